"""flexopt export --mcap/--rosbag2, read back by readers that are not flexopt's: mcap with
mcap-ros2-support's decoder (which parses the file's own ros2msg schemas) and rosbags' AnyReader
with its ROS 2 Humble type store."""
from __future__ import annotations

import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from flexopt.cli import main
from flexopt.robot import Robot, RobotSpec
from flexopt.ros.markers import CYLINDER, CYLINDERS_PER_MODULE, DELETEALL, SPHERE
from flexopt.ros.recording import TOPICS
from flexopt.sim import simulate
from flexopt.sim.metrics import write_run
from flexopt.sim.problem import problem_from_dict

from scenes import short_scene

# in and a little exploration (30 steps of 20 ms), a zone given at 0.2 s
SCENE = short_scene("ros", 0.07, (0.4, 0.2, 0.2, 0.2), 1)
SCENE["tip_path"] = SCENE["tip_path"][:2]
SCENE["forbidden"] = [{"type": "sphere", "center": [0.0, 0.04, 0.05], "radius": 0.01, "from": 0.2}]


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> tuple[dict, Path, Path]:
    """The run's arrays, its MCAP file and its rosbag2 folder (written by the command)."""
    root = tmp_path_factory.mktemp("ros")
    write_run(simulate(problem_from_dict(SCENE), "qp"), root / "run")
    mcap, bag = root / "out" / "run.mcap", root / "out" / "bag"
    assert main(["export", str(root / "run"), "--mcap", str(mcap), "--rosbag2", str(bag)]) == 0
    with np.load(root / "run" / "trajectory.npz") as data:
        arrays = {k: data[k] for k in data.files}
    return arrays, mcap, bag


@pytest.fixture(scope="module")
def from_mcap(exported) -> dict[str, list]:
    """{topic: [(schema name, schema encoding, message encoding, log time ns, decoded message)]}."""
    out = defaultdict(list)
    with open(exported[1], "rb") as f:
        for schema, channel, message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            out[channel.topic].append((schema.name, schema.encoding, channel.message_encoding, message.log_time, decoded))
    return out


