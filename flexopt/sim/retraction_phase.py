"""The retraction phase of a run (paper §6.2, follow the leader): the body out through the port.

A ``retract`` segment ends a tip path. Along the recorded route (the default, for a controller
that takes tasks: qp) the whole configuration is driven back through the way in's
configurations (flexopt.sim.retrace) until the route's tip is near the port, then the tip on
along the route's tip path and out along an exit ray (flexopt.sim.retraction). Along the learned
path (the paper's, and the baselines' and the oracle's way) the tip is first brought onto the
controller's learned mean path (Controller.learned_path) and then driven back along it. Either
way the reference recedes at the segment's speed times the fraction of the command the
controller executed, and the modules straighten before they reach the port. Units: m, rad, s.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.limits.port import AT_PORT, StraightAtPortLimit
from ..control.limits.smooth import StepChangeLimit
from ..control.tasks.smoothing import ConfigurationTask, StepSmoothingTask
from ..learning.swept import SweptSpace
from .record import mixture_arrays
from .retrace import RecordedRoute
from .retraction import RetractionPath
from .scene import Segment
from .surgeon import min_jerk, remember_last


@dataclass
class RetractionState:
    """A retraction in progress. Its learned path is computed once, at its start, from the
    configuration and the mixture of that instant; both are kept so that a resumed run rebuilds
    the very same path. q0 (n_dof,), mixture {gmm_priors, gmm_means, gmm_covariances} (m, m^2),
    start_tip (3,) m, distance0 and distance: the tip's distance from the trocar at the start and
    the receding reference distance now (m), k: steps taken, first_row: its first row, previous:
    its last step (n_dof,), which its smoothness rows start from (None before the first),
    stalled: the steps in a row the tip has barely moved (RetractionPhase.STALL), swept: the swept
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


class RetractionPhase:
    """The retraction of a Simulation, which inherits it: it drives the run's robot, controller
    and rows (``robot``, ``ctrl``, ``settings``, ``problem``, ``q``, ``q_measured``, ``tip``,
    ``m``, ``rows``, ``steps``, ``shapes``, ``advance``, ``_path``). ``retraction_state`` is the
    retraction in progress (None outside one); the limits and tasks it adds to the controller
    are kept here, for it to take them away at its end.
    """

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

    retraction_state: RetractionState | None = None
    _port_limit: StraightAtPortLimit | None = None
    _step_change: StepChangeLimit | None = None
    _smoothing: StepSmoothingTask | None = None
    _configuration: ConfigurationTask | None = None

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

    def _retract_step(self, segment: Segment, phase: int) -> dict[str, Any] | None:
        """One step of the retraction in progress; its result once it is over, else None."""
        r, dt = self.retraction_state, self.problem.dt
        ds = segment.speed * dt
        if self._on_route(r) and self.robot.distance_from_trocar(
                r.route(r.route_u), self.m) <= 2 * self.robot.nominal_length:
            self._leave_route(r)
        if self._path is None and not self._on_route(r):
            path = remember_last(self._exit_path(r))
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
