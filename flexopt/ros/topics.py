"""The ROS 2 topics of ``flexopt node`` and ``flexopt robot-sim``: names, types and who sends.

Every topic has ROS 2's default QoS (reliable, volatile, keep last 10; flexopt.ros.bus). Stamps
are the robot's clock (``flexopt robot-sim``: the simulated time in lockstep, the wall clock with
--realtime), in ``header.stamp``; the node's command and status carry the stamp of the measured
state they answer.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import messages as msg


@dataclass(frozen=True)
class TopicSpec:
    """A ROS 2 topic: ``name`` (``/joint_states``), message class, who publishes it, what it carries."""

    name: str
    cls: type
    publisher: str
    carries: str


TIP_COMMAND = TopicSpec("/tip_cmd", msg.TwistStamped, "robot (surgeon)",
                        "the tip's velocity command, m/s (twist.linear) in the trocar frame")
MEASURED_STATE = TopicSpec("/joint_states", msg.JointState, "robot",
                           "the measured configuration q in flexopt's order (position; rad and m)")
COMMANDED_STATE = TopicSpec("/joint_commands", msg.JointState, "node",
                            "the command: position q + dq and velocity dq / dt, stamped with the state it answers")
MARKERS = TopicSpec("/flexopt/markers", msg.MarkerArray, "node",
                    "the body's modules as cylinders and the zones in force, for RViz")
STATUS = TopicSpec("/diagnostics", msg.DiagnosticArray, "node",
                   "the step's status and figures (key/value), and the node's counts of refused messages")
REQUEST = TopicSpec("/flexopt/request", msg.String, "anyone",
                    "JSON requests: forbid or allow a zone, hello, model (flexopt.ros.requests)")
REPLY = TopicSpec("/flexopt/reply", msg.String, "node", "JSON replies to the requests, by their id")

ALL = (TIP_COMMAND, MEASURED_STATE, COMMANDED_STATE, MARKERS, STATUS, REQUEST, REPLY)
