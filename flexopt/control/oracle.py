"""The oracle: an upper bound of what the robot can do on a scene, for comparisons only.

Unlike every other controller it knows the organs. At each step it solves a nonlinear program
(CasADi, IPOPT) over the step dq:

    maximise    t  -  eps ||D dq||^2 / L0^2  -  eps_L ||L + dL - L_nom||^2 / L0^2,   t <= r
    subject to  P_tip(q + dq) = tip + v dt                        the surgeon's command, exactly
                P(q + dq, s) = 0, distance(q + dq, s) = 0          the trocar (s: the body index
                                                                  at the port, a variable)
                |theta_m| <= max_bending, |tilt| <= max_pivot    the limits, exactly (circles; an
                                                                  actuated model's chambers in
                                                                  their ranges instead of the
                                                                  bending circles)
                lb <= dq <= ub                                   box and rates, as the QP's
                c_jk(q + dq) - r >= t                            every body point j inside the
                                                                  patient, every organ k

with c_jk the first-order distance of point j from ellipsoid k ((f - 1) / |grad f|, f the
ellipsoid's normalised radius: exact on its surface and for spheres), r the body radius; points
less than one body radius behind the tip are left out of the epigraph (their clearance is the
surgeon's: the tip is on its command). t is capped at one body radius: a greedy step that
buys clearance it does not need (straight modules at full length, far from every organ) leaves
the body where the rates cannot take it back when the tip later turns toward an organ (it did:
7 mm against ik's 17 mm on a small scene, uncapped); below the cap, the module lengths are
pulled to nominal as in the QP.

Each step is solved first by a warm-started SQP (WarmSQP: 2-4 QPs, daqp, from the previous step's
solution and multipliers); when it fails (an infeasible QP, a stalled line search, no
convergence) by IPOPT as before: warm-started from the previous step's solution, then cold. When
the command cannot be met, the tip and the trocar become heavy penalties (status
"limits_relaxed"). Both solve the same NLP to the same tolerance on its constraints. Units: m,
rad, s.
"""
from __future__ import annotations

from collections import Counter
from functools import lru_cache

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..robot import Robot, pcc
from ..robot.actuation import ActuationSpec, actuator_lengths
from ..robot.configuration import Layout
from .base import Controller, StepResult
from .limits import limit_violation, project_to_limits, rate_bounds
from .oracle_sqp import WarmSQP
from .settings import ControllerSettings
from .zones import Zone

#: Weights of the step's size and of the module lengths' distance from nominal against the
#: clearance (m) in the objective: tie-breakers.
STEP_WEIGHT, POSTURE_WEIGHT = 1e-3, 1e-2
#: Weight of the tip and trocar residuals (m^2) when they are relaxed.
RELAXED = 1e6
#: Body points of the epigraph per module, and points along the rigid shaft when it is inside.
POINTS_PER_MODULE, SHAFT_POINTS = 4, 3

#: Warm-started from the previous step's primal solution only: its multipliers, with a small
#: initial barrier, made IPOPT fail 5x more often on the insertion scene (127 of 1000 steps, 26 so).
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-9,
                 "ipopt.constr_viol_tol": 1e-10, "ipopt.max_iter": 200}


