"""A saved run as a ROS 2 recording: MCAP (``flexopt export RUN_DIR --mcap FILE``) and a rosbag2
folder (``--rosbag2 DIR``), with the topics of :data:`TOPICS`.

Each control step k of the run (a row of ``trajectory.npz``) gives one message on each per-step
topic, stamped (header and log time) with the run's time ``t[k]`` (s, the end of the step); the
scene goes out whole at step 0 and again at each step where it changes (a zone given or lifted,
a snapshot of the controller's mixture). Messages are written in time order, at one step in the
order of :data:`TOPICS`. The MCAP file holds ros2msg schemas (each type's definition with its
dependencies, from rosbags' ROS 2 Humble type store) and CDR messages, serialized by
mcap-ros2-support's writer; the rosbag2 folder (rosbag2 format 8, sqlite3 storage) is written by
rosbags, which serializes the same content by its own CDR code. Both say what run they hold
(:func:`run_metadata`): the MCAP file in a metadata record "flexopt", the rosbag2 folder in its
``custom_data``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import ConfigError
from . import markers

JOINT_STATE, POSE, MARKERS, TF = ("sensor_msgs/msg/JointState", "geometry_msgs/msg/PoseStamped",
                                  "visualization_msgs/msg/MarkerArray", "tf2_msgs/msg/TFMessage")
#: topic: (ROS 2 type, what it carries).
TOPICS = {
    "/flexopt/joint_states": (JOINT_STATE, "the configuration q after each step (rad, m), in q's order "
                                           "under flexopt's coordinate names (flexopt.ros.markers.joint_names)"),
    "/flexopt/tip": (POSE, "the tip: the recorded position (m), the orientation of the model's backbone "
                           "frame at the tip (z: the tangent)"),
    "/flexopt/tip_reference": (POSE, "the surgeon's tip reference (m; identity orientation)"),
    "/tf": (TF, "the backbone frames module1_base ... moduleM_base and tip in the trocar frame"),
    "/flexopt/body_markers": (MARKERS, "the recorded body: cylinders of the body's radius along its backbone"),
    "/flexopt/scene_markers": (MARKERS, "organs, the zones in force, the trocar port and the explored space "
                                        "(the controller's mixture, 1-sigma ellipsoids)"),
}


@dataclass(frozen=True)
class Message:
    """One message of a recording: its topic, its time (s) and its content (a dict)."""

    topic: str
    time: float
    content: dict[str, Any]

    @property
    def type(self) -> str:
        return TOPICS[self.topic][0]

    @property
    def nanoseconds(self) -> int:
        """The log time (ns): the header stamp's."""
        s = markers.stamp(self.time)
        return s["sec"] * 1_000_000_000 + s["nanosec"]


def run_messages(run: Any) -> Iterator[Message]:
    """The messages of a saved run (``flexopt.viz.run.RunData``, from ``load_run``), in time order."""
    from ..robot import Robot

    a, robot = run.arrays, Robot(run.spec)
    names = markers.joint_names(robot.layout)
    scenes = _scene_changes(run)
    for k, t in enumerate(float(x) for x in a["t"]):
        q = a["q"][k]
        frames = [robot.frame(q, float(s)) for s in range(robot.n_modules + 1)]
        # one conversion of the step's matrices to quaternions (scipy's costs ~0.1 ms a call)
        rotations = Rotation.from_matrix(np.stack([r for r, _ in frames])).as_quat()
        yield Message("/flexopt/joint_states", t, markers.joint_state(t, names, q))
        yield Message("/flexopt/tip", t, markers.pose_stamped(t, a["tip"][k], rotations[-1]))
        yield Message("/flexopt/tip_reference", t, markers.pose_stamped(t, a["tip_ref"][k]))
        yield Message("/tf", t, markers.body_frames(t, rotations, [p for _, p in frames]))
        yield Message("/flexopt/body_markers", t, markers.body_markers(
            t, a["backbone"][k], a["backbone_s"][k], a["module_lengths"][k], float(a["radius"])))
        if k in scenes:
            in_force = [s.zone for s in run.zones if s.from_step <= k and (s.until_step is None or k < s.until_step)]
            yield Message("/flexopt/scene_markers", t, markers.scene_markers(
                t, run.obstacles, in_force, float(a["radius"]), scenes[k]))


