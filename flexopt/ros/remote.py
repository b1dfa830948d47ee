"""The controller on the other side of the wire, as flexopt.sim.Simulation sees a controller.

:class:`RemoteController` has the controller interface the simulator uses (``step``, ``reset``,
``forbid``, ``zones``, ``zone_log``, ``model``): a step publishes the tip command and the
measured state under one stamp and waits for the node's command and status of that stamp
(flexopt.ros.node). In lockstep (the default) it waits as long as it takes (up to ``timeout`` s,
asking again every :data:`RESEND` s), so the run is the one ``flexopt run`` makes; with
``realtime`` the first step is waited for so (the node's first step loads its compiled step),
then the steps are paced at dt on the wall clock from its answer, each waiting until
:data:`BUDGET` of the period: a period without a command holds the robot still (``command_late``), and after
``deadline`` periods without one it says ``link_lost`` and keeps holding its last safe pose
until commands come again. A command that is malformed, or whose stamp is not the state's, is
refused (logged, counted) and never moves the robot.
"""
from __future__ import annotations

import itertools
import json
import sys
import time
from collections import Counter
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from ..control.base import StepResult
from ..control.zone_log import ZoneLog
from ..control.zones import Zone, as_zone
from ..errors import FlexoptError
from ..robot import Robot
from . import markers, messages as msg, status as st, topics
from .bus import Bus
from .checks import Refused, joint_vectors, stamp_ns, time_of
from .convert import build
from .requests import unpack

#: Seconds between two sendings of the same state while the node does not answer (lockstep).
RESEND = 1.0
#: Fraction of the period a real-time step waits for its command.
BUDGET = 0.8
#: Seconds a real-time run waits for the learned model (a lost link must not stall it).
MODEL_WAIT = 0.5


class LinkError(FlexoptError):
    """The node did not answer in time (lockstep), or is not the one the run needs."""


