"""The prioritized QP controller, ``qp`` (the default): the tip command and every hard limit
exactly, the body on its learned targets in the null space.

Its step: the step function evaluated at q into the step's state, every task and limit's rows at
that state (:func:`flexopt.control.blocks.evaluate`), then the attempts of the fallback order
(:data:`flexopt.control.priorities.FALLBACK`), each stacked (:func:`flexopt.control.blocks.step_blocks`,
:func:`flexopt.control.qp.build_qp`) and solved (:mod:`flexopt.control.fallback`) until one is
answered. Units: q in rad and m, tip velocity in m/s, dt in s, dq per step in q's units.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ConfigError
from ..learning.explored import ExploredPath
from ..learning.index import warm as warm_index
from ..learning.swept import SweptSpace
from ..robot import Robot
from . import correction, fallback
from .base import Controller, StepResult, norm, trocar_residual
from .blocks import BlockPlan, StepRows, evaluate, present, step_blocks
from .limits import active_limits, clip, limit_violation, project_to_limits
from .limits.points import ExploredLimit, ForbiddenLimit
from .limits.chambers import held_range
from .limits.pressure import PressureLimit
from .orientation import TipTurn, orientation_error, tip_turn
from .priorities import FALLBACK, ZONE_BLOCKED, Attempt, join_status, orientation_hard
from .protocol import Limit, Task, as_limit, as_task, remove_object
from .qp import QPProblem, build_qp
from .settings import ControllerSettings
from .solvers import check_solver
from .state import ControllerState
from .step_state import StepState
from .zone_log import ZoneLog
from .zones import Zone, as_zone


class QPController(Controller):
    """The prioritized QP, the default: the tip command and every hard limit exactly, the body on
    its learned targets in the null space. The tasks and limits of :mod:`flexopt.control.tasks`
    and :mod:`flexopt.control.limits`, placed by :mod:`flexopt.control.priorities` (hard tip task,
    trocar, step bounds, tilt and bending, the learned tube, user limits; body tracking in the
    null space), with its fallback order when the hard level is infeasible.

    ``limits``, ``tasks``: a user's own (:mod:`flexopt.control.protocol`), as :meth:`add_limit`, :meth:`add_task`."""

    name = "qp"
    #: Tip miss (m) of a step's first-order solution above which it is corrected (fallback.second_order).
    SECOND_ORDER_TOL = 1e-6

    def default_resolution(self) -> tuple[float, float]:
        """(lam, sample_std) in m: the demonstrated geometry, not one module length. DP-means
        groups tip samples within one body radius r, so that a component spans no more of the
        path than the tip's own cross-section and the GMR mean follows the path around a bend
        instead of cutting it (one module length left three components over a whole inserted
        corridor, whose mean passed 1.8-3.0 mm from an organ the tip passed 12 mm from); a tip
        sample spreads by r / 4, so that the tube, tube_bound standard deviations wide, stays
        inside the tube of radius r that the tip's cross-section swept (tested)."""
        return self.robot.radius, self.robot.radius / 4

    def __init__(self, robot: Robot, settings: ControllerSettings | None = None, limits=(), tasks=()):
        super().__init__(robot, settings)
        check_solver(self.settings.solver)
        for name in fallback.backups(self.settings):
            check_solver(name)
        self.limits: list[Limit] = []
        #: an actuated robot's pressures (tensions) within their range, hard (limits.pressure)
        self._pressure = PressureLimit() if robot.actuation is not None else None
        if self._pressure is not None:
            self.limits.append(self._pressure)
        for limit in limits:
            self.add_limit(limit)
        self.tasks: list[Task] = []
        for task in tasks:
            self.add_task(task)
        k = self.settings.safety_points
        self.safety_sigma = np.arange(0, k * robot.n_modules + 1) / k  # the base: the shaft's end
        #: distance (m) of the explored-space rule (settings.explored_delta; default r / 4)
        self.delta = self.settings.explored_delta or robot.radius / 4
        #: distance (m) of the hold to the swept space (settings.swept_delta; default r / 8)
        self.swept_delta = self.settings.swept_delta or robot.radius / 8
        self.explored: ExploredPath | None = None
        self._start_swept()
        self._zones: list[Zone] = []
        #: when each zone was given and lifted, by the steps taken and their time (s)
        self.zone_log = ZoneLog()
        self._plan: BlockPlan | None = None

    def _start_swept(self) -> None:
        """An empty swept space, not held."""
        self.swept = SweptSpace(self.swept_delta / 2, len(self.safety_sigma))
        #: the largest bending (rad) of each module while the swept space was recorded
        self.swept_bending = np.zeros(self.robot.n_modules)
        self.held = False

    def prepare(self, max_components: int = 64, index: bool | None = None) -> None:
        """As Controller.prepare, and (``index``; default: with the explored rule) the numba
        kernels of the nearest-point index (~10 s the first time on a machine, else loaded from
        numba's cache), which the explored rule and the retraction's hold need; without them a
        step imports no numba."""
        super().prepare(max_components)
        if self.settings.explored_rule if index is None else index:
            warm_index()

    # -- what the controller is told and has seen ------------------------------------------
    def reset(self, q0) -> None:
        """Start the online model at q0 (Algorithm 2), with the explored-space rule the explored
        path at the trocar point (the tip entered through it), and an empty swept space."""
        super().reset(q0)
        # kept only for the rule (a setting, fixed for the controller's life)
        self.explored = ExploredPath(self.delta / 4, np.zeros((1, 3))) if self.settings.explored_rule else None
        self._start_swept()

    def observe(self, state: StepState | np.ndarray) -> np.ndarray:
        """As Controller.observe, and the tip sample added to the explored path (with the
        explored rule), the safety points inside the patient to the swept space (unless held)."""
        state = self._state_of(state)
        xi = super().observe(state)
        if self.explored is not None:
            self.explored.add(xi[1:])
        if not self.held:
            safety = state.safety
            if safety is not None:
                self.swept.add(safety[0], state.safety_distance > 0)
                bending = state.q[self.layout.bending]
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
    def gravity(self) -> tuple[float, float, float] | None:
        """The gravity vector (m/s^2, trocar frame) the pressure limit's feedforward holds the body
        against (flexopt.robot.pressure); None: not known, no feedforward. Known, the pressure
        limit alone bounds the actuators: the chamber rows open (limits.chambers.held_range)."""
        return None if self._pressure is None else self._pressure.gravity

    @gravity.setter
    def gravity(self, value) -> None:
        if self._pressure is None:
            return  # no actuators: nothing to hold
        limit = PressureLimit(value)  # a new object: a CasADi limit keeps the numbers of its first trace
        limit.command = self._pressure.command
        self.limits[self.limits.index(self._pressure)] = limit
        self._pressure = limit
        self._step_function().set_chamber_range(*held_range(self.robot, limit.gravity))

    def hold_command(self, q) -> None:
        """The command the actuators hold now (n_dof,): the pressure limit's rows are taken there,
        where the step's dq is added (on a rod the measured q the step receives is not the command)."""
        if self._pressure is not None:
            self._pressure.command = np.array(q, float)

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
        self.zone_log.given(zone)
        return zone

    def allow(self, zone: Zone | dict) -> None:
        """Lift a zone given to :meth:`forbid` (an equal one; ConfigError if none is in force)."""
        zone = as_zone(zone)
        if zone not in self._zones:
            raise ConfigError(f"zone {zone.to_dict()} is not forbidden on this controller")
        self._zones.remove(zone)
        self.zone_log.lifted(zone)

    def state(self) -> ControllerState:
        explored = None if self.explored is None else self.explored.vertices.copy()
        return dataclasses.replace(super().state(), explored=explored, zones=[z.to_dict() for z in self._zones],
                                   zone_log=self.zone_log.to_dict(),
                                   swept={**self.swept.to_dict(), "bending": self.swept_bending.copy()},
                                   held=self.held)

    def restore(self, state: ControllerState) -> None:
        super().restore(state)
        self.explored = None if state.explored is None else ExploredPath(self.delta / 4, state.explored)
        self._zones = [as_zone(z) for z in state.zones]
        self.zone_log = ZoneLog.from_dict(state.zone_log, state.zones)
        if state.swept is not None:
            self.swept, self.held = SweptSpace.from_dict(state.swept), bool(state.held)
            self.swept_bending = np.array(state.swept["bending"], float)

    def point_limits(self, state: StepState) -> dict[str, Limit]:
        """The point limits in force at the step, by place: the explored-space rule (held, on
        the swept space instead of the explored path), the forbidden zones."""
        out: dict[str, Limit] = {}
        explored = self.settings.explored_rule and self.explored is not None
        if not (explored or self.held or self._zones) or state.safety is None:  # (evaluated when asked for)
            return out
        if explored or self.held:
            # held, the body's own past replaces the tip's (it holds the tip's samples too: the
            # tip is a safety point)
            out["explored"] = (ExploredLimit(self.swept, self.swept_delta) if self.held
                               else ExploredLimit(self.explored, self.delta))
        if self._zones:
            out["forbidden"] = ForbiddenLimit(self._zones, self.settings.safety_points)
        return out

    def add_limit(self, limit: Limit | object) -> None:
        """Enforce ``limit`` (a :class:`flexopt.Limit`, an object with ``constraint(robot, q)``,
        or the older ``inequalities(robot, q, dt)``) as hard rows from the next step on."""
        self.limits.append(as_limit(limit))

    def remove_limit(self, limit: Limit | object) -> None:
        """Stop enforcing ``limit`` (one added before: ConfigError otherwise)."""
        remove_object(self.limits, limit, "limit")

    def add_task(self, task: Task | object) -> None:
        """Track ``task`` (a :class:`flexopt.Task`, an object with ``error(robot, q)`` and a
        ``weight``, or the older ``residual(robot, q, dt)`` and a ``weight``) from the next step
        on, at its priority (soft: least squares under the hard level; hard: an equality)."""
        self.tasks.append(as_task(task))

    def remove_task(self, task: Task | object) -> None:
        """Stop tracking ``task`` (one added before: ConfigError otherwise)."""
        remove_object(self.tasks, task, "task")

    # -- the step ----------------------------------------------------------------------------
    def step_rows(self, state: StepState) -> StepRows:
        """The rows of the user limits and tasks and the point limits at the evaluated state."""
        return evaluate(state, self.limits, self.tasks, self.point_limits(state))

    def build(self, q: np.ndarray, tip_velocity: np.ndarray, dt: float, attempt: Attempt = FALLBACK[0],
              tip_scale: float = 1.0, tip_direction: np.ndarray | None = None,
              tip_orientation: np.ndarray | None = None,
              tip_angular_velocity: np.ndarray | None = None) -> QPProblem:
        """The QP of this step for one attempt of the fallback order, without solving it (for
        inspection and tests); its ``targets`` are the step's body targets. The orientation
        command as in :meth:`step`."""
        q, v, dt = self._check_step(q, tip_velocity, dt)
        state = self.step_state(q, dt, v * dt, tip_turn(tip_direction, tip_orientation, tip_angular_velocity))
        self.evaluate(state)
        rows = self.step_rows(state)
        self._stop_tip(state, rows)  # as the step does
        return self._build(state, rows, attempt, tip_scale)

    def orientation_hard(self, turn: TipTurn | None) -> bool:
        """Whether ``turn``'s rows are hard (priorities.orientation_hard)."""
        return orientation_hard(self.settings, self.robot.n_dof, turn)

    def _build(self, state: StepState, rows: StepRows, attempt: Attempt, tip_scale: float = 1.0,
               hard_turn: bool | None = None) -> QPProblem:
        hard_turn = self.orientation_hard(state.turn) if hard_turn is None else hard_turn
        if self._plan is None or self._plan.settings is not self.settings:  # once (again for new settings)
            self._plan = BlockPlan(self.settings, self.robot.rest_length, self._step_function().row_layout)
        blocks = step_blocks(state, rows, attempt, self._plan, hard_turn)
        return build_qp(blocks, length_unit=self.robot.rest_length, scale_tip=attempt.scale_tip,
                        tip_scale=tip_scale, targets=state.numbers.targets)

    def _step(self, state, v, planned=False):
        self.evaluate(state)
        rows = self.step_rows(state)
        stopped = self._stop_tip(state, rows)
        result = self._solve(state, v, rows, planned)  # (its tip_residual: against the whole command)
        self.zone_log.tick(state.dt)
        if stopped:
            result.status = join_status(result.status, ZONE_BLOCKED)
        return result

    def _stop_tip(self, state: StepState, rows: StepRows) -> bool:
        """Whether the tip command would enter a zone (then stopped at its boundary: ForbiddenLimit.stop_tip)."""
        return "forbidden" in rows.points and ForbiddenLimit(self._zones, self.settings.safety_points).stop_tip(state)

    def _solve(self, state: StepState, v: np.ndarray, rows: StepRows, planned: bool) -> StepResult:
        timer, q, dt, numbers = self.timer, state.q, state.dt, state.numbers
        hard_turn = self.orientation_hard(state.turn)
        there = present(state, rows, hard_turn)
        tried = set()
        for attempt in FALLBACK:
            # an attempt that relaxes nothing that is there is the problem before it
            key = (tuple(name for name in attempt.relax if there[name]), attempt.scale_tip)
            if key in tried or (attempt.planned_only and not planned):
                continue
            tried.add(key)
            problem = self._build(state, rows, attempt, hard_turn=hard_turn)
            if timer:
                timer.lap("qp_build")
            x = fallback.solve(problem, self.settings, self.robot.rest_length)
            if timer:
                timer.lap("qp_solve")
            if x is None:
                continue
            if not attempt.scale_tip:
                x, miss = fallback.second_order(self.robot, q, numbers.kinematics.tip, x, problem, self.settings,
                                                self.SECOND_ORDER_TOL)
                result = self._result(state, v, x, problem, attempt, rows, miss=miss)
                if result.forbidden_slack > 1e-9:
                    # a zone outranks the tip: where the body cannot keep out of it at the whole
                    # command, the command is scaled before the zone gives way
                    scaled = self._scaled(state, v, rows, Attempt("tip_scaled", attempt.relax, True), hard_turn)
                    if scaled is not None and scaled.forbidden_slack < result.forbidden_slack - 1e-9:
                        scaled.status = join_status(scaled.status, ZONE_BLOCKED)
                        return scaled
                return result
            scaled = self._scaled(state, v, rows, attempt, hard_turn, problem, x)
            if scaled is not None:
                return scaled
        # nothing feasible (e.g. q measured outside its limits): step back inside, flagged
        dq = project_to_limits(self.robot, q) - q
        jac = numbers.kinematics.tip_jacobian
        return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)), status="solver_failed",
                          tip_scale=0.0, scaled=True, targets=numbers.targets)

    def _scaled(self, state: StepState, v: np.ndarray, rows: StepRows, attempt: Attempt, hard_turn: bool,
                problem: QPProblem | None = None, x: np.ndarray | None = None) -> StepResult | None:
        """The step of a tip-scaling ``attempt``, lexicographic: the largest feasible fraction
        alpha of the command (its first stage, ``problem`` answered by ``x`` when already
        solved), then the body a hair inside it (so that the second stage is not degenerate);
        None when the first stage has no answer."""
        if problem is None:
            problem = self._build(state, rows, attempt, hard_turn=hard_turn)
            x = fallback.solve(problem, self.settings, self.robot.rest_length)
            if x is None:
                return None
        alpha = float(np.clip(x[problem.alpha_index], 0.0, 1.0))
        inside = alpha * (1 - 1e-6)
        stage2 = self._build(state, rows, Attempt(attempt.status, attempt.relax), inside, hard_turn)
        x2 = fallback.solve(stage2, self.settings, self.robot.rest_length)
        if x2 is not None:
            return self._result(state, v, x2, stage2, attempt, rows, inside)
        return self._result(state, v, x, problem, attempt, rows, alpha)

    def _result(self, state: StepState, v, x, problem: QPProblem, attempt: Attempt, rows: StepRows,
                alpha: float = 1.0, miss: np.ndarray | None = None) -> StepResult:
        q, dt, numbers = state.q, state.dt, state.numbers
        n, blocks = problem.n_dq, problem.blocks
        broken = x[blocks["user"]] > correction.TOLERANCE if "user" in blocks else ()
        relaxed = sorted({name for name, bad in zip(problem.user_names, broken) if bad})
        curved = correction.held_limits(self.limits, self.point_limits(state), problem, x, relaxed)
        x, held = correction.hold(state, x, problem, curved, self.settings, self.robot.rest_length, miss)
        lb, ub = problem.lb[:n], problem.ub[:n]
        dq = clip(x[:n], lb, ub)
        if limit_violation(self.robot, q + dq) > 1e-12:
            # the inscribed polygons make this unreachable from inside the limits; kept as the
            # last guard of the contract "never emit a command that breaks a hard limit"
            dq = project_to_limits(self.robot, q + dq) - q
        jac = numbers.kinematics.tip_jacobian

        def largest(name: str) -> float:
            block = blocks.get(name)
            return float(x[block].max(initial=0.0)) if block else 0.0
        keep = problem.hard_rows
        explored = rows.points.get("explored")
        return StepResult(
            dq=dq, tip_residual=norm(jac.dot(dq) - v * dt + (0.0 if miss is None else miss)),
            trocar_residual=trocar_residual(numbers, dq),
            status=attempt.status if held else join_status(attempt.status, correction.UNHELD), tip_scale=alpha,
            scaled=attempt.scale_tip, trocar_relaxed="trocar" in attempt.relax and numbers.crossing,
            tube_slack=largest("tube"), explored_slack=largest("explored"),
            explored_distance=explored.measure if explored is not None else 0.0,
            forbidden_slack=largest("forbidden"), orientation_error=orientation_error(numbers, state.turn, dq),
            active=active_limits(self.layout.names, lb, ub, problem.G[keep, :n], problem.h[keep],
                                 problem.g_names[keep], dq),
            relaxed=relaxed, targets=numbers.targets)

