"""flexopt node with flexopt robot-sim over DDS (loopback): in lockstep the run is flexopt run's;
a node killed in mid-run and restarted from its checkpoint resumes exactly; in real time a robot
whose commands stop holds its pose and says link_lost; the latency benchmark writes its JSON."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections import Counter

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from flexopt.ros.node_checkpoint import NODE_CHECKPOINT
from flexopt.sim import load_problem, simulate

from ros_loop import ROOT, domain, env, short_insertion, start, stop, wait_for

pytestmark = pytest.mark.slow


def _steps_in(checkpoint) -> int:
    try:
        return json.loads(str(np.load(checkpoint)["meta"]))["steps"]
    except (OSError, KeyError, ValueError, EOFError):
        return 0


def _run(tmp_path, problem, dom, *robot_args, node_args=(), kill_at=None):
    """Node and robot-sim on ``problem``; with ``kill_at``: SIGKILL the node at that step and start
    it again. (exit status of robot-sim, its output folder, the node logs)."""
    logs = [tmp_path / "node.log"]
    node = start("node", "stiff-flop-2", "--domain", str(dom), *node_args, log=logs[0])
    wait_for("waiting for /joint_states", logs[0])
    out = tmp_path / "out"
    sim_log = tmp_path / "robot-sim.log"
    robot = start("robot-sim", str(problem), "--domain", str(dom), "--out", str(out), "--timeout", "600", *robot_args,
                  log=sim_log)  # (a cold cache compiles the node's step first)
    try:
        if kill_at is not None:
            checkpoint = tmp_path / "ck" / NODE_CHECKPOINT
            end = time.monotonic() + 300
            while _steps_in(checkpoint) < kill_at and time.monotonic() < end:
                time.sleep(0.05)
            stop(node, signal.SIGKILL)
            logs.append(tmp_path / "node2.log")
            node = start("node", "stiff-flop-2", "--domain", str(dom), *node_args, log=logs[1])
        status = robot.wait(1200)
    finally:
        stop(robot)
        stop(node)
    return status, out, sim_log.read_text(), [log.read_text() for log in logs]


def test_lockstep_reproduces_flexopt_run_on_insertion(tmp_path):
    status, out, text, _ = _run(tmp_path, "insertion", domain(1))
    assert status == 0, text
    wire = json.loads((out / "metrics.json").read_text())
    batch = simulate(load_problem("insertion"))
    assert wire["collision_steps"] == 0
    assert abs(wire["min_clearance"] - float(np.min(batch.arrays["clearance"]))) < 1e-3
    run = np.load(out / "trajectory.npz")
    assert np.allclose(run["q"], batch.arrays["q"], rtol=0, atol=1e-12)  # in fact to the bit
    assert wire["link"]["answered_steps"] == 1700 and wire["link"].get("refused", 0) == 0


def test_a_killed_node_restarts_from_its_checkpoint_and_the_run_is_the_same(tmp_path):
    problem = short_insertion(tmp_path / "short.yaml", 0.1)  # 170 steps
    data = yaml.safe_load(problem.read_text())  # a zone given over the wire at 0.5 s, kept by the checkpoint
    data["forbidden"] = [{"type": "sphere", "center": [0.05, 0.0, 0.03], "radius": 0.005, "from": 0.5}]
    problem.write_text(yaml.safe_dump(data))
    status, out, text, logs = _run(tmp_path, problem, domain(2), node_args=("--checkpoint", str(tmp_path / "ck")),
                                   kill_at=60)
    assert status == 0, text
    resumed = int(logs[1].split("at step ")[1].split()[0])
    assert 60 <= resumed < 170
    batch = simulate(load_problem(problem))
    run = np.load(out / "trajectory.npz")
    assert np.array_equal(run["q"], batch.arrays["q"])
    assert list(run["status"]) == list(batch.arrays["status"])
    spans = {k: v for k, v in batch.saved.items() if k.startswith("zone")}
    assert spans and all(np.array_equal(run[k], v) for k, v in spans.items())  # given at the same step and time
    assert "forbid {'type': 'sphere'" in logs[0]


def test_in_real_time_a_robot_without_commands_holds_its_pose_and_says_link_lost(tmp_path):
    problem = short_insertion(tmp_path / "short.yaml", 0.4)  # 680 steps, 6.8 s
    dom = domain(3)
    node_log, sim_log = tmp_path / "node.log", tmp_path / "robot-sim.log"
    node = start("node", "stiff-flop-2", "--domain", str(dom), log=node_log)
    wait_for("waiting for /joint_states", node_log)
    robot = start("robot-sim", str(problem), "--domain", str(dom), "--out", str(tmp_path / "out"), "--realtime",
                  "--deadline", "5", "--record", str(tmp_path / "robot.mcap"), "--timeout", "600", log=sim_log)
    try:
        wait_for("pacing the steps at 0.01 s", sim_log)
        time.sleep(2.5)
        stop(node, signal.SIGKILL)
        assert robot.wait(120) == 0, sim_log.read_text()
    finally:
        stop(robot)
        stop(node)
    run = np.load(tmp_path / "out" / "trajectory.npz")
    statuses = [str(x) for x in run["status"]]
    missed = [x.startswith(("command_late", "link_lost")) for x in statuses]
    last = len(missed) - 1 - missed[::-1].index(False)  # the last step the node answered
    after = statuses[last + 1:]
    assert len(after) > 100  # killed 2.5 s into 6.8 s (a loaded machine may lose periods before too)
    assert all(x.startswith("command_late") for x in after[:5]) and all(x.startswith("link_lost") for x in after[5:])
    assert np.array_equal(run["q"][last + 1:], np.repeat(run["q"][last:last + 1], len(after), axis=0))
    text = sim_log.read_text()
    assert "link_lost: no command for 5 periods" in text and "latency median" in text
    link = json.loads((tmp_path / "out" / "metrics.json").read_text())["link"]
    assert link["link_lost"] == sum(x.startswith("link_lost") for x in statuses)
    assert link["latency_ms"]["median"] > 0
    with open(tmp_path / "robot.mcap", "rb") as fh:  # the robot's recording: each state it sent, each command it took
        counts = Counter(channel.topic for _, channel, _ in make_reader(fh).iter_messages())
    assert counts["/joint_states"] >= len(statuses) and counts["/tip_cmd"] == counts["/joint_states"]
    assert counts["/joint_commands"] >= link["answered_steps"]


def test_the_latency_benchmark_writes_its_json(tmp_path):
    problem = short_insertion(tmp_path / "short.yaml", 0.1)
    out = tmp_path / "latency.json"
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "node_latency.py"), "--problem", str(problem),
                    "--domain", str(domain(6)), "--out", str(out)], check=True, capture_output=True, timeout=900, env=env())
    data = json.loads(out.read_text())
    assert data["command"].startswith("python benchmarks/node_latency.py --problem ")
    assert data["steps"] == 170 and 0 < data["answered_steps"] <= 170
    assert 0 < data["latency_ms"]["median"] <= data["latency_ms"]["p99"] <= data["latency_ms"]["max"]
    assert {"nproc", "load_average_before"} <= data["machine"].keys()
