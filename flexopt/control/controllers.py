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
from ..validation import as_array
from .limits import UserLimit, active_limits, limit_name, limit_violation, project_to_limits
from .priorities import FALLBACK, Attempt
from .qp import QPProblem, build_qp, check_solver, solve_qp
from .reference import LearnedPath
from .settings import ControllerSettings
from .state import ControllerState
from .stepfunction import CompiledStep, StepNumbers
from .targets import BodyTargets, default_body_points, desired_distances
from .timing import StepTimer


@dataclass
class StepResult:
    """One control step.

    dq: (n_dof,) configuration step to apply (rad and m).
    tip_residual: ||J_tip dq - v dt||, m (first order), against the whole command.
    trocar_residual: distance of the body from the port after dq to first order, m (0 if no soft
        body crosses the port).
    status: "optimal", "trocar_relaxed", "tip_scaled", "limits_relaxed", "solver_failed" or
        "unconstrained" (the attempts of flexopt.control.priorities.FALLBACK).
    tip_scale: the fraction alpha of the tip command that was executed (1 = all of it).
    scaled: whether the tip command had to be scaled to keep the hard limits.
    trocar_relaxed: whether the hard trocar constraint was infeasible and became a penalty.
    tube_slack: largest slack of the variability tube (0 = every point inside its tube).
    active: names of the binding hard limits.
    relaxed: names of the user limits that had to be relaxed (their rows broken), else empty.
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
    relaxed: list[str] = field(default_factory=list)
    time_s: float = 0.0
    targets: BodyTargets | None = None


class Controller:
    """Base class: the online model of free space and the per-step bookkeeping."""

    name = "base"

    def __init__(self, robot: Robot, settings: ControllerSettings | None = None):
        self.robot = robot
        self.layout = robot.layout
        self.settings = settings or ControllerSettings()
        s = self.settings
        self.sigma = (np.asarray(s.body_points, float) if s.body_points is not None
                      else default_body_points(robot.n_modules))
        if np.any(self.sigma > robot.n_modules) or np.any(self.sigma < 0):
            raise ConfigError(f"controller: body_points must lie in [0, {robot.n_modules}], "
                              f"got {self.sigma.tolist()}")
        self._numbers_of: tuple[bytes, StepNumbers] | None = None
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
        self._numbers_of = None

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
        """One control step from configuration q (rad, m) for the tip velocity command (m/s) over
        dt (s)."""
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

    def prepare(self, max_components: int = 64) -> None:
        """Compile now what the step will need for mixtures of up to ``max_components``
        components (cached on disk: fast after the first time on a machine). Call it before a
        real-time loop: otherwise a new mixture or grid size compiles (~1 s) at the step that
        first needs it."""
        self._step_function().prepare(max_components)

    def _step_function(self) -> CompiledStep:
        if self._compiled is None:
            self._compiled = CompiledStep(self.robot, self.settings, self.sigma, self.nominal_length)
        return self._compiled

    def _numbers(self, q: np.ndarray, dt: float, tip_step: np.ndarray) -> StepNumbers:
        """The step function at q with this step's mixture, kept for the rest of the step (the
        model update asks for the tip again); step() and build() start without them."""
        m = self.model
        numbers = self._step_function()(q, dt, tip_step, m.priors, m.means, m.covariances, self.timer)
        self._numbers_of = (q.tobytes(), numbers)
        return numbers

    def _tip(self, q: np.ndarray) -> np.ndarray:
        """The tip at q (m), from this step's numbers when they are of q."""
        if self._numbers_of is not None and self._numbers_of[0] == q.tobytes():
            return self._numbers_of[1].kinematics.tip
        return self.robot.step_kinematics_unchecked(q, (), 0.0).tip

    def _learn(self, q: np.ndarray) -> np.ndarray:
        """Add the tip sample xi = [L_tip, P_tip] (m) of q to the model; return it."""
        xi = np.empty(4)
        xi[0] = self.layout.tip_distance(q)
        xi[1:] = self._tip(q)
        self.model.update(xi)
        self.steps += 1
        return xi

    def _mixture(self, q: np.ndarray, mixture: dict[str, np.ndarray] | None) -> tuple[np.ndarray, ...]:
        """(priors, means, covariances) of ``mixture`` ({gmm_priors, gmm_means, gmm_covariances},
        as run files store them), or of the controller's model (started at q if it has none)."""
        if mixture is not None:
            return mixture["gmm_priors"], mixture["gmm_means"], mixture["gmm_covariances"]
        if self.model is None:
            self.reset(q)
        return self.model.priors, self.model.means, self.model.covariances

    def learned_path(self, q, mixture: dict[str, np.ndarray] | None = None) -> LearnedPath:
        """The learned mean path from the port to the tip's distance at q (paper §6.2): the LQR
        curve of the model's GMR, as a function of the distance L from the trocar (m) -> point
        (m); the carrier axis for L < 0. ``mixture``: {gmm_priors, gmm_means, gmm_covariances}
        to use instead of the controller's model (a retraction keeps the one of its start)."""
        q = self.robot.check_q(q)
        path = self._step_function().learned_path(q, *self._mixture(q, mixture))
        self._numbers_of = None
        return path

    def body_targets(self, q, dt: float = 0.01, mixture: dict[str, np.ndarray] | None = None) -> BodyTargets:
        """The body targets of Algorithm 3 at q (rad, m) with the model, or with ``mixture``
        (as in :meth:`learned_path`); ``dt`` (s) scales the displacements V only."""
        q = self.robot.check_q(q)
        numbers = self._step_function()(q, dt, np.zeros(3), *self._mixture(q, mixture))
        self._numbers_of = None
        return numbers.targets

    def _step(self, q: np.ndarray, v: np.ndarray, dt: float) -> StepResult:
        raise NotImplementedError


