"""Scenes, surgeon, geometry, the run files and the CLI."""
from __future__ import annotations

import json
from pathlib import Path

import coal
import numpy as np
import pytest
import yaml

import flexopt
from flexopt.sim import load_problem, problem_from_dict, simulate
from flexopt.sim.compare import compare, format_table
from flexopt.sim.geometry import ClearanceModel, Obstacle, _distance, _z_to, point_distance
from flexopt.sim.metrics import run_metrics, write_run
from flexopt.sim.surgeon import random_targets, segment_path

from scenes import short_scene

#: every scene in problems/ (the corridors, the hooks and the deep ones, on the arm too): what the
#: docs' "no collision on any shipped scene but the hooks" is checked on
EVERY_SCENE = sorted((Path(__file__).parents[1] / "problems").glob("*.yaml"))

SMALL = short_scene("small", 0.04, (0.6, 0.6, 0.6, 0.4), 2)


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(dt=-1), "dt must be > 0, got -1"),
    (lambda d: d.pop("obstacles"), "obstacles is missing"),
    (lambda d: d.update(colour=1), "colour: unknown key; known: "),
    (lambda d: d["tip_path"][0].update({"a\nb": 1}), "tip_path[0].'a\\nb': unknown key"),  # one line
    (lambda d: d.update(controller={"x\ny": 1}), "'x\\ny': unknown key"),
    (lambda d: d["obstacles"].append({"type": "cube"}), "obstacles[1].type must be ellipsoid or sphere, got 'cube'"),
    (lambda d: d["obstacles"].append({"type": "sphere", "center": [0, 0, 0.01], "radius": 0.02}),
     "obstacles[1] covers the trocar (the origin lies within one body radius of it): move its center or make "
     "it smaller"),
    (lambda d: d["tip_path"].insert(0, {"to": [0.06, 0.0, 0.08], "duration": 1.0}),
     "tip_path[0].to [0.06, 0.0, 0.08] lies inside obstacles[0]: unreachable tip target; move it out of the organ"),
    (lambda d: d["tip_path"].insert(0, {"to": [0, 0, 0.05], "duration": 1e9}),
     "tip_path[0].duration 1e+09 s is more than 10000000 steps of dt = 0.02 s: shorten it or split the segment"),
    (lambda d: d["tip_path"].insert(0, {"random": {"count": 3, "radius": 0.09}, "duration": 1.0}),
     "tip_path[0].random.radius 0.09 m is larger than the free space around its start"),
    (lambda d: d["tip_path"].insert(0, {"explore": {"amplitude": 0.01}, "duration": 1.0}),
     "tip_path[0].explore.cycles is missing"),
    (lambda d: d["tip_path"].insert(0, {"to": [0, 0, 0.05]}), "tip_path[0].duration is missing"),
    # null is "automatic" for a retraction only
    (lambda d: d["tip_path"].insert(0, {"to": [0, 0, 0.05], "duration": None}),
     "tip_path[0].duration must be a number, got None"),
    (lambda d: d["tip_path"].insert(0, {"retract": {}}), "tip_path[0] retract must be the last segment"),
    (lambda d: d["tip_path"][-1]["retract"].update(along="sideways"),
     "retract.along must be one of recorded, learned, got 'sideways'"),
    (lambda d: d.update(robot="no-such"), "robot: unknown robot model 'no-such'"),
    (lambda d: d.update(controller={"R": 0}), "controller: R must be > 0, got 0"),
    (lambda d: d["obstacles"][0].update(radius="big"), "obstacles[0].radius must be a number, got 'big'"),
])
def test_bad_problem_files_name_file_field_value(tmp_path, change, message):
    data = yaml.safe_load(yaml.safe_dump(SMALL))
    change(data)
    path = write(tmp_path, data)
    with pytest.raises(flexopt.ConfigError) as err:
        load_problem(path)
    assert str(err.value).startswith(f"{path}: "), str(err.value)
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_coal_clearance_matches_closed_form_for_spheres():
    sphere = Obstacle((0.1, 0.0, 0.05), (0.02, 0.02, 0.02))
    model = ClearanceModel((sphere,), 0.01)
    # a segment along z at x = 0: the nearest point is (0, 0, 0.05), 0.1 from the centre
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1]])
    assert model.segments(pts)[0] == pytest.approx(0.1 - 0.02 - 0.01, abs=1e-9)
    assert model.minimum(pts) == pytest.approx(0.07, abs=1e-9)
    # penetration depths come from coal's EPA: exact near contact, which is what a collision is
    assert point_distance(sphere, np.array([0.095, 0.0, 0.05])) == pytest.approx(-0.015, abs=1e-5)
    grazing = np.array([[0.075, 0.0, 0.0], [0.075, 0.0, 0.1]])
    assert model.minimum(grazing) == pytest.approx(-0.005, abs=1e-8)  # 5 mm into the organ


