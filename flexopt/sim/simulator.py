"""The simulator: a controller drives the robot while the simulated surgeon moves the tip.

Physics: the command q is integrated with the controller's dq, and a module cannot exceed its
limits, so a command beyond them is clamped (and counted). The plant (flexopt.sim.plant) turns
the command into the true body, on which clearance and the metrics are computed and whose tip
the surgeon follows: by default the PCC body of the command itself, or a Cosserat rod. On a
model with an ``actuation`` block the command's chamber pressures (tensions) are computed with
the gravity the controller is told (flexopt.robot.pressure), kept within their range and
delivered to the plant; a step whose tip misses its reference by more than the problem's tip
tolerance says ``cannot_follow`` and why (flexopt.sim.following). The
controller receives only the configuration its sensing model measures, and never sees the
organs; only the surgeon and the metrics do. A ``retract`` segment, the last, takes the body out
through the port (flexopt.sim.retraction_phase). Units: m, rad, s.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from ..control import ControllerSettings, make_controller
from ..control.base import StepResult
from ..control.limits import limit_violation, project_to_limits
from ..control.zone_log import ZoneSpan
from ..control.zones import Zone
from ..robot import Robot
from ..robot.pressure import ActuatorModel
from .following import follow_reason, honest_status
from .ftl import ftl_deviation
from .forbidden import ZoneClearance, warn_zones_on_path, zone_arrays
from .geometry import ClearanceModel
from .plant import BackboneSampler, Sensor, make_plant
from .record import RunRecord, mixture_arrays, status_array
from .retrace import ShapeHistory
from .retraction_phase import RetractionPhase
from .scene import Problem
from .surgeon import remember_last, segment_path, tip_command


class Simulation(RetractionPhase):
    """One run: the robot, the controller, the scene and the record of every step.

    The run is a sequence of steps; where it stands is ``segment`` (index into the tip path),
    ``k`` (steps taken in that segment), ``reference`` (the tip reference at the start of the
    segment, m) and ``retraction_state`` during a retraction. Together with q, t, tip, the rows
    and the controller's state, that is all a run needs to continue (see flexopt.sim.checkpoint).
    """

    COLUMNS = ("t", "q", "tip", "tip_ref", "backbone", "backbone_s", "module_lengths", "bending",
               "phase", "clearance", "point_clearance", "trocar_error", "step_time", "limit_request",
               "tip_scaled", "trocar_relaxed", "tube_slack", "explored_slack", "explored_distance",
               "forbidden_slack", "status", "q_measured", "model_error", "tip_direction_error", "zone_clearance",
               "actuation_error", "actuator_lengths", "pressures")
    #: Steps between two snapshots of the controller's mixture (also taken at every phase end).
    HISTORY_EVERY = 100

    def __init__(self, problem: Problem, controller: str = "qp",
                 overrides: Mapping[str, Any] | None = None, feedforward: bool = True, ctrl: Any = None):
        self.problem = problem
        self.robot = robot = Robot(problem.robot)
        self.settings = ControllerSettings.from_dict({**problem.controller, **dict(overrides or {})},
                                                     source=f"{problem.source}: controller")
        self.controller_name = controller
        # the oracle alone is told the organs (it bounds what any controller could do)
        organs = tuple(Zone("ellipsoid", center=o.center, semi_axes=o.semi_axes, rotation=o.rotation)
                       for o in problem.obstacles) if controller == "oracle" else ()
        #: ``ctrl``: a controller made elsewhere and named ``controller`` (flexopt.ros.remote: one
        #: across a DDS link), instead of the one make_controller makes
        self.ctrl = ctrl if ctrl is not None else make_controller(controller, robot, self.settings, organs=organs)
        self.q = robot.initial_configuration()
        self.clearance = ClearanceModel(problem.obstacles, robot.radius)
        self.sampler = BackboneSampler(robot)
        self._length_idx, self._bending_idx = robot.layout.lengths, robot.layout.bending
        self.m = float(robot.n_modules)
        #: the gravity the controller is told (m/s^2): the plant's, on a plant with weight (the
        #: kinematic plant is the weightless PCC body of the command); None: no feedforward (nor
        #: with ``feedforward=False``: the controller is not told, to measure what the feedforward does)
        weighs = feedforward and problem.plant.type != "kinematic" and any(problem.plant.gravity)
        gravity = problem.plant.gravity if weighs else None
        if hasattr(self.ctrl, "gravity"):
            self.ctrl.gravity = gravity
        #: the command's chamber lengths and the pressures (tensions) that hold it (None: no actuation block)
        self.actuators = ActuatorModel(robot, gravity) if robot.actuation is not None else None
        #: the simulated robot: q is its command (its pressures, on an actuated model), the body it returns is the truth
        self.plant = make_plant(robot, problem.plant, problem.dt, self.sampler, self.q,
                                None if self.actuators is None else self._forces(self.q)[2])
        body = self.plant.reset(self.q)
        warn_zones_on_path(problem, body.inside)
        self.zone_clearance = ZoneClearance(robot.radius)
        self.sensor = Sensor(robot, problem.sensing_settings(), self.sampler)
        #: the configuration the controller receives (flexopt.sim.plant.sensing)
        self.q_measured = self.sensor.reset(body, self.q)
        self.ctrl.reset(self.q_measured)  # the robot as measured at rest
        self._exact = problem.plant.type == "kinematic"
        self.tip = robot.point(self.q, self.m) if self._exact else body.points[-1].copy()
        self.rows: dict[str, list] = {k: [] for k in self.COLUMNS}
        self.t = 0.0
        self.segment = 0
        self.k = 0
        self.reference = self.tip.copy()
        #: the retraction's result (RetractionPhase._retract_step), once it is over
        self.retraction: dict[str, Any] = {}
        #: the rows a retraction along the recorded route plans over (qp's: it alone follows one)
        self.shapes = ShapeHistory(robot, tuple(float(x) for x in self.ctrl.safety_sigma), self.ctrl.swept_delta) \
            if hasattr(self.ctrl, "add_task") else None
        #: [first row, end row, file name] of the row chunks its checkpoints wrote so far
        #: (flexopt.sim.checkpoint): a checkpoint writes only the rows after the last one
        self.row_chunks: list[list[Any]] = []
        self.mixture_history: list = [(0, mixture_arrays(self.ctrl.model))]
        # the current segment's reference path (and the retraction's goal), rebuilt on demand
        self._path: tuple[Callable[[float], np.ndarray], np.ndarray | None] | None = None

    @property
    def finished(self) -> bool:
        """Whether every segment of the tip path has been run."""
        return self.segment >= len(self.problem.tip_path)

    @property
    def steps(self) -> int:
        """Control steps taken so far."""
        return len(self.rows["t"])

    def run(self, on_step: Callable[["Simulation"], None] | None = None) -> RunRecord:
        """Every remaining segment of the tip path in order (all of them for a new simulation);
        ``on_step(self)`` is called after every step (e.g. to write a checkpoint)."""
        while not self.finished:
            self.step()
            if on_step is not None:
                on_step(self)
        return self.record()

    def step(self) -> None:
        """One control step of the current segment; at the segment's end, on to the next one."""
        index = self.segment
        segment = self.problem.tip_path[index]
        if segment.kind == "retract":
            if self.retraction_state is None:
                self.retraction_state = self._begin_retraction(segment)
            result = self._retract_step(segment, index)
            if result is not None:
                self.retraction = result
                self._next_segment(self.reference)
            return
        if self._path is None:
            self._path = (remember_last(segment_path(segment, self.reference, self.clearance,
                                                      self.problem.source, f"tip_path[{index}]")), None)
        path, dt = self._path[0], self.problem.dt
        direction = None if segment.tip_direction is None else np.array(segment.tip_direction)
        self.advance(path(self.k * dt), path((self.k + 1) * dt), index, direction)
        if self.shapes is not None:
            self.shapes.add(self.steps - 1, self.q)
        self.k += 1
        if self.k == max(1, int(round(segment.duration / dt))):
            self._next_segment(path(self.k * dt))

    def _next_segment(self, reference: np.ndarray) -> None:
        if self.mixture_history[-1][0] != self.steps:  # the mixture at the phase's end
            self.mixture_history.append((self.steps, mixture_arrays(self.ctrl.model)))
        self.segment += 1
        self.k = 0
        self.reference = reference
        self._path = None

    def record(self) -> RunRecord:
        """The record of the steps so far."""
        arrays = {k: np.asarray(v) for k, v in self.rows.items() if k != "status"}
        arrays["status"] = status_array(self.rows["status"])
        # computed from the recorded body after the run, exactly (flexopt.sim.ftl)
        arrays["ftl_deviation"] = ftl_deviation(arrays["backbone"], arrays["backbone_s"])
        phase_names = [f"{i}-{s.kind}" for i, s in enumerate(self.problem.tip_path)]
        saved = {"zone_clearance": arrays["zone_clearance"], **zone_arrays(self.zone_spans(), self.steps),
                 "actuation_error": arrays["actuation_error"]}
        if self.actuators is not None:  # the commanded chambers (m), the pressures (Pa; tendons: tensions, N)
            shape = (self.steps, self.robot.n_modules, -1)
            saved.update(actuator_lengths=arrays["actuator_lengths"].reshape(shape),
                         pressures=arrays["pressures"].reshape(shape))
        return RunRecord(arrays, phase_names, self.problem, self.controller_name, self.settings,
                         mixture_arrays(self.ctrl.model), self.retraction, list(self.mixture_history), saved)

    def advance(self, ref_now: np.ndarray, ref_next: np.ndarray, phase: int,
                direction: np.ndarray | None = None, planned: bool = False) -> StepResult:
        """One control step toward the reference (and the tip tangent ``direction``, for a
        controller that takes one; ``planned``: the simulator's own motion, which the controller
        may slow), the physics, and the record of it; the controller's step result."""
        robot, dt = self.robot, self.problem.dt
        v = tip_command(ref_now, ref_next, self.tip, dt, self.problem.feedback_gain)
        zones = self._give_zones()
        if direction is not None and not self.ctrl.orients:
            direction = None  # the oracle holds the tip's position only
        if self.actuators is not None and hasattr(self.ctrl, "hold_command"):
            self.ctrl.hold_command(self.q)  # the actuators' range is the command's
        step = self.ctrl.step(self.q_measured, v, dt, tip_direction=direction, planned=planned)
        # the command integrates the controller's increments: on a rod, the measured q (sag read
        # as bending) fed back into the command would make the body sag further every period
        wanted = self.q + step.dq
        request = limit_violation(robot, wanted) > 1e-12
        wanted = project_to_limits(robot, wanted) if request else wanted
        if self.actuators is None:
            wanted = self.plant.follow(wanted)
        else:
            # the step slowed as a whole to what the plant follows (slowing some modules' bending
            # alone would leave the step's pressures, and the range the controller held them in),
            # then held within the actuators' range (the controller held it to first order)
            wanted = self.q + along(self.q, wanted, self.plant.follow(wanted)) * (wanted - self.q)
            wanted, held = self.actuators.hold(self.q, wanted)
            request = request or not held
        q = self.q = wanted
        self.t += dt
        lengths, forces, delivered = self._forces(q)
        body = self.plant.step(q, delivered)
        q_measured = self.q_measured = self.sensor.measure(body, q)
        # the PCC body of the measured q; on the kinematic plant read exactly, the body itself
        model = body if self._exact and np.array_equal(q_measured, q) else self.sampler(q_measured)
        model_error = float(np.sqrt(np.max(np.sum((body.points - model.points) ** 2, axis=1))))
        point_clear = np.full(3, np.nan)
        if body.track_inside.any():
            point_clear[body.track_inside] = self.clearance.points(body.track[body.track_inside])
        self.tip = body.points[-1]
        # the commanded arc's tip against the plant's (to round-off the same on the kinematic plant)
        commanded = robot.point(q, self.m)
        actuation_error = float(np.linalg.norm(commanded - self.tip))
        reason = follow_reason(float(np.linalg.norm(self.tip - ref_next)), float(np.linalg.norm(commanded - ref_next)),
                               actuation_error, self.problem.tip_tolerance, robot.actuation,
                               None if lengths is None else lengths / robot.rest_length - 1, forces)
        bending = np.hypot(q[self._bending_idx[:, 0]], q[self._bending_idx[:, 1]])  # robot.bending_angles
        # the tip's tangent against the commanded one, on the body (the last chord on a rod)
        turn_error = np.nan
        if direction is not None:
            tangent = robot.frame(q, self.m)[0][:, 2] if self._exact else body.points[-1] - body.points[-2]
            turn_error = math.atan2(np.linalg.norm(np.cross(tangent, direction)), tangent @ direction)
        row = (self.t, q.copy(), self.tip, ref_next, body.points, body.s, q[self._length_idx], bending,
               phase, self.clearance.minimum(body.inside), point_clear, body.trocar_error, step.time_s,
               request, step.scaled, step.trocar_relaxed, step.tube_slack, step.explored_slack,
               step.explored_distance, step.forbidden_slack, honest_status(step.status, reason), q_measured.copy(),
               model_error, turn_error, self.zone_clearance(zones, body.inside), actuation_error,
               np.zeros(0) if lengths is None else lengths.ravel(), np.zeros(0) if delivered is None else delivered.ravel())
        rows = self.rows
        for key, value in zip(self.COLUMNS, row):
            rows[key].append(value)
        if self.steps % self.HISTORY_EVERY == 0:
            self.mixture_history.append((self.steps, mixture_arrays(self.ctrl.model)))
        return step

    def _forces(self, q: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """(chamber lengths (M, n) m, pressures (M, n) Pa or tensions N, the same within [0, max]
        as the actuators deliver them) of the command q; (None, None, None) without actuation."""
        if self.actuators is None:
            return None, None, None
        lengths, forces = self.actuators(q)
        return lengths, forces, self.actuators.clipped(forces)

    def _give_zones(self) -> tuple[Zone, ...]:
        """Tell the controller the forbidden zones whose time has come (problem.forbidden), each
        at the first step that starts at or after its time (found from the times recorded, so
        that a zone lifted by ``ctrl.allow`` is not given again); the zones in force at this
        step. A controller that cannot enforce zones (the baselines) is not told: for it, the
        scene's zones whose time has come (as the record and zone_clearance have them)."""
        forbid = getattr(self.ctrl, "forbid", None)
        t, times = self.t, self.rows["t"]
        if forbid is None:
            return tuple(zone for start, zone in self.problem.forbidden if t + 1e-9 >= start)
        before = times[-2] if len(times) > 1 else 0.0  # the previous step's start
        for start, zone in self.problem.forbidden:
            if t + 1e-9 >= start and (not times or before + 1e-9 < start):
                forbid(zone)
        return self.ctrl.zones

    def zone_spans(self) -> list[ZoneSpan]:
        """The zones in force during the run and when (the controller's ZoneLog; for a controller
        not told the zones, the scene's, from the first step at or after their time)."""
        log = getattr(self.ctrl, "zone_log", None)
        if log is not None:
            return list(log.spans)
        starts = np.concatenate([[0.0], self.rows["t"][:-1]]) + 1e-9
        spans = []
        for start, zone in self.problem.forbidden:
            k = int(np.searchsorted(starts, start))
            if k < self.steps:
                spans.append(ZoneSpan(zone, k, float(starts[k] - 1e-9)))
        return spans


def along(start: np.ndarray, end: np.ndarray, followed: np.ndarray) -> float:
    """The largest fraction s in [0, 1] of the step from ``start`` to ``end`` that ``followed``
    (a per-coordinate shortening of it) keeps of every coordinate."""
    step = end - start
    moved = np.abs(step) > 1e-300
    return float(np.clip(((followed - start)[moved] / step[moved]).min(initial=1.0), 0.0, 1.0))


def simulate(problem: Problem, controller: str = "qp",
             overrides: Mapping[str, Any] | None = None) -> RunRecord:
    """Run ``controller`` on ``problem``; ``overrides`` change controller settings on top of the
    problem's ``controller`` section."""
    return Simulation(problem, controller, overrides).run()

