"""Body controllers behind one interface: ``qp`` (default), ``pinv``, ``closest``, ``ik``.

A controller knows the robot, its configuration and the tip commands it received; never the
organs (paper §1): what it knows of free space it learned from the tip. Every ``step`` adds the
current tip sample xi = [L_tip, P_tip] to the controller's online model (Algorithm 3, last line).
Units: q in rad and m, tip velocity in m/s, dt in s, dq per step in q's units.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError, InputError
from ..learning import OnlineGMM, initial_model
from ..robot import Robot, RobotSpec
from ..robot.robot import StepKinematics
from ..validation import as_array
from .limits import active_limits, limit_violation, project_to_limits, step_limits
from .distance import distance_task
from .qp import build_qp, check_solver, least_squares_rows, solve_qp, tube_rows
from .settings import ControllerSettings
from .state import ControllerState
from .stepfunction import CompiledStep, StepNumbers
from .targets import BodyTargets, body_targets, default_body_points, desired_distances
from .timing import StepTimer
from .trocar import trocar_sigma, trocar_task


@dataclass
class StepResult:
    """One control step.

    dq: (n_dof,) configuration step to apply (rad and m).
    tip_residual: ||J_tip dq - v dt||, m (first order), against the whole command.
    trocar_residual: distance of the body from the port after dq to first order, m (0 if no soft
        body crosses the port).
    status: "optimal", "trocar_relaxed", "tip_scaled", "solver_failed" or "unconstrained".
    tip_scale: the fraction alpha of the tip command that was executed (1 = all of it).
    scaled: whether the tip command had to be scaled to keep the hard limits.
    trocar_relaxed: whether the hard trocar constraint was infeasible and became a penalty.
    tube_slack: largest slack of the variability tube (0 = every point inside its tube).
    active: names of the binding hard limits.
    time_s: wall time of the step, s.
    targets: the body targets used (None for ``ik``).
    """

    dq: np.ndarray
    tip_residual: float
    trocar_residual: float = 0.0
    status: str = "optimal"
    tip_scale: float = 1.0
    scaled: bool = False
    trocar_relaxed: bool = False
    tube_slack: float = 0.0
    active: list[str] = field(default_factory=list)
    time_s: float = 0.0
    targets: BodyTargets | None = None


class Controller:
    """Base class: the online model of free space and the per-step bookkeeping."""

    name = "base"
    #: Whether the step computes the body targets (the learned model's GMR and LQR).
    uses_targets = False

    def __init__(self, robot: Robot, settings: ControllerSettings | None = None):
        self.robot = robot
        self.settings = settings or ControllerSettings()
        s = self.settings
        self.sigma = (np.asarray(s.body_points, float) if s.body_points is not None
                      else default_body_points(robot.n_modules))
        if np.any(self.sigma > robot.n_modules) or np.any(self.sigma < 0):
            raise ConfigError(f"controller: body_points must lie in [0, {robot.n_modules}], "
                              f"got {self.sigma.tolist()}")
        self._sigma_key = tuple(self.sigma.tolist())
        self._kin: tuple[bytes, StepKinematics, float | None] | None = None
        self._numbers_of: tuple[tuple[bytes, float], StepNumbers] | None = None
        self._compiled: CompiledStep | None = None
        elong = robot.spec.nominal_elongation if s.nominal_elongation is None else s.nominal_elongation
        self.nominal_length = robot.rest_length * (1.0 + elong)
        self.model: OnlineGMM | None = None
        self.steps = 0
        #: Optional clock of the parts of each step (see :mod:`flexopt.control.timing`).
        self.timer: StepTimer | None = None

    def reset(self, q0) -> None:
        """Initialise the online model from the robot's backbone at q0 (Algorithm 2)."""
        q0 = self.robot.check_q(q0, "q0")
        std = self.settings.sample_std or self.robot.radius / 2
        self.model = initial_model(self.robot, q0, lam=self.settings.lam, sigma_hat=std ** 2 * np.eye(4),
                                   exact_counts=self.settings.exact_counts)
        self.steps = 0

    def state(self) -> ControllerState:
        """Everything that changes per step, as plain data (copies): see ControllerState."""
        return ControllerState(self.name, self.robot.spec.to_dict(), self.settings.to_dict(), self.steps,
                               None if self.model is None else self.model.to_dict())

    def restore(self, state: ControllerState) -> None:
        """Continue from ``state`` (from :meth:`state` of a controller of the same name, robot and
        settings): the commands that follow are bit-identical to those of the saved controller."""
        for what, mine, theirs in (("controller", self.name, state.controller),
                                   ("robot", self.robot.spec.to_dict(), state.robot),
                                   ("settings", self.settings.to_dict(), state.settings)):
            if mine != theirs:
                raise ConfigError(f"controller state: {what} differs from this controller's "
                                  f"({theirs!r} != {mine!r})")
        self.model = None if state.model is None else OnlineGMM.from_dict(state.model)
        self.steps = int(state.steps)
        self._kin = self._numbers_of = None

    def _check_step(self, q, tip_velocity, dt) -> tuple[np.ndarray, np.ndarray, float]:
        q = self.robot.check_q(q)
        v = as_array("tip_velocity", tip_velocity, (3,))
        if isinstance(dt, bool) or not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
        if self.model is None or self.model.n_components == 0:
            # no model yet, or an empty one (restored or assigned): start from the backbone as
            # Algorithm 2 does; the body targets need at least one component
            self.reset(q)
        return q, v, float(dt)

    def step(self, q, tip_velocity, dt: float) -> StepResult:
        """One control step from configuration q for the tip velocity command (m/s) over dt (s)."""
        start = time.perf_counter()
        self._numbers_of = None  # they depend on the model too, which changed since (or was replaced)
        q, v, dt = self._check_step(q, tip_velocity, dt)
        result = self._step(q, v, dt)
        if not np.all(np.isfinite(result.dq)):  # never emit NaN, whatever happened inside
            # the safe command: stay, or step back inside when q was measured outside its limits
            result = StepResult(project_to_limits(self.robot, q) - q, float(np.linalg.norm(v * dt)),
                                status="solver_failed", tip_scale=0.0, scaled=True)
        if self.timer:
            self.timer.lap("result")
        self._learn(q)
        if self.timer:
            self.timer.lap("model_update")
        result.time_s = time.perf_counter() - start
        return result

    def _kinematics(self, q: np.ndarray) -> tuple[StepKinematics, float | None]:
        """Everything kinematic of this step at q in one compiled call, and the trocar body index
        (None: no soft body crosses the port). Kept for the rest of the step, keyed by the bytes
        of q: the trocar task, the QP and the model update ask for the same q again."""
        key = q.tobytes()
        if self._kin is not None and self._kin[0] == key:
            return self._kin[1], self._kin[2]
        sigma_t = trocar_sigma(self.robot, q)
        kin = self.robot.step_kinematics_unchecked(q, self._sigma_key, 0.0 if sigma_t is None else sigma_t)
        self._kin = (key, kin, sigma_t)
        return kin, sigma_t

    def _trocar(self, q: np.ndarray):
        kin, sigma_t = self._kinematics(q)
        return None if sigma_t is None else trocar_task(self.robot, q, kin)

    @property
    def compiled(self) -> bool:
        """Whether the step's numbers come from the compiled step function (settings.compiled)."""
        return self.settings.compiled and not self.settings.infinite_horizon

    def prepare(self, max_components: int = 64) -> None:
        """Compile now what the compiled step will need for mixtures of up to ``max_components``
        components (cached on disk: fast after the first time on a machine). Call it before a
        real-time loop: otherwise a new mixture or grid size compiles (~1 s) at the step that
        first needs it. A no-op for the numpy path and for controllers without body targets."""
        if self.compiled and self.uses_targets:
            self._step_function().prepare(max_components)

    def _step_function(self) -> CompiledStep:
        if self._compiled is None:
            self._compiled = CompiledStep(self.robot, self.settings, self.sigma, self.nominal_length)
        return self._compiled

    def _numbers(self, q: np.ndarray, dt: float) -> StepNumbers:
        """The compiled step function at (q, dt) with this step's mixture, kept for the rest of the
        step (its kinematics too, so that every later query of this q is free); step() and build()
        start without them."""
        key = (q.tobytes(), dt)
        if self._numbers_of is not None and self._numbers_of[0] == key:
            return self._numbers_of[1]
        sigma_t = trocar_sigma(self.robot, q)
        m = self.model
        numbers = self._step_function()(q, dt, sigma_t, m.priors, m.means, m.covariances, self.uses_distance,
                                        self.timer)
        self._numbers_of = (key, numbers)
        self._kin = (q.tobytes(), numbers.kinematics, sigma_t)
        return numbers

    def _learn(self, q: np.ndarray) -> np.ndarray:
        """Add the tip sample xi = [L_tip, P_tip] (m) of q to the model; return it."""
        # the distance as Robot.distance_from_trocar at sigma = M (q[5::3]: the module lengths)
        xi = np.empty(4)
        xi[0] = q[2] + q[5::3].sum()
        xi[1:] = self._kinematics(q)[0].tip
        self.model.update(xi)
        self.steps += 1
        return xi

    def _targets(self, q: np.ndarray, dt: float) -> BodyTargets:
        if self.compiled:
            return self._numbers(q, dt).targets
        m = self.model
        return body_targets(self.robot, q, m.priors, m.means, m.covariances, self.settings, dt,
                            self.sigma, self.nominal_length, timer=self.timer,
                            kinematics=self._kinematics(q)[0], reverse=self.uses_distance)

    @property
    def uses_distance(self) -> bool:
        """Whether the step needs the learned tip distance E[L | P_tip] (the qp's distance task)."""
        return False

    def _step(self, q: np.ndarray, v: np.ndarray, dt: float) -> StepResult:
        raise NotImplementedError


