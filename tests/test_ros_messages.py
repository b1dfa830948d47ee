"""flexopt's DDS structs are ROS 2's messages on the wire: the same content gives the same CDR
bytes as rosbags' ROS 2 Humble type store (an independent definition), under ROS 2's DDS type
names; the loopback configuration is a default only."""
from __future__ import annotations

import numpy as np
import pytest

from flexopt.robot import load_robot
from flexopt.ros import markers, messages as msg
from flexopt.ros.bus import LOOPBACK_CONFIG, use_loopback_default
from flexopt.ros.convert import build
from flexopt.ros.serialize import cdr, typestore
from flexopt.ros.status import status_message, step_result, values_of
from flexopt.control.base import StepResult

ROBOT = load_robot("stiff-flop-2")
Q = ROBOT.initial_configuration() + np.linspace(0.0, 0.01, ROBOT.n_dof)


def _contents():
    backbone, s = ROBOT.backbone(Q, 0.01)
    body = markers.body_markers(1.25, backbone, s, Q[ROBOT.layout.lengths], ROBOT.radius)
    step = StepResult(dq=np.zeros(ROBOT.n_dof), tip_residual=1e-7, status="tip_scaled+zone_blocked", scaled=True,
                      active=["trocar", "length"], time_s=0.00123)
    return {
        msg.Time: markers.stamp(12.5),
        msg.String: {"data": '{"op": "hello"}'},
        msg.JointState: markers.joint_state(0.01, markers.joint_names(ROBOT.layout), Q, Q / 2),
        msg.TwistStamped: {"header": markers.header(0.02), "twist": {"linear": {"x": 0.001, "y": -2e-3, "z": 0.5}}},
        msg.PoseStamped: markers.pose_stamped(3.0, (0.01, 0.02, 0.1), (0.0, 0.0, 0.38268343, 0.92387953)),
        msg.MarkerArray: body,
        msg.DiagnosticArray: status_message(markers.header(0.03), "running", 1, "stiff-flop-2", step, {"step": 4}),
    }


@pytest.mark.parametrize("cls", list(_contents()), ids=lambda c: c.__name__)
def test_the_same_content_is_the_same_cdr_as_rosbags_writes(cls):
    content = _contents()[cls]
    sample = build(cls, content)
    name = msg.ROS_NAMES[cls]
    wire = bytes(sample.serialize())
    assert wire[:4] == b"\x00\x01\x00\x00"  # CDR little-endian, XCDR1: ROS 2's encapsulation
    assert wire == cdr(name, content)
    back = typestore().deserialize_cdr(wire, name)  # and rosbags reads flexopt's bytes
    assert type(back).__name__ == name.replace("/", "__")
    assert bytes(cls.deserialize(wire).serialize()) == wire


def test_dds_type_names_follow_ros2s_mangling():
    assert msg.TwistStamped.__idl_typename__ == "geometry_msgs::msg::dds_::TwistStamped_"
    assert msg.ROS_NAMES[msg.DiagnosticArray] == "diagnostic_msgs/msg/DiagnosticArray"
    assert all(typestore().fielddefs[name] for name in msg.ROS_NAMES.values())


def test_a_step_result_travels_to_the_bit():
    step = StepResult(dq=np.zeros(3), tip_residual=0.1 + 0.2, status="tip_scaled", scaled=True,
                      explored_distance=1 / 3, active=["a", "b"], time_s=2.5e-4)
    sample = build(msg.DiagnosticArray, status_message({}, "running", 0, "r", step))
    assert step_result(values_of(msg.DiagnosticArray.deserialize(sample.serialize())), step.dq) == step


def test_unknown_fields_are_refused():
    with pytest.raises(TypeError, match="no field colour"):
        build(msg.Marker, {"colour": {}})


def test_the_loopback_configuration_is_the_default_only(monkeypatch):
    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    assert use_loopback_default() == LOOPBACK_CONFIG.resolve().as_uri()
    text = LOOPBACK_CONFIG.read_text()
    assert '<NetworkInterface address="127.0.0.1"/>' in text and "<AllowMulticast>false</AllowMulticast>" in text
    assert '<Peer address="127.0.0.1"/>' in text
    monkeypatch.setenv("CYCLONEDDS_URI", "file:///etc/my-cyclone.xml")
    assert use_loopback_default() == "file:///etc/my-cyclone.xml"
