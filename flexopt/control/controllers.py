"""Body controllers behind one interface: ``qp`` (default, here), ``pinv``, ``closest``, ``ik``
(:mod:`.baselines`), on the base of :mod:`.base`.

A controller knows the robot, its configuration and the tip commands it received; never the
organs (paper §1): what it knows of free space it learned from the tip. Every ``step`` adds the
current tip sample xi = [L_tip, P_tip] to the controller's online model (Algorithm 3, last line).
Units: q in rad and m, tip velocity in m/s, dt in s, dq per step in q's units.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import ConfigError, InputError
from ..robot import Robot, RobotSpec
from .base import Controller, StepResult, clip, norm, orientation_error, trocar_residual
from .baselines import ClosestController, IKController, PinvController
from ..learning.explored import ExploredPath
from ..learning.index import warm as warm_index
from ..learning.swept import SweptSpace
from .limits import UserLimit, active_limits, limit_name, limit_violation, project_to_limits
from .oracle import OracleController
from .orientation import TipTurn, tip_turn
from .limits.points import ExploredLimit, ForbiddenLimit, PointRows, sagitta_margin
from .priorities import FALLBACK, LEAST_SLACK_ORDER, LEAST_SLACK_RATIO, Attempt
from .qp import QPProblem, build_qp, check_solver, solve_qp
from .settings import ControllerSettings
from .state import ControllerState
from .stepfunction import StepNumbers
from .zones import Zone, as_zone

__all__ = ["CONTROLLERS", "ClosestController", "Controller", "IKController", "OracleController", "PinvController",
           "QPController",
           "StepResult", "controller_from_state", "make_controller"]


class QPController(Controller):
    """The prioritized QP, the default: the tip command and every hard limit exactly, the body on
    its learned targets in the null space. The tasks and limits of :mod:`flexopt.control.tasks`
    and :mod:`flexopt.control.limits`, placed by :mod:`flexopt.control.priorities` (hard tip task,
    trocar, step bounds, tilt and bending, the learned tube, user limits; body tracking in the
    null space), with its fallback order when the hard level is infeasible.

    ``limits``: user limits, objects with ``inequalities(robot, q, dt) -> (G, h)`` meaning
    ``G @ dq <= h`` (see :class:`flexopt.control.limits.UserLimit`), enforced as hard rows.
    User tasks (:meth:`add_task`): objects with ``residual(robot, q, dt) -> (A, b)`` or None and
    a ``weight``, meaning ``weight ||A dq - b||^2`` (m) at the soft level."""

    name = "qp"
    #: Tip miss (m) of a step's first-order solution above which it is corrected (_second_order).
    SECOND_ORDER_TOL = 1e-6

    def default_resolution(self) -> tuple[float, float]:
        """(lam, sample_std) in m: the demonstrated geometry, not one module length (issue 13).
        DP-means groups tip samples within one body radius r, so that a component spans no more
        of the path than the tip's own cross-section and the GMR mean follows the path around a
        bend instead of cutting it (one module length left three components over a whole
        inserted corridor, whose mean passed 1.8-3.0 mm from an organ the tip passed 12 mm
        from); a tip sample spreads by r / 4, so that the tube, tube_bound standard deviations
        wide, stays inside the tube of radius r that the tip's cross-section swept (tested)."""
        return self.robot.radius, self.robot.radius / 4

    def __init__(self, robot: Robot, settings: ControllerSettings | None = None, limits=()):
        super().__init__(robot, settings)
        check_solver(self.settings.solver)
        for name in self._backups():
            check_solver(name)
        self.limits: list = []
        for limit in limits:
            self.add_limit(limit)
        self.tasks: list = []
        k = self.settings.safety_points
        self.safety_sigma = np.arange(0, k * robot.n_modules + 1) / k  # the base: the shaft's end
        # each safety point's fraction of each module (Layout.distance's, made once: it is
        # evaluated at every step to record the swept space)
        self._safety_fraction = np.clip(self.safety_sigma[:, None] - np.arange(robot.n_modules)[None, :], 0.0, 1.0)
        #: distance (m) of the explored-space rule (settings.explored_delta; default r / 4)
        self.delta = self.settings.explored_delta or robot.radius / 4
        #: distance (m) of the hold to the swept space (settings.swept_delta; default r / 8)
        self.swept_delta = self.settings.swept_delta or robot.radius / 8
        self.explored: ExploredPath | None = None
        self._start_swept()
        self._zones: list[Zone] = []

    def _start_swept(self) -> None:
        """An empty swept space, not held."""
        self.swept = SweptSpace(self.swept_delta / 2, len(self.safety_sigma))
        #: the largest bending (rad) of each module while the swept space was recorded
        self.swept_bending = np.zeros(self.robot.n_modules)
        self.held = False

    def prepare(self, max_components: int = 64) -> None:
        """As Controller.prepare, and the numba kernels of the explored path, the swept space and
        their index (~10 s the first time on a machine, else loaded from numba's cache), which
        the first step, the explored rule and the retraction's hold need."""
        super().prepare(max_components)
        warm_index()
        SweptSpace(1e-3, 1).add(np.zeros((1, 3)), np.ones(1, bool))

    # -- what the controller is told and has seen ------------------------------------------
    def reset(self, q0) -> None:
        """Start the online model at q0 (Algorithm 2), with the explored-space rule the explored
        path at the trocar point (the tip entered through it), and an empty swept space."""
        super().reset(q0)
        # kept only for the rule (a setting, fixed for the controller's life)
        self.explored = ExploredPath(self.delta / 4, np.zeros((1, 3))) if self.settings.explored_rule else None
        self._start_swept()

    def _learn(self, q: np.ndarray) -> np.ndarray:
        xi = super()._learn(q)
        if self.explored is not None:
            self.explored.add(xi[1:])
        if not self.held and self._numbers_of is not None and self._numbers_of[0] == q.tobytes():
            safety = self._numbers_of[1].safety
            if safety is not None:
                inside = self.layout.insertion_of(q) + self._safety_fraction @ q[self.layout.lengths] > 0
                self.swept.add(safety[0], inside)
                bending = q[self.layout.bending]
                np.maximum(self.swept_bending, np.hypot(bending[:, 0], bending[:, 1]), out=self.swept_bending)
        return xi

    def hold_to_swept(self, on: bool = True) -> None:
        """From the next step on (``on``), hold every safety point inside the patient, one body
        radius or more behind the tip, within settings.swept_delta (m) of where the body has
        been (:class:`flexopt.learning.swept.SweptSpace`, frozen while held): the explored-space
        rule's rows and slack (``step.explored_slack``, ``step.explored_distance``), on the
        body's own past instead of the tip's. The retraction holds it (flexopt.sim.simulator);
        ``on=False`` lets the body go where the tip leads again, and the space grow."""
        self.held = bool(on)

    @property
    def zones(self) -> tuple[Zone, ...]:
        """The forbidden zones in force."""
        return tuple(self._zones)

    def forbid(self, zone: Zone | dict) -> Zone:
        """From the next step on, no body point enters ``zone`` (a Zone, or its mapping:
        ``{type: sphere, center, radius}``, ellipsoid, halfspace; m) grown by the body radius
        (hard; slacked only when it cannot be kept, e.g. a zone the body is already in)."""
        zone = as_zone(zone)
        self._zones.append(zone)
        return zone

    def allow(self, zone: Zone | dict) -> None:
        """Lift a zone given to :meth:`forbid` (an equal one; ConfigError if none is in force)."""
        zone = as_zone(zone)
        if zone not in self._zones:
            raise ConfigError(f"zone {zone.to_dict()} is not forbidden on this controller")
        self._zones.remove(zone)

    def state(self) -> ControllerState:
        explored = None if self.explored is None else self.explored.vertices.copy()
        return dataclasses.replace(super().state(), explored=explored, zones=[z.to_dict() for z in self._zones],
                                   swept={**self.swept.to_dict(), "bending": self.swept_bending.copy()},
                                   held=self.held)

    def restore(self, state: ControllerState) -> None:
        super().restore(state)
        self.explored = None if state.explored is None else ExploredPath(self.delta / 4, state.explored)
        self._zones = [as_zone(z) for z in state.zones]
        if state.swept is not None:
            self.swept, self.held = SweptSpace.from_dict(state.swept), bool(state.held)
            self.swept_bending = np.array(state.swept["bending"], float)

    def point_rows(self, q: np.ndarray, numbers: StepNumbers) -> dict[str, PointRows]:
        """The rows of the point limits at q (the explored-space rule, the forbidden zones)."""
        out = {}
        explored = self.settings.explored_rule and self.explored is not None
        if not (explored or self.held or self._zones) or numbers.safety is None:  # (evaluated when asked for)
            return out
        P, J = numbers.safety
        radius, sigma = self.robot.radius, self.safety_sigma
        distance = self.layout.insertion_of(q) + self._safety_fraction @ q[self.layout.lengths]  # Layout.distance
        if explored or self.held:
            # held, the body's own past replaces the tip's (it holds the tip's samples too: the
            # tip is a safety point)
            path, delta = (self.swept, self.swept_delta) if self.held else (self.explored, self.delta)
            out["explored"] = ExploredLimit().rows(path, P, J, distance, self.layout.tip_distance(q), delta, radius)
        if self._zones:
            margin = sagitta_margin(self.layout, q, sigma, self.settings.safety_points, radius)
            out["forbidden"] = ForbiddenLimit().rows(self._zones, P, J, distance, radius, margin,
                                                     self.robot.rest_length)
        return out

    def add_limit(self, limit) -> None:
        """Enforce ``limit`` (an object with ``inequalities(robot, q, dt)``) from the next step on."""
        if not isinstance(limit, UserLimit):
            raise ConfigError(f"a limit needs a method inequalities(robot, q, dt) -> (G, h); got {limit!r}")
        self.limits.append(limit)

    def remove_limit(self, limit) -> None:
        """Stop enforcing ``limit`` (one added before: ConfigError otherwise)."""
        _remove_same(self.limits, limit, "limit")

    def add_task(self, task) -> None:
        """Track ``task`` (``residual(robot, q, dt) -> (A (k, n_dof), b (k,))`` in m, or None for
        no rows this step, and a ``weight``) at the soft level from the next step on."""
        if not callable(getattr(task, "residual", None)) or not hasattr(task, "weight"):
            raise ConfigError(f"a task needs a method residual(robot, q, dt) -> (A, b) and a weight; got {task!r}")
        self.tasks.append(task)

    def remove_task(self, task) -> None:
        """Stop tracking ``task`` (one added before: ConfigError otherwise)."""
        _remove_same(self.tasks, task, "task")

    def _user_costs(self, q: np.ndarray, dt: float) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
        """Every user task's rows at q, checked as the user limits' are."""
        out = []
        for task in self.tasks:
            rows = task.residual(self.robot, q.copy(), dt)
            if rows is None:
                continue
            name = limit_name(task)
            a, b = np.atleast_2d(np.asarray(rows[0], float)), np.atleast_1d(np.asarray(rows[1], float))
            if a.shape != (len(b), self.robot.n_dof) or b.ndim != 1:
                raise InputError(f"task {name!r}: residual must return A of shape (k, {self.robot.n_dof}) "
                                 f"and b of shape (k,), got {a.shape} and {b.shape}")
            if not (np.isfinite(a).all() and np.isfinite(b).all()):
                raise InputError(f"task {name!r}: residual returned a value that is not finite")
            out.append((name, a, b, float(task.weight)))
        return out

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
              tip_scale: float = 1.0, tip_direction=None, tip_orientation=None,
              tip_angular_velocity=None) -> QPProblem:
        """The QP of this step for one attempt of the fallback order, without solving it (for
        inspection and tests); its ``targets`` are the step's body targets. The orientation
        command as in :meth:`step`."""
        self._numbers_of = None
        q, v, dt = self._check_step(q, tip_velocity, dt)
        turn = tip_turn(tip_direction, tip_orientation, tip_angular_velocity)
        numbers = self._numbers(q, dt, v * dt, turn)
        return self._build(numbers, self._user_rows(q, dt), self.point_rows(q, numbers), attempt, turn, tip_scale,
                           self._user_costs(q, dt))

    def orientation_hard(self, turn: TipTurn) -> bool:
        """Whether ``turn``'s rows are hard (settings.orientation_priority; "auto": when two
        degrees of freedom or more remain after the tip, the trocar and these rows)."""
        priority = self.settings.orientation_priority
        if priority == "auto":
            return self.robot.n_dof - 3 - 2 - turn.n_rows >= 2
        return priority == "hard"

    def _build(self, numbers: StepNumbers, user, points, attempt: Attempt, turn: TipTurn | None,
               tip_scale: float = 1.0, costs=()) -> QPProblem:
        return build_qp(numbers.rows, self._step_function().row_layout, crossing=numbers.crossing, attempt=attempt,
                        settings=self.settings, length_unit=self.robot.rest_length, user=user,
                        tip_scale=tip_scale, targets=numbers.targets, points=points,
                        orientation=None if turn is None else turn.task,
                        orientation_hard=turn is not None and self.orientation_hard(turn), costs=costs)

    def _step(self, q, v, dt, turn=None, planned=False):
        timer = self.timer
        numbers = self._numbers(q, dt, v * dt, turn)
        user = self._user_rows(q, dt)
        costs = self._user_costs(q, dt)
        points = self.point_rows(q, numbers)
        present = {"trocar": numbers.crossing, "user": bool(user),
                   "orientation": turn is not None and self.orientation_hard(turn)}
        tried = set()
        for attempt in FALLBACK:
            # an attempt that relaxes nothing that is there is the problem before it
            key = (tuple(name for name in attempt.relax if present[name]), attempt.scale_tip)
            if key in tried or (attempt.planned_only and not planned):
                continue
            tried.add(key)
            problem = self._build(numbers, user, points, attempt, turn, costs=costs)
            if timer:
                timer.lap("qp_build")
            x = self._solve(problem)
            if timer:
                timer.lap("qp_solve")
            if x is None:
                continue
            if not attempt.scale_tip:
                x, miss = self._second_order(q, x, problem, numbers)
                return self._result(q, v, dt, x, problem, numbers, attempt, points, turn, miss=miss)
            # lexicographic: the largest feasible fraction, then the body a hair inside it
            # (so that the second stage is not degenerate)
            alpha = float(np.clip(x[problem.alpha_index], 0.0, 1.0))
            inside = alpha * (1 - 1e-6)
            stage2 = self._build(numbers, user, points, Attempt(attempt.status, attempt.relax), turn, inside, costs)
            x2 = self._solve(stage2)
            if x2 is not None:
                return self._result(q, v, dt, x2, stage2, numbers, attempt, points, turn, inside)
            return self._result(q, v, dt, x, problem, numbers, attempt, points, turn, alpha)
        # nothing feasible (e.g. q measured outside its limits): step back inside, flagged
        dq = project_to_limits(self.robot, q) - q
        jac = numbers.kinematics.tip_jacobian
        return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)), status="solver_failed",
                          tip_scale=0.0, scaled=True, targets=numbers.targets)

    def _second_order(self, q: np.ndarray, x: np.ndarray, problem: QPProblem,
                      numbers: StepNumbers) -> tuple[np.ndarray, np.ndarray]:
        """(x, the tip's second-order miss (3,) m that x's step was solved for): when the tip
        at q + dq misses J_tip dq by more than SECOND_ORDER_TOL, the same QP once more with that
        miss taken off the tip rows (a second-order correction, as in SQP): a fast null-space
        motion on an arm's long lever moved the tip 0.16 mm off its command while every row
        held to first order. One forward kinematics (~3 us) a step; one more QP at such steps."""
        n, tip_rows = problem.n_dq, problem.eq_rows["tip"]
        dq = x[:n]
        reached = self.robot.fixed_points(q + dq, (float(self.robot.n_modules),))[0]
        miss = reached - numbers.kinematics.tip - problem.A[tip_rows, :n].dot(dq)
        if norm(miss) <= self.SECOND_ORDER_TOL:
            return x, np.zeros(3)
        b = problem.b.copy()
        b[tip_rows] -= miss
        corrected = self._solve(dataclasses.replace(problem, b=b))
        if corrected is None or self._slacks_more(problem, corrected, x):
            return x, np.zeros(3)
        return corrected, miss

    @staticmethod
    def _slacks_more(problem: QPProblem, x: np.ndarray, than: np.ndarray) -> bool:
        """Whether ``x`` slacks a hard block by more than 1e-9 past where ``than`` has it: the
        hard rows outrank a second-order refinement of the tip, and the shifted tip rows can
        make a row that the first-order step kept infeasible by a micrometre."""
        theirs = _largest_slacks(problem, than)
        return any(slack > max(theirs[name], 1e-9) for name, slack in _largest_slacks(problem, x).items())

    def _solve(self, problem: QPProblem) -> np.ndarray | None:
        """The answer, slacks lexicographically first (:meth:`_least_slack`), or None."""
        x = self._answer(problem)
        if x is None or "alpha" in problem.blocks:
            return x
        return self._least_slack(problem, x)

    def _answer(self, problem: QPProblem) -> np.ndarray | None:
        """The solver's answer, or the first backup solver's that has one (settings.backup_solver)."""
        x = solve_qp(problem, self.settings.solver)
        for name in self._backups() if x is None else ():
            x = solve_qp(problem, name)
            if x is not None:
                break
        return x

    def _backups(self) -> tuple[str, ...]:
        """settings.backup_solver as names, without the solver itself."""
        backup = self.settings.backup_solver
        names = () if backup is None else (backup,) if isinstance(backup, str) else tuple(backup)
        return tuple(name for name in names if name != self.settings.solver)

    def _least_slack(self, problem: QPProblem, x: np.ndarray) -> np.ndarray:
        """``x``, or, when it has a slacked block's slack above 1e-9 although the rows can all be
        kept, the least-cost step that keeps them: a penalty, however heavy, trades a little
        slack for a lot of tracking when the tracking cost is large, and the rows are hard
        (their slack is 0 whenever they can be kept). Two more QPs, only at such steps: the
        slacks, weighed in priorities.LEAST_SLACK_ORDER, with the cost as a 1e-6 tie-break;
        then the cost with the blocks that found at 0 held there. A block that cannot be kept
        stays penalised: a least largest violation chased to the last millimetre swings the
        body from one worst point to the next."""
        slacks = _largest_slacks(problem, x)
        if not slacks or max(slacks.values()) <= 1e-9:
            return x
        c = 1e-6 * problem.c
        for rank, name in enumerate(LEAST_SLACK_ORDER):
            if name in problem.blocks:
                c[problem.blocks[name]] += LEAST_SLACK_RATIO ** (len(LEAST_SLACK_ORDER) - 1 - rank) / self.robot.rest_length
        first = self._answer(dataclasses.replace(problem, P=1e-6 * problem.P, c=c))
        kept = [] if first is None else [problem.blocks[name] for name, slack in _largest_slacks(problem, first).items()
                                         if slack <= 1e-9]
        if not kept:
            return x
        ub = problem.ub.copy()
        for block in kept:
            ub[block] = 1e-10
        second = self._answer(dataclasses.replace(problem, ub=ub))
        return second if second is not None else x

    def _result(self, q, v, dt, x, problem: QPProblem, numbers: StepNumbers, attempt: Attempt,
                points: dict[str, PointRows], turn: TipTurn | None, alpha: float = 1.0,
                miss: np.ndarray | None = None) -> StepResult:
        n = problem.n_dq
        lb, ub = problem.lb[:n], problem.ub[:n]
        dq = clip(x[:n], lb, ub)
        if limit_violation(self.robot, q + dq) > 1e-12:
            # the inscribed polygons make this unreachable from inside the limits; kept as the
            # last guard of the contract "never emit a command that breaks a hard limit"
            dq = project_to_limits(self.robot, q + dq) - q
        jac = numbers.kinematics.tip_jacobian
        blocks = problem.blocks
        relaxed = []

        def largest(name: str) -> float:
            block = blocks.get(name)
            return float(x[block].max(initial=0.0)) if block else 0.0
        if "user" in blocks:
            broken = x[blocks["user"]] > 1e-12
            relaxed = sorted({name for name, bad in zip(problem.user_names, broken) if bad})
        keep = problem.hard_rows
        return StepResult(
            dq=dq, tip_residual=norm(jac.dot(dq) - v * dt + (0.0 if miss is None else miss)),
            trocar_residual=trocar_residual(numbers, dq), status=attempt.status, tip_scale=alpha,
            scaled=attempt.scale_tip, trocar_relaxed="trocar" in attempt.relax and numbers.crossing,
            tube_slack=largest("tube"), explored_slack=largest("explored"),
            explored_distance=points["explored"].measure if "explored" in points else 0.0,
            forbidden_slack=largest("forbidden"), orientation_error=orientation_error(numbers, turn, dq),
            active=active_limits(self.layout.names, lb, ub, problem.G[keep, :n], problem.h[keep],
                                 problem.g_names[keep], dq),
            relaxed=relaxed, targets=numbers.targets)