class IKController(Controller):
    """Minimal-norm IK of the tip alone, dq = J^+ v dt: the floor with no body control."""

    name = "ik"

    def _step(self, q, v, dt):
        jac = self._kinematics(q)[0].tip_jacobian
        dq = np.linalg.pinv(jac) @ (v * dt)
        return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)), status="unconstrained")


class PinvController(Controller):
    """The paper's RBBC, Algorithm 3 as printed: dq = J^+ theta + mean_i (I - J^+ J) J_i^+ V_i,
    no limit handling (the simulator enforces physics). V_i from :mod:`flexopt.control.targets`."""

    name = "pinv"
    uses_targets = True

    def _displacements(self, q, dt) -> tuple[np.ndarray, np.ndarray, BodyTargets]:
        t = self._targets(q, dt)
        return t.J, t.V, t

    def _step(self, q, v, dt):
        jacs, disp, targets = self._displacements(q, dt)  # first: the compiled path brings the kinematics
        jac = self._kinematics(q)[0].tip_jacobian
        jpinv = np.linalg.pinv(jac)
        null = np.eye(self.robot.n_dof) - jpinv @ jac
        # mean_i (I - J^+ J) J_i^+ V_i, with the points' pseudo-inverses in one batched call
        dq_null = null @ np.einsum("nij,nj->i", np.linalg.pinv(jacs), disp) / len(disp)
        dq = jpinv @ (v * dt) + dq_null
        if self.timer:
            self.timer.lap("pinv")
        task = self._trocar(q)
        return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)),
                          trocar_residual=task.residual(dq) if task else 0.0,
                          status="unconstrained", targets=targets)