def _trocar_residual(numbers: StepNumbers, dq: np.ndarray) -> float:
    """Distance (m) of the body from the port after dq, to first order (0 if none crosses it)."""
    if not numbers.crossing:
        return 0.0
    return float(np.linalg.norm(numbers.rows["trocar.A"] @ dq - numbers.rows["trocar.b"]))


class IKController(Controller):
    """Minimal-norm IK of the tip alone, dq = J^+ v dt: the floor with no body control."""

    name = "ik"

    def _step(self, q, v, dt):
        jac = self.robot.step_kinematics_unchecked(q, (), 0.0).tip_jacobian
        dq = np.linalg.pinv(jac) @ (v * dt)
        return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)), status="unconstrained")


class PinvController(Controller):
    """The paper's RBBC, Algorithm 3 as printed: dq = J^+ theta + mean_i (I - J^+ J) J_i^+ V_i,
    no limit handling (the simulator enforces physics). V_i from :mod:`flexopt.control.targets`."""

    name = "pinv"

    def _displacements(self, q, dt, numbers: StepNumbers) -> tuple[np.ndarray, np.ndarray, BodyTargets | None]:
        t = numbers.targets
        return t.J, t.V, t

    def _step(self, q, v, dt):
        numbers = self._numbers(q, dt, v * dt)
        jacs, disp, targets = self._displacements(q, dt, numbers)
        jac = numbers.kinematics.tip_jacobian
        jpinv = np.linalg.pinv(jac)
        null = np.eye(self.robot.n_dof) - jpinv @ jac
        # mean_i (I - J^+ J) J_i^+ V_i, with the points' pseudo-inverses in one batched call
        dq_null = null @ np.einsum("nij,nj->i", np.linalg.pinv(jacs), disp) / len(disp)
        dq = jpinv @ (v * dt) + dq_null
        if self.timer:
            self.timer.lap("pinv")
        return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)),
                          trocar_residual=_trocar_residual(numbers, dq), status="unconstrained", targets=targets)


class ClosestController(PinvController):
    """The paper's closest-point baseline (§6.1): each control point is attracted to the nearest
    demonstrated point in the 4-D [L, P] space (the tip samples, and the initial backbone); no
    statistical model and no LQR. The same null-space merge as ``pinv``."""

    name = "closest"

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

    def _displacements(self, q, dt, numbers):
        kin = numbers.kinematics
        P, J = kin.P, kin.J
        delta = desired_distances(self.layout, q, self.sigma, self.nominal_length)
        demos = self._demos[:self._n_demos]
        query = np.column_stack([delta, P])
        # |x - d|^2 = |d|^2 - 2 x.d + |x|^2, the last the same for every d: one product per step
        # instead of an (N, demos, 4) difference array
        score = np.einsum("ij,ij->i", demos, demos)[None, :] - 2.0 * query @ demos.T
        nearest = demos[np.argmin(score, axis=1), 1:]
        V = min(self.settings.gain * dt, 1.0) * (nearest - P)
        return J, V, None


