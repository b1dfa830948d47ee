"""The node's serving rules, driven step by step in this process: of several states waiting only
the newest is answered (the others counted stale), and a state whose tip command is missing or
too old is answered with the tip held still (tip_lost)."""
from __future__ import annotations

import time

import numpy as np
import pytest

from flexopt.robot import load_robot
from flexopt.ros import markers, messages as msg
from flexopt.ros.bus import Bus
from flexopt.ros.checks import time_of
from flexopt.ros.convert import build
from flexopt.ros.node import ControllerNode
from flexopt.ros.status import values_of

from ros_loop import domain

pytestmark = pytest.mark.slow  # the controller's compiled step is loaded (compiled on a cold cache)
DT_NS = 10_000_000


@pytest.fixture(scope="module")
def loop():
    robot = load_robot("stiff-flop-2")
    bus = Bus(domain(5))
    node = ControllerNode(robot, bus, markers_every=0, log=lambda line: None)
    names = markers.joint_names(robot.layout)
    writers = {"state": bus.writer("/joint_states", msg.JointState), "tip": bus.writer("/tip_cmd", msg.TwistStamped)}
    commands, status = bus.reader("/joint_commands", msg.JointState), bus.reader("/diagnostics", msg.DiagnosticArray)

    def send(k: int, tip: bool = True) -> None:
        header = {"stamp": time_of(k * DT_NS), "frame_id": "trocar"}
        if tip:
            writers["tip"].write(build(msg.TwistStamped, {"header": header, "twist": {"linear": {"z": 0.002}}}))
        writers["state"].write(build(msg.JointState, {"header": header, "name": names,
                                                      "position": robot.initial_configuration().tolist()}))

    def serve() -> tuple[list[int], list[dict[str, str]]]:
        time.sleep(0.2)  # delivered within the participant
        node._tips()
        node._states()
        time.sleep(0.2)
        stamps = [c.header.stamp.sec * 1_000_000_000 + c.header.stamp.nanosec for c, _ in commands.take()]
        return stamps, [values_of(s) for s, _ in status.take()]

    yield node, send, serve
    bus.close()


def test_of_several_states_waiting_only_the_newest_is_answered(loop):
    node, send, serve = loop
    for k in (1, 2, 3):
        send(k)
    stamps, statuses = serve()
    assert stamps == [3 * DT_NS] and node.counts["stale"] == 2
    assert statuses[-1]["state"] == "running" and statuses[-1]["stale"] == "2"


def test_a_state_without_a_fresh_tip_command_holds_the_tip_still(loop):
    node, send, serve = loop
    send(4)
    stamps, statuses = serve()
    assert stamps == [4 * DT_NS] and statuses[-1]["state"] == "running"
    send(20, tip=False)  # the newest tip command is 16 periods old: past the deadline of 5
    stamps, statuses = serve()
    assert stamps == [20 * DT_NS] and statuses[-1]["state"] == "tip_lost" and node.counts["tip_lost"] == 1
    assert float(statuses[-1]["tip_residual"]) < 1e-6  # asked to hold the tip, it held it
    assert np.isfinite(float(statuses[-1]["time_s"]))