class ClosestController(PinvController):
    """The paper's closest-point baseline (§6.1): each control point is attracted to the nearest
    demonstrated point in the 4-D [L, P] space (the tip samples, and the initial backbone); no
    statistical model and no LQR. The same null-space merge as ``pinv``."""

    name = "closest"
    uses_targets = False

    def reset(self, q0) -> None:
        super().reset(q0)
        points, s = self.robot.backbone(self.robot.check_q(q0, "q0"), self.robot.radius / 2)
        self._demos = np.zeros((max(1024, 2 * len(s)), 4))
        self._n_demos = len(s)
        self._demos[:len(s)] = np.column_stack([s, points])

    def state(self) -> ControllerState:
        demos = self._demos[:self._n_demos].copy() if self.model is not None else None
        return dataclasses.replace(super().state(), demos=demos)

    def restore(self, state: ControllerState) -> None:
        super().restore(state)
        if state.model is not None:
            demos = np.asarray(state.demos, float).reshape(-1, 4)
            # the same doubling capacity as reset and _learn, so nothing else changes
            self._demos = np.zeros((max(1024, 2 * len(demos)), 4))
            self._demos[:len(demos)] = demos
            self._n_demos = len(demos)

    def _learn(self, q):
        xi = super()._learn(q)
        if self._n_demos == len(self._demos):
            self._demos = np.vstack([self._demos, np.zeros_like(self._demos)])
        self._demos[self._n_demos] = xi  # the demonstrations are the tip samples
        self._n_demos += 1
        return xi

    def _displacements(self, q, dt):
        kin = self._kinematics(q)[0]
        P, J = kin.P, kin.J
        delta = desired_distances(self.robot, q, self.sigma, self.nominal_length)
        demos = self._demos[:self._n_demos]
        query = np.column_stack([delta, P])
        # |x - d|^2 = |d|^2 - 2 x.d + |x|^2, the last the same for every d: one product per step
        # instead of an (N, demos, 4) difference array
        score = np.einsum("ij,ij->i", demos, demos)[None, :] - 2.0 * query @ demos.T
        nearest = demos[np.argmin(score, axis=1), 1:]
        V = min(self.settings.gain * dt, 1.0) * (nearest - P)
        return J, V, None