class QPController(Controller):
    """The prioritized QP (our design): the tasks and limits of :mod:`flexopt.control.tasks` and
    :mod:`flexopt.control.limits`, placed by :mod:`flexopt.control.priorities` (hard tip task,
    trocar, step bounds, tilt and bending, the learned tube, user limits; body tracking in the
    null space), with its fallback order when the hard level is infeasible.

    ``limits``: user limits, objects with ``inequalities(robot, q, dt) -> (G, h)`` meaning
    ``G @ dq <= h`` (see :class:`flexopt.control.limits.UserLimit`), enforced as hard rows."""

    name = "qp"

    def __init__(self, robot: Robot, settings: ControllerSettings | None = None, limits=()):
        super().__init__(robot, settings)
        check_solver(self.settings.solver)
        self.limits: list = []
        for limit in limits:
            self.add_limit(limit)

    def add_limit(self, limit) -> None:
        """Enforce ``limit`` (an object with ``inequalities(robot, q, dt)``) from the next step on."""
        if not isinstance(limit, UserLimit):
            raise ConfigError(f"a limit needs a method inequalities(robot, q, dt) -> (G, h); got {limit!r}")
        self.limits.append(limit)

    def remove_limit(self, limit) -> None:
        """Stop enforcing ``limit`` (one added before: ConfigError otherwise)."""
        for i, mine in enumerate(self.limits):
            if mine is limit:
                del self.limits[i]
                return
        raise ConfigError(f"limit {limit_name(limit)!r} is not one of this controller's limits")

    def _user_rows(self, q: np.ndarray, dt: float) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """Every user limit's rows at q, checked: finite, G (k, n_dof), h (k,)."""
        out = []
        for limit in self.limits:
            name = limit_name(limit)
            g, h = limit.inequalities(self.robot, q.copy(), dt)
            g, h = np.atleast_2d(np.asarray(g, float)), np.atleast_1d(np.asarray(h, float))
            if g.shape != (len(h), self.robot.n_dof) or h.ndim != 1:
                raise InputError(f"limit {name!r}: inequalities must return G of shape (k, {self.robot.n_dof}) "
                                 f"and h of shape (k,), got {g.shape} and {h.shape}")
            if not (np.isfinite(g).all() and np.isfinite(h).all()):
                raise InputError(f"limit {name!r}: inequalities returned a value that is not finite")
            out.append((name, g, h))
        return out

    def build(self, q, tip_velocity, dt: float, attempt: Attempt = FALLBACK[0],
              tip_scale: float = 1.0) -> QPProblem:
        """The QP of this step for one attempt of the fallback order, without solving it (for
        inspection and tests); its ``targets`` are the step's body targets."""
        self._numbers_of = None
        q, v, dt = self._check_step(q, tip_velocity, dt)
        return self._build(q, self._numbers(q, dt, v * dt), self._user_rows(q, dt), attempt, tip_scale)

    def _build(self, q, numbers: StepNumbers, user, attempt: Attempt, tip_scale: float = 1.0) -> QPProblem:
        step = self._step_function()
        return build_qp(numbers.rows, step.row_names, crossing=numbers.crossing, attempt=attempt,
                        settings=self.settings, length_unit=self.robot.rest_length, user=user,
                        tip_scale=tip_scale, targets=numbers.targets, cost_blocks=step.cost_blocks)

    def _step(self, q, v, dt):
        timer = self.timer
        numbers = self._numbers(q, dt, v * dt)
        user = self._user_rows(q, dt)
        for attempt in FALLBACK:
            if ("trocar" in attempt.relax and not numbers.crossing and not attempt.scale_tip) or \
                    ("user" in attempt.relax and not user):
                continue  # relaxes nothing that is there: the same problem as before
            problem = self._build(q, numbers, user, attempt)
            if timer:
                timer.lap("qp_build")
            x = solve_qp(problem, self.settings.solver)
            if timer:
                timer.lap("qp_solve")
            if x is None:
                continue
            if not attempt.scale_tip:
                return self._result(q, v, dt, x, problem, numbers, attempt)
            # lexicographic: the largest feasible fraction, then the body a hair inside it
            # (so that the second stage is not degenerate)
            alpha = float(np.clip(x[problem.alpha_index], 0.0, 1.0))
            inside = alpha * (1 - 1e-6)
            stage2 = self._build(q, numbers, user, Attempt(attempt.status, attempt.relax), inside)
            x2 = solve_qp(stage2, self.settings.solver)
            if x2 is not None:
                return self._result(q, v, dt, x2, stage2, numbers, attempt, inside)
            return self._result(q, v, dt, x, problem, numbers, attempt, alpha)
        # nothing feasible (e.g. q measured outside its limits): step back inside, flagged
        dq = project_to_limits(self.robot, q) - q
        jac = numbers.kinematics.tip_jacobian
        return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)), status="solver_failed",
                          tip_scale=0.0, scaled=True, targets=numbers.targets)

    def _result(self, q, v, dt, x, problem: QPProblem, numbers: StepNumbers, attempt: Attempt,
                alpha: float = 1.0) -> StepResult:
        n = problem.n_dq
        lb, ub = problem.lb[:n], problem.ub[:n]
        dq = np.clip(x[:n], lb, ub)
        if limit_violation(self.robot, q + dq) > 1e-12:
            # the inscribed polygons make this unreachable from inside the limits; kept as the
            # last guard of the contract "never emit a command that breaks a hard limit"
            dq = project_to_limits(self.robot, q + dq) - q
        jac = numbers.kinematics.tip_jacobian
        blocks = problem.blocks
        tube = blocks.get("tube")
        relaxed = []
        if "user" in blocks:
            broken = x[blocks["user"]] > 1e-12
            relaxed = sorted({name for name, bad in zip(problem.user_names, broken) if bad})
        keep = np.r_[problem.g_rows["tilt"], problem.g_rows["bending"],
                     problem.g_rows["user"] if "user" in problem.g_rows else np.zeros(0, int)]
        return StepResult(
            dq=dq, tip_residual=float(np.linalg.norm(jac @ dq - v * dt)),
            trocar_residual=_trocar_residual(numbers, dq), status=attempt.status, tip_scale=alpha,
            scaled=attempt.scale_tip, trocar_relaxed="trocar" in attempt.relax and numbers.crossing,
            tube_slack=float(np.max(x[tube], initial=0.0)) if tube else 0.0,
            active=active_limits(self.layout.names, lb, ub, problem.G[keep, :n], problem.h[keep],
                                 [problem.g_names[i] for i in keep], dq),
            relaxed=relaxed, targets=numbers.targets)


