"""flexopt node against a robot played by the test over DDS (loopback): the wire format is ROS
2's (rosbags decodes the raw samples), every malformed, stale or out-of-order message is refused
or dropped and counted without a command, zones come and go at run time, the commands stop with
the states, a second node on the domain is refused, SIGTERM ends the node cleanly and its MCAP
recording holds what it sent and received."""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_typestore

from flexopt.robot import load_robot
from flexopt.ros import markers, messages as msg
from flexopt.ros.bus import Bus
from flexopt.ros.checks import time_of
from flexopt.ros.convert import build
from flexopt.ros.status import values_of

from ros_loop import ROOT, domain, env, start, stop, wait_for

pytestmark = pytest.mark.slow  # a node's first controller compiles its step (tens of s on a cold cache)
DOMAIN = domain(0)
ROBOT = load_robot("stiff-flop-2")
NAMES = markers.joint_names(ROBOT.layout)
TYPES = get_typestore(Stores.ROS2_HUMBLE)
DT_NS = 10_000_000


class Robot:
    """The test's side: writes states, tips and requests, keeps the raw samples it takes."""

    def __init__(self, bus: Bus):
        self.state = bus.writer("/joint_states", msg.JointState)
        self.tip = bus.writer("/tip_cmd", msg.TwistStamped)
        self.request = bus.writer("/flexopt/request", msg.String)
        self.readers = {name: bus.reader(name, cls) for name, cls in (
            ("/joint_commands", msg.JointState), ("/diagnostics", msg.DiagnosticArray),
            ("/flexopt/markers", msg.MarkerArray), ("/flexopt/reply", msg.String))}
        self.raw: dict[str, list[bytes]] = {name: [] for name in self.readers}

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for name, reader in self.readers.items():
                self.raw[name] += reader.take_raw()
            time.sleep(0.005)

    def decoded(self, name: str) -> list:
        return [self.readers[name].cls.deserialize(b) for b in self.raw[name]]

    def send(self, k: int, q=None, names=NAMES, v=(0.0, 0.0, 0.002)) -> None:
        header = {"stamp": time_of(k * DT_NS), "frame_id": "trocar"}
        q = ROBOT.initial_configuration() if q is None else q
        self.tip.write(build(msg.TwistStamped, {"header": header, "twist": {"linear": dict(zip("xyz", v))}}))
        self.state.write(build(msg.JointState, {"header": header, "name": list(names), "position": list(q)}))

    def answered(self) -> set[int]:
        return {c.header.stamp.sec * 1_000_000_000 + c.header.stamp.nanosec for c in self.decoded("/joint_commands")}

    def last_values(self) -> dict[str, str]:
        return values_of(self.decoded("/diagnostics")[-1])


