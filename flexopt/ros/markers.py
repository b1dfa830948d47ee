"""ROS 2 message content for flexopt's robot and scene, as plain dicts.

Every function returns the content of one ROS 2 message as nested dicts and lists whose keys are
the message's ROS 2 field names (``header.stamp.sec``, ``pose.orientation.w`` ...), numbers as
Python floats and ints. The same dict serializes with mcap_ros2's writer, converts to a rosbags
message (:func:`flexopt.ros.serialize.to_rosbags`) and fills a DDS sample. Fields left out take
their ROS 2 default (0, "", empty) in every one of them. Units are SI (m, rad, s); times are s
from the run's start, stamps are ``builtin_interfaces/msg/Time`` (int32 sec, uint32 nanosec).

The API (kept small and stable):

- :func:`stamp`, :func:`header`: time stamps and headers from a time in s;
- :func:`joint_names`, :func:`joint_state`: ``sensor_msgs/msg/JointState`` of a configuration q;
- :func:`pose_stamped`: ``geometry_msgs/msg/PoseStamped`` (the tip, its reference);
- :func:`transform_stamped`, :func:`tf_message`, :func:`body_frames`: ``tf2_msgs/msg/TFMessage``;
- :func:`body_markers`: the body as a ``visualization_msgs/msg/MarkerArray`` of cylinders;
- :func:`scene_markers`: organs, forbidden zones, the trocar and the explored space, the same type.

Frames: everything is given in :data:`FRAME` ("trocar"), the trocar frame of flexopt (origin at the
trocar point, z into the patient); a viewer takes it as its fixed frame. :func:`body_frames` names
the body's frames ``module1_base`` ... ``moduleM_base`` (sigma = 0 ... M - 1) and ``tip`` (sigma = M).

Joint names (:func:`joint_names`) are flexopt's names of the coordinates of q, in q's order
(:attr:`flexopt.robot.configuration.Layout.names`): ``pivot_x, pivot_y`` (rad), ``insertion`` (m),
then ``theta_x1, theta_y1, L1, theta_x2, ...`` (rad, rad, m) per module; on a carrier arm the
arm's URDF joint names (rad) replace the first three. They are the ``q_*`` columns of
``flexopt export --csv`` without the prefix.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..robot.configuration import Layout

Message = dict[str, Any]

#: The fixed frame of every message: flexopt's trocar frame.
FRAME = "trocar"
#: visualization_msgs/msg/Marker's type and action constants.
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP = 0, 1, 2, 3, 4
ADD, DELETE, DELETEALL = 0, 2, 3
#: Colours (r, g, b, a in [0, 1]), those of flexopt's figures (flexopt.viz.scene).
SHAFT_COLOUR = (0.55, 0.55, 0.55, 1.0)
MODULE_COLOURS = ((0.12, 0.47, 0.71, 1.0), (0.42, 0.68, 0.84, 1.0))  # alternate, so modules part
ORGAN_COLOUR = (0.851, 0.467, 0.420, 0.5)
ZONE_COLOUR = (0.902, 0.655, 0.0, 0.35)
TROCAR_COLOUR = (0.2, 0.2, 0.2, 1.0)
EXPLORED_COLOUR = (0.302, 0.686, 0.290, 0.25)
#: Cylinders per module in :func:`body_markers`: chords of the arc, each within L (1 - cos(θ/16)) / θ
#: of it for a module of length L bent by θ.
CYLINDERS_PER_MODULE = 8
#: Thickness (m) drawn for a flat object (the trocar's disc, a halfspace's plate) and the side
#: (m) of a halfspace's plate.
FLAT, PLATE = 1e-3, 0.3


def stamp(t: float) -> Message:
    """``builtin_interfaces/msg/Time`` of ``t`` s (>= 0), to the nearest ns."""
    ns = int(round(float(t) * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def header(t: float, frame_id: str = FRAME) -> Message:
    """``std_msgs/msg/Header`` stamped ``t`` s in ``frame_id``."""
    return {"stamp": stamp(t), "frame_id": frame_id}


def joint_names(layout: Layout) -> list[str]:
    """The joint names of a robot of this configuration layout (``Robot.layout``), in q's order."""
    return list(layout.names)