@pytest.fixture(scope="module")
def from_rosbag2(exported) -> dict[str, list]:
    """{topic: [(type, timestamp ns, deserialized message, raw CDR)]}."""
    out = defaultdict(list)
    with AnyReader([exported[2]], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for connection, timestamp, raw in reader.messages():
            out[connection.topic].append((connection.msgtype, timestamp,
                                          reader.deserialize(raw, connection.msgtype), bytes(raw)))
    return out


def _seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def test_mcap_holds_the_documented_topics_and_types_as_ros2msg_and_cdr(exported, from_mcap):
    steps = len(exported[0]["t"])
    assert set(from_mcap) == set(TOPICS)
    for topic, rows in from_mcap.items():
        assert {r[:3] for r in rows} == {(TOPICS[topic][0], "ros2msg", "cdr")}
        if topic != "/flexopt/scene_markers":
            assert len(rows) == steps, topic
    # the scene at step 0, when the zone is given (step 10) and after each snapshot of the mixture
    assert len(from_mcap["/flexopt/scene_markers"]) == 4


def test_mcap_joint_states_are_the_trajectory_one_per_step_stamped_with_its_time(exported, from_mcap):
    a = exported[0]
    rows = from_mcap["/flexopt/joint_states"]
    positions = np.array([r[4].position for r in rows])
    assert positions.shape == a["q"].shape
    assert np.max(np.abs(positions - a["q"])) <= 1e-12
    stamps = np.array([_seconds(r[4].header.stamp) for r in rows])
    np.testing.assert_allclose(stamps, a["t"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array([r[3] for r in rows]) * 1e-9, a["t"], rtol=0, atol=1e-9)
    assert rows[0][4].name == ["pivot_x", "pivot_y", "insertion", "theta_x1", "theta_y1", "L1",
                               "theta_x2", "theta_y2", "L2"]
    # nothing comes before step 0's message on any topic
    first = min(r[3] for topic in from_mcap.values() for r in topic)
    assert first == rows[0][3]


def test_mcap_tip_frames_and_body_agree_with_the_run(exported, from_mcap):
    a = exported[0]
    robot = Robot(RobotSpec.from_dict(json.loads(str(a["robot"]))))
    k = len(a["t"]) - 1
    tip = from_mcap["/flexopt/tip"][k][4].pose
    np.testing.assert_allclose([tip.position.x, tip.position.y, tip.position.z], a["tip"][k], atol=1e-15)
    ref = from_mcap["/flexopt/tip_reference"][k][4].pose.position
    np.testing.assert_allclose([ref.x, ref.y, ref.z], a["tip_ref"][k], atol=1e-15)
    rotation, _ = robot.frame(a["q"][k], 2.0)
    o = tip.orientation
    np.testing.assert_allclose(Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix(), rotation, atol=1e-12)
    frames = from_mcap["/tf"][k][4].transforms
    assert [f.child_frame_id for f in frames] == ["module1_base", "module2_base", "tip"]
    assert {f.header.frame_id for f in frames} == {"trocar"}
    for sigma, f in enumerate(frames):
        p = f.transform.translation
        np.testing.assert_allclose([p.x, p.y, p.z], robot.point(a["q"][k], float(sigma)), atol=1e-12)
    body = from_mcap["/flexopt/body_markers"][k][4].markers
    assert len(body) == 1 + 2 * CYLINDERS_PER_MODULE
    assert [m.ns for m in body[:2]] == ["shaft", "module1"] and body[-1].ns == "module2"
    assert {m.type for m in body} == {CYLINDER}
    assert {(m.scale.x, m.scale.y) for m in body} == {(2 * float(a["radius"]),) * 2}
    # the last cylinder ends at the recorded tip: its centre plus half its length along its z
    last = body[-1]
    q = last.pose.orientation
    axis = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()[:, 2]
    centre = np.array([last.pose.position.x, last.pose.position.y, last.pose.position.z])
    np.testing.assert_allclose(centre + axis * last.scale.z / 2, a["backbone"][k][-1], atol=1e-12)
    # the modules' cylinders are as long as the modules, to the chords' shortening (< 1 %)
    for m in range(2):
        length = sum(x.scale.z for x in body if x.ns == f"module{m + 1}")
        assert a["module_lengths"][k][m] * 0.99 < length <= a["module_lengths"][k][m] + 1e-12


def test_mcap_scene_shows_the_organ_the_zone_while_it_holds_and_the_explored_space(exported, from_mcap):
    scenes = [r[4] for r in from_mcap["/flexopt/scene_markers"]]
    for scene in scenes:
        assert scene.markers[0].action == DELETEALL
        organs = [m for m in scene.markers if m.ns == "organs"]
        assert len(organs) == 1 and organs[0].type == SPHERE
        np.testing.assert_allclose([organs[0].scale.x, organs[0].scale.y, organs[0].scale.z], 0.04)
        assert len([m for m in scene.markers if m.ns == "trocar"]) == 1
        assert len([m for m in scene.markers if m.ns == "explored"]) >= 1
    zones = [[m for m in s.markers if m.ns == "zones"] for s in scenes]
    assert [len(z) for z in zones] == [0, 1, 1, 1]
    assert _seconds(scenes[1].markers[0].header.stamp) == pytest.approx(exported[0]["t"][10], abs=1e-9)
    assert zones[1][0].pose.position.y == pytest.approx(0.04) and zones[1][0].scale.x == pytest.approx(0.02)


def test_both_files_say_which_run_they_hold(exported):
    with open(exported[1], "rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    custom = yaml.safe_load((exported[2] / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    for said in (records["flexopt"], custom):
        assert said["problem"] == "ros" and said["controller"] == "qp"
        assert json.loads(said["robot"]) == json.loads(str(exported[0]["robot"]))
        assert said["joint_names"].split(",")[:3] == ["pivot_x", "pivot_y", "insertion"]


def test_rosbag2_holds_the_same_messages_read_by_rosbags(exported, from_rosbag2, from_mcap):
    a = exported[0]
    assert {t: rows[0][0] for t, rows in from_rosbag2.items()} == {t: v[0] for t, v in TOPICS.items()}
    rows = from_rosbag2["/flexopt/joint_states"]
    assert len(rows) == len(a["t"])
    positions = np.array([r[2].position for r in rows])
    assert np.max(np.abs(positions - a["q"])) <= 1e-12
    np.testing.assert_allclose([_seconds(r[2].header.stamp) for r in rows], a["t"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array([r[1] for r in rows]) * 1e-9, a["t"], rtol=0, atol=1e-9)
    assert {t: len(r) for t, r in from_rosbag2.items()} == {t: len(r) for t, r in from_mcap.items()}
    # two serializers, one CDR: mcap-ros2-support's (the MCAP file) and rosbags' (the rosbag2)
    with open(exported[1], "rb") as f:
        mcap_raw = defaultdict(list)
        for _, channel, message in make_reader(f).iter_messages():
            mcap_raw[channel.topic].append(message.data)
    for topic, rows in from_rosbag2.items():
        assert [r[3] for r in rows] == mcap_raw[topic], topic


def test_export_refuses_a_bad_run_folder_or_destination_in_one_line(exported, tmp_path, capsys):
    run = exported[1].parent.parent / "run"
    assert main(["export", str(tmp_path / "nothing"), "--mcap", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path / "nothing") in err[0] and "not a run folder" in err[0]
    assert not (tmp_path / "x.mcap").exists()
    # an existing rosbag2 folder is refused before anything is written
    assert main(["export", str(run), "--rosbag2", str(exported[2]), "--mcap", str(tmp_path / "y.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--rosbag2 {exported[2]}" in err[0] and "exists" in err[0]
    assert not (tmp_path / "y.mcap").exists()
    (tmp_path / "file").write_text("")
    assert main(["export", str(run), "--mcap", str(tmp_path / "file" / "z.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--mcap {tmp_path / 'file' / 'z.mcap'}" in err[0]
    assert main(["export", str(run)]) == 2
    assert "--mcap FILE" in capsys.readouterr().err


def test_the_example_reader_reports_the_recording_equal_to_the_run(exported):
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(root / "examples" / "read_recording.py"),
                           str(exported[1].parent.parent / "run"), str(exported[1])],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    steps = len(exported[0]["t"])
    assert f"steps in the run: {steps}; joint states: {steps}" in done.stdout
    assert "max |position - q|: 0\n" in done.stdout
    assert f"{steps:6d}  /flexopt/joint_states (sensor_msgs/msg/JointState)" in done.stdout


def test_export_without_the_ros_extra_says_what_to_install(exported, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mcap_ros2.writer", None)  # as if mcap-ros2-support were not installed
    assert main(["export", str(exported[1].parent.parent / "run"), "--mcap", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mcap_ros2" in err[0] and "pip install 'flexopt[ros]'" in err[0]
    assert not (tmp_path / "x.mcap").exists()
