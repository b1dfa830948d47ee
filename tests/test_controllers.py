"""Constraint-satisfaction suite of the body controllers.

Property-based over random robots (2-6 modules), configurations inside the limits (exactly straight
and exactly at limits included), feasible and infeasible tip commands and random mixtures.
Feasibility is decided independently of the QP path, by a linear program (scipy's HiGHS).
"""
from __future__ import annotations

import copy

import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, given, settings, strategies as st
from scipy.optimize import linprog

import flexopt
from flexopt.control import ControllerSettings, make_controller
from flexopt.control.limits import limit_violation
from flexopt.learning import OnlineGMM
from flexopt.robot import RobotSpec

DT = 0.01


def make_robot(modules: int, rest: float = 0.05, radius: float = 0.02) -> flexopt.Robot:
    return flexopt.load_robot(RobotSpec(name=f"r{modules}", modules=modules, rest_length=rest,
                                        radius=radius, max_elongation=0.8, max_bending=3.0,
                                        nominal_elongation=0.4, insertion=(-0.4, 0.3), pivot=0.6))


def random_configuration(robot, rng, mode: str) -> np.ndarray:
    """A configuration inside every hard limit; mode 'random', 'straight' or 'limits'."""
    q = robot.initial_configuration()
    q[2] = rng.uniform(max(robot.lower[2], -robot.n_modules * robot.max_length * 0.95), 0.25)
    tilt = rng.uniform(0, robot.max_pivot * 0.9)
    ang = rng.uniform(0, 2 * np.pi)
    q[0], q[1] = tilt * np.cos(ang), tilt * np.sin(ang)
    for m, (ix, iy) in enumerate(robot.bending_indices):
        li = robot.length_indices[m]
        if mode == "straight":
            q[ix] = q[iy] = 0.0
            q[li] = rng.uniform(robot.rest_length, robot.max_length)
        elif mode == "limits":
            a = rng.uniform(0, 2 * np.pi)
            q[ix], q[iy] = robot.max_bending * np.cos(a), robot.max_bending * np.sin(a)
            q[li] = robot.max_length if rng.random() < 0.5 else robot.rest_length
        else:
            bend = rng.uniform(0, 0.6 * robot.max_bending)
            a = rng.uniform(0, 2 * np.pi)
            q[ix], q[iy] = bend * np.cos(a), bend * np.sin(a)
            q[li] = rng.uniform(robot.rest_length, robot.max_length)
    if mode == "limits":
        q[0], q[1] = robot.max_pivot * np.cos(ang), robot.max_pivot * np.sin(ang)
    return q


def random_mixture(robot, q, rng) -> OnlineGMM:
    """A random model of explored space around the current body (K components in [L, P])."""
    k = int(rng.integers(2, 12))
    sig = np.linspace(0, robot.n_modules, k)
    pts = robot.point(q, sig) + rng.normal(0, robot.radius, (k, 3))
    dist = robot.distance_from_trocar(q, sig) + rng.normal(0, robot.radius, k)
    means = np.column_stack([dist, pts])
    covs = []
    for _ in range(k):
        a = rng.normal(0, robot.radius, (4, 4))
        covs.append(a @ a.T + (robot.radius ** 2) * np.eye(4))
    pri = rng.dirichlet(np.ones(k))
    return OnlineGMM.from_mixture(pri, means, np.array(covs), 100, robot.rest_length,
                                  robot.radius ** 2 * np.eye(4))


class Limits:
    """The hard limits on dq of a step, read off its QP (bounds, polygons and user rows: the
    rows without a slack)."""

    def __init__(self, problem):
        n = problem.n_dq
        keep = problem.hard_rows
        self.lb, self.ub = problem.lb[:n], problem.ub[:n]
        self.G, self.h = problem.G[keep, :n], problem.h[keep]

    def with_rows(self, g: np.ndarray, h: np.ndarray) -> "Limits":
        """These limits and the rows g dq <= h."""
        out = copy.copy(self)
        out.G, out.h = np.vstack([self.G, g]), np.concatenate([self.h, h])
        return out


