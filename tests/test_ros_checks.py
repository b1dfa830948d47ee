"""The fail-safe's guards on their own: what a JointState or TwistStamped must be to be used, and
the stamps' order."""
from __future__ import annotations

import math

import pytest

from flexopt.ros import messages as msg
from flexopt.ros.checks import Refused, StampGuard, joint_vectors, tip_velocity
from flexopt.ros.convert import build

NAMES = ["pivot_x", "pivot_y", "insertion"]


def _state(names=NAMES, position=(0.0, 0.1, -0.2), velocity=()):
    return build(msg.JointState, {"name": list(names), "position": list(position), "velocity": list(velocity)})


@pytest.mark.parametrize("state, reason", [
    (_state(names=NAMES[::-1]), "joint names [insertion, pivot_y, pivot_x] are not the robot's"),
    (_state(position=(0.0, 0.1)), "position has 2 values, the robot has 3 joints"),
    (_state(position=(0.0, math.nan, 0.0)), "position[1] is nan, not a finite number"),
    (_state(velocity=(0.0, 0.0)), "velocity has 2 values"),
    (_state(velocity=(0.0, 0.0, -math.inf)), "velocity[2] is -inf"),
])
def test_a_malformed_joint_state_is_refused_with_its_reason(state, reason):
    with pytest.raises(Refused, match=reason.replace("[", r"\[").replace("]", r"\]")):
        joint_vectors("/joint_commands", state, NAMES)


def test_a_command_needs_its_velocities():
    with pytest.raises(Refused, match="velocity has 0 values"):
        joint_vectors("/joint_commands", _state(), NAMES, velocity=True)
    position, velocity = joint_vectors("/joint_commands", _state(velocity=(1.0, 2.0, 3.0)), NAMES, velocity=True)
    assert position.tolist() == [0.0, 0.1, -0.2] and velocity.tolist() == [1.0, 2.0, 3.0]


def test_a_tip_command_must_be_finite():
    tip = build(msg.TwistStamped, {"twist": {"linear": {"x": 0.0, "y": math.nan}}})
    with pytest.raises(Refused, match=r"twist.linear\[1\] is nan"):
        tip_velocity("/tip_cmd", tip)


def test_stamps_must_grow_per_topic():
    guard = StampGuard()
    assert guard.newer("/a", 10) and guard.newer("/a", 20) and guard.newer("/b", 5)
    assert not guard.newer("/a", 20) and not guard.newer("/a", 15, "tip_")
    assert guard.counts == {"repeated": 1, "tip_out_of_order": 1}
    assert guard.last == {"/a": 20, "/b": 5}