def joint_state(t: float, names: Sequence[str], position: Sequence[float],
                velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> Message:
    """``sensor_msgs/msg/JointState`` at ``t`` s: q (rad, m) in q's order under ``names``, and
    optionally dq/dt (rad/s, m/s) and efforts (left empty, as ROS 2 does for an unknown one)."""
    return {"header": header(t, ""), "name": list(names), "position": _floats(position),
            "velocity": _floats(velocity), "effort": _floats(effort)}


def pose(position: Sequence[float], orientation: np.ndarray | Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> Message:
    """``geometry_msgs/msg/Pose``: a position (m) and an orientation, a unit quaternion
    (x, y, z, w) or a (3, 3) rotation matrix."""
    return {"position": _xyz(position), "orientation": _quaternion(orientation)}


def pose_stamped(t: float, position: Sequence[float],
                 orientation: np.ndarray | Sequence[float] = (0.0, 0.0, 0.0, 1.0), frame_id: str = FRAME) -> Message:
    """``geometry_msgs/msg/PoseStamped`` at ``t`` s: a position (m), an orientation (a quaternion
    (x, y, z, w) or a (3, 3) rotation matrix)."""
    return {"header": header(t, frame_id), "pose": pose(position, orientation)}


def transform_stamped(t: float, child: str, translation: Sequence[float], rotation: np.ndarray | Sequence[float],
                      parent: str = FRAME) -> Message:
    """``geometry_msgs/msg/TransformStamped`` at ``t`` s of frame ``child`` in ``parent``: its
    origin (m) and its rotation, a quaternion (x, y, z, w) or a (3, 3) matrix (columns: the
    child's axes)."""
    return {"header": header(t, parent), "child_frame_id": child,
            "transform": {"translation": _xyz(translation), "rotation": _quaternion(rotation)}}


def tf_message(transforms: Sequence[Message]) -> Message:
    """``tf2_msgs/msg/TFMessage`` of ``transforms`` (:func:`transform_stamped`)."""
    return {"transforms": list(transforms)}


def body_frames(t: float, rotations: Sequence[np.ndarray], origins: Sequence[np.ndarray]) -> Message:
    """``tf2_msgs/msg/TFMessage`` at ``t`` s of the body's M + 1 backbone frames at sigma = 0 ... M
    (``Robot.frame(q, sigma)``: rotation, a (3, 3) matrix whose z is the tangent or its quaternion
    (x, y, z, w); origin (3,) m), named
    ``module1_base`` ... ``moduleM_base`` and ``tip``."""
    names = [f"module{m + 1}_base" for m in range(len(origins) - 1)] + ["tip"]
    return tf_message([transform_stamped(t, n, p, r) for n, r, p in zip(names, rotations, origins)])


def marker(t: float, ns: str, id: int, type: int, position: Sequence[float], scale: Sequence[float],
           colour: Sequence[float], orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
           frame_id: str = FRAME) -> Message:
    """``visualization_msgs/msg/Marker`` (action ADD, no lifetime: it stays until replaced) at
    ``t`` s: a shape ``type`` of ``scale`` (m) at a pose, in an RGBA ``colour``."""
    return {"header": header(t, frame_id), "ns": ns, "id": int(id), "type": int(type), "action": ADD,
            "pose": pose(position, orientation), "scale": _xyz(scale), "color": _colour(colour)}


def delete_all(t: float, frame_id: str = FRAME) -> Message:
    """A Marker with action DELETEALL: the markers a viewer holds from this topic go first."""
    return {"header": header(t, frame_id), "action": DELETEALL}


def body_markers(t: float, backbone: np.ndarray, s: np.ndarray, lengths: Sequence[float], radius: float,
                 per_module: int = CYLINDERS_PER_MODULE, frame_id: str = FRAME) -> Message:
    """The body at ``t`` s as a ``visualization_msgs/msg/MarkerArray``: a tube of cylinders of the
    body's ``radius`` (m) along its backbone.

    ``backbone`` (S, 3) m are centre-line samples from the carrier axis to the tip and ``s`` (S,)
    their signed distances from the trocar (m, increasing; ``Robot.backbone(q, spacing)`` or a
    run's ``backbone``, ``backbone_s``), ``lengths`` (M,) the module lengths (m). The array holds
    1 + M ``per_module`` cylinders, always in this order and with these ids: the rigid part
    (ns "shaft", id 0: from the first sample to the base of module 1, zero long when there is
    none), then module m's chords (ns "module{m}", m from 1, ids 0 ... per_module - 1), so each
    message replaces the previous body in place."""
    backbone, s = np.asarray(backbone, float), np.asarray(s, float)
    edges = s[-1] - np.concatenate([np.cumsum(np.asarray(lengths, float)[::-1])[::-1], [0.0]])
    markers = [_cylinder(t, "shaft", 0, _at(backbone, s, s[0]), _at(backbone, s, max(edges[0], s[0])), radius,
                         SHAFT_COLOUR, frame_id)]
    for m in range(len(edges) - 1):
        knots = _at(backbone, s, np.linspace(edges[m], edges[m + 1], per_module + 1))
        markers += [_cylinder(t, f"module{m + 1}", i, knots[i], knots[i + 1], radius,
                              MODULE_COLOURS[m % len(MODULE_COLOURS)], frame_id) for i in range(per_module)]
    return {"markers": markers}


def scene_markers(t: float, obstacles: Sequence[Any] = (), zones: Sequence[Any] = (), trocar_radius: float = 0.0,
                  explored: tuple[np.ndarray, np.ndarray] | None = None, frame_id: str = FRAME) -> Message:
    """The scene at ``t`` s as a ``visualization_msgs/msg/MarkerArray``, whole: a DELETEALL
    first, then the organs (``flexopt.sim.geometry.Obstacle``: ellipsoids, ns "organs"), the
    forbidden zones in force (``flexopt.control.zones.Zone``, ns "zones": spheres, ellipsoids, a
    halfspace as a plate of PLATE m on its plane), the trocar port (ns "trocar": a disc of radius
    1.5 ``trocar_radius``, the body's radius in m, in the z = 0 plane; none when 0) and optionally the
    explored space: the 1-sigma ellipsoids of the mixture's position block, ``explored`` =
    (means (K, 4), covariances (K, 4, 4)) over [L, x, y, z] (m, m^2), ns "explored"."""
    out = [delete_all(t, frame_id)]
    for i, o in enumerate(obstacles):
        q = Rotation.from_matrix(o.matrix).as_quat()
        out.append(marker(t, "organs", i, SPHERE, o.center, 2 * np.asarray(o.semi_axes), ORGAN_COLOUR, q, frame_id))
    out += [_zone(t, i, z, frame_id) for i, z in enumerate(zones)]
    if trocar_radius > 0:
        out.append(marker(t, "trocar", 0, CYLINDER, (0, 0, 0), (3 * trocar_radius, 3 * trocar_radius, FLAT),
                          TROCAR_COLOUR, frame_id=frame_id))
    if explored is not None:
        for i, (mu, cov) in enumerate(zip(*explored)):
            variance, axes = np.linalg.eigh(np.asarray(cov, float)[1:4, 1:4])
            axes[:, 2] *= np.sign(np.linalg.det(axes))  # a rotation (det +1), the same ellipsoid
            out.append(marker(t, "explored", i, SPHERE, np.asarray(mu)[1:4], 2 * np.sqrt(np.clip(variance, 0, None)),
                              EXPLORED_COLOUR, Rotation.from_matrix(axes).as_quat(), frame_id))
    return {"markers": out}


def _zone(t: float, i: int, zone: Any, frame_id: str) -> Message:
    if zone.type == "sphere":
        return marker(t, "zones", i, SPHERE, zone.center, (2 * zone.radius,) * 3, ZONE_COLOUR, frame_id=frame_id)
    if zone.type == "ellipsoid":
        q = Rotation.from_matrix(zone.rotation_matrix).as_quat()
        return marker(t, "zones", i, SPHERE, zone.center, 2 * np.asarray(zone.semi_axes), ZONE_COLOUR, q, frame_id)
    normal = np.asarray(zone.normal, float) / np.linalg.norm(zone.normal)
    return marker(t, "zones", i, CUBE, np.asarray(zone.center) + normal * FLAT / 2, (PLATE, PLATE, FLAT),
                  ZONE_COLOUR, _z_to(normal), frame_id)


def _cylinder(t: float, ns: str, id: int, a: np.ndarray, b: np.ndarray, radius: float,
              colour: Sequence[float], frame_id: str) -> Message:
    """A CYLINDER of ``radius`` from point a to point b (a Marker's cylinder runs along its z)."""
    d = b - a
    length = float(np.linalg.norm(d))
    return marker(t, ns, id, CYLINDER, (a + b) / 2, (2 * radius, 2 * radius, length), colour,
                  _z_to(d / length) if length > 0 else (0.0, 0.0, 0.0, 1.0), frame_id)


def _z_to(direction: np.ndarray) -> tuple[float, float, float, float]:
    """The shortest rotation (x, y, z, w) that turns e_z into the unit ``direction``."""
    x, y, z = direction
    # 1 + z, written as (x^2 + y^2) / (1 - z) where 1 + z would cancel (a direction near -e_z)
    w = 1.0 + z if z >= 0 else (x * x + y * y) / (1.0 - z)
    if w == 0.0:  # opposite to e_z: half a turn about x
        return (1.0, 0.0, 0.0, 0.0)
    n = math.sqrt(2.0 * w)  # |(-y, x, 0, 1 + z)|
    return (-y / n, x / n, 0.0, w / n)


def _at(backbone: np.ndarray, s: np.ndarray, where: float | np.ndarray) -> np.ndarray:
    """The backbone's points at the signed distances ``where`` (m), interpolated along s."""
    return np.stack([np.interp(where, s, backbone[:, c]) for c in range(3)], axis=-1)


def _floats(values: Sequence[float]) -> list[float]:
    return [float(v) for v in np.asarray(values, float).ravel()]


def _xyz(v: Sequence[float]) -> Message:
    x, y, z = (float(c) for c in v)
    return {"x": x, "y": y, "z": z}


def _quaternion(q: np.ndarray | Sequence[float]) -> Message:
    """A Quaternion of (x, y, z, w) or of a (3, 3) rotation matrix."""
    q = np.asarray(q, float)
    x, y, z, w = (float(c) for c in (Rotation.from_matrix(q).as_quat() if q.shape == (3, 3) else q))
    return {"x": x, "y": y, "z": z, "w": w}


def _colour(c: Sequence[float]) -> Message:
    r, g, b, a = (float(v) for v in c)
    return {"r": r, "g": g, "b": b, "a": a}