def trocar_rows(ctrl, q, v):
    """(A, b, G, h) of the trocar constraint A dq = b and its slip bound G dq <= h (slacked in
    the QP, exact whenever it can be kept; no rows where the step cannot reach it) of the step
    at q, or None when no body crosses the port (checked against finite differences in
    test_stepfunction)."""
    problem = ctrl.build(q, v, DT)
    rows = problem.eq_rows.get("trocar")
    if rows is None:
        return None
    # the slip rows are in the QP only where the step can reach their bound (build_qp)
    slip, n = problem.g_rows.get("trocar_slip", slice(0)), problem.n_dq
    return problem.A[rows, :n], problem.b[rows], problem.G[slip, :n], problem.h[slip]


def lp_feasible(a_eq, b_eq, limits, margin: float = 1e-7) -> bool:
    """Is there a dq with a_eq dq = b_eq strictly inside the step's linear limits, by ``margin``
    (rad or m)? (independent of the QP). The margin keeps the oracle off the knife edge where
    HiGHS's own feasibility tolerance (1e-7) would call feasible what is not, to 1e-10."""
    lb, ub = limits.lb + margin, limits.ub - margin
    if np.any(lb > ub):
        return False
    res = linprog(np.zeros(a_eq.shape[1]), A_ub=limits.G, b_ub=limits.h - margin, A_eq=a_eq, b_eq=b_eq,
                  bounds=list(zip(lb, ub)), method="highs")
    return res.status == 0


def constraint_case(data):
    modules = data.draw(st.integers(2, 6), label="modules")
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1), label="seed"))
    mode = data.draw(st.sampled_from(["random", "straight", "limits"]), label="mode")
    speed = data.draw(st.sampled_from([0.005, 0.03, 0.3, 5.0]), label="speed")
    robot = make_robot(modules)
    q = random_configuration(robot, rng, mode)
    direction = rng.normal(size=3)
    v = speed * direction / np.linalg.norm(direction)
    return robot, q, v, rng


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_qp_keeps_hard_limits_and_meets_feasible_tasks(data):
    robot, q, v, rng = constraint_case(data)
    ctrl = make_controller("qp", robot, compiled=False)  # a new size per example: not worth compiling
    ctrl.reset(q)
    ctrl.model = random_mixture(robot, q, rng)
    assert limit_violation(robot, q) <= 1e-12
    mixture = ctrl.model.to_dict()
    limits = Limits(ctrl.build(q, v, DT))
    trocar = trocar_rows(ctrl, q, v)
    ctrl.model = OnlineGMM.from_dict(mixture)  # build() leaves the model as it was; to be sure
    result = ctrl.step(q, v, DT)
    dq = result.dq
    assert np.all(np.isfinite(dq))
    assert limit_violation(robot, q + dq) <= 1e-9
    assert np.all(dq >= limits.lb - 1e-9) and np.all(dq <= limits.ub + 1e-9)  # rate bounds too
    jac = robot.point_jacobian(q, float(robot.n_modules))
    tip_ok = lp_feasible(jac, v * DT, limits)
    if tip_ok:
        assert result.tip_residual <= 1e-9, result.status
        assert not result.scaled
        if trocar is not None and lp_feasible(np.vstack([jac, trocar[0]]), np.concatenate([v * DT, trocar[1]]),
                                              limits.with_rows(trocar[2], trocar[3])):
            assert np.linalg.norm(trocar[0] @ dq - trocar[1]) <= 1e-9
            assert np.all(trocar[2] @ dq <= trocar[3] + 1e-9)  # the port point's slip bound
            assert result.status == "optimal"
    else:
        assert result.scaled
        # the executed part keeps the command's direction: J dq = alpha v dt
        np.testing.assert_allclose(jac @ dq, result.tip_scale * v * DT, atol=1e-9)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_every_controller_is_finite_and_qp_recovers(data):
    robot, q0, v, rng = constraint_case(data)
    for name in ("qp", "pinv", "closest", "ik"):
        ctrl = make_controller(name, robot, compiled=False)
        ctrl.reset(q0)
        q = q0.copy()
        for _ in range(3):
            result = ctrl.step(q, v, DT)
            assert np.all(np.isfinite(result.dq)), name
            if name == "qp":
                assert limit_violation(robot, q + result.dq) <= 1e-9
                q = q + result.dq
        if name == "qp":
            # recovers: after any of these commands (infeasible ones included), a command that
            # is feasible (stay) is met exactly again, unscaled, inside every limit
            result = ctrl.step(q, np.zeros(3), DT)
            assert result.status in ("optimal", "trocar_relaxed"), result.status
            assert not result.scaled and result.tip_residual <= 1e-9
            assert limit_violation(robot, q + result.dq) <= 1e-9