class QPController(Controller):
    """The prioritized QP (our design): hard tip task, trocar, module length, bending, tilt,
    insertion and rate limits; body tracking inside the learned variability tube in the null space
    (see :mod:`flexopt.control.qp`). Fallbacks in order: trocar relaxed to a heavy penalty, then
    the tip command scaled (same direction, largest feasible fraction), then a zero command."""

    name = "qp"
    uses_targets = True

    def __init__(self, robot: Robot, settings: ControllerSettings | None = None):
        super().__init__(robot, settings)
        check_solver(self.settings.solver)
        ang = robot.rest_length
        self._damping_scale = np.array([ang, ang, 1.0] + [ang, ang, 1.0] * robot.n_modules)

    @property
    def uses_distance(self) -> bool:
        return self.settings.distance_weight > 0

    def build(self, q, tip_velocity, dt: float, *, trocar_hard: bool = True, scale_tip: bool = False,
              tip_scale: float = 1.0, targets: BodyTargets | None = None):
        """The QP of this step without solving it (for inspection and tests)."""
        self._numbers_of = None
        q, v, dt = self._check_step(q, tip_velocity, dt)
        return self._build(q, v, dt, trocar_hard=trocar_hard, scale_tip=scale_tip, tip_scale=tip_scale,
                           targets=targets)

    def _build(self, q, v, dt, *, trocar_hard: bool = True, scale_tip: bool = False,
               tip_scale: float = 1.0, targets: BodyTargets | None = None):
        """:meth:`build` of checked arguments (the step's own calls)."""
        s = self.settings
        if self.compiled:
            numbers = self._numbers(q, dt)
            targets = targets if targets is not None else numbers.targets
            rows, limits, tube = numbers.rows, numbers.limits, numbers.tube
            trocar = numbers.trocar
        else:
            targets = targets if targets is not None else self._targets(q, dt)
            rows = self._cost_rows(q, dt, targets)
            limits = step_limits(self.robot, q, s, dt)
            tube = tube_rows(targets, s.tube_bound)
            trocar = self._trocar(q)
        problem = build_qp(rows, self._kinematics(q)[0].tip_jacobian, v * dt, limits, targets, tube,
                           trocar, trocar_hard=trocar_hard, trocar_weight=s.trocar_weight,
                           tube_bound=s.tube_bound, tube_weight=s.tube_weight,
                           length_unit=self.robot.rest_length, scale_tip=scale_tip, tip_scale=tip_scale)
        return problem, limits, targets

    def _cost_rows(self, q: np.ndarray, dt: float, targets: BodyTargets) -> tuple[np.ndarray, np.ndarray]:
        """Least-squares rows of the numpy path: body tracking, follow the leader, lengths,
        damping, then the tip-distance task."""
        s = self.settings
        gain_dt = min(s.gain * dt, 1.0)
        lengths = q[self.robot.length_indices]
        rows = least_squares_rows(targets, self.robot.n_dof, self.robot.length_indices,
                                  gain_dt * (self.nominal_length - lengths), s.length_weight,
                                  self._damping_scale, s.damping, gain_dt, s.lateral_weight)
        if s.distance_weight > 0:
            row, dL = distance_task(self.robot, targets, gain_dt)
            w = np.sqrt(s.distance_weight)
            rows = (np.vstack([rows[0], w * row]), np.concatenate([rows[1], [w * dL]]))
        return rows

    def _step(self, q, v, dt):
        timer = self.timer
        targets = self._targets(q, dt)
        task = self._numbers(q, dt).trocar if self.compiled else self._trocar(q)
        if timer and not self.compiled:
            timer.lap("kinematics")
        attempts = [dict(trocar_hard=True)] + ([dict(trocar_hard=False)] if task is not None else [])
        for attempt in attempts:
            problem, limits, _ = self._build(q, v, dt, targets=targets, **attempt)
            if timer:
                timer.lap("qp_build")
            x = solve_qp(problem, self.settings.solver)
            if timer:
                timer.lap("qp_solve")
            if x is not None:
                return self._result(q, v, dt, x, problem, limits, targets, task,
                                    "optimal" if attempt["trocar_hard"] else "trocar_relaxed")
        # lexicographic fallback: the largest feasible fraction of the command, then the body
        stage1, limits, _ = self._build(q, v, dt, targets=targets, trocar_hard=False, scale_tip=True)
        x1 = solve_qp(stage1, self.settings.solver)
        if x1 is not None:
            alpha = float(np.clip(x1[stage1.alpha_index], 0.0, 1.0))
            # stage 2 a hair inside the largest fraction, so that it is not degenerate
            inside = alpha * (1 - 1e-6)
            stage2, _, _ = self._build(q, v, dt, targets=targets, trocar_hard=False, tip_scale=inside)
            x2 = solve_qp(stage2, self.settings.solver)
            if x2 is not None:
                return self._result(q, v, dt, x2, stage2, limits, targets, task, "tip_scaled", inside)
            return self._result(q, v, dt, x1, stage1, limits, targets, task, "tip_scaled", alpha)
        # nothing feasible (e.g. q measured outside its limits): step back inside, flagged
        dq = project_to_limits(self.robot, q) - q
        jac = self._kinematics(q)[0].tip_jacobian
        return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)), status="solver_failed",
                          tip_scale=0.0, scaled=True, targets=targets)

    def _result(self, q, v, dt, x, problem, limits, targets, task, status, alpha=1.0) -> StepResult:
        n = problem.n_dq
        dq = np.clip(x[:n], limits.lb, limits.ub)
        if limit_violation(self.robot, q + dq) > 1e-12:
            # the inscribed polygons make this unreachable from inside the limits; kept as the
            # last guard of the contract "never emit a command that breaks a hard limit"
            dq = project_to_limits(self.robot, q + dq) - q
        n_t = len(problem.tube_points)
        jac = self._kinematics(q)[0].tip_jacobian
        return StepResult(
            dq=dq,
            tip_residual=float(np.linalg.norm(jac @ dq - v * dt)),
            trocar_residual=task.residual(dq) if task else 0.0,
            status=status, tip_scale=alpha, scaled=status == "tip_scaled",
            trocar_relaxed=status in ("trocar_relaxed", "tip_scaled") and task is not None,
            tube_slack=float(np.max(x[n:n + n_t], initial=0.0)),
            active=active_limits(self.robot, q, dq, limits), targets=targets)


