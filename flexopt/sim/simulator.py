"""The simulator: a controller drives the robot while the simulated surgeon moves the tip.

Physics: the command q is integrated with the controller's dq, and a module cannot exceed its
limits, so a command beyond them is clamped (and counted). The plant (flexopt.sim.plant) turns
the command into the true body, on which clearance and the metrics are computed and whose tip
the surgeon follows: by default the PCC body of the command itself, or a Cosserat rod. The
controller receives only the configuration its sensing model measures, and never sees the
organs; only the surgeon and the metrics do. Retraction (paper §6.2) is automatic: the tip is brought onto the
learned mean path (the controller's, Controller.learned_path) and driven back along it until the
whole body is out through the trocar. Units: m, rad, s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable, Mapping

import casadi as ca
import numpy as np

from ..control import ControllerSettings, make_controller
from ..control.base import StepResult
from ..control.limits import limit_violation, project_to_limits
from ..control.limits.port import AT_PORT, StraightAtPortLimit
from ..control.limits.smooth import StepChangeLimit
from ..control.tasks.smoothing import ConfigurationTask, StepSmoothingTask
from ..control.zones import Zone
from ..learning.swept import SweptSpace
from ..compiled import Buffered
from ..robot import Robot, pcc
from ..robot.configuration import Layout
from .geometry import ClearanceModel
from .plant import Sensor, make_plant
from .problem import Problem, Segment
from .retrace import RecordedRoute, ShapeHistory
from .retraction import RetractionPath
from .surgeon import min_jerk, segment_path, tip_command


@lru_cache(maxsize=64)
def _sample_function(layout: Layout, sigma: tuple[float, ...]) -> ca.Function:
    """(q, sigma_port) -> (P (3, n) at the fixed body indices ``sigma``, the point at
    sigma_port): the expressions of Robot.fixed_points and Robot.point, so the same numbers, in
    one compiled call instead of two (one of them through CasADi's slow generic call path)."""
    q = ca.SX.sym("q", layout.n_dof)
    s = ca.SX.sym("sigma")
    extra = pcc.carrier_input(layout)  # an arm's flange (Arm.carrier_vector)
    points = pcc.build_points_function(layout, sigma)(q, *extra)
    return ca.Function("samples", [q, s, *extra], [points, pcc.frame_expr(q, s, layout, *extra)[1]])


class BackboneSampler:
    """Backbone samples with a fixed count S (for stacking over time): a stretch of the carrier
    axis from L0 outside the port (or behind the base, when it is outside) up to the base, then
    every module at a fixed number of samples; spacing <= radius / 2, last sample = tip.
    One buffered compiled call evaluates them with the base, middle and tip points and the point
    of the body at the port (its buffers make a sampler one thread's)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        spacing = robot.radius / 2
        self.layout = layout = robot.layout
        ins_max = max(robot.max_insertion, 0.0)
        self.n_shaft = int(np.ceil((ins_max + robot.rest_length) / spacing)) + 1
        self.n_module = int(np.ceil(robot.max_length / spacing))
        m = robot.n_modules
        self.sigma = np.concatenate([np.arange(m * self.n_module) / self.n_module, [float(m)]])
        self.track_sigma = np.array([0.0, m / 2, float(m)])  # base, middle, tip
        fixed = np.concatenate([self.sigma, self.track_sigma])
        self._fixed = tuple(fixed.tolist())
        # distance from the trocar of fixed body indices: insertion + U @ lengths (as in
        # Robot.distance_from_trocar), U the fraction of each module before the index
        self._fraction = np.clip(fixed[:, None] - np.arange(m)[None, :], 0.0, 1.0)
        self.size = self.n_shaft + len(self.sigma)
        self._lengths = layout.lengths
        self._module_ends = np.arange(m + 1.0)
        self._shaft_steps = np.arange(float(self.n_shaft))
        self._samples = Buffered(_sample_function(layout, self._fixed))

    def __call__(self, q: np.ndarray) -> "BodySample":
        """The body at q, a finite (n_dof,) configuration within the limits (not checked)."""
        robot, n = self.robot, len(self.sigma)
        insertion = self.layout.insertion_of(q)
        lengths = q[self._lengths]
        crossing = insertion < 0 < insertion + lengths.sum()
        # the port's body index, as Robot.sigma_at_distance(q, 0.0)
        port_sigma = float(np.interp(0.0, insertion + np.concatenate([[0.0], np.cumsum(lengths)]),
                                     self._module_ends)) if crossing else 0.0
        carrier = robot.carrier_inputs(q)
        pts, port = self._samples(q, port_sigma, *carrier)
        pts = pts.reshape(-1, 3)
        s_fixed = insertion + self._fraction @ lengths
        return self.assemble(q, pts[:n], s_fixed[:n], port if crossing else None, pts[n:].copy(),
                             s_fixed[n:] >= 0)

    def assemble(self, q: np.ndarray, soft: np.ndarray, s_soft: np.ndarray, port: np.ndarray | None,
                 track: np.ndarray, track_inside: np.ndarray) -> "BodySample":
        """The body sample of a soft body given at the body indices ``self.sigma`` (soft (n, 3)
        m, their signed distances from the trocar s_soft (n,) m) behind the carrier shaft of q:
        ``port`` is the body's point at distance 0 when the soft body crosses the port (else
        None), track (3, 3) the base, middle and tip points and track_inside which are inside.
        A PCC body (``__call__``) and a rod (flexopt.sim.plant.rod) are sampled alike."""
        robot, n_shaft = self.robot, self.n_shaft
        insertion = self.layout.insertion_of(q)
        # np.linspace(start, insertion, n_shaft + 1)[:-1], by its own arithmetic
        start = min(0.0, insertion) - robot.rest_length
        s_shaft = self._shaft_steps * ((insertion - start) / n_shaft) + start
        points = np.empty((self.size, 3))
        if robot.arm is None:
            np.multiply(s_shaft[:, None], _carrier_axis(*q[list(self.layout.pivot)]), out=points[:n_shaft])
        else:  # the shaft's line from the base back: it passes through the port only as closely as the RCM holds
            axis = robot.carrier_axis(q)
            np.multiply((s_shaft - insertion)[:, None], axis, out=points[:n_shaft])
            points[:n_shaft] += soft[0]
        points[n_shaft:] = soft
        s = np.concatenate([s_shaft, s_soft])
        first = int(np.searchsorted(s, 0.0))  # s increases along the body: s >= 0 from here on
        if port is not None:
            trocar_error = math.sqrt(port.dot(port))  # np.linalg.norm's own formula
        elif robot.arm is None:  # the rigid shaft crosses the port at the trocar point, or nothing does
            port, trocar_error = _ORIGIN, 0.0
        else:  # the shaft's line at the port: the remote centre of motion's error
            port = soft[0] - insertion * axis
            trocar_error = math.sqrt(port.dot(port))
        if 0 < first < len(s) and s[first] > 0:  # start exactly at the port crossing
            inside = np.empty((len(s) - first + 1, 3))
            inside[0] = port
            inside[1:] = points[first:]
        else:
            inside = points[first:]
        return BodySample(points, s, inside, track, track_inside, trocar_error)


_ORIGIN = np.zeros(3)


def _carrier_axis(wx: float, wy: float) -> np.ndarray:
    """Robot.carrier_axis for the tilt (wx, wy) without the argument check, by the same
    operations (np.sinc's included: it costs more than the rest on a scalar)."""
    angle = float(np.hypot(wx, wy))
    x = angle / np.pi
    y = np.pi * (x if x != 0 else 1e-20)
    sinc = np.sin(y) / y
    return np.array([sinc * wy, -sinc * wx, np.cos(angle)])


@dataclass
class BodySample:
    """One configuration's body: backbone (S, 3) m and s (S,) m (signed distance from the trocar),
    the part inside the patient (from the port), base/middle/tip points (3, 3) m and which are
    inside, and the trocar error: distance of the body at distance 0 from the port, m (0 when the
    rigid shaft crosses the port or the body has not entered; on an arm, then the distance of the
    shaft's line from the port)."""

    points: np.ndarray
    s: np.ndarray
    inside: np.ndarray
    track: np.ndarray
    track_inside: np.ndarray
    trocar_error: float


@dataclass
class RunRecord:
    """Everything a run records, one row per control step (see ``trajectory.npz`` in the README)."""

    arrays: dict[str, np.ndarray]
    phase_names: list[str]
    problem: Problem
    controller: str
    settings: ControllerSettings
    final_mixture: dict[str, np.ndarray]
    retraction: dict[str, Any] = field(default_factory=dict)
    #: (steps taken, mixture) snapshots of the controller's model (flexopt.sim.history)
    mixture_history: list = field(default_factory=list)


@dataclass
class RetractionState:
    """A retraction in progress. Its learned path is computed once, at its start, from the
    configuration and the mixture of that instant; both are kept so that a resumed run rebuilds
    the very same path. q0 (n_dof,), mixture {gmm_priors, gmm_means, gmm_covariances} (m, m^2),
    start_tip (3,) m, distance0 and distance: the tip's distance from the trocar at the start and
    the receding reference distance now (m), k: steps taken, first_row: its first row, previous:
    its last step (n_dof,), which its smoothness rows start from (None before the first),
    stalled: the steps in a row the tip has barely moved (Simulation.STALL), swept: the swept
    space's vertices (N, 3) m at the start, where the exit ray is chosen (RetractionPath.plan;
    None for a controller that records none); along the recorded route, route: the route
    (flexopt.sim.retrace.RecordedRoute), route_u: how far along it
    the reference is (m), exit_u: where it was left for the exit (m; None while on it); route
    None along the learned path."""

    q0: np.ndarray
    mixture: dict[str, np.ndarray]
    start_tip: np.ndarray
    distance0: float
    distance: float
    k: int
    first_row: int
    previous: np.ndarray | None = None
    stalled: int = 0
    swept: np.ndarray | None = None
    route: RecordedRoute | None = None
    route_u: float = 0.0
    exit_u: float | None = None


class Simulation:
    """One run: the robot, the controller, the scene and the record of every step.

    The run is a sequence of steps; where it stands is ``segment`` (index into the tip path),
    ``k`` (steps taken in that segment), ``reference`` (the tip reference at the start of the
    segment, m) and ``retraction_state`` during a retraction. Together with q, t, tip, the rows
    and the controller's state, that is all a run needs to continue (see flexopt.sim.checkpoint).
    """

    COLUMNS = ("t", "q", "tip", "tip_ref", "backbone", "backbone_s", "module_lengths", "bending",
               "phase", "clearance", "point_clearance", "trocar_error", "step_time", "limit_request",
               "tip_scaled", "trocar_relaxed", "tube_slack", "explored_slack", "explored_distance",
               "forbidden_slack", "status", "q_measured", "model_error", "tip_direction_error")
    #: Duration (s) of the retraction's first phase, which brings the tip onto the learned path.
    ALIGN = 1.0
    #: The retraction's exit ray tilts at most this fraction of the carrier's largest tilt
    #: (flexopt.sim.retraction): room left for the body to reach it.
    EXIT_TILT = 0.8
    #: Weight of the retraction's smooth-step task (tasks.smoothing), against the body rows.
    SMOOTHING = 10.0
    #: The retraction lets the body leave the space it swept (QPController.hold_to_swept) for
    #: good once the tip has executed less than STALL_SCALE of its command for STALL seconds in a
    #: row, or once the hold's slack exceeds LOST body radii. Held there, the body can reach a
    #: shape from which the port's and the length band's rows admit no tip motion (seen on 1 in
    #: 30 generated scenes): out is worth more than off the path by mm. And a hold already off by
    #: half a radius no longer tells where the body was: its nearest points jump from step to
    #: step, and chasing the worst of them swung a 5-module body ever further off (226 mm).
    STALL = 0.5
    STALL_SCALE = 0.1
    LOST = 0.5
    #: Weight of the recorded route's configuration task (tasks.smoothing.ConfigurationTask).
    ROUTE_WEIGHT = 100.0
    #: Steps between two snapshots of the controller's mixture (also taken at every phase end).
    HISTORY_EVERY = 100

    def __init__(self, problem: Problem, controller: str = "qp",
                 overrides: Mapping[str, Any] | None = None):
        self.problem = problem
        self.robot = robot = Robot(problem.robot)
        self.settings = ControllerSettings.from_dict({**problem.controller, **dict(overrides or {})},
                                                     source=f"{problem.source}: controller")
        self.controller_name = controller
        # the oracle alone is told the organs (it bounds what any controller could do)
        organs = tuple(Zone("ellipsoid", center=o.center, semi_axes=o.semi_axes, rotation=o.rotation)
                       for o in problem.obstacles) if controller == "oracle" else ()
        self.ctrl = make_controller(controller, robot, self.settings, organs=organs)
        self.q = robot.initial_configuration()
        self.clearance = ClearanceModel(problem.obstacles, robot.radius)
        self.sampler = BackboneSampler(robot)
        self._length_idx, self._bending_idx = robot.layout.lengths, robot.layout.bending
        self.m = float(robot.n_modules)
        #: the simulated robot: q is its command, the body it returns is the truth
        self.plant = make_plant(robot, problem.plant, problem.dt, self.sampler, self.q)
        body = self.plant.reset(self.q)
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
        self.retraction_state: RetractionState | None = None
        self.retraction: dict[str, Any] = {}
        self._port_limit: StraightAtPortLimit | None = None
        self._smoothing: StepSmoothingTask | None = None
        self._configuration: ConfigurationTask | None = None
        self._step_change: StepChangeLimit | None = None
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
            self._path = (_remember_last(segment_path(segment, self.reference, self.clearance,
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
        arrays["status"] = np.asarray(self.rows["status"], dtype="U24")
        phase_names = [f"{i}-{s.kind}" for i, s in enumerate(self.problem.tip_path)]
        return RunRecord(arrays, phase_names, self.problem, self.controller_name, self.settings,
                         mixture_arrays(self.ctrl.model), self.retraction, list(self.mixture_history))

    def advance(self, ref_now: np.ndarray, ref_next: np.ndarray, phase: int,
                direction: np.ndarray | None = None, planned: bool = False) -> StepResult:
        """One control step toward the reference (and the tip tangent ``direction``, for a
        controller that takes one; ``planned``: the simulator's own motion, which the controller
        may slow), the physics, and the record of it; the controller's step result."""
        robot, dt = self.robot, self.problem.dt
        v = tip_command(ref_now, ref_next, self.tip, dt, self.problem.feedback_gain)
        self._give_zones()
        if direction is not None and not self.ctrl.orients:
            direction = None  # the oracle holds the tip's position only
        step = self.ctrl.step(self.q_measured, v, dt, tip_direction=direction, planned=planned)
        # the command integrates the controller's increments: on a rod, the measured q (sag read
        # as bending) fed back into the command would make the body sag further every period
        wanted = self.q + step.dq
        request = limit_violation(robot, wanted) > 1e-12
        q = self.q = self.plant.follow(project_to_limits(robot, wanted) if request else wanted)
        self.t += dt
        body = self.plant.step(q)
        q_measured = self.q_measured = self.sensor.measure(body, q)
        # the PCC body of the measured q; on the kinematic plant read exactly, the body itself
        model = body if self._exact and np.array_equal(q_measured, q) else self.sampler(q_measured)
        model_error = float(np.sqrt(np.max(np.sum((body.points - model.points) ** 2, axis=1))))
        point_clear = np.full(3, np.nan)
        if body.track_inside.any():
            point_clear[body.track_inside] = self.clearance.points(body.track[body.track_inside])
        self.tip = body.points[-1]
        bending = np.hypot(q[self._bending_idx[:, 0]], q[self._bending_idx[:, 1]])  # robot.bending_angles
        # the tip's tangent against the commanded one, on the body (the last chord on a rod)
        turn_error = np.nan
        if direction is not None:
            tangent = robot.frame(q, self.m)[0][:, 2] if self._exact else body.points[-1] - body.points[-2]
            turn_error = math.atan2(np.linalg.norm(np.cross(tangent, direction)), tangent @ direction)
        row = (self.t, q.copy(), self.tip, ref_next, body.points, body.s, q[self._length_idx], bending,
               phase, self.clearance.minimum(body.inside), point_clear, body.trocar_error, step.time_s,
               request, step.scaled, step.trocar_relaxed, step.tube_slack, step.explored_slack,
               step.explored_distance, step.forbidden_slack, step.status, q_measured.copy(), model_error,
               turn_error)
        rows = self.rows
        for key, value in zip(self.COLUMNS, row):
            rows[key].append(value)
        if self.steps % self.HISTORY_EVERY == 0:
            self.mixture_history.append((self.steps, mixture_arrays(self.ctrl.model)))
        return step

    def _give_zones(self) -> None:
        """Tell the controller the forbidden zones whose time has come (problem.forbidden), once
        each; a controller that cannot enforce zones (the baselines) is not told."""
        forbid = getattr(self.ctrl, "forbid", None)
        if forbid is None:
            return
        given = len(self.ctrl.zones)
        for start, zone in self.problem.forbidden[given:]:
            if self.t + 1e-9 < start:
                break
            forbid(zone)

    def _begin_retraction(self, segment: Segment) -> RetractionState:
        """``segment.along`` "learned" (the paper's): align the tip with the learned path (ALIGN
        s: onto it, its tangent on the path's), then drive it back along it, its tangent on the
        path's; "recorded" (the default, on a controller that takes tasks: qp): drive the whole
        configuration back along the recorded route (flexopt.sim.retrace), the tip and its
        tangent the route's, until the route's tip is within two nominal module lengths of the
        port, then on along the route's tip path as along the learned one. Either until the tip
        has left through the port (its distance from the trocar <= 0), or until
        ``segment.duration`` (default: ALIGN + twice the tip's distance at ``segment.speed`` +
        5 s, plus the route's arc at that speed). Paper §6.2, follow the leader. The path is
        parametrised by the distance from the trocar along the manipulator (the route by the
        largest body-point motion); the reference recedes at ``segment.speed`` (m/s) times the
        fraction of the command the controller executed: the motion is planned, and the
        controller slows it rather than relax the trocar; the modules straighten before they
        reach the port (limits.port.StraightAtPortLimit, for a controller that takes limits)."""
        distance = self.robot.distance_from_trocar(self.q, self.m)
        self._path = None
        self._straighten(True)
        swept = getattr(self.ctrl, "swept", None)
        r = RetractionState(self.q_measured.copy(), mixture_arrays(self.ctrl.model), self.tip.copy(),
                            distance, distance, 0, self.steps,
                            swept=None if swept is None or not len(swept) else swept.vertices.copy())
        # the route is driven through a configuration task, which only qp takes: the baselines
        # (the paper's controllers) and the oracle retract along the learned path, the paper's
        if segment.along == "recorded" and self.steps and self.shapes is not None:
            self._plan_route(r)
        return r

    def _straighten(self, on: bool, previous: np.ndarray | None = None, hold: bool = True) -> None:
        """Add (or remove) the retraction's own limits and task on a controller that takes them:
        straight at the port (limits.port), a bounded second difference of the modules'
        coordinates (limits.smooth) and smooth steps (tasks.smoothing), the last two from the
        step ``previous`` (a resumed retraction's); and, with ``hold``, hold the body to where
        it has been (QPController.hold_to_swept: the way in, reversed, is a way out), bent no
        more than it was then (StraightAtPortLimit's bending_cap)."""
        if not hasattr(self.ctrl, "add_limit"):
            return
        self.ctrl.hold_to_swept(on and hold)
        if on and self._port_limit is None:
            self._port_limit = StraightAtPortLimit(self.robot.rest_length, self.settings.polygon_sides,
                                                   bending_cap=getattr(self.ctrl, "swept_bending", None) if hold else None)
            self._step_change = StepChangeLimit(self.settings, previous=previous)
            self._smoothing = StepSmoothingTask(self.SMOOTHING, previous)
            self.ctrl.add_limit(self._port_limit)
            self.ctrl.add_limit(self._step_change)
            self.ctrl.add_task(self._smoothing)
        elif not on and self._port_limit is not None:
            self.ctrl.remove_limit(self._port_limit)
            self.ctrl.remove_limit(self._step_change)
            self.ctrl.remove_task(self._smoothing)
            self._port_limit = self._step_change = self._smoothing = None

    def _plan_route(self, r: RetractionState) -> None:
        """The recorded route (flexopt.sim.retrace) from the configuration now back through the
        way in's, the rows before the retraction that ``shapes`` kept; its body points the
        controller's safety points, linked within its swept_delta."""
        kept = [k for k in self.shapes.rows if k < r.first_row]
        if not kept or kept[-1] != r.first_row - 1:
            kept.append(r.first_row - 1)  # the way in's last row
        route = RecordedRoute.plan(self.robot, np.asarray([self.rows["q"][k] for k in kept]), self.q,
                                   self.shapes.sigma, self.shapes.link)
        r.route, r.route_u = route, 0.0
        self._follow_route(r)

    def _follow_route(self, r: RetractionState) -> None:
        """Add the configuration task toward the route, while on it."""
        if self._on_route(r) and self._configuration is None:
            self._configuration = ConfigurationTask(self.ROUTE_WEIGHT)
            self.ctrl.add_task(self._configuration)

    def _on_route(self, r: RetractionState) -> bool:
        """Whether the reference still drives the whole configuration along the recorded route
        (until the route's tip comes within the exit's blend of the port, ``exit_u`` set then)."""
        return r.route is not None and r.exit_u is None

    def _route_ends(self, r: RetractionState, ds: float) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
        """The tip reference's ends and tangent for the step ``ds`` (m) along the recorded route,
        the configuration task's target set to the route's configuration at the step's end."""
        now, nxt = r.route(r.route_u), r.route(r.route_u + ds)
        self._configuration.target = nxt
        m = self.m
        return (self.robot.point(now, m), self.robot.point(nxt, m)), self.robot.frame(nxt, m)[0][:, 2]

    def _leave_route(self, r: RetractionState) -> None:
        """From the route's tip within the exit's blend of the port on, the exit (RetractionPath)
        on the route's tip path from here: the modules straighten for the port (the way in may
        have passed it bent, which a body leaving cannot), the tip blends into the exit ray."""
        r.exit_u = r.route_u
        r.distance = self.robot.distance_from_trocar(r.route(r.route_u), self.m)
        self._path = None
        if self._configuration is not None:
            self.ctrl.remove_task(self._configuration)
            self._configuration = None

    def _exit_path(self, r: RetractionState) -> RetractionPath:
        """The retraction's tip path from the learned path (``along: learned``) or the recorded
        route's tip from where it was left (``recorded``), its exit where the body has been."""
        robot = self.robot
        if r.route is None:
            learned = self.ctrl.learned_path(r.q0, r.mixture)
        else:
            learned = r.route.tip_path(robot, r.exit_u)
        space, within = None, 0.0
        if r.swept is not None:  # the exit where the body has been (RetractionPath.plan)
            within = self.ctrl.swept_delta
            space = SweptSpace(within, 0, r.swept, np.zeros((0, 3)))
        return RetractionPath.plan(learned, robot.nominal_length, robot.nominal_length,
                                   self.EXIT_TILT * robot.max_pivot, space, within)

    def _retract_step(self, segment, phase: int) -> dict[str, Any] | None:
        """One step of the retraction in progress; its result once it is over, else None."""
        r, dt = self.retraction_state, self.problem.dt
        ds = segment.speed * dt
        if self._on_route(r) and self.robot.distance_from_trocar(
                r.route(r.route_u), self.m) <= 2 * self.robot.nominal_length:
            self._leave_route(r)
        if self._path is None and not self._on_route(r):
            path = _remember_last(self._exit_path(r))
            self._path = (path, path(r.distance0))
        if r.route is None and r.k < int(round(self.ALIGN / dt)):
            path, goal = self._path
            now = r.start_tip + min_jerk(r.k * dt / self.ALIGN) * (goal - r.start_tip)
            nxt = r.start_tip + min_jerk((r.k + 1) * dt / self.ALIGN) * (goal - r.start_tip)
            step = self.advance(now, nxt, phase, path.__wrapped__.direction(r.distance0), planned=True)
        else:
            nxt = r.distance - ds
            last_base = self.robot.layout.distance(self.q_measured, self.m - 1.0)[0]
            if nxt < 0 or last_base <= AT_PORT:
                # once the last module's base is out (or at the port: AT_PORT), the rest is that module, straight: the tip
                # leaves along its own tangent, from where it is (at the port the trocar rows
                # and the tip's are one point's, and a reference off that line contradicts them)
                tangent = self.robot.frame(self.q_measured, self.m)[0][:, 2]
                ends, direction = (self.tip, self.tip - ds * tangent), tangent
            elif self._on_route(r):
                ends, direction = self._route_ends(r, ds)
            else:
                path = self._path[0]
                ends, direction = (path(r.distance), path(nxt)), path.__wrapped__.direction(nxt)
            step = self.advance(*ends, phase, direction, planned=True)
            if self._on_route(r):
                r.route_u += ds * step.tip_scale
            else:
                r.distance -= ds * step.tip_scale
            r.stalled = r.stalled + 1 if step.tip_scale < self.STALL_SCALE else 0
            lost = step.explored_slack > self.LOST * self.robot.radius
            if (lost or r.stalled * dt >= self.STALL) and getattr(self.ctrl, "held", False):
                self.ctrl.hold_to_swept(False)
                self._port_limit.bending_cap = None  # the way in's bending goes with its space
        r.previous = step.dq
        if self._smoothing is not None:
            self._smoothing.previous = self._step_change.previous = step.dq
        r.k += 1
        done = self.robot.distance_from_trocar(self.q, self.m) <= 0
        limit = segment.duration or self.ALIGN + 2 * r.distance0 / segment.speed + 5.0 + (
            0.0 if r.route is None else r.route.length / segment.speed)
        if r.k * dt < limit and not done:
            return None
        clear = np.asarray(self.rows["clearance"][r.first_row:])
        finite = clear[np.isfinite(clear)]
        min_clear = float(finite.min()) if finite.size else None
        self.retraction_state = None
        self._path = None
        self._straighten(False)
        if self._configuration is not None:
            self.ctrl.remove_task(self._configuration)
            self._configuration = None
        return {"done": bool(done), "success": bool(done and (min_clear is None or min_clear >= 0)),
                "min_clearance": min_clear, "duration": r.k * dt}


def _remember_last(path: Callable[[float], np.ndarray]) -> Callable[[float], np.ndarray]:
    """``path`` with its last value kept: a step asks for the reference at the start of its
    interval, which the step before asked for at the end of its own (``__wrapped__``: path)."""
    last: list[Any] = [None, None]

    def remembered(x: float) -> np.ndarray:
        if x != last[0]:
            last[:] = x, path(x)
        return last[1]
    remembered.__wrapped__ = path
    return remembered


def simulate(problem: Problem, controller: str = "qp",
             overrides: Mapping[str, Any] | None = None) -> RunRecord:
    """Run ``controller`` on ``problem``; ``overrides`` change controller settings on top of the
    problem's ``controller`` section."""
    return Simulation(problem, controller, overrides).run()


def mixture_arrays(model) -> dict[str, np.ndarray]:
    """{gmm_priors, gmm_means, gmm_covariances} of an OnlineGMM (copies; m, m^2), as run files
    store them."""
    return {"gmm_priors": model.priors, "gmm_means": model.means, "gmm_covariances": model.covariances}
