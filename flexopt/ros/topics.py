"""The ROS 2 topics of ``flexopt node`` and ``flexopt robot-sim``: names and types.

=====================  ====================================  ==========  ==============================================
topic                  type                                  sent by     what it carries
=====================  ====================================  ==========  ==============================================
``/tip_cmd``           ``geometry_msgs/msg/TwistStamped``    robot       the tip's velocity command (twist.linear, m/s,
                                                                         trocar frame)
``/joint_states``      ``sensor_msgs/msg/JointState``        robot       the measured q in flexopt's order (rad, m)
``/joint_commands``    ``sensor_msgs/msg/JointState``        node        position q + dq, velocity dq / dt, stamped with
                                                                         the state it answers
``/flexopt/markers``   ``visualization_msgs/msg/MarkerArray``  node      the body's cylinders, zones, explored space
``/diagnostics``       ``diagnostic_msgs/msg/DiagnosticArray``  node     the step's result and the node's counts
``/flexopt/request``   ``std_msgs/msg/String``               anyone      JSON requests (flexopt.ros.requests)
``/flexopt/reply``     ``std_msgs/msg/String``               node        JSON replies, by the request's id
=====================  ====================================  ==========  ==============================================

Every topic has ROS 2's default QoS (reliable, volatile, keep last 10; flexopt.ros.bus). Stamps
are the robot's clock (``flexopt robot-sim``: the simulated time in lockstep, the wall clock with
--realtime); the node's command and status carry the stamp of the measured state they answer.
"""
from __future__ import annotations

from typing import NamedTuple

from . import messages as msg


class TopicSpec(NamedTuple):
    """A ROS 2 topic: its name (``/joint_states``) and message class."""

    name: str
    cls: type


TIP_COMMAND = TopicSpec("/tip_cmd", msg.TwistStamped)
MEASURED_STATE = TopicSpec("/joint_states", msg.JointState)
COMMANDED_STATE = TopicSpec("/joint_commands", msg.JointState)
MARKERS, STATUS = TopicSpec("/flexopt/markers", msg.MarkerArray), TopicSpec("/diagnostics", msg.DiagnosticArray)
REQUEST, REPLY = TopicSpec("/flexopt/request", msg.String), TopicSpec("/flexopt/reply", msg.String)
