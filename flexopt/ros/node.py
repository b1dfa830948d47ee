"""``flexopt node``: the controller as a ROS 2 node on DDS (topics: flexopt.ros.topics).

The loop answers each measured state (``/joint_states``) with one command (``/joint_commands``:
position q + dq, velocity dq / dt, stamped with the state's stamp) and one status
(``/diagnostics``), from the tip command (``/tip_cmd``) of the same stamp, or the newest one if
it comes within :data:`TIP_WAIT` periods. It never commands unasked: when the states stop, the
commands stop, and the status says ``state_lost`` after the deadline. Fail-safe rules
(flexopt.ros.checks): a malformed message is refused with a logged reason; a state older than the
last one answered is dropped (``out_of_order``); the last one again gets the same answer
(``repeated``: a robot that lost an answer asks again); of several states waiting only the newest
is served (``stale``); a tip command older than ``deadline`` periods is not used (the tip is
held still: v = 0, ``tip_lost``). Units: SI (m, rad, s).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..control import ControllerSettings, make_controller
from ..control.zones import as_zone
from ..robot import Robot
from ..sim.record import mixture_arrays
from . import markers, messages as msg, status as st, topics
from .bus import Bus
from .checks import Refused, StampGuard, joint_vectors, stamp_ns, time_of, tip_velocity
from .convert import build
from .node_checkpoint import NODE_CHECKPOINT, load_node, save_node
from .requests import pack, parse_request, reply_text, request_id as read_id

#: Periods the node waits for the tip command of a state's stamp before it uses the newest one.
TIP_WAIT = 0.5
#: Periods after which a missing state (node) or command (robot) counts as lost.
DEADLINE = 5
#: Seconds between two statuses while no state comes.
IDLE_STATUS = 0.5


class ControllerNode:
    """A controller (``qp`` by default, with the robot's default settings) serving one robot on a bus."""

    def __init__(self, robot: Robot, bus: Bus, controller: str = "qp", settings: Mapping[str, Any] | None = None,
                 dt: float = 0.01, checkpoint: Path | None = None, deadline: int = DEADLINE,
                 markers_every: int = 10, log: Callable[[str], None] | None = None):
        self.robot = robot
        self.settings = ControllerSettings.from_dict(dict(settings or {}), source="--settings")
        self.controller_name, self.dt, self.deadline = controller, float(dt), int(deadline)
        self.dt_ns = int(round(self.dt * 1e9))
        self.ctrl = make_controller(controller, self.robot, self.settings)
        self.names = markers.joint_names(self.robot.layout)
        self.bus, self.markers_every = bus, int(markers_every)
        self.log = log or (lambda line: print(f"flexopt node: {line}", file=sys.stderr, flush=True))
        self.guard = StampGuard()
        self.counts = self.guard.counts
        self.steps = 0
        self.last_ns: int | None = None  # the state answered last
        self.answer: tuple[Any, Any] | None = None  # its command and status samples
        self.tip: tuple[int, np.ndarray] | None = None  # the newest tip command (stamp ns, m/s)
        self.last_state_wall = None
        self.checkpoint = None if checkpoint is None else Path(checkpoint) / NODE_CHECKPOINT
        self.identity = {"robot": robot.spec.name, "controller": controller, "settings": self.settings.to_dict(), "dt": self.dt}
        if self.checkpoint is not None and self.checkpoint.exists():
            self._restore()
        else:  # the model at rest, as a request may ask before the first state (reset again then)
            self.ctrl.reset(robot.initial_configuration())
        self.readers = {t.name: bus.reader(t.name, t.cls) for t in (topics.MEASURED_STATE, topics.TIP_COMMAND, topics.REQUEST)}
        self.writers = {t.name: bus.writer(t.name, t.cls)
                        for t in (topics.COMMANDED_STATE, topics.STATUS, topics.MARKERS, topics.REPLY)}
        self._tip_wait = bus.waiter([self.readers[topics.TIP_COMMAND.name]])

    # -- the loop ---------------------------------------------------------------------------
    def run(self, stopped: Callable[[], bool]) -> None:
        """Serve until ``stopped()`` is true (checked at least every 0.1 s)."""
        wait = self.bus.waiter(list(self.readers.values()))
        idle = 0.0
        while not stopped():
            wait(0.1)
            self._requests()
            self._tips()
            if self._states():
                idle = time.monotonic()
            elif time.monotonic() - idle > IDLE_STATUS:
                idle = time.monotonic()
                self._idle_status()

    def _refuse(self, reason: str) -> None:
        self.counts["refused"] += 1
        self.log(f"refused {reason}")

    def _tips(self) -> None:
        for sample, bad in self.readers[topics.TIP_COMMAND.name].take():
            try:
                if bad:
                    raise Refused(bad)
                v = tip_velocity(topics.TIP_COMMAND.name, sample)
            except Refused as exc:
                self._refuse(str(exc))
                continue
            ns = stamp_ns(sample.header)
            if self.guard.newer(topics.TIP_COMMAND.name, ns, "tip_"):
                self.tip = (ns, v)

    def _states(self) -> bool:
        """Serve the newest well-formed state waiting; whether one came."""
        newest = None
        for sample, bad in self.readers[topics.MEASURED_STATE.name].take():
            try:
                if bad:
                    raise Refused(bad)
                q, _ = joint_vectors(topics.MEASURED_STATE.name, sample, self.names)
            except Refused as exc:
                self._refuse(str(exc))
                continue
            ns = stamp_ns(sample.header)
            if ns == self.last_ns and self.answer is not None:
                self.counts["repeated"] += 1
                self._send(*self.answer)
                continue
            if self.last_ns is not None and ns < self.last_ns:
                self.counts["out_of_order"] += 1
                continue
            if newest is not None:
                self.counts["stale"] += 1
            if newest is None or ns > newest[0]:
                newest = (ns, q)
        if newest is None:
            return False
        self.last_state_wall = time.monotonic()
        self._serve(*newest)
        return True

    def _tip_for(self, ns: int) -> tuple[np.ndarray, bool]:
        """The tip velocity for the state stamped ``ns`` and whether it is fresh."""
        wait_until = time.monotonic() + TIP_WAIT * self.dt
        while (self.tip is None or self.tip[0] < ns) and time.monotonic() < wait_until:
            self._tip_wait(wait_until - time.monotonic())
            self._tips()
        if self.tip is None or ns - self.tip[0] > self.deadline * self.dt_ns:
            return np.zeros(3), False
        return self.tip[1], True

    def _serve(self, ns: int, q: np.ndarray) -> None:
        v, fresh = self._tip_for(ns)
        if not fresh:
            self.counts["tip_lost"] += 1
        if self.steps == 0:
            self.ctrl.reset(q)  # the robot as measured at the start
        if self.robot.actuation is not None and hasattr(self.ctrl, "hold_command"):
            self.ctrl.hold_command(q)
        step = self.ctrl.step(q, v, self.dt)
        if not np.isfinite(step.dq).all():  # a controller never emits NaN; if one did, nothing goes out
            self._refuse(f"its own step at stamp {ns} ns: dq not finite ({step.status})")
            return
        self.steps += 1
        self.last_ns = ns
        header = {"stamp": time_of(ns), "frame_id": markers.FRAME}
        command = build(msg.JointState, {"header": header, "name": self.names, "position": (q + step.dq).tolist(),
                                         "velocity": (step.dq / self.dt).tolist()})
        state = "running" if fresh else "tip_lost"
        level = st.OK if step.status == "optimal" and fresh else st.WARN
        status = build(msg.DiagnosticArray, st.status_message(header, state, level, self.robot.spec.name, step,
                                                              self._extra()))
        self.answer = (command, status)
        if self.checkpoint is not None:
            save_node(self.checkpoint, self.ctrl, {**self.identity, **self._place()},
                      {"position": np.asarray(command.position), "velocity": np.asarray(command.velocity)})
        self._send(command, status)
        if self.markers_every and self.steps % self.markers_every == 1 % self.markers_every:
            self._markers(ns, q + step.dq)

    def _send(self, command: Any, status: Any) -> None:
        self.writers[topics.COMMANDED_STATE.name].write(command)
        self.writers[topics.STATUS.name].write(status)

    def _extra(self) -> dict[str, Any]:
        return {"step": self.steps, "dt": self.dt, "zones": len(getattr(self.ctrl, "zones", ())),
                **{k: self.counts[k] for k in ("refused", "out_of_order", "stale", "repeated", "tip_lost",
                                          "tip_out_of_order", "tip_repeated")}}

    def _idle_status(self) -> None:
        never = self.last_state_wall is None
        state = "waiting_for_state" if never else "state_lost" \
            if time.monotonic() - self.last_state_wall > self.deadline * self.dt else "running"
        if state == "running":
            return
        header = {"stamp": time_of(time.time_ns()), "frame_id": markers.FRAME}
        self.writers[topics.STATUS.name].write(build(msg.DiagnosticArray, st.status_message(
            header, state, st.WARN if never else st.ERROR, self.robot.spec.name, None, self._extra())))

    def _markers(self, ns: int, q: np.ndarray) -> None:
        t = ns / 1e9
        backbone, s = self.robot.backbone(q, self.robot.radius / 2)
        lengths = q[self.robot.layout.lengths]
        model = self.ctrl.model
        scene = markers.scene_markers(t, zones=getattr(self.ctrl, "zones", ()), trocar_radius=self.robot.radius,
                                      explored=(model.means, model.covariances) if len(model.priors) else None)
        body = markers.body_markers(t, backbone, s, lengths, self.robot.radius)
        self.writers[topics.MARKERS.name].write(build(msg.MarkerArray, {"markers": scene["markers"] + body["markers"]}))

    # -- requests ---------------------------------------------------------------------------
    def _requests(self) -> None:
        for sample, bad in self.readers[topics.REQUEST.name].take():
            request_id = None
            try:
                if bad:
                    raise Refused(bad)
                request_id = read_id(sample.data)
                request = parse_request(sample.data)
                text = reply_text(request_id, **self._answer(request))
            except Exception as exc:  # a request the node cannot answer is refused, never fatal
                self._refuse(f"request {request_id!r}: {exc}")
                text = reply_text(request_id, ok=False, reason=str(exc))
            self.writers[topics.REPLY.name].write(msg.String(text))

    def _answer(self, request: dict[str, Any]) -> dict[str, Any]:
        op = request["op"]
        if op == "hello":
            return {**self.identity, "joint_names": self.names, "steps": self.steps}
        if op == "model":
            return {"steps": self.steps, "mixture": pack(mixture_arrays(self.ctrl.model))}
        if not hasattr(self.ctrl, "forbid"):
            raise Refused(f"controller {self.controller_name} does not enforce zones (qp does)")
        zone = as_zone(request["zone"])
        if op == "forbid":
            self.ctrl.forbid(zone)
        else:
            self.ctrl.allow(zone)
        log = self.ctrl.zone_log
        self.log(f"{op} {zone.to_dict()} from step {log.steps} (t = {log.time:.6g} s)")
        return {"zones": [z.to_dict() for z in self.ctrl.zones], "step": log.steps, "time": log.time}

    # -- checkpoint -------------------------------------------------------------------------
    def _place(self) -> dict[str, Any]:
        return {"steps": self.steps, "last_ns": self.last_ns, "counts": dict(self.counts),
                "tip": None if self.tip is None else [self.tip[0], self.tip[1].tolist()],
                "guard": dict(self.guard.last),
                "status": None if self.answer is None else st.values_of(self.answer[1])}

    def _restore(self) -> None:
        meta, state, command = load_node(self.checkpoint, self.identity)
        self.ctrl.restore(state)
        self.steps, self.last_ns = int(meta["steps"]), meta["last_ns"]
        self.counts.update(meta["counts"])
        self.guard.last.update({k: int(v) for k, v in meta["guard"].items()})
        self.tip = None if meta["tip"] is None else (int(meta["tip"][0]), np.array(meta["tip"][1], float))
        if self.last_ns is not None and meta["status"] is not None:
            header = {"stamp": time_of(self.last_ns), "frame_id": markers.FRAME}
            self.answer = (build(msg.JointState, {"header": header, "name": self.names,
                                                  "position": command["position"].tolist(),
                                                  "velocity": command["velocity"].tolist()}),
                           build(msg.DiagnosticArray, {"header": header, "status": [{
                               "level": st.OK, "name": st.NAME, "message": f"running: {meta['status']['status']}",
                               "hardware_id": self.robot.spec.name,
                               "values": [{"key": k, "value": v} for k, v in meta["status"].items()]}]}))
        self.log(f"resumed {self.checkpoint} at step {self.steps}")