CONTROLLERS: dict[str, type[Controller]] = {
    "qp": QPController, "pinv": PinvController, "closest": ClosestController, "ik": IKController}


def make_controller(name: str, robot: Robot, settings: ControllerSettings | dict[str, Any] | None = None,
                    *, limits=(), **overrides: Any) -> Controller:
    """A controller by name ("qp" default, "pinv", "closest", "ik") for ``robot``.

    ``settings`` is a :class:`ControllerSettings` or a mapping of overrides; keyword arguments
    override single fields (validated: unknown names and bad values raise ConfigError).
    ``limits``: user limits for ``qp`` (see QPController.add_limit).
    """
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    if isinstance(settings, ControllerSettings):
        settings = settings.replace(**overrides) if overrides else settings
    else:
        merged = dict(settings or {})
        merged.update(overrides)
        settings = ControllerSettings.from_dict(merged)
    if limits:
        if name != "qp":
            raise ConfigError(f"controller {name!r} takes no limits (only qp enforces them)")
        return QPController(robot, settings, limits)
    return CONTROLLERS[name](robot, settings)


def controller_from_state(state: ControllerState, robot: Robot | None = None) -> Controller:
    """A controller rebuilt from ``state`` (its name and settings), continuing exactly where the
    saved one was; ``robot`` defaults to one built from the robot fields of the state."""
    robot = robot or Robot(RobotSpec.from_dict(state.robot, source="controller state: robot"))
    ctrl = make_controller(state.controller, robot, state.settings)
    ctrl.restore(state)
    return ctrl
