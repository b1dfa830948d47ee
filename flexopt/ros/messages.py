"""ROS 2 message types as Cyclone DDS IDL structs, with the names ROS 2 gives them on the wire.

ROS 2's middleware (rmw_cyclonedds, and the other RTPS ones) maps the message type
``pkg/msg/Type`` to the DDS type ``pkg::msg::dds_::Type_`` and serializes it as CDR (XCDR1,
little-endian, 4-byte encapsulation header); a struct here with the same fields in the same order
and that type name is, on the wire, the ROS 2 message. ROS 2 messages are final (not appendable)
types: ``@annotate.final`` keeps XCDR1 without a delimiter header. Field names are ROS 2's, so
that flexopt.ros.markers' dicts fill them as they are (:mod:`flexopt.ros.convert`). The fields
are those of the ROS 2 Humble (and Jazzy) definitions; ``byte`` is an unsigned octet.

Hand-written because no registry package ships them without ROS 2 itself (rclpy's generated
Python types need a ROS 2 installation); rosbags' type store, an independent definition, checks
them in the tests. (No ``from __future__ import annotations``: Cyclone DDS reads the
field types as objects.)
"""
from dataclasses import dataclass

import cyclonedds.idl.annotations as annotate
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float32, float64, int32, sequence, uint8, uint32

# -- builtin_interfaces, std_msgs -------------------------------------------------------------


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    """builtin_interfaces/msg/Time: s and ns since the clock's epoch."""
    sec: int32
    nanosec: uint32


@dataclass
@annotate.final
class Duration(IdlStruct, typename="builtin_interfaces::msg::dds_::Duration_"):
    """builtin_interfaces/msg/Duration."""
    sec: int32
    nanosec: uint32


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    """std_msgs/msg/Header."""
    stamp: Time
    frame_id: str


@dataclass
@annotate.final
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    """std_msgs/msg/String."""
    data: str


@dataclass
@annotate.final
class ColorRGBA(IdlStruct, typename="std_msgs::msg::dds_::ColorRGBA_"):
    """std_msgs/msg/ColorRGBA, each in [0, 1]."""
    r: float32
    g: float32
    b: float32
    a: float32

# -- geometry_msgs ----------------------------------------------------------------------------


@dataclass
@annotate.final
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    """geometry_msgs/msg/Vector3."""
    x: float64
    y: float64
    z: float64


@dataclass
@annotate.final
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    """geometry_msgs/msg/Point, m."""
    x: float64
    y: float64
    z: float64


@dataclass
@annotate.final
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    """geometry_msgs/msg/Quaternion (x, y, z, w)."""
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
@annotate.final
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    """geometry_msgs/msg/Pose."""
    position: Point
    orientation: Quaternion


@dataclass
@annotate.final
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    """geometry_msgs/msg/PoseStamped."""
    header: Header
    pose: Pose


@dataclass
@annotate.final
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    """geometry_msgs/msg/Twist: linear (m/s) and angular (rad/s) velocity."""
    linear: Vector3
    angular: Vector3


@dataclass
@annotate.final
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    """geometry_msgs/msg/TwistStamped."""
    header: Header
    twist: Twist

# -- sensor_msgs ------------------------------------------------------------------------------


@dataclass
@annotate.final
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    """sensor_msgs/msg/JointState: names, positions (rad or m), velocities (per s), efforts."""
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
@annotate.final
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    """sensor_msgs/msg/CompressedImage (a Marker's texture; left empty)."""
    header: Header
    format: str
    data: sequence[uint8]

# -- visualization_msgs -----------------------------------------------------------------------


@dataclass
@annotate.final
class UVCoordinate(IdlStruct, typename="visualization_msgs::msg::dds_::UVCoordinate_"):
    """visualization_msgs/msg/UVCoordinate."""
    u: float32
    v: float32


@dataclass
@annotate.final
class MeshFile(IdlStruct, typename="visualization_msgs::msg::dds_::MeshFile_"):
    """visualization_msgs/msg/MeshFile."""
    filename: str
    data: sequence[uint8]


@dataclass
@annotate.final
class Marker(IdlStruct, typename="visualization_msgs::msg::dds_::Marker_"):
    """visualization_msgs/msg/Marker (RViz's shapes)."""
    header: Header
    ns: str
    id: int32
    type: int32
    action: int32
    pose: Pose
    scale: Vector3
    color: ColorRGBA
    lifetime: Duration
    frame_locked: bool
    points: sequence[Point]
    colors: sequence[ColorRGBA]
    texture_resource: str
    texture: CompressedImage
    uv_coordinates: sequence[UVCoordinate]
    text: str
    mesh_resource: str
    mesh_file: MeshFile
    mesh_use_embedded_materials: bool


@dataclass
@annotate.final
class MarkerArray(IdlStruct, typename="visualization_msgs::msg::dds_::MarkerArray_"):
    """visualization_msgs/msg/MarkerArray."""
    markers: sequence[Marker]

# -- diagnostic_msgs --------------------------------------------------------------------------


@dataclass
@annotate.final
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    """diagnostic_msgs/msg/KeyValue."""
    key: str
    value: str


@dataclass
@annotate.final
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    """diagnostic_msgs/msg/DiagnosticStatus: level OK 0, WARN 1, ERROR 2, STALE 3."""
    level: uint8
    name: str
    message: str
    hardware_id: str
    values: sequence[KeyValue]


@dataclass
@annotate.final
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    """diagnostic_msgs/msg/DiagnosticArray."""
    header: Header
    status: sequence[DiagnosticStatus]


#: The ROS 2 name (``pkg/msg/Type``) of each struct, as rosbags, MCAP schemas and ``ros2 topic`` give it.
ROS_NAMES: dict[type, str] = {cls: cls.__idl_typename__.replace("::dds_::", "::").replace("::", "/").rstrip("_")
                              for cls in (Time, Duration, Header, String, ColorRGBA, Vector3, Point, Quaternion,
                                          Pose, PoseStamped, Twist, TwistStamped, JointState, CompressedImage,
                                          UVCoordinate, MeshFile, Marker, MarkerArray, KeyValue, DiagnosticStatus,
                                          DiagnosticArray)}
