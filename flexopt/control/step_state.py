"""The state of one control step: q and everything computed from it, once (as pink's Configuration).

A controller makes one :class:`StepState` per step (``Controller.step_state``), evaluates the
step function into it (``numbers``), hands it to every task and limit that is evaluated at the
step (their ``qp_rows(state)``) and, after solving, to ``Controller.observe`` (learning). Each
quantity is computed when first asked for, and kept: nothing is recomputed for the same q within
a step, and nothing outlives it. Units: q in rad and m, positions in m, dt in s.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..robot import Robot
from ..robot.robot import StepKinematics
from .context import Outputs
from .targets import BodyTargets


class _once:
    """A property computed when first asked for, then kept in the instance (as
    functools.cached_property, without its lock: a step asks for half a dozen of them, and the
    lock cost a microsecond each)."""

    def __init__(self, func: Callable):
        self.func, self.name, self.__doc__ = func, func.__name__, func.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, instance, owner: type | None = None):
        if instance is None:
            return self
        value = instance.__dict__[self.name] = self.func(instance)
        return value


@dataclass
class StepNumbers:
    """Everything one evaluation gives (copies): the kinematics, the named outputs of the tasks
    function in numpy shapes (``rows``: e.g. rows["tip.A"], rows["bending.G"]), the body targets
    (None when the step was evaluated without the learned reference: then the rows that depend on
    it are stale, the others hold), whether the trocar rows apply (a soft body crosses the port;
    on an arm: always, on the body there or else on the shaft's line), the tip's distance from
    the trocar at q (Layout.tip_distance), m, and ``safety``: the safety points' positions
    (S, 3) m and Jacobians (S, 3, n_dof) at q, evaluated when first asked for (by
    ``safety_points``; None without safety points)."""

    kinematics: StepKinematics
    rows: Outputs
    targets: BodyTargets | None
    crossing: bool
    tip_distance: float = 0.0
    safety_points: Callable[[], tuple[np.ndarray, np.ndarray]] | None = field(default=None, repr=False)

    @_once
    def safety(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(P (S, 3) m, J (S, 3, n_dof)) of the safety points at the step's q, or None."""
        return None if self.safety_points is None else self.safety_points()


class StepState:
    """q (n_dof,) of a step over dt (s) on ``robot``; ``compiled_of``: a function that gives the
    controller's step functions (stepfunction.CompiledStep: the safety points, the controller's
    constants), called when first needed; ``tip_step`` (3,) m and ``turn`` (orientation.TipTurn or None): the step's command;
    ``tip_stopped``: whether that command was stopped at a forbidden zone's boundary.
    ``numbers``: the step function evaluated at q (step_state.StepNumbers), set by the
    controller that evaluates it; without them the kinematics come from the robot."""

    def __init__(self, robot: Robot, q: np.ndarray, dt: float = 0.0, compiled_of=None, tip_step=None, turn=None):
        self.robot, self.q, self.dt = robot, q, dt
        self._compiled_of = compiled_of
        self.tip_step, self.turn = tip_step, turn
        self.tip_stopped = False
        self.numbers = None

    @_once
    def compiled(self):
        """The controller's step functions (stepfunction.CompiledStep), or None without a controller."""
        return None if self._compiled_of is None else self._compiled_of()

    @property
    def layout(self):
        """The layout of q (robot.configuration.Layout)."""
        return self.robot.layout

    @property
    def kinematics(self) -> StepKinematics:
        """The kinematics at q: the step function's, else the robot's of the tip alone."""
        return self.numbers.kinematics if self.numbers is not None else self._tip_kinematics

    @_once
    def _tip_kinematics(self) -> StepKinematics:
        return self.robot.step_kinematics_unchecked(self.q, (), 0.0)

    @property
    def rows(self):
        """The named outputs of the step function (StepNumbers.rows)."""
        return self.numbers.rows

    @property
    def crossing(self) -> bool:
        """Whether the trocar's rows apply (StepNumbers.crossing)."""
        return self.numbers.crossing

    @property
    def tip(self) -> np.ndarray:
        """The tip at q, m."""
        return self.kinematics.tip

    @_once
    def tip_distance(self) -> float:
        """The tip's signed distance from the trocar along the manipulator at q, m."""
        return self.numbers.tip_distance if self.numbers is not None else self.layout.tip_distance(self.q)

    @_once
    def tip_sample(self) -> np.ndarray:
        """xi = [L_tip, P_tip] (4,), m: the sample the online model learns from (Algorithm 3)."""
        xi = np.empty(4)
        xi[0], xi[1:] = self.tip_distance, self.tip
        return xi

    @_once
    def safety(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(P (S, 3) m, J (S, 3, n_dof)) of the controller's safety points at q, or None."""
        if self.numbers is not None:
            return self.numbers.safety
        return None if self.compiled is None else self.compiled.safety_points(self.q)

    @_once
    def safety_distance(self) -> np.ndarray:
        """(S,) signed distances of the safety points from the trocar along the body, m
        (Layout.distance, with the controller's fractions of each module)."""
        return self.layout.insertion_of(self.q) + self.compiled.safety_fraction @ self.q[self.layout.lengths]

    @_once
    def step_scale(self) -> np.ndarray:
        """D (n_dof,): a step's coordinates in metres, the damping task's (tasks.posture.step_scale)."""
        return self.compiled.step_scale()
