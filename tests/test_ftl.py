"""The follow-the-leader deviation (flexopt.sim.ftl): against a brute-force computation on a
small run, and on bodies whose deviation is known by construction."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flexopt.cli.summary import summary
from flexopt.sim import simulate
from flexopt.sim.ftl import ftl_deviation
from flexopt.sim.metrics import write_run
from flexopt.sim.problem import problem_from_dict

from scenes import short_scene


def brute_force(backbone: np.ndarray, backbone_s: np.ndarray, k: int) -> float:
    """Step k's deviation by the definition, one body point and one piece of the traced path at
    a time: the trocar at distance 0, then the tip of every step up to k."""
    trace = [(0.0, np.zeros(3))] + [(float(backbone_s[j, -1]), backbone[j, -1]) for j in range(k + 1)]
    worst = 0.0
    for s, p in zip(backbone_s[k], backbone[k]):
        if not s > 0:
            continue
        nearest = math.inf
        for (sa, a), (sb, b) in zip(trace[:-1], trace[1:]):
            if not min(sa, sb) <= s <= max(sa, sb):
                continue
            if sa == sb:  # the whole piece lies at distance s: its nearest point
                u = float(np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-300), 0.0, 1.0))
            else:
                u = (s - sa) / (sb - sa)
            nearest = min(nearest, float(np.linalg.norm(p - (a + u * (b - a)))))
        assert math.isfinite(nearest), f"step {k}: no traced point at {s} m"
        worst = max(worst, nearest)
    return worst


def test_a_run_records_the_deviation_the_definition_gives(tmp_path):
    # in, explore, random motions, a cut and out again through the port: the tip's distance from
    # the trocar goes back and forth, so the traced path holds some distances several times
    problem = problem_from_dict(short_scene("ftl", 0.05, (0.6, 0.6, 0.6, 0.4), 2), "ftl.yaml")
    record = simulate(problem, "qp")
    a = record.arrays
    dev = a["ftl_deviation"]
    assert dev.shape == a["t"].shape and np.all(np.isfinite(dev)) and np.all(dev >= 0)
    for k in range(0, len(dev), 3):
        assert dev[k] == pytest.approx(brute_force(a["backbone"], a["backbone_s"], k), abs=1e-12), k
    outside = ~np.any(a["backbone_s"] > 0, axis=1)
    assert outside.any() and np.all(dev[outside] == 0)  # before the tip enters, after the body left
    assert dev.max() > 1e-4  # the body does leave the path somewhere: the check could fail
    metrics = write_run(record, tmp_path)
    np.testing.assert_array_equal(np.load(tmp_path / "trajectory.npz")["ftl_deviation"], dev)
    saved = json.loads((tmp_path / "metrics.json").read_text())["ftl_deviation"]
    assert saved == metrics["ftl_deviation"] == {"median": float(np.median(dev)), "max": float(dev.max())}
    line = next(x for x in summary(metrics).splitlines() if "ftl deviation" in x)
    assert f"median {1e3 * np.median(dev):.1f} mm, max {1e3 * dev.max():.1f} mm" in line


def body_along(path: np.ndarray, s_path: np.ndarray, s_body: np.ndarray) -> np.ndarray:
    """Body points at distances ``s_body`` on the polyline ``path`` parametrised by ``s_path``."""
    return np.column_stack([np.interp(s_body, s_path, path[:, i]) for i in range(3)])


def test_a_body_on_the_traced_path_deviates_nothing_and_an_offset_body_by_the_offset():
    # the tip in along z for 10 steps, then sideways in x: an L-shaped traced path
    steps = 20
    tips = np.array([[0, 0, 0.01 * (k + 1)] if k < 10 else [0.01 * (k - 9), 0, 0.1] for k in range(steps)])
    s_tip = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(np.vstack([np.zeros(3), tips]), axis=0), axis=1))])[1:]
    trace, s_trace = np.vstack([np.zeros(3), tips]), np.concatenate([[0.0], s_tip])
    n = 8
    backbone_s = s_tip[:, None] + np.linspace(-0.05, 0.0, n)[None, :]  # some samples outside
    backbone = np.array([body_along(trace, s_trace, s) for s in backbone_s])
    np.testing.assert_allclose(ftl_deviation(backbone, backbone_s), 0.0, atol=1e-15)
    # every body point inside, but the tip's, moved 3 mm across the path (y is across both legs)
    shifted = backbone.copy()
    shifted[:, :-1, 1] += np.where(backbone_s[:, :-1] > 0, 0.003, 0.0)
    dev = ftl_deviation(shifted, backbone_s)
    assert dev[0] == pytest.approx(0.003) and np.allclose(dev, 0.003)


def test_a_path_that_passes_a_depth_several_times_counts_the_nearest_pass():
    # the tip in along z to 40 mm, back out to 20 mm along the same line, then in again along a
    # line that leans 10 mm over in x by 50 mm
    tips = np.array([[0, 0, 0.04], [0, 0, 0.02], [0.01, 0, 0.05]])
    s_tip = np.array([0.04, 0.02, 0.05])
    # the first steps: a body point on the axis; the last: one 1 mm off the axis at s = 0.03
    backbone = np.array([[[0, 0, 0.01], tips[0]], [[0, 0, 0.01], tips[1]], [[-0.001, 0, 0.03], tips[2]]])
    backbone_s = np.array([[0.01, s_tip[0]], [0.01, s_tip[1]], [0.03, s_tip[2]]])
    dev = ftl_deviation(backbone, backbone_s)
    # at s = 0.03 the path holds (0, 0, 0.03) twice (in, then out) and (0.0033, 0, 0.03) on the
    # way in again, the latest: the nearest, 1 mm away, counts
    np.testing.assert_allclose(dev, [0.0, 0.0, 0.001], atol=1e-15)
    assert brute_force(backbone, backbone_s, 2) == pytest.approx(0.001)
    backbone_s[:2] -= 0.05  # the first two steps outside the patient: nothing past the trocar
    assert np.array_equal(ftl_deviation(backbone, backbone_s)[:2], [0.0, 0.0])