def test_branch_and_bound_minimum_equals_all_pairs():
    problem = load_problem("pelvis")
    model = ClearanceModel(problem.obstacles, 0.006)
    rng = np.random.default_rng(0)
    for _ in range(100):
        pts = np.cumsum(rng.normal(0, 0.004, (30, 3)), axis=0) + rng.uniform([-0.02, -0.03, 0.05],
                                                                           [0.1, 0.03, 0.2])
        assert model.minimum(pts) == pytest.approx(model.segments(pts).min(), abs=1e-12)


def _elongated_organs(rng) -> tuple[Obstacle, ...]:
    # long, thin, turned ellipsoids: where a_min / a_max is small the bounds are loosest
    return tuple(Obstacle(tuple(rng.uniform([-0.02, -0.02, 0.04], [0.02, 0.02, 0.08])),
                          tuple(rng.uniform([0.004, 0.008, 0.02], [0.01, 0.02, 0.06])),
                          tuple(rng.uniform(-np.pi, np.pi, 3))) for _ in range(3))


def test_pruned_minimum_equals_every_pair_also_in_penetration():
    rng = np.random.default_rng(1)
    penetrating = []
    for trial in range(60):
        model = ClearanceModel(_elongated_organs(rng), 0.004)
        n = 2 + trial % 39  # every padded length of the bound functions
        pts = np.cumsum(rng.normal(0, 0.003, (n, 3)), axis=0) + rng.uniform([-0.02, -0.02, 0.03],
                                                                           [0.02, 0.02, 0.08])
        if trial == 0:
            pts[1] = model.obstacles[0].center  # where the bounds have no plane to offer
        every_pair = min(_distance(g, t, coal.Capsule(model.radius, float(np.linalg.norm(b - a))),
                                   coal.Transform3s(_z_to(b - a, float(np.linalg.norm(b - a))), (a + b) / 2))
                         for a, b in zip(pts[:-1], pts[1:]) for g, t in model._objects)
        penetrating.append(every_pair < 0)
        assert model.minimum(pts) == pytest.approx(every_pair, abs=1e-12)
        assert model.minimum(pts) == pytest.approx(model.segments(pts).min(), abs=1e-12)
    assert 5 < sum(penetrating) < 55  # the draw has both cases


def test_clearance_minimum_is_safe_to_share_between_threads():
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(2)
    model = ClearanceModel(_elongated_organs(rng), 0.004)
    lines = [np.cumsum(rng.normal(0, 0.003, (n, 3)), axis=0) + [0.0, 0.0, 0.05] for n in range(2, 30)]
    alone = [model.minimum(p) for p in lines]
    with ThreadPoolExecutor(4) as pool:
        shared = list(pool.map(lambda _: [model.minimum(p) for p in lines], range(8)))
    assert all(r == alone for r in shared)