@lru_cache(maxsize=16)
def oracle_problem(layout: Layout, n_organs: int, max_bending: float, max_pivot: float,
                   actuation: ActuationSpec | None = None, rest_length: float = 0.0):
    """(the NLP solver (IPOPT), the SQP's derivatives and values, its number of epigraph points,
    the bounds of its constraints g (lbg, ubg), the body indices of its points) for a robot layout
    and a number of organs; with ``actuation`` (and the modules' ``rest_length``, m) every
    actuator's length in its range (actuation.actuator_lengths) replaces the bending circles. Variables x = [dq (n), t, s, tip slack (3), trocar slack (3)];
    parameters p = [q (n), tip target (3), crossing (1), point weights (S), L0, radius, nominal
    length, organs (n_organs x 15: center, semi-axes, rotation matrix row-major)]. The SQP's
    functions are those of the exact problem (slacks zero) over z = [dq, t, s]: derivatives (z, p,
    lam) -> (f, g, grad f, jac g, hess of f + lam' g), dense; values (z, p) -> (f, g)."""
    n, m = layout.n_dof, layout.n_modules
    dq, t, s = ca.SX.sym("dq", n), ca.SX.sym("t"), ca.SX.sym("s")
    e_tip, e_troc = ca.SX.sym("e_tip", 3), ca.SX.sym("e_troc", 3)
    sigma = tuple(np.arange(0, POINTS_PER_MODULE * m + 1) / POINTS_PER_MODULE)
    n_points = len(sigma) + SHAFT_POINTS
    q, target, crossing = ca.SX.sym("q", n), ca.SX.sym("target", 3), ca.SX.sym("crossing")
    weights, l0, radius = ca.SX.sym("w", n_points), ca.SX.sym("l0"), ca.SX.sym("radius")
    nominal = ca.SX.sym("nominal")
    organs = ca.SX.sym("organs", 15 * n_organs)
    qn = q + dq
    points = pcc.build_points_function(layout, sigma)(qn)
    base = points[:, 0]
    shaft = [base * ((k + 1) / (SHAFT_POINTS + 1)) for k in range(SHAFT_POINTS)]
    every = ca.horzcat(points, *shaft)
    tip = pcc.build_points_function(layout, (float(m),))(qn)
    port = pcc.frame_expr(qn, s, layout)[1]
    distance = ca.dot(ca.vertcat(*layout.distance_row(s)), qn)
    g, lbg, ubg = [tip - target - e_tip, crossing * (port - e_troc), crossing * distance], [0.0] * 7, [0.0] * 7
    for tilt in [ca.vertcat(*[qn[i] for i in layout.pivot])]:
        g.append(ca.sumsqr(tilt))
        lbg.append(-ca.inf)
        ubg.append(max_pivot ** 2)
    if actuation is None:
        for idx in layout.bending:
            g.append(qn[int(idx[0])] ** 2 + qn[int(idx[1])] ** 2)
            lbg.append(-ca.inf)
            ubg.append(max_bending ** 2)
    else:
        bending = ca.horzcat(*[ca.vertcat(*[qn[int(i)] for i in column]) for column in layout.bending.T])  # (M, 2)
        backbone = ca.vertcat(*[qn[int(i)] for i in layout.lengths])
        actuators = actuator_lengths(actuation, bending, backbone)  # (M, n), m
        shortest, longest = actuation.length_range(rest_length)
        g.append(ca.vec(actuators))
        lbg += [shortest] * actuators.numel()
        ubg += [longest] * actuators.numel()
    big = 10.0  # m: a point out of the epigraph (weight 0) is never binding
    for k in range(n_organs):
        o = organs[15 * k:15 * (k + 1)]
        center, axes, rot = o[0:3], o[3:6], ca.reshape(o[6:15], 3, 3).T
        for j in range(n_points):
            y = (rot.T @ (every[:, j] - center)) / axes
            f = ca.norm_2(y)
            grad = ca.norm_2(rot @ (y / axes)) / ca.fmax(f, 1e-12)
            clearance = (f - 1.0) / grad - radius
            g.append(clearance - t + (1.0 - weights[j]) * big)
            lbg.append(0.0)
            ubg.append(ca.inf)
    scale = ca.SX.ones(n)
    for j in layout.angles:
        scale[int(j)] = l0
    lengths = ca.vertcat(*[qn[int(i)] for i in layout.lengths])
    objective = (-t + STEP_WEIGHT * ca.sumsqr(scale * dq) / l0 ** 2 + POSTURE_WEIGHT * ca.sumsqr(lengths - nominal) / l0 ** 2
                 + RELAXED * (ca.sumsqr(e_tip) + ca.sumsqr(e_troc)) / l0 ** 2)
    x = ca.vertcat(dq, t, s, e_tip, e_troc)
    p = ca.vertcat(q, target, crossing, weights, l0, radius, nominal, organs)
    g = ca.vertcat(*g)
    solver = ca.nlpsol("oracle", "ipopt", {"x": x, "p": p, "f": objective, "g": g}, dict(IPOPT_OPTIONS, expand=True))
    # the SQP's functions: the command exact, so the slacks are zero and left out (z = [dq, t, s])
    z = ca.vertcat(dq, t, s)
    slack = ca.vertcat(e_tip, e_troc)
    f_z, g_z = (ca.substitute(e, slack, ca.SX.zeros(6)) for e in (objective, g))
    lam = ca.SX.sym("lam", g.shape[0])
    hessian = ca.densify(ca.hessian(f_z + ca.dot(lam, g_z), z)[0])
    derivatives = ca.Function("oracle_sqp", [z, p, lam],
                              [f_z, g_z, ca.densify(ca.gradient(f_z, z)), ca.densify(ca.jacobian(g_z, z)), hessian],
                              ["z", "p", "lam"], ["f", "g", "grad", "jac", "hess"])
    values = ca.Function("oracle_values", [z, p], [f_z, g_z], ["z", "p"], ["f", "g"])
    return (solver, derivatives, values, n_points, np.asarray(lbg, float), np.asarray(ubg, float),
            np.asarray(sigma))


