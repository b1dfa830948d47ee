"""The ROS 2 message content of flexopt.ros.markers: stamps, shapes and their poses, checked
against their geometry, and through rosbags' CDR (the content is valid for the ROS 2 types)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from flexopt.control.zones import Zone
from flexopt.errors import ConfigError
from flexopt.robot import load_robot
from flexopt.ros import markers
from flexopt.ros.serialize import cdr, msgdef, typestore
from flexopt.sim.geometry import Obstacle


def _matrix(q: dict) -> np.ndarray:
    return Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).as_matrix()


@pytest.mark.parametrize("t, sec, nanosec", [(0.0, 0, 0), (0.02, 0, 20_000_000), (1.25, 1, 250_000_000),
                                             (0.3, 0, 300_000_000), (12.9999999996, 13, 0)])
def test_stamp_is_the_time_to_the_nearest_nanosecond(t, sec, nanosec):
    assert markers.stamp(t) == {"sec": sec, "nanosec": nanosec}


@given(st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3))
def test_a_cylinder_runs_from_one_point_to_the_other(d):
    a, b = np.array([0.01, -0.02, 0.03]), np.array([0.01, -0.02, 0.03]) + np.array(d)
    backbone = np.stack([a, b])
    m = markers.body_markers(0.0, backbone, np.array([0.0, np.linalg.norm(d)]), [np.linalg.norm(d)], 0.005,
                             per_module=1)["markers"]
    cylinder = m[1]
    z = _matrix(cylinder["pose"]["orientation"])[:, 2]
    centre = np.array([cylinder["pose"]["position"][c] for c in "xyz"])
    half = cylinder["scale"]["z"] / 2
    np.testing.assert_allclose(centre - half * z, a, atol=1e-12)
    np.testing.assert_allclose(centre + half * z, b, atol=1e-12)
    assert m[0]["scale"]["z"] == 0.0  # no shaft before the base


def test_joint_state_and_frames_of_a_robot_serialize_as_ros2_messages():
    robot = load_robot("stiff-flop-3")
    q = robot.initial_configuration()
    q[[2, 3, 7]] = 0.03, 0.3, -0.2
    names = markers.joint_names(robot.layout)
    assert names[:3] == ["pivot_x", "pivot_y", "insertion"] and names[-3:] == ["theta_x3", "theta_y3", "L3"]
    store = typestore()
    js = store.deserialize_cdr(cdr("sensor_msgs/msg/JointState", markers.joint_state(2.5, names, q)),
                               "sensor_msgs/msg/JointState")
    assert list(js.name) == names and np.array_equal(js.position, q) and js.velocity.size == 0
    frames = markers.body_frames(2.5, *zip(*(robot.frame(q, float(s)) for s in range(4))))
    tf = store.deserialize_cdr(cdr("tf2_msgs/msg/TFMessage", frames), "tf2_msgs/msg/TFMessage")
    rotation, origin = robot.frame(q, 3.0)
    r = tf.transforms[-1].transform.rotation
    np.testing.assert_allclose(Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix(), rotation, atol=1e-12)
    assert tf.transforms[-1].child_frame_id == "tip" and tf.transforms[-1].header.stamp.sec == 2
    points, s = robot.backbone(q, robot.radius / 2)
    body = markers.body_markers(2.5, points, s, robot.module_lengths(q), robot.radius)
    decoded = store.deserialize_cdr(cdr("visualization_msgs/msg/MarkerArray", body), "visualization_msgs/msg/MarkerArray")
    assert len(decoded.markers) == 1 + 3 * markers.CYLINDERS_PER_MODULE
    # the shaft runs from the first sample on the carrier axis to the base of module 1
    assert decoded.markers[0].scale.z == pytest.approx(0.03)


def test_scene_markers_draw_organs_zones_and_the_explored_space_where_they_are():
    organ = Obstacle((0.0, 0.05, 0.1), (0.02, 0.03, 0.04), (0.1, 0.2, 0.3))
    zones = [Zone("ellipsoid", (0.0, 0.0, 0.1), semi_axes=(0.01, 0.02, 0.03), rotation=(0.3, 0.0, 0.1)),
             Zone("halfspace", (0.0, 0.0, 0.2), normal=(0.0, 1.0, 1.0))]
    cov = np.diag([1e-4, 1e-4, 4e-4, 9e-4])
    cov[1:4, 1:4] = Rotation.from_euler("xyz", [0.2, 0.4, 0.6]).as_matrix() @ cov[1:4, 1:4] @ \
        Rotation.from_euler("xyz", [0.2, 0.4, 0.6]).as_matrix().T
    scene = markers.scene_markers(0.5, [organ], zones, 0.005, (np.array([[0.1, 0.0, 0.0, 0.05]]), cov[None]))["markers"]
    assert [m.get("ns") for m in scene] == [None, "organs", "zones", "zones", "trocar", "explored"]
    assert scene[0]["action"] == markers.DELETEALL
    # an ellipsoid's axes: R diag(semi-axes) is the marker's orientation times half its scale
    for m, rotation, axes in ((scene[1], organ.matrix, organ.semi_axes), (scene[2], zones[0].rotation_matrix,
                                                                          zones[0].semi_axes)):
        shape = _matrix(m["pose"]["orientation"]) @ np.diag([m["scale"][c] / 2 for c in "xyz"])
        np.testing.assert_allclose(shape @ shape.T, rotation @ np.diag(np.square(axes)) @ rotation.T, atol=1e-15)
    plate = scene[3]
    np.testing.assert_allclose(_matrix(plate["pose"]["orientation"])[:, 2], np.array([0, 1, 1]) / np.sqrt(2), atol=1e-12)
    explored = scene[5]
    shape = _matrix(explored["pose"]["orientation"]) @ np.diag([explored["scale"][c] / 2 for c in "xyz"])
    np.testing.assert_allclose(shape @ shape.T, cov[1:4, 1:4], atol=1e-15)  # the 1-sigma ellipsoid
    assert np.linalg.det(_matrix(explored["pose"]["orientation"])) == pytest.approx(1.0)
    typestore().deserialize_cdr(cdr("visualization_msgs/msg/MarkerArray", {"markers": scene}),
                                "visualization_msgs/msg/MarkerArray")


def test_message_definitions_carry_their_dependencies_and_unknown_types_are_refused():
    text = msgdef("visualization_msgs/msg/MarkerArray")
    assert text.startswith("visualization_msgs/Marker[] markers")
    for dependency in ("MSG: std_msgs/Header", "MSG: builtin_interfaces/Time", "MSG: geometry_msgs/Pose"):
        assert dependency in text
    with pytest.raises(ConfigError, match="no_msgs/msg/Nothing"):
        msgdef("no_msgs/msg/Nothing")