def test_surgeon_paths_start_and_end_where_they_should():
    problem = problem_from_dict(SMALL)
    clearance = ClearanceModel(problem.obstacles, problem.robot.radius)
    start = np.array([0.0, 0.0, 0.04])
    to = segment_path(problem.tip_path[0], np.zeros(3), clearance, "s", "w")
    np.testing.assert_allclose(to(0.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(to(0.6), [0.0, 0.0, 0.04], atol=1e-15)
    for seg in problem.tip_path[1:4]:
        path = segment_path(seg, start, clearance, "s", "w")
        np.testing.assert_allclose(path(0.0), start, atol=1e-12)
        np.testing.assert_allclose(path(seg.duration), random_targets(seg, start, clearance, "s", "w")[-1]
                                   if seg.kind == "random" else start, atol=1e-12)


def test_random_targets_are_seeded_and_clear():
    problem = problem_from_dict(SMALL)
    clearance = ClearanceModel(problem.obstacles, problem.robot.radius)
    seg = problem.tip_path[2]
    start = np.array([0.0, 0.0, 0.05])
    a = random_targets(seg, start, clearance, "s", "w")
    b = random_targets(seg, start, clearance, "s", "w")
    np.testing.assert_array_equal(a, b)
    assert np.all(clearance.points(a) >= 0)  # one body radius from every organ
    assert np.all(np.linalg.norm(a[1:] - start, axis=1) <= seg.radius + 1e-12)
    other = problem.with_seed_offset(1).tip_path[2]
    assert not np.allclose(random_targets(other, start, clearance, "s", "w"), a)


@pytest.fixture(scope="module")
def small_run():
    return simulate(problem_from_dict(SMALL), "qp")


def test_run_files_follow_the_contract(small_run, tmp_path):
    metrics = write_run(small_run, tmp_path)
    data = np.load(tmp_path / "trajectory.npz")
    T = len(data["t"])
    robot = flexopt.load_robot("stiff-flop-2")
    assert data["q"].shape == (T, robot.n_dof)
    for key in ("tip", "tip_ref"):
        assert data[key].shape == (T, 3)
    S = data["backbone"].shape[1]
    assert data["backbone"].shape == (T, S, 3) and data["backbone_s"].shape == (T, S)
    np.testing.assert_allclose(data["backbone"][:, -1], data["tip"], atol=1e-15)  # last = tip
    gaps = np.linalg.norm(np.diff(data["backbone"], axis=1), axis=2)
    assert gaps.max() <= robot.radius / 2 + 1e-12
    assert np.all(data["backbone_s"][:, 0] < 0)  # from outside
    assert data["module_lengths"].shape == (T, 2) and data["bending"].shape == (T, 2)
    assert data["phase"].dtype.kind == "i" and list(data["phase_names"]) == [
        "0-to", "1-explore", "2-random", "3-cut", "4-retract"]
    assert float(data["radius"]) == robot.radius
    assert data["gmm_means"].shape[1] == 4 and data["gmm_covariances"].shape[1:] == (4, 4)
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved == json.loads(json.dumps(metrics))
    for key in ("problem", "controller", "steps", "collision_steps", "collision_fraction", "min_clearance",
                "mean_clearance", "limit_requests", "length_ratio", "length_out_of_range_steps",
                "tip_error", "trocar_error_max", "step_time_ms", "retraction", "phases"):
        assert key in saved, key
    assert set(saved["retraction"]) >= {"done", "success", "min_clearance"}
    assert saved["steps"] == T == sum(ph["steps"] for ph in saved["phases"].values())


def test_qp_run_keeps_limits_and_tip(small_run):
    a = small_run.arrays
    assert not a["limit_request"].any()
    assert np.linalg.norm(a["tip"] - a["tip_ref"], axis=1).max() < 1e-3
    assert small_run.retraction["done"]
    assert a["backbone_s"][-1, -1] <= 0  # the tip is out


def test_metrics_count_collisions():
    record = simulate(problem_from_dict(dict(SMALL, tip_path=SMALL["tip_path"][:1])), "ik")
    record.arrays["clearance"][:3] = -0.001
    m = run_metrics(record)
    assert m["collision_steps"] >= 3
    assert m["min_clearance"] == pytest.approx(min(-0.001, np.min(record.arrays["clearance"])))


def test_compare_sweeps_and_tables():
    problem = problem_from_dict(dict(SMALL, tip_path=SMALL["tip_path"][:2]))
    result = compare(problem, ["qp", "ik"], trials=1, sweeps={"R": [1.0, 0.01]})
    labels = [s["label"] for s in result["summary"]]
    assert labels == ["qp R=1.0", "qp R=0.01", "ik R=1.0", "ik R=0.01"]
    assert "collision %" in format_table(result["summary"])
    assert format_table(result["summary"], markdown=True).count("\n") == len(labels) + 1
    phase = compare(problem, ["ik"], trials=1, phase="1-explore")
    whole = compare(problem, ["ik"], trials=1)
    assert phase["summary"][0]["min_clearance"] == whole["runs"][0]["phases"]["1-explore"]["min_clearance"]
    with pytest.raises(flexopt.ConfigError, match="--phase must be one of 0-to, 1-explore"):
        compare(problem, ["ik"], phase="2-random")


#: the hook scenes, where qp's body cuts the corner of the tip's hook and touches the organ
#: (docs/benchmarks.md, "The body around an organ"): a strict expected failure, so the test says so
#: the day qp keeps the body on the hook
CUTS_THE_HOOK = pytest.mark.xfail(raises=AssertionError, strict=True,
                                  reason="qp's body cuts the corner of the hook and touches the organ")


@pytest.mark.parametrize("name", [pytest.param(path.stem, marks=() if path.stem == "insertion" else (
    (pytest.mark.slow, CUTS_THE_HOOK) if path.stem.startswith("hook-") else pytest.mark.slow)) for path in EVERY_SCENE])
def test_qp_is_collision_free_on_every_shipped_scene(name):
    m = run_metrics(simulate(load_problem(name), "qp"))
    assert m["collision_steps"] == 0
    assert m["limit_requests"] == 0
    assert m["tip_error"]["max"] <= 5e-5  # the README's 0.05 mm
    assert 0.9 <= m["length_ratio"]["min"] and m["length_ratio"]["max"] <= 1.15  # measured: [0.95, 1.13]
    if name == "retraction":  # out through the port, the trocar held, no module at a limit
        rt = m["retraction"]
        assert rt["success"] and rt["trocar_relaxed_steps"] == 0 and rt["trocar_error_max"] <= 0.5e-3
        assert rt["length_limit_fraction"] <= 0.01


@pytest.mark.parametrize("name, controller", [("insertion", "pinv"),
                                              pytest.param("obstacle-cutting", "ik", marks=pytest.mark.slow)])
def test_a_body_without_control_collides(name, controller):
    # on insertion the simulator's projection onto the chambers' ranges keeps ik's bends short of
    # the organ (3.5 mm clear); pinv's null-space step still reaches it
    assert run_metrics(simulate(load_problem(name), controller))["collision_steps"] > 0