class OracleController(Controller):
    """Knows the organs: per step an NLP (IPOPT) keeps the tip command, the trocar and every limit
    and maximises the body's smallest clearance (module docstring). ``organs``: the scene's organs
    as zones (ellipsoids or spheres, m). An upper bound for comparisons, never a body controller
    of a real robot (which does not know its organs)."""

    name = "oracle"
    uses_reference = False
    orients = False  # its NLP holds the tip's position only

    def __init__(self, robot: Robot, settings: ControllerSettings | None = None, organs: tuple[Zone, ...] = ()):
        super().__init__(robot, settings)
        if robot.arm is not None:  # its NLP is written in the ideal carrier's pivot and insertion
            raise ConfigError(f"controller 'oracle' drives the ideal carrier only; {robot.name} is on the arm "
                              f"{robot.spec.carrier.arm!r}")
        for zone in organs:
            if zone.type not in ("ellipsoid", "sphere"):
                raise ConfigError(f"oracle: organs must be ellipsoids or spheres, got {zone.type!r}")
        self.organs = tuple(organs)
        (self._solver, derivatives, values, self._n_points, self._lbg, self._ubg,
         self._sigma) = oracle_problem(robot.layout, len(self.organs), robot.max_bending, robot.max_pivot,
                                       robot.actuation, robot.rest_length if robot.actuation else 0.0)
        layout = robot.layout
        scale = np.full(layout.n_dof + 2, 1.0 / robot.rest_length)  # m -> L0; rad, t (m) and s as they are
        scale[layout.angles] = 1.0
        scale[layout.n_dof + 1] = 1.0
        self._sqp = WarmSQP(derivatives, values, self._lbg, self._ubg, scale, layout.bending)
        #: how each step was solved: "sqp", else IPOPT "warm", "cold" or "relaxed"
        self.solves: Counter[str] = Counter()
        packed = []
        for zone in self.organs:
            axes = zone.semi_axes if zone.type == "ellipsoid" else (zone.radius,) * 3
            rot = np.eye(3) if zone.type == "sphere" else zone.rotation_matrix
            packed.append(np.concatenate([zone.center, axes, rot.ravel()]))
        self._organs = np.concatenate(packed) if packed else np.zeros(0)
        self._warm: np.ndarray | None = None  # the previous step's solution x
        self._lam = np.zeros(len(self._lbg))  # and its constraints' multipliers

    def reset(self, q0) -> None:
        super().reset(q0)
        self._warm = None
        self._lam = np.zeros(len(self._lbg))

    def _weights(self, q: np.ndarray) -> np.ndarray:
        """1 for the epigraph's points inside the patient and one radius or more behind the tip."""
        layout = self.layout
        distance = layout.distance(q, self._sigma)
        tip = layout.tip_distance(q)
        body = (distance > 0) & (tip - distance >= self.robot.radius)
        insertion = q[layout.insertion]
        shaft = np.full(self._n_points - len(self._sigma), insertion > 0)
        return np.concatenate([body, shaft]).astype(float)

    def _step(self, state, v, planned=False):
        q, dt = state.q, state.dt
        robot, layout = self.robot, self.layout
        rates = rate_bounds(layout, self.settings, dt)
        lb, ub = np.maximum(robot.lower - q, -rates), np.minimum(robot.upper - q, rates)
        lb, ub = np.minimum(lb, 0.0), np.maximum(ub, 0.0)  # q measured outside: stay is allowed
        tip = state.tip
        sigma_t = layout.trocar_sigma(q)
        crossing = sigma_t is not None
        p = np.concatenate([q, tip + v * dt, [float(crossing)], self._weights(q),
                            [robot.rest_length, robot.radius, self.nominal_length], self._organs])
        n = layout.n_dof
        big = np.inf
        lbx = np.concatenate([lb, [-big, 0.0], np.zeros(6)])
        ubx = np.concatenate([ub, [robot.radius, float(layout.n_modules)], np.zeros(6)])
        x0 = np.concatenate([np.zeros(n), [0.0, sigma_t or 0.0], np.zeros(6)])
        cold = dict(p=p, lbg=self._lbg, ubg=self._ubg, x0=x0)
        warm = cold if self._warm is None else dict(cold, x0=np.concatenate(
            [self._warm[:n].clip(lb, ub), self._warm[n:n + 1], [sigma_t or 0.0], np.zeros(6)]))
        status, relaxed = "optimal", False
        solved = self._sqp.solve(warm["x0"][:n + 2], self._lam, p, lbx[:n + 2], ubx[:n + 2], crossing)
        if solved is not None:
            x, self._lam = np.concatenate([solved[0], np.zeros(6)]), solved[1]
            self.solves["sqp"] += 1
        else:
            # IPOPT: warm, then cold with the command exact; then the tip and the trocar as heavy
            # penalties
            for attempt, given in enumerate((warm, cold, cold)):
                if attempt == 2:
                    lbx[n + 2:], ubx[n + 2:] = -big, big
                    status, relaxed = "limits_relaxed", True
                out = self._solver(lbx=lbx, ubx=ubx, **given)
                if self._solver.stats()["success"]:
                    break
            self.solves["relaxed" if attempt == 2 else "warm" if attempt == 0 and self._warm is not None
                        else "cold"] += 1
            x, lam = np.asarray(out["x"]).ravel(), np.asarray(out["lam_g"]).ravel()
            self._lam = lam if np.all(np.isfinite(lam)) else np.zeros(len(self._lbg))
        self._warm = x
        dq = np.clip(x[:n], lb, ub)
        if not np.all(np.isfinite(dq)):
            dq = np.zeros(n)
            status = "solver_failed"
        if limit_violation(robot, q + dq) > 1e-12:
            dq = project_to_limits(robot, q + dq) - q
        residual = float(np.linalg.norm(robot.point_jacobian(q, float(layout.n_modules)) @ dq - v * dt))
        return StepResult(dq, residual, status=status, scaled=relaxed, trocar_relaxed=relaxed and crossing,
                          tip_scale=1.0)