CONTROLLERS: dict[str, type[Controller]] = {
    "qp": QPController, "pinv": PinvController, "closest": ClosestController, "ik": IKController}


def make_controller(name: str, robot: Robot, settings: ControllerSettings | dict[str, Any] | None = None,
                    **overrides: Any) -> Controller:
    """A controller by name ("qp" default, "pinv", "closest", "ik") for ``robot``.

    ``settings`` is a :class:`ControllerSettings` or a mapping of overrides; keyword arguments
    override single fields (validated: unknown names and bad values raise ConfigError).
    """
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    if isinstance(settings, ControllerSettings):
        settings = settings.replace(**overrides) if overrides else settings
    else:
        merged = dict(settings or {})
        merged.update(overrides)
        settings = ControllerSettings.from_dict(merged)
    return CONTROLLERS[name](robot, settings)


def controller_from_state(state: ControllerState, robot: Robot | None = None) -> Controller:
    """A controller rebuilt from ``state`` (its name and settings), continuing exactly where the
    saved one was; ``robot`` defaults to one built from the robot fields of the state."""
    robot = robot or Robot(RobotSpec.from_dict(state.robot, source="controller state: robot"))
    ctrl = make_controller(state.controller, robot, state.settings)
    ctrl.restore(state)
    return ctrl