@pytest.fixture(scope="module")
def node(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("node")
    log = tmp / "node.log"
    proc = start("node", "stiff-flop-2", "--domain", str(DOMAIN), "--record", str(tmp / "node.mcap"),
                 "--markers-every", "1", log=log)
    wait_for("waiting for /joint_states", log)
    bus = Bus(DOMAIN)
    robot = Robot(bus)
    end = time.monotonic() + 10
    while not (robot.state.matched() and robot.readers["/joint_commands"].matched()) and time.monotonic() < end:
        time.sleep(0.01)
    assert robot.state.matched() and robot.readers["/joint_commands"].matched(), log.read_text()
    yield proc, robot, tmp, log
    stop(proc)
    bus.close()


def test_the_node_answers_each_state_with_ros2_messages(node):
    proc, robot, tmp, log = node
    robot.send(0)
    end = time.monotonic() + 600  # the first step loads the compiled step (compiles it on a cold cache)
    while not robot.answered() and time.monotonic() < end:
        robot.pump(0.1)
    for k in (1, 2):
        robot.send(k)
        robot.pump(0.2)
    assert robot.answered() == {0, DT_NS, 2 * DT_NS}
    # rosbags' ROS 2 Humble type store, not flexopt's structs, decodes what came over the wire
    command = TYPES.deserialize_cdr(robot.raw["/joint_commands"][-1], "sensor_msgs/msg/JointState")
    assert list(command.name) == NAMES and command.position.shape == command.velocity.shape == (ROBOT.n_dof,)
    assert np.allclose(command.velocity * 0.01, command.position - ROBOT.initial_configuration(), atol=1e-9)
    status = TYPES.deserialize_cdr(robot.raw["/diagnostics"][-1], "diagnostic_msgs/msg/DiagnosticArray")
    values = {kv.key: kv.value for kv in status.status[0].values}
    assert status.status[0].name == "flexopt/controller" and values["status"] == "optimal" and values["step"] == "3"
    shapes = TYPES.deserialize_cdr(robot.raw["/flexopt/markers"][-1], "visualization_msgs/msg/MarkerArray")
    assert {m.ns for m in shapes.markers} >= {"shaft", "module1", "module2"}
    assert all(m.header.frame_id == "trocar" for m in shapes.markers)


def test_malformed_messages_are_refused_with_a_reason_and_never_answered(node):
    proc, robot, tmp, log = node
    robot.pump(0.2)
    before = (robot.answered(), int(robot.last_values()["refused"]))
    q = ROBOT.initial_configuration()
    robot.send(10, q=q[:-1])                                   # wrong length
    robot.send(11, q=np.where(np.arange(q.size) == 4, math.nan, q))  # NaN
    robot.send(12, names=NAMES[::-1])                          # wrong joint names
    robot.send(13, v=(math.inf, 0.0, 0.0))                     # a tip command not finite (its state is fine)
    robot.pump(1.0)
    text = log.read_text()
    assert "position has 8 values, the robot has 9 joints" in text
    assert "position[4] is nan" in text and "are not the robot's" in text and "twist.linear[0] is inf" in text
    assert robot.answered() - before[0] == {13 * DT_NS}  # only the well-formed state, with the tip held still
    assert int(robot.last_values()["refused"]) - before[1] == 4
    assert proc.poll() is None


def test_out_of_order_and_repeated_states_are_dropped_and_counted(node):
    proc, robot, tmp, log = node
    robot.send(20)
    robot.pump(0.5)
    counts = robot.last_values()
    n = len(robot.raw["/joint_commands"])
    robot.send(15)  # older than the last answered: dropped
    robot.send(20)  # the same again: the same answer again
    robot.pump(0.5)
    commands = robot.decoded("/joint_commands")
    assert len(commands) == n + 1 and list(commands[-1].position) == list(commands[n - 1].position)
    robot.send(21)
    robot.pump(0.5)
    after = robot.last_values()
    assert int(after["out_of_order"]) == int(counts["out_of_order"]) + 1
    assert int(after["repeated"]) == int(counts["repeated"]) + 1
    assert int(after["tip_out_of_order"]) == int(counts["tip_out_of_order"]) + 1


def test_zones_are_added_and_removed_at_run_time(node):
    proc, robot, tmp, log = node
    zone = {"type": "sphere", "center": [0.03, 0.0, 0.12], "radius": 0.01}
    for i, op in enumerate(("forbid", "allow", "launch")):
        robot.request.write(msg.String(json.dumps({"id": f"z{i}", "op": op, "zone": zone})))
        robot.pump(0.3)
    replies = {r["id"]: r for r in (json.loads(s.data) for s in robot.decoded("/flexopt/reply"))}
    assert replies["z0"]["ok"] and [z["center"] for z in replies["z0"]["zones"]] == [zone["center"]]
    assert replies["z1"]["ok"] and replies["z1"]["zones"] == []
    assert not replies["z2"]["ok"] and "op 'launch' is not one of" in replies["z2"]["reason"]
    assert "forbid {'type': 'sphere'" in log.read_text()


def test_when_the_states_stop_the_commands_stop(node):
    proc, robot, tmp, log = node
    robot.send(30)
    robot.pump(0.3)
    n = len(robot.raw["/joint_commands"])
    robot.pump(1.5)  # no state: no command, and the status says so
    assert len(robot.raw["/joint_commands"]) == n
    states = [s.status[0].message for s in robot.decoded("/diagnostics")[-2:]]
    assert states == ["state_lost", "state_lost"]


def test_a_second_node_on_the_domain_is_refused_in_one_line(node):
    out = subprocess.run([sys.executable, "-m", "flexopt", "node", "stiff-flop-2", "--domain", str(DOMAIN)],
                         capture_output=True, text=True, cwd=ROOT, env=env(), timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1] == (
        f"flexopt: error: --domain {DOMAIN}: a node already publishes /joint_commands on this DDS domain; "
        "stop it or choose another --domain")


def test_sigterm_ends_the_node_cleanly_and_the_recording_holds_both_directions(node):
    proc, robot, tmp, log = node
    assert stop(proc, signal.SIGTERM) == 0
    assert "stopped by signal 15" in log.read_text()
    with open(tmp / "node.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        topics = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            topics.setdefault(channel.topic, (schema.name, decoded))
    assert topics["/joint_states"][0] == "sensor_msgs/msg/JointState"
    assert topics["/joint_commands"][1].name == NAMES
    assert {"/tip_cmd", "/diagnostics", "/flexopt/markers", "/flexopt/request", "/flexopt/reply"} <= set(topics)