def analytic_null_space_solution(a_ls, b_ls, c_eq, d_eq):
    """argmin ||A dq - b||^2 subject to C dq = d, by the null space of C (no limits)."""
    particular = np.linalg.pinv(c_eq) @ d_eq
    _, sv, vt = np.linalg.svd(c_eq)
    basis = vt[np.sum(sv > 1e-12):].T
    z = np.linalg.lstsq(a_ls @ basis, b_ls - a_ls @ particular, rcond=None)[0]
    return particular + basis @ z


@pytest.mark.parametrize("modules, insertion", [(2, -0.05), (3, 0.02), (4, -0.12)])
def test_qp_without_active_limits_equals_null_space_least_squares(modules, insertion):
    robot = make_robot(modules)
    rng = np.random.default_rng(modules)
    q = random_configuration(robot, rng, "random")
    q[robot.length_indices] = robot.nominal_length
    q[2] = insertion
    # straight modules up to the port, so that the body passes through it: the trocar task has
    # no offset to correct and no limit binds
    outside = int(np.ceil(-insertion / robot.nominal_length)) if insertion < 0 else 0
    q[robot.bending_indices[:outside].ravel()] = 0.0
    # small steps: no rate bound binds; the explored-space rule off (its path is the origin alone
    # after a reset, so it would bind on any body inside)
    ctrl = make_controller("qp", robot, tube_bound=0.0, gain=0.5, explored_rule=False, compiled=False)
    ctrl.reset(q)
    ctrl.model = random_mixture(robot, q, rng)
    v = np.array([0.003, -0.002, 0.004])
    problem = ctrl.build(q, v, DT)
    targets = problem.targets
    trocar = trocar_rows(ctrl, q, v)
    tip = robot.point(q, float(modules))
    # E[L | P_tip] of the model the step uses (the step itself then learns the tip sample)
    mu_l, _ = flexopt.gmr(ctrl.model.priors, ctrl.model.means, ctrl.model.covariances, tip[None], [1, 2, 3], [0])
    result = ctrl.step(q, v, DT)
    assert result.active == [], result.active
    jac = robot.point_jacobian(q, float(modules))
    c_eq, d_eq = jac, v * DT
    if trocar is not None:
        c_eq, d_eq = np.vstack([jac, trocar[0]]), np.concatenate([d_eq, trocar[1]])
    # the cost rebuilt here from the targets, not taken from the QP
    s = ctrl.settings
    d = np.ones(robot.n_dof)
    d[[0, 1]] = robot.rest_length
    d[robot.bending_indices.ravel()] = robot.rest_length
    sel = np.zeros((modules, robot.n_dof))
    sel[np.arange(modules), robot.length_indices] = 1.0
    lengths = q[robot.length_indices]
    g = min(s.gain * DT, 1)
    w = np.sqrt(targets.weight)
    track = np.vstack([w[i] * targets.J[i] for i in range(len(w))])
    lateral = np.vstack([(np.eye(3) - np.outer(t, t)) @ targets.J[i] for i, t in enumerate(targets.tangent)])
    dist_row = np.zeros(robot.n_dof)
    dist_row[[2, *robot.length_indices]] = 1.0
    # bending energy sum theta^2 / L: rows L0 sqrt(L0 / L_m) on each bending coordinate
    bend_cols = robot.bending_indices
    spread = np.zeros((2 * modules, robot.n_dof))
    spread_scale = np.repeat(robot.rest_length * np.sqrt(robot.rest_length / lengths), 2)
    spread[np.arange(2 * modules), bend_cols.ravel()] = spread_scale
    a_ls = np.vstack([track, np.sqrt(s.lateral_weight) * lateral, np.sqrt(s.length_weight) * sel,
                      np.sqrt(s.damping) * np.diag(d), np.sqrt(s.distance_weight) * dist_row,
                      np.sqrt(s.shape_weight) * spread])
    b_ls = np.concatenate([np.concatenate([w[i] * g * targets.error[i] for i in range(len(w))]),
                           np.zeros(3 * len(w)),
                           np.sqrt(s.length_weight) * g * (ctrl.nominal_length - lengths),
                           np.zeros(robot.n_dof),
                           [np.sqrt(s.distance_weight) * g * (mu_l[0, 0] - dist_row @ q)],
                           -np.sqrt(s.shape_weight) * g * spread_scale * q[bend_cols.ravel()]])
    expected = analytic_null_space_solution(a_ls, b_ls, c_eq, d_eq)
    assert np.linalg.norm(result.dq - expected) <= 1e-8 * max(np.linalg.norm(expected), 1e-6)