def run_metadata(run: Any) -> dict[str, str]:
    """What a recording says of its run (an MCAP metadata record "flexopt", a rosbag2's
    custom_data): problem, controller, robot (the model, JSON) and joint_names (comma-separated)."""
    from ..robot import Robot

    names = markers.joint_names(Robot(run.spec).layout)
    return {"problem": str(run.metrics.get("problem", run.path.name)), "controller": str(run.metrics.get("controller", "")),
            "robot": json.dumps(run.spec.to_dict()), "joint_names": ",".join(names)}


def write_mcap(messages: Iterator[Message], path: str | Path, metadata: dict[str, str] | None = None) -> int:
    """Write ``messages`` to the MCAP file ``path`` (replaced if it exists), with a metadata
    record "flexopt" of ``metadata``; the number written."""
    from mcap_ros2.writer import Writer

    from .serialize import msgdef

    path = Path(path)
    count = 0
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        f = open(path, "wb")
    except OSError as exc:
        raise ConfigError(f"--mcap {path}: cannot write it ({exc.strerror}); name a file in a writable folder") from None
    with f:
        writer = Writer(f)
        schemas = {name: writer.register_msgdef(name, msgdef(name)) for name, _ in TOPICS.values()}
        for count, m in enumerate(messages, 1):
            writer.write_message(m.topic, schemas[m.type], m.content, log_time=m.nanoseconds,
                                 publish_time=m.nanoseconds, sequence=count)
        if metadata:
            writer.add_metadata("flexopt", metadata)
        writer.finish()
    return count


def write_rosbag2(messages: Iterator[Message], folder: str | Path, metadata: dict[str, str] | None = None) -> int:
    """Write ``messages`` into the new rosbag2 folder ``folder`` (ConfigError if it exists, as
    ``ros2 bag record`` refuses one), ``metadata`` as its custom_data; the number written."""
    from rosbags.rosbag2 import Writer

    from .serialize import cdr, typestore

    folder = _new_folder(folder)
    count = 0
    writer = Writer(folder, version=8)
    try:
        writer.open()
    except OSError as exc:
        raise ConfigError(f"--rosbag2 {folder}: cannot create it ({exc.strerror}); name a folder in a writable one") from None
    for key, value in (metadata or {}).items():
        writer.set_custom_data(key, value)
    try:
        connections = {topic: writer.add_connection(topic, name, typestore=typestore())
                       for topic, (name, _) in TOPICS.items()}
        for count, m in enumerate(messages, 1):
            writer.write(connections[m.topic], m.nanoseconds, cdr(m.type, m.content))
    finally:  # metadata.yaml, with what was written
        writer.close()
    return count


def export(run_dir: str | Path, mcap: str | Path | None = None, rosbag2: str | Path | None = None) -> dict[str, int]:
    """Write the run in ``run_dir`` as an MCAP file and/or a rosbag2 folder; {path: messages}.
    ConfigError when the folder is not a run or the extra is missing."""
    from ..viz.run import load_run

    try:
        import mcap_ros2.writer  # noqa: F401
        import rosbags  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"export --mcap/--rosbag2 needs {exc.name}: pip install 'flexopt[ros]'") from None
    run = load_run(run_dir)
    if rosbag2 is not None:  # refused before any file is written
        _new_folder(rosbag2)
    out, metadata = {}, run_metadata(run)
    if mcap is not None:
        out[str(mcap)] = write_mcap(run_messages(run), mcap, metadata)
    if rosbag2 is not None:
        out[str(rosbag2)] = write_rosbag2(run_messages(run), rosbag2, metadata)
    return out


def _new_folder(folder: str | Path) -> Path:
    folder = Path(folder)
    if folder.exists():
        raise ConfigError(f"--rosbag2 {folder}: exists already; remove it or name a new folder")
    return folder


def _scene_changes(run: Any) -> dict[int, tuple[np.ndarray, np.ndarray] | None]:
    """{step: the explored space then (means, covariances) or None} of each step whose scene
    differs from the step before's: step 0, a zone's first and last step, the step after which a
    snapshot of the mixture was taken (snapshots count steps taken: n taken is step n - 1)."""
    steps = len(run.arrays["t"])
    history = run.mixture_history
    changes = {0} | {s.from_step for s in run.zones} | {s.until_step for s in run.zones if s.until_step is not None}
    changes |= {max(n - 1, 0) for n, _ in history}
    out = {}
    for k in sorted(c for c in changes if 0 <= c < steps):
        taken = [m for n, m in history if n <= k + 1]
        out[k] = (taken[-1]["gmm_means"], taken[-1]["gmm_covariances"]) if taken else None
    return out