def _remove_same(items: list, item, kind: str) -> None:
    """Remove ``item`` itself (not an equal one) from ``items``; ConfigError naming ``kind`` if absent."""
    for i, mine in enumerate(items):
        if mine is item:
            del items[i]
            return
    raise ConfigError(f"{kind} {limit_name(item)!r} is not one of this controller's {kind}s")


CONTROLLERS: dict[str, type[Controller]] = {
    "qp": QPController, "pinv": PinvController, "closest": ClosestController, "ik": IKController,
    "oracle": OracleController}


def make_controller(name: str, robot: Robot, settings: ControllerSettings | dict[str, Any] | None = None,
                    *, limits=(), organs=(), **overrides: Any) -> Controller:
    """A controller by name ("qp" default, "pinv", "closest", "ik"; "oracle", which must be given
    the scene's ``organs`` as zones) for ``robot``.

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
    if name == "oracle":
        return OracleController(robot, settings, tuple(organs))
    if organs:
        raise ConfigError(f"controller {name!r} is not given the organs (only the oracle knows them)")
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


def _largest_slacks(problem: QPProblem, x: np.ndarray) -> dict[str, float]:
    """The largest slack (m) of each block of priorities.LEAST_SLACK_ORDER in ``problem`` (the
    point limits and the port's slip) in its answer ``x``, in that order."""
    return {name: float(x[problem.blocks[name]].max()) for name in LEAST_SLACK_ORDER if name in problem.blocks}
