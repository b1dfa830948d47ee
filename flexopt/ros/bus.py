"""One DDS participant with ROS 2's topic names, QoS and wire format, and what it sent and received.

A ROS 2 topic ``/name`` is the DDS topic ``rt/name`` (ROS 2's RMW prefix); each sample goes and
comes as CDR bytes (flexopt.ros.messages). The QoS is ROS 2's default: reliable, volatile, keep
the last 10 (a ROS 2 subscriber with the default or the sensor-data profile matches it). Every
sample written or taken is handed, as its bytes, to the ``record`` hook (flexopt.ros.recorder).

Traffic: when the user has set no ``CYCLONEDDS_URI``, the configuration shipped beside this file
(``loopback.xml``: the loopback interface, multicast off, peer 127.0.0.1) is used, so that
nothing leaves the machine; a user's own configuration is respected, as ROS 2 users expect.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any, Callable

from ..errors import ConfigError

#: The configuration used when CYCLONEDDS_URI is unset.
LOOPBACK_CONFIG = Path(__file__).with_name("loopback.xml")
#: DDS domain ids ROS 2 accepts (ROS_DOMAIN_ID; 0-232 keep the RTPS ports within 65535).
DOMAINS = range(0, 233)
#: record(topic, ROS type name, CDR bytes, wall time in ns) after each write and take.
Record = Callable[[str, str, bytes, int], None]


def use_loopback_default() -> str:
    """Point CYCLONEDDS_URI at the shipped loopback configuration unless the user has set it;
    the URI in force."""
    if not os.environ.get("CYCLONEDDS_URI"):
        os.environ["CYCLONEDDS_URI"] = LOOPBACK_CONFIG.resolve().as_uri()
    return os.environ["CYCLONEDDS_URI"]


def check_domain(domain: int, flag: str = "--domain") -> int:
    """``domain`` if it is a ROS 2 domain id; ConfigError naming ``flag`` otherwise."""
    if domain not in DOMAINS:
        raise ConfigError(f"{flag} {domain}: a DDS domain id is 0-232 (ROS_DOMAIN_ID); choose one in that range")
    return domain


class Bus:
    """A participant on DDS ``domain``; :meth:`writer` and :meth:`reader` open ROS 2 topics."""

    def __init__(self, domain: int, record: Record | None = None):
        check_domain(domain)
        uri = use_loopback_default()
        from cyclonedds.core import DDSException, Policy, Qos
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.util import duration

        try:
            self.participant = DomainParticipant(domain)
        except DDSException as exc:
            raise ConfigError(f"cannot join DDS domain {domain} with CYCLONEDDS_URI={uri}: {exc} "
                              f"(are its ports in use, or the configuration wrong?)") from None
        self.domain = domain
        self.record = record
        self.qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.Durability.Volatile,
                       Policy.History.KeepLast(10), Policy.DataRepresentation(use_cdrv0_representation=True))
        self._topics: dict[str, Any] = {}

    def _topic(self, name: str, cls: type) -> Any:
        from cyclonedds.topic import Topic

        if name not in self._topics:
            self._topics[name] = Topic(self.participant, "rt" + name, cls, qos=self.qos)
        return self._topics[name]

    def writer(self, name: str, cls: type) -> "Writer":
        """A writer of ROS 2 topic ``name`` (``/joint_commands``) with samples of ``cls``."""
        from cyclonedds.pub import DataWriter

        return Writer(self, name, cls, DataWriter(self.participant, self._topic(name, cls), qos=self.qos))

    def reader(self, name: str, cls: type) -> "Reader":
        """A reader of ROS 2 topic ``name`` with samples of ``cls``."""
        from cyclonedds.sub import DataReader

        return Reader(self, name, cls, DataReader(self.participant, self._topic(name, cls), qos=self.qos))

    def waiter(self, readers: "list[Reader]") -> Callable[[float], None]:
        """``wait(s)``: block until a sample waits on one of ``readers``, or ``s`` seconds pass
        (a DDS WaitSet: the process sleeps, and leaves the CPU to the other side of the link)."""
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

        waitset = WaitSet(self.participant)
        conditions = [ReadCondition(r.dds, SampleState.Any | ViewState.Any | InstanceState.Any) for r in readers]
        for condition in conditions:
            waitset.attach(condition)

        def wait(seconds: float) -> None:
            waitset.wait(max(int(seconds * 1e9), 0))

        return wait

    def close(self) -> None:
        """Leave the domain (the participant's readers and writers go with it)."""
        participant, self.participant = self.participant, None
        if participant is not None:
            participant.__del__()  # leave now, not when the garbage collector gets to it


class Writer:
    """Writes samples of one topic and records their bytes."""

    def __init__(self, bus: Bus, name: str, cls: type, writer: Any):
        from .messages import ROS_NAMES

        self.bus, self.name, self.cls, self.dds = bus, name, cls, writer
        self.type_name = ROS_NAMES[cls]

    def write(self, sample: Any) -> None:
        """Send ``sample`` (an instance of the topic's class)."""
        self.dds.write(sample)
        if self.bus.record is not None:
            self.bus.record(self.name, self.type_name, bytes(sample.serialize()), time.time_ns())

    def matched(self) -> int:
        """Readers of this topic found on the domain (this participant's own included)."""
        return len(self.dds.get_matched_subscriptions())


class Reader:
    """Takes the samples of one topic as they came, with their bytes."""

    def __init__(self, bus: Bus, name: str, cls: type, reader: Any):
        from .messages import ROS_NAMES

        self.bus, self.name, self.cls, self.dds = bus, name, cls, reader
        self.type_name = ROS_NAMES[cls]

    def take_raw(self, n: int = 64) -> list[bytes]:
        """The CDR bytes (with their 4-byte encapsulation header) of the samples waiting, oldest first."""
        from cyclonedds._clayer import ddspy_take
        from cyclonedds.core import DDSException, InstanceState, SampleState, ViewState

        taken = ddspy_take(self.dds._ref, SampleState.Any | ViewState.Any | InstanceState.Any, n)
        if isinstance(taken, int):
            raise DDSException(taken, f"taking samples of {self.name}")
        out = [bytes(data) for data, info in taken if info.valid_data]
        if self.bus.record is not None:
            now = time.time_ns()
            for data in out:
                self.bus.record(self.name, self.type_name, data, now)
        return out

    def take(self, n: int = 64) -> list[tuple[Any, str | None]]:
        """(sample, None) for each sample waiting, or (None, reason) for bytes that are not a
        sample of the topic's type (a malformed message is refused, never raised)."""
        out = []
        for data in self.take_raw(n):
            try:
                out.append((self.cls.deserialize(data), None))
            except Exception as exc:  # any decoding failure of foreign bytes is a refusal, not a crash
                out.append((None, f"{self.name}: cannot decode a {self.type_name} ({type(exc).__name__}: {exc})"))
        return out

    def matched(self) -> int:
        """Writers of this topic found on the domain (this participant's own included)."""
        return len(self.dds.get_matched_publications())


#: Seconds to listen for another publisher of a topic before taking it (discovery on loopback
#: takes milliseconds), and to wait for a killed one's lease to run out (loopback.xml: 3 s).
LISTEN, LEASE = 0.5, 4.0


def refuse_second(bus: Bus, topic: str, who: str) -> None:
    """ConfigError when another participant on the bus's domain already publishes ``topic`` (a
    JointState topic): two nodes (or robots) on one domain would answer each other's messages."""
    from .messages import JointState

    reader = bus.reader(topic, JointState)
    time.sleep(LISTEN)
    end = time.monotonic() + LEASE
    if reader.matched():
        print(f"flexopt: {topic} already has a publisher on DDS domain {bus.domain}; waiting {LEASE:.0f} s "
              f"for it to leave", file=sys.stderr, flush=True)
    while reader.matched() and time.monotonic() < end:
        time.sleep(0.1)
    if reader.matched():
        raise ConfigError(f"--domain {bus.domain}: {who} already publishes {topic} on this DDS domain; "
                          f"stop it or choose another --domain")
    reader.dds.__del__()
