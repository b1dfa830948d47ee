"""Random scenes and the Monte Carlo summary."""
from __future__ import annotations

import json

import numpy as np
import pytest

import flexopt
from flexopt.robot import load_spec
from flexopt.sim.geometry import ClearanceModel
from flexopt.sim.montecarlo import format_retraction, format_summary, mean_ci, montecarlo, wilson
from flexopt.sim.scenegen import PATH_MARGIN, random_scene
from flexopt.sim.surgeon import segment_path


@pytest.mark.parametrize("robot", flexopt.available_models())
def test_random_scenes_are_seeded_and_leave_a_corridor(robot):
    spec = load_spec(robot)
    for seed in list(range(5)) + [119]:  # 119: a random motion grazed an organ before PATH_MARGIN
        a, b = random_scene(spec, seed), random_scene(spec, seed)
        assert a == b
        clearance = ClearanceModel(a.obstacles, spec.radius)
        point = np.zeros(3)
        for i, segment in enumerate(a.tip_path):  # sampled 5x finer than the generator does
            trace = segment_path(segment, point, clearance, "t", f"tip_path[{i}]")
            samples = np.array([trace(t) for t in np.linspace(0.0, segment.duration, 1000)])
            assert clearance.points(samples).min() >= 0.9 * PATH_MARGIN * spec.radius, (seed, i)
            point = samples[-1]
        assert all(not o.contains(np.zeros(3), margin=spec.radius) for o in a.obstacles)
    assert random_scene(spec, 0).obstacles != random_scene(spec, 1).obstacles


def test_mean_ci_contains_the_mean():
    ci = mean_ci([1.0, 2.0, 3.0, None, float("inf")])
    assert ci["mean"] == 2.0 and ci["low"] < 2.0 < ci["high"]


def test_montecarlo_summarises_every_controller():
    result = montecarlo(["stiff-flop-2"], ["ik"], trials=1, jobs=1, progress=False)
    assert [s["controller"] for s in result["summary"]] == ["ik"]
    assert len(result["runs"]) == 1 and result["runs"][0]["steps"] > 0
    assert "runs colliding" in format_summary(result)
    # without retract: no retraction figures anywhere
    assert "retract_speed" not in result and "retraction" not in result["summary"][0]
    assert "retraction" not in result["runs"][0] and format_retraction(result) == ""


def test_montecarlo_command_writes_its_files(tmp_path):
    from flexopt.cli import main

    out = tmp_path / "mc"
    assert main(["montecarlo", "--trials", "1", "--robots", "surgical-4", "--controllers", "ik",
                 "--jobs", "1", "--out", str(out)]) == 0
    result = json.loads((out / "montecarlo.json").read_text())
    assert result["summary"][0]["robot"] == "surgical-4"
    assert (out / "montecarlo.md").read_text().startswith("# Monte Carlo")
    assert main(["montecarlo", "--robots", "nope"]) == 2


UNSHIPPED = [
    flexopt.RobotSpec("six-thin", 6, 0.03, 0.008, 0.5, 2.0, 0.25, (-0.3, 0.3), 0.4),
    flexopt.RobotSpec("stiff-3", 3, 0.04, 0.012, 0.3, 1.2, 0.15, (-0.25, 0.25), 0.5),
    flexopt.RobotSpec("long-2", 2, 0.08, 0.015, 1.0, 3.0, 0.5, (-0.4, 0.3), 0.7),
]


@pytest.mark.slow
@pytest.mark.parametrize("spec", UNSHIPPED, ids=lambda s: s.name)
def test_qp_on_robots_and_scenes_not_in_the_repository(spec):
    from flexopt.sim import simulate
    from flexopt.sim.metrics import run_metrics

    m = run_metrics(simulate(random_scene(spec, 0), "qp"))
    assert m["collision_steps"] == 0
    assert m["limit_requests"] == 0
    assert m["tip_error"]["max"] < 1e-3


def test_summary_shows_counts_and_no_negative_zero():
    ci = {"mean": 0.0, "low": -1e-9, "high": 1e-9}
    result = {"summary": [{"robot": "r", "controller": "qp", "trials": 200, "collision_probability": 0.005,
                           "collision_probability_ci": wilson(1, 200), "collision_fraction": ci,
                           "min_clearance": {"mean": 0.005, "low": 0.004, "high": 0.006},
                           "limit_requests": ci}]}
    text = format_summary(result)
    assert "1/200 = 0.5 % [0.1, 2.8]" in text
    assert "-0" not in text