class RemoteController:
    """The node's controller for a simulated robot (see the module docstring)."""

    orients = False  # the tip's direction does not travel on /tip_cmd

    def __init__(self, bus: Bus, robot: Robot, dt: float, realtime: bool = False, timeout: float = 60.0,
                 deadline: int = 5, log: Callable[[str], None] | None = None,
                 stopped: Callable[[], bool] = lambda: False):
        self.bus, self.robot, self.dt, self.realtime = bus, robot, float(dt), realtime
        #: checked while waiting: true (SIGINT, SIGTERM) ends a wait with KeyboardInterrupt
        self.stopped = stopped
        self.timeout, self.deadline = float(timeout), int(deadline)
        self.dt_ns = int(round(self.dt * 1e9))
        self.names = markers.joint_names(robot.layout)
        self.log = log or (lambda line: print(f"flexopt robot-sim: {line}", file=sys.stderr, flush=True))
        self.writers = {t.name: bus.writer(t.name, t.cls) for t in (topics.TIP_COMMAND, topics.MEASURED_STATE, topics.REQUEST)}
        self.readers = {t.name: bus.reader(t.name, t.cls) for t in (topics.COMMANDED_STATE, topics.STATUS, topics.REPLY)}
        self._answers = bus.waiter([self.readers[topics.COMMANDED_STATE.name], self.readers[topics.STATUS.name]])
        self._replies = bus.waiter([self.readers[topics.REPLY.name]])
        self.zone_log = ZoneLog()
        self._zones: list[Zone] = []
        self._ids = itertools.count(1)
        self.counts: Counter[str] = Counter()
        self.latency_ns: list[int] = []
        self.steps, self.missed = 0, 0
        self.identity: dict[str, Any] = {}
        self._start: float | None = None
        self._model: SimpleNamespace | None = None
        self._commands: dict[int, tuple[np.ndarray, int]] = {}
        self._statuses: dict[int, dict[str, str]] = {}

    # -- the link ---------------------------------------------------------------------------
    def request(self, op: str, wait: float | None = None, **fields: Any) -> dict[str, Any]:
        """Send a request (flexopt.ros.requests) and wait up to ``wait`` s (default: the timeout)
        for its reply, asking again every RESEND s; LinkError if none comes."""
        request_id = next(self._ids)
        text = json.dumps({"id": request_id, "op": op, **fields})
        wait = self.timeout if wait is None else wait
        end = time.monotonic() + wait
        sent = -np.inf
        while time.monotonic() < end and not self._interrupted():
            if time.monotonic() - sent > RESEND:
                self.writers[topics.REQUEST.name].write(msg.String(text))
                sent = time.monotonic()
            for sample, _ in self.readers[topics.REPLY.name].take():
                try:
                    reply = json.loads(sample.data) if sample is not None else {}
                except ValueError:
                    continue
                if reply.get("id") == request_id:
                    if not reply.get("ok"):
                        raise LinkError(f"the node refused {op}: {reply.get('reason')}")
                    return reply
            self._replies(min(RESEND, end - time.monotonic()))
        raise LinkError(f"no reply to {op} on {topics.REPLY.name} within {wait:.0f} s on DDS domain "
                        f"{self.bus.domain}; is `flexopt node` running there (same --domain, same CYCLONEDDS_URI)?")

    def connect(self) -> dict[str, Any]:
        """Wait for the node (hello), then until its readers of the state and the tip are matched;
        the node's identity (robot, controller, settings, dt, steps)."""
        self.log(f"waiting up to {self.timeout:.0f} s for flexopt node on DDS domain {self.bus.domain} "
                 f"(a reply on {topics.REPLY.name})")
        self.identity = self.request("hello")
        end = time.monotonic() + self.timeout
        needed = (self.writers[topics.TIP_COMMAND.name], self.writers[topics.MEASURED_STATE.name],
                  self.readers[topics.COMMANDED_STATE.name], self.readers[topics.STATUS.name])
        while not all(e.matched() for e in needed):
            if time.monotonic() > end:
                raise LinkError("the node answered but its state, tip and command topics did not match within "
                                f"{self.timeout:.0f} s")
            time.sleep(0.01)
        return self.identity

    # -- the controller interface -----------------------------------------------------------
    def reset(self, q: np.ndarray) -> None:
        """The node resets its controller on the first state it gets."""

    @property
    def zones(self) -> tuple[Zone, ...]:
        return tuple(self._zones)

    def forbid(self, zone: Zone | dict) -> Zone:
        """Ask the node to enforce ``zone`` from the next step on (its reply confirms it)."""
        zone = as_zone(zone)
        self.request("forbid", zone=zone.to_dict())
        self._zones.append(zone)
        self.zone_log.given(zone)
        return zone

    def allow(self, zone: Zone | dict) -> None:
        """Ask the node to lift ``zone``."""
        zone = as_zone(zone)
        self.request("allow", zone=zone.to_dict())
        self._zones.remove(zone)
        self.zone_log.lifted(zone)

    @property
    def model(self) -> SimpleNamespace:
        """The node's learned model now (priors, means m, covariances m^2); in real time, when
        the node does not answer within :data:`MODEL_WAIT` s, the last one it sent."""
        try:
            mixture = unpack(self.request("model", MODEL_WAIT if self.realtime else None)["mixture"])
        except LinkError:
            if not self.realtime or self._model is None:
                raise
            self.counts["model_unanswered"] += 1
            return self._model
        self._model = SimpleNamespace(priors=mixture["gmm_priors"], means=mixture["gmm_means"],
                                      covariances=mixture["gmm_covariances"])
        return self._model

    def step(self, q: np.ndarray, v: np.ndarray, dt: float, tip_direction: Any = None,
             planned: bool = False) -> StepResult:
        """Publish the tip command ``v`` (m/s) and the measured state ``q``; the node's step."""
        if self.realtime and self._start is not None:
            pause = self._start + self.steps * self.dt - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            ns = time.time_ns()
        else:  # lockstep, and the first real-time step (the node's first step loads its compiled step)
            ns = self.steps * self.dt_ns if not self.realtime else time.time_ns()
        header = {"stamp": time_of(ns), "frame_id": markers.FRAME}
        tip = build(msg.TwistStamped, {"header": header, "twist": {"linear": dict(zip("xyz", map(float, v)))}})
        state = build(msg.JointState, {"header": header, "name": self.names, "position": np.asarray(q, float).tolist()})
        sent = time.time_ns()
        self.writers[topics.TIP_COMMAND.name].write(tip)
        self.writers[topics.MEASURED_STATE.name].write(state)
        result = self._wait(ns, np.asarray(q, float), tip, state, sent, paced=self._start is not None)
        if self.realtime and self._start is None:  # the clock starts with the first answer
            self._start = time.monotonic() - self.dt
            self.log(f"the node answered the first state; pacing the steps at {self.dt} s")
        self.steps += 1
        self.zone_log.tick(dt)
        return result

    def _wait(self, ns: int, q: np.ndarray, tip: Any, state: Any, sent: int, paced: bool) -> StepResult:
        start = time.monotonic()
        end = start + (BUDGET * self.dt if paced else self.timeout)
        resent = start
        while time.monotonic() < end and not self._interrupted():
            self._take(ns)
            if ns in self._commands and ns in self._statuses:
                position, arrived = self._commands.pop(ns)
                # from the state's stamp (the wall clock in real time; in lockstep, from its sending);
                # not the first real-time step, which loads the node's compiled step
                if paced or not self.realtime:
                    self.latency_ns.append(arrived - (ns if self.realtime else sent))
                self.missed = 0
                return st.step_result(self._statuses.pop(ns), position - q)
            if not paced and time.monotonic() - resent > RESEND:
                if resent == start:
                    self.log(f"waiting for the node's command of step {self.steps} (sending the state again "
                             f"every {RESEND:.0f} s, up to {self.timeout:.0f} s)")
                self.writers[topics.TIP_COMMAND.name].write(tip)
                self.writers[topics.MEASURED_STATE.name].write(state)
                resent = time.monotonic()
            self._answers(min(end, resent + RESEND) - time.monotonic())
        if not paced:
            raise LinkError(f"no command from the node for {self.timeout:.0f} s at step {self.steps} "
                            f"(stamp {ns} ns); is `flexopt node` still running on DDS domain {self.bus.domain}?")
        self.missed += 1
        status = "link_lost" if self.missed > self.deadline else "command_late"
        self.counts[status] += 1
        if status == "link_lost" and self.missed == self.deadline + 1:
            self.log(f"link_lost: no command for {self.deadline} periods at step {self.steps}; holding the pose")
        return StepResult(dq=np.zeros_like(q), tip_residual=0.0, status=status)

    def _interrupted(self) -> bool:
        if self.stopped():
            raise KeyboardInterrupt
        return False

    def _take(self, ns: int) -> None:
        """Sort the commands and statuses that came: the state's stamp is kept, others dropped."""
        for sample, bad in self.readers[topics.COMMANDED_STATE.name].take():
            arrived = time.time_ns()
            try:
                if bad:
                    raise Refused(bad)
                position, _ = joint_vectors(topics.COMMANDED_STATE.name, sample, self.names, velocity=True)
            except Refused as exc:
                self.counts["refused"] += 1
                self.log(f"refused {exc}")
                continue
            got = stamp_ns(sample.header)
            if got != ns:
                self.counts["stale" if got < ns else "out_of_order"] += 1
                continue
            self._commands[ns] = (position, arrived)
        for sample, _ in self.readers[topics.STATUS.name].take():
            values = st.values_of(sample) if sample is not None else {}
            if "status" in values and stamp_ns(sample.header) == ns:
                self._statuses[ns] = values