def test_pinv_equals_algorithm_3():
    robot = make_robot(3)
    rng = np.random.default_rng(1)
    q = random_configuration(robot, rng, "random")
    ctrl = make_controller("pinv", robot, compiled=False)
    ctrl.reset(q)
    ctrl.model = random_mixture(robot, q, rng)
    v = np.array([0.01, 0.0, 0.02])
    result = ctrl.step(q, v, DT)
    t = result.targets
    np.testing.assert_allclose(result.dq, algorithm_3(robot.point_jacobian(q, 3.0), v * DT, t.J, t.V), atol=1e-12)


def algorithm_3(jac, tip_step, point_jacobians, displacements):
    """dq = J^+ v dt + mean_i (I - J^+ J) J_i^+ V_i written out independently: the null-space
    projector from an orthonormal basis, the pseudo-inverses by least squares."""
    _, sv, vt = np.linalg.svd(jac)
    basis = vt[np.sum(sv > 1e-12):].T
    proj = basis @ basis.T
    terms = [proj @ np.linalg.lstsq(j, d, rcond=None)[0] for j, d in zip(point_jacobians, displacements)]
    return np.linalg.lstsq(jac, tip_step, rcond=None)[0] + np.mean(terms, axis=0)


BACKENDS = [s for s in ("daqp", "osqp", "quadprog", "piqp", "clarabel", "proxqp")
            if s in qpsolvers.available_solvers]


@pytest.mark.parametrize("solver", [s for s in BACKENDS if s != "daqp"])
def test_backends_agree(solver):
    robot = make_robot(3)
    rng = np.random.default_rng(3)
    for mode in ("random", "limits", "straight"):
        q = random_configuration(robot, rng, mode)
        v = rng.normal(size=3) * 0.02
        steps = {}
        for name in ("daqp", solver):
            ctrl = make_controller("qp", robot, solver=name, compiled=False)
            ctrl.reset(q)
            ctrl.model = random_mixture(robot, q, np.random.default_rng(7))
            steps[name] = ctrl.step(q, v, DT)
        assert steps[solver].status == steps["daqp"].status
        np.testing.assert_allclose(steps[solver].dq, steps["daqp"].dq, atol=1e-6)


def test_infeasible_command_is_scaled_in_its_direction():
    robot = make_robot(2)
    q = robot.initial_configuration()
    q[2] = -0.05
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    v = np.array([0.0, 3.0, 3.0])  # far beyond the rate bounds
    result = ctrl.step(q, v, DT)
    assert result.scaled and result.status == "tip_scaled"
    assert 0 < result.tip_scale < 1
    jac = robot.point_jacobian(q, 2.0)
    np.testing.assert_allclose(jac @ result.dq, result.tip_scale * v * DT, atol=1e-10)
    assert limit_violation(robot, q + result.dq) == 0.0
    # what stopped it is named: a coordinate at its rate bound (by its name in the layout)
    assert result.active and set(result.active) <= set(robot.layout.names) | {"tilt", "bending1", "bending2"}
    lb, ub = Limits(ctrl.build(q, v, DT)).lb, Limits(ctrl.build(q, v, DT)).ub
    at_bound = {robot.layout.names[j] for j in range(robot.n_dof)
                if min(result.dq[j] - lb[j], ub[j] - result.dq[j]) <= 1e-9}
    assert at_bound and at_bound <= set(result.active)


