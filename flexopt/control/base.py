"""The controller interface: the online model of free space, the step's bookkeeping and the
step result, shared by every controller (``qp`` in :mod:`.controllers`, the paper's baselines in
:mod:`.baselines`).

A controller knows the robot, its configuration and the tip commands it received; never the
organs (paper §1): what it knows of free space it learned from the tip. Learning is
:meth:`Controller.observe`: it adds the tip sample xi = [L_tip, P_tip] of a configuration to the
controller's online model (Algorithm 3, last line); every ``step`` calls it after solving unless
told not to (``learn=False``). Each step's numbers live in one
:class:`~flexopt.control.step_state.StepState`. Units: q in rad and m, tip velocity in m/s, dt in s, dq per step in q's units.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError, InputError
from ..learning import OnlineGMM, initial_model
from ..robot import Robot
from ..validation import as_array
from .limits import project_to_limits
from .orientation import TipTurn, tip_turn
from .reference import LearnedPath
from .settings import ControllerSettings
from .state import ControllerState, first_difference
from .step_state import StepState
from .stepfunction import CompiledStep, StepNumbers
from .targets import BodyTargets, default_body_points
from .timing import StepTimer


#: numpy's float64 (native byte order): one instance, compared by identity
_FLOAT64 = np.dtype(np.float64)


def _plain(value, n: int) -> bool:
    """Whether ``value`` is already what validation.as_array makes of a checked (n,) argument: a
    finite float64 array of that shape (as_array returns it as it is)."""
    return type(value) is np.ndarray and value.dtype is _FLOAT64 and value.shape == (n,) and np.isfinite(value).all()


def norm(v: np.ndarray) -> float:
    """np.linalg.norm of a vector, the same number (it is sqrt(v . v)) without its overhead.
    (The step's products are ndarray.dot, not @: the same BLAS call for a matrix and a vector,
    without the matmul ufunc's overhead.)"""
    return math.sqrt(v.dot(v))


@dataclass
class StepResult:
    """One control step.

    dq: (n_dof,) configuration step to apply (rad and m).
    tip_residual: ||J_tip dq - v dt||, m (first order), against the whole command.
    trocar_residual: distance of the body from the port after dq to first order, m (0 if no soft
        body crosses the port).
    status: ``qp``: the answered attempt of priorities.FALLBACK, "optimal",
        "orientation_relaxed", "tip_scaled", "limits_relaxed" or "trocar_relaxed"; ``oracle``:
        "optimal" or "limits_relaxed" (tip and trocar heavy penalties); ``ik``, ``pinv``,
        ``closest``: "unconstrained" (no hard level); any: "solver_failed" (nothing answered, or
        a command not finite: the step back inside the limits instead); ``qp``: "limit_unheld"
        joined with "+" where a curved limit was not held to 1e-9 after the step (control.correction).
    tip_scale: the fraction alpha of the tip command that was executed (1 = all of it).
    scaled: whether the tip command had to be scaled to keep the hard limits.
    trocar_relaxed: whether the trocar was a penalty, not a hard constraint, while a soft body
        crosses the port: on every FALLBACK attempt that relaxes "trocar" ("trocar_relaxed" and
        the "tip_scaled" and "limits_relaxed" after it) and the oracle's "limits_relaxed". The
        trocar could give way, not that it did: trocar_residual says how far the body is.
    tube_slack: largest slack of the variability tube (0 = every point inside its tube).
    explored_slack: largest slack of the explored-space rule, m (0 = every row kept).
    explored_distance: largest distance of a controlled safety point from the explored path at
        q, m (``qp``; 0 for the others).
    forbidden_slack: largest slack of the forbidden zones' rows, m (0 = no zone entered).
    orientation_error: with an orientation command, the angle (rad) left between the tip's frame
        after dq (to first order) and the command's goal (orientation.turn_error); else 0.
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
    explored_slack: float = 0.0
    explored_distance: float = 0.0
    forbidden_slack: float = 0.0
    orientation_error: float = 0.0
    active: list[str] = field(default_factory=list)
    relaxed: list[str] = field(default_factory=list)
    time_s: float = 0.0
    targets: BodyTargets | None = None


class Controller:
    """Base class: the online model of free space and the per-step bookkeeping."""

    name = "base"
    #: Whether the step needs the learned reference (GMR and LQR of the online model).
    uses_reference = True
    #: Whether the step takes tip orientation commands (tip_direction, ...).
    orients = True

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
        self._compiled: CompiledStep | None = None
        #: Body indices of the safety points (the point limits'), none unless a controller uses them.
        self.safety_sigma = np.zeros(0)
        elong = robot.spec.nominal_elongation if s.nominal_elongation is None else s.nominal_elongation
        self.nominal_length = robot.rest_length * (1.0 + elong)
        self.model: OnlineGMM | None = None
        self.steps = 0
        #: Optional clock of the parts of each step (see :mod:`flexopt.control.timing`).
        self.timer: StepTimer | None = None

    def default_resolution(self) -> tuple[float, float]:
        """(lam, sample_std) in m when the settings leave them None: the paper's (§5.1), DP-means
        grouping within one module rest length L0 and a tip sample spread by half a body radius."""
        return float(self.robot.rest_length), self.robot.radius / 2

    def resolution(self) -> tuple[float, float]:
        """(lam, sample_std) in m of the online model: the settings', else :meth:`default_resolution`."""
        lam, std = self.default_resolution()
        s = self.settings
        return (lam if s.lam is None else s.lam), (std if s.sample_std is None else s.sample_std)

    def reset(self, q0: ArrayLike) -> None:
        """Initialise the online model from the robot's backbone at q0 (Algorithm 2)."""
        q0 = self.robot.check_q(q0, "q0")
        lam, std = self.resolution()
        self.model = initial_model(self.robot, q0, lam=lam, sigma_hat=std ** 2 * np.eye(4),
                                   exact_counts=self.settings.exact_counts)
        self.steps = 0

    def state(self) -> ControllerState:
        """Everything that changes per step, as plain data (copies): see ControllerState."""
        return ControllerState(self.name, self.robot.spec.to_dict(), self.settings.to_dict(), self.steps,
                               None if self.model is None else self.model.to_dict())

    def restore(self, state: ControllerState) -> None:
        """Continue from ``state`` (from :meth:`state` of a controller of the same name, robot and
        settings): the commands that follow are bit-identical to those of the saved controller.
        A user's own tasks and limits (``add_task``, ``add_limit``, ``make_controller(...)``) are
        objects, not part of the state: add them again to the restored controller."""
        for what, mine, theirs in (("controller", self.name, state.controller),
                                   ("robot", self.robot.spec.to_dict(), state.robot),
                                   ("settings", self.settings.to_dict(), state.settings)):
            if mine != theirs:
                raise ConfigError(f"controller state: {what} differs from this controller's: "
                                  f"{first_difference(mine, theirs)}")
        self.model = None if state.model is None else OnlineGMM.from_dict(state.model)
        self.steps = int(state.steps)

    def _check_step(self, q, tip_velocity, dt) -> tuple[np.ndarray, np.ndarray, float]:
        # a control loop's arguments pass as they are (what the checks would return), the others
        # through the checks
        if not _plain(q, self.robot.n_dof):
            q = self.robot.check_q(q)
        v = tip_velocity if _plain(tip_velocity, 3) else as_array("tip_velocity", tip_velocity, (3,))
        if not (type(dt) is float and math.isfinite(dt) and dt > 0) and (
                isinstance(dt, bool) or not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0)):
            raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
        self._start_model(q)
        return q, v, float(dt)

    def _start_model(self, q: np.ndarray) -> None:
        """Start the online model at q (checked) from the backbone (Algorithm 2) when there is
        none or an empty one (restored, assigned): the body targets need a component."""
        if self.model is None or self.model.n_components == 0:
            self.reset(q)

    def step(self, q: ArrayLike, tip_velocity: ArrayLike, dt: float, tip_direction: ArrayLike | None = None,
             tip_orientation: ArrayLike | None = None, tip_angular_velocity: ArrayLike | None = None,
             planned: bool = False, learn: bool = True) -> StepResult:
        """One control step from configuration q (rad, m) for the tip velocity command (m/s) over
        dt (s).

        At most one orientation command (flexopt.control.orientation): ``tip_direction`` the unit
        tangent (3,) the tip should reach (2 degrees of freedom), ``tip_orientation`` the rotation
        matrix (3, 3) of the tip's frame to reach (the full 6-D pose with the tip velocity), or
        ``tip_angular_velocity`` (3,) rad/s; the frame turns toward a goal at most at
        settings.turn_rate. Its priority is settings.orientation_priority. ``planned``: the
        command is the controller's own plan (the retraction), not the surgeon's: the tip may be
        slowed (scaled) before the trocar is relaxed (priorities.FALLBACK). ``learn``: after
        solving, learn from q (:meth:`observe`); False leaves the model as it is."""
        start = time.perf_counter()
        q, v, dt = self._check_step(q, tip_velocity, dt)
        turn = (None if tip_direction is None and tip_orientation is None and tip_angular_velocity is None
                else tip_turn(tip_direction, tip_orientation, tip_angular_velocity))
        if turn is not None and not self.orients:
            raise ConfigError(f"controller {self.name!r} takes no tip orientation command")
        state = self.step_state(q, dt, v * dt, turn)
        result = self._step(state, v, bool(planned))
        if not np.isfinite(result.dq).all():  # never emit NaN, whatever happened inside
            # the safe command: stay, or step back inside when q was measured outside its limits
            result = StepResult(project_to_limits(self.robot, q) - q, float(np.linalg.norm(v * dt)),
                                status="solver_failed", tip_scale=0.0, scaled=True)
        if self.timer:
            self.timer.lap("result")
        if learn:
            self.observe(state)
            if self.timer:
                self.timer.lap("model_update")
        result.time_s = time.perf_counter() - start
        return result

    def step_state(self, q: np.ndarray, dt: float = 0.0, tip_step: np.ndarray | None = None,
                   turn: TipTurn | None = None) -> StepState:
        """The state of a step from q (checked) over dt (s) for the tip step (m) and turn given,
        before anything is evaluated."""
        return StepState(self.robot, q, dt, self._step_function, tip_step, turn)

    def observe(self, state: StepState | ArrayLike) -> np.ndarray:
        """Learn from a configuration (a step's state, or q in rad and m): add its tip sample
        xi = [L_tip, P_tip] (m) to the online model (Algorithm 3, last line), started at q as
        :meth:`step` starts it if there is none (or an empty one); return xi."""
        state = self._state_of(state)
        xi = state.tip_sample
        self.model.update(xi)
        self.steps += 1
        return xi

    def prepare(self, max_components: int = 64) -> None:
        """Compile now what the step will need for mixtures of up to ``max_components``
        components (cached on disk: fast after the first time on a machine). Call it before a
        real-time loop: otherwise a new mixture or grid size compiles (~1 s) at the step that
        first needs it."""
        self._step_function().prepare(max_components)

    def _step_function(self) -> CompiledStep:
        if self._compiled is None:
            self._compiled = CompiledStep(self.robot, self.settings, self.sigma, self.nominal_length,
                                          self.safety_sigma)
        return self._compiled

    def _state_of(self, state: StepState | np.ndarray) -> StepState:
        """``state``, or the state of the configuration q given instead; the model started at
        the state's q if there is none (or an empty one), as :meth:`step` starts it."""
        if not isinstance(state, StepState):
            state = self.step_state(self.robot.check_q(state))
        self._start_model(state.q)
        return state

    def evaluate(self, state: StepState) -> StepNumbers:
        """The step function at the state's q with this step's mixture (and command), kept in
        the state (``state.numbers``)."""
        priors, means, covariances = self.model.arrays()  # copied into the step function's buffers
        state.numbers = self._step_function()(state.q, state.dt, state.tip_step, priors, means, covariances,
                                              self.timer, reference=self.uses_reference, turn=state.turn)
        return state.numbers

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
        return self._step_function().learned_path(q, *self._mixture(q, mixture))

    def body_targets(self, q, dt: float = 0.01, mixture: dict[str, np.ndarray] | None = None) -> BodyTargets:
        """The body targets of Algorithm 3 at q (rad, m) with the model, or with ``mixture``
        (as in :meth:`learned_path`); ``dt`` (s) scales the displacements V only."""
        q = self.robot.check_q(q)
        return self._step_function()(q, dt, np.zeros(3), *self._mixture(q, mixture)).targets

    def _step(self, state: StepState, v: np.ndarray, planned: bool = False) -> StepResult:
        """The step from ``state`` (its q, dt and command) for the tip velocity v (m/s)."""
        raise NotImplementedError


def trocar_residual(numbers: StepNumbers, dq: np.ndarray) -> float:
    """Distance (m) of the body from the port after dq, to first order (0 if none crosses it)."""
    if not numbers.crossing:
        return 0.0
    return norm(numbers.rows["trocar.A"].dot(dq) - numbers.rows["trocar.b"])