def test_measured_q_outside_limits_is_brought_back():
    robot = make_robot(2)
    q = robot.initial_configuration()
    q[robot.length_indices[0]] = robot.max_length + 1e-3  # noise on the measurement
    ctrl = make_controller("qp", robot)
    ctrl.reset(robot.initial_configuration())
    result = ctrl.step(q, np.array([0, 0, 0.01]), DT)
    assert limit_violation(robot, q + result.dq) <= 1e-12
    assert np.all(np.isfinite(result.dq))


def test_settings_are_validated_and_round_trip():
    s = ControllerSettings.from_dict({"R": 0.01, "solver": "osqp", "body_points": [0.5, 1.0]})
    assert ControllerSettings.from_dict(s.to_dict()) == s
    with pytest.raises(flexopt.ConfigError, match="R must be > 0, got -1"):
        ControllerSettings.from_dict({"R": -1})
    with pytest.raises(flexopt.ConfigError, match=r"gains: unknown key; did you mean gain\?"):
        ControllerSettings.from_dict({"gains": 1})
    with pytest.raises(flexopt.ConfigError, match="unknown controller 'foo'"):
        make_controller("foo", make_robot(2))


def test_step_arguments_are_checked():
    robot = make_robot(2)
    ctrl = make_controller("qp", robot)
    q = robot.initial_configuration()
    with pytest.raises(flexopt.InputError, match="tip_velocity must be finite"):
        ctrl.step(q, [np.nan, 0, 0], DT)
    with pytest.raises(flexopt.InputError, match="q must have shape"):
        ctrl.step(q[:3], [0, 0, 0], DT)
    with pytest.raises(flexopt.InputError, match="dt must be a positive"):
        ctrl.step(q, [0, 0, 0], -1.0)


def test_trocar_sigma_is_the_body_index_at_the_port():
    rng = np.random.default_rng(4)
    for modules in (2, 3, 5):
        robot = make_robot(modules)
        for i in range(400):
            q = random_configuration(robot, rng, "random")
            if i % 4 == 0:  # exactly at a module end (or the tip) at the port
                q[2] = -np.sum(q[robot.length_indices][:rng.integers(1, modules + 1)])
            tip = robot.distance_from_trocar(q, float(modules))
            sigma = robot.layout.trocar_sigma(q)
            if q[2] >= 0 or tip <= 0:
                assert sigma is None
            else:
                assert sigma == pytest.approx(float(robot.sigma_at_distance(q, 0.0)), abs=1e-12)
                assert robot.distance_from_trocar(q, sigma) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("seed", [0, 4])
def test_a_fast_null_space_step_puts_the_tip_on_its_command_to_second_order(seed, monkeypatch):
    """Where the tip is at q + dq (forward kinematics), not only J dq, is what the command asks
    for: a step that reshapes the body fast (targets far off, a high gain) misses the commanded
    tip by the linearisation's second order, 50-150 um here; the second-order correction takes
    it to the third order, a twentieth of that."""
    from flexopt.control.controllers import QPController

    robot = make_robot(3)
    rng = np.random.default_rng(seed)
    q = random_configuration(robot, rng, "random")
    model = random_mixture(robot, q, rng)
    v = np.array([0.01, 0.0, 0.0])

    def miss() -> float:
        ctrl = make_controller("qp", robot, gain=100.0, compiled=False)
        ctrl.reset(q)
        ctrl.model = OnlineGMM.from_dict(model.to_dict())
        result = ctrl.step(q, v, DT)
        assert result.status == "optimal"
        return float(np.linalg.norm(robot.point(q + result.dq, 3.0) - robot.point(q, 3.0) - v * DT))

    corrected = miss()
    monkeypatch.setattr(QPController, "SECOND_ORDER_TOL", np.inf)  # first order only
    first_order = miss()
    assert first_order > 2e-5 and corrected <= first_order / 20
