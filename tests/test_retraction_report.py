"""The reporting side of the retraction: the trocar error only while the body is inside,
the retraction's figures in metrics.json and the run summary, the Monte Carlo of retractions with
Wilson intervals, and the retraction figures."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import binomtest

from flexopt.cli import _summary
from flexopt.robot import load_spec
from flexopt.sim import problem_from_dict, simulate
from flexopt.sim.metrics import figures, retraction_figures, write_run
from flexopt.sim.montecarlo import format_retraction, format_summary, montecarlo, wilson
from flexopt.sim.scenegen import corridor_scene, random_scene
from flexopt.outputs import RUN
from flexopt.viz import load_run, plot_run
from flexopt.viz.plot import PORT, RETRACTION
from flexopt.viz.retraction import PORT_SIZE, port_figure, retraction_figure, tip_tangents
from flexopt.viz.scene import SCENE_SIZE

from scenes import short_scene

REST, TOP = 0.03, 0.045  # module length limits of the synthetic arrays, m


def synthetic(tip_s: list[float], trocar: list[float], lengths: np.ndarray | None = None,
              bending: np.ndarray | None = None, relaxed: list[int] | None = None) -> dict[str, np.ndarray]:
    """The arrays ``figures`` reads, for T steps of a 2-module body: the tip's distance from the
    trocar ``tip_s`` (m), the trocar error (m), module lengths (T, 2) m and bending (T, 2) rad."""
    T = len(tip_s)
    s = np.asarray(tip_s, float)
    return {
        "backbone_s": np.stack([s - 0.1, s - 0.05, s], axis=1), "trocar_error": np.asarray(trocar, float),
        "clearance": np.full(T, 0.01), "module_lengths": np.full((T, 2), 0.035) if lengths is None else lengths,
        "bending": np.zeros((T, 2)) if bending is None else bending,
        "tip": np.zeros((T, 3)), "tip_ref": np.zeros((T, 3)), "step_time": np.full(T, 1e-3),
        "limit_request": np.zeros(T, bool), "tip_scaled": np.zeros(T, bool), "tube_slack": np.zeros(T),
        "trocar_relaxed": np.zeros(T, bool) if relaxed is None else np.asarray(relaxed, bool),
        "model_error": np.zeros(T), "status": np.full(T, "optimal"),
    }


# the body enters, goes out at step 4 (tip at -1 mm) and its shaft's line then swings 174 mm off
# the port (a carrier arm's trocar error once nothing crosses it)
TIP_S = [-0.01, 0.02, 0.03, 0.01, -0.001, -0.02]
TROCAR = [0.5, 0.001, 0.004, 0.002, 0.174, 0.3]


def test_trocar_error_counts_only_while_the_body_is_inside():
    a = synthetic(TIP_S, TROCAR)
    every = np.ones(len(TIP_S), bool)
    assert figures(a, REST, TOP, every)["trocar_error_max"] == 0.004
    assert figures(a, REST, TOP, np.arange(6) >= 3)["trocar_error_max"] == 0.002  # step 3 alone is inside
    assert figures(a, REST, TOP, np.arange(6) >= 4)["trocar_error_max"] is None   # never inside
    a["backbone_s"][2, -1] = 0.0  # at the port exactly: out
    assert figures(a, REST, TOP, every)["trocar_error_max"] == 0.002


def test_retraction_figures_from_the_arrays():
    lengths = np.array([[0.035, 0.04], [0.036, 0.04], [0.038, 0.045], [0.035, 0.045 - 2e-6],
                        [REST + 5e-7, 0.04], [0.035, 0.04]])
    bending = np.array([[0.1, 0.0], [0.2, 0.0], [0.3, 0.0], [0.3, 0.5], [0.3, 0.0], [0.3, 0.0]])
    a = synthetic(TIP_S, TROCAR, lengths, bending, relaxed=[0, 0, 1, 1, 0, 0])
    rows = np.arange(6) >= 1
    r = retraction_figures(a, REST, TOP, rows)
    assert r["steps"] == 5 and r["trocar_relaxed_steps"] == 2
    assert r["trocar_error_max"] == 0.004
    # steps 2 (0.045 = the limit) and 4 (within 1e-6 of L0); step 3 is 2e-6 short of the limit
    assert r["length_limit_steps"] == 2 and r["length_limit_fraction"] == pytest.approx(0.4)
    # over steps 1..5, by hand: module 1 at step 4, 0.035 - 2 (L0 + 5e-7) + 0.035
    assert r["max_length_second_difference"] == pytest.approx(0.01 - 1e-6, rel=1e-9)
    assert r["max_bending_second_difference"] == pytest.approx(1.0)  # 0 - 2 * 0.5 + 0 on module 2
    assert "tip_direction_error_max" not in r
    a["tip_direction_error"] = np.array([9.0, 0.01, np.nan, 0.03, 0.02, 0.0])
    assert retraction_figures(a, REST, TOP, rows)["tip_direction_error_max"] == 0.03
    short = retraction_figures(a, REST, TOP, np.arange(6) >= 4)
    assert short["max_length_second_difference"] is None and short["trocar_error_max"] is None


TINY = short_scene("tiny-retraction", 0.09, (1.0, 0.6, 0.6, 0.4), 2)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return write_run(simulate(problem_from_dict(TINY), "qp"), out), out


def test_metrics_json_carries_the_retraction_figures(tiny_run):
    metrics, out = tiny_run
    saved = json.loads((out / "metrics.json").read_text())
    rt, phase = saved["retraction"], saved["phases"]["4-retract"]
    assert rt["done"] and {"success", "min_clearance", "duration"} <= set(rt)
    assert rt["steps"] == phase["steps"] > 0
    assert rt["trocar_relaxed_steps"] == phase["trocar_relaxed_steps"]
    assert rt["trocar_error_max"] == phase["trocar_error_max"] is not None
    assert rt["length_limit_fraction"] == rt["length_limit_steps"] / rt["steps"]
    assert rt["max_length_second_difference"] >= 0 and rt["max_bending_second_difference"] >= 0
    for ph in saved["phases"].values():  # every phase of this run has the body inside
        assert ph["trocar_error_max"] is not None
    summary = _summary(metrics)
    assert "while inside" in summary and f"{rt['steps']} steps, trocar relaxed" in summary
    assert "largest second difference: module lengths" in summary


def test_every_generated_scene_can_end_with_a_retraction():
    spec = load_spec("stiff-flop-2")
    for make in (random_scene, corridor_scene):
        plain, retract = make(spec, 3), make(spec, 3, retract=0.03)
        assert retract.tip_path[:-1] == plain.tip_path and retract.obstacles == plain.obstacles
        assert retract.tip_path[-1].kind == "retract" and retract.tip_path[-1].speed == 0.03


def test_wilson_interval_known_values_and_scipy():
    assert wilson(0, 100) == (0.0, pytest.approx(0.037, abs=5e-4))
    assert wilson(50, 100) == (pytest.approx(0.404, abs=5e-4), pytest.approx(0.596, abs=5e-4))
    for k, n in [(0, 1), (1, 1), (0, 100), (50, 100), (3, 17), (99, 100), (100, 100)]:
        ci = binomtest(k, n).proportion_ci(method="wilson")
        np.testing.assert_allclose(wilson(k, n), (ci.low, ci.high), atol=1e-8)


@pytest.mark.slow
def test_montecarlo_of_retractions_reports_rates_within_their_intervals():
    result = montecarlo(["stiff-flop-2"], ["qp"], trials=2, jobs=1, progress=False, retract=0.04)
    assert result["retract_speed"] == 0.04 and len(result["runs"]) == 2
    for run in result["runs"]:
        assert {"done", "success", "trocar_relaxed_steps", "trocar_error_max"} <= set(run["retraction"])
    rt = result["summary"][0]["retraction"]
    for key in ("done", "success"):
        lo, hi = rt[f"{key}_ci"]
        assert rt[key] == sum(r["retraction"][key] for r in result["runs"])
        assert lo <= rt[f"{key}_rate"] <= hi and (lo, hi) == wilson(rt[key], 2)
    assert rt["trocar_relaxed_steps"] == sum(r["retraction"]["trocar_relaxed_steps"] for r in result["runs"])
    assert rt["trocar_error_max"] == max(r["retraction"]["trocar_error_max"] for r in result["runs"])
    assert "retraction done [95 % CI]" in format_retraction(result)
    assert "runs colliding" in format_summary(result)


def test_montecarlo_refuses_a_speed_not_above_zero(tmp_path):
    from flexopt.cli import main

    assert main(["montecarlo", "--retract", "--retract-speed", "0", "--trials", "1", "--robots", "stiff-flop-2",
                 "--out", str(tmp_path / "mc")]) == 2
    assert not (tmp_path / "mc").exists()


def test_tip_tangents_are_the_last_segments_direction():
    backbone = np.array([[[0, 0, 0], [0, 0, 1.0], [0, 0, 3.0]], [[0, 0, 0], [1.0, 0, 0], [1.0, 2.0, 0]]])
    np.testing.assert_allclose(tip_tangents(backbone), [[0, 0, 1.0], [0, 1.0, 0]])


def test_retraction_figures_show_the_port_and_the_tip_direction(tiny_run, tmp_path):
    from test_viz import assert_picture

    _, out = tiny_run
    written = {p.name for p in plot_run(out, tmp_path, html=False)}
    assert {RETRACTION, PORT} <= written and PORT in RUN
    assert_picture(tmp_path / RETRACTION, SCENE_SIZE)
    assert_picture(tmp_path / PORT, PORT_SIZE)
    run = load_run(out)
    rows = np.flatnonzero(run.arrays["phase"] == run.retract_phase)
    fig = retraction_figure(run)
    ax = fig.axes[0]
    assert any(h.get_label().startswith("tip direction") for h in fig.legends[0].legend_handles)
    assert len(ax.collections) > 0  # the quiver among them
    top, bottom = port_figure(run).axes
    error = top.lines[0].get_ydata()
    inside = run.arrays["backbone_s"][rows, -1] > 0
    assert np.isnan(error[~inside]).all() and np.isfinite(error[inside]).all()
    np.testing.assert_allclose(error[inside], 1e3 * run.arrays["trocar_error"][rows][inside])
    np.testing.assert_allclose(bottom.lines[0].get_ydata(), 1e3 * run.arrays["backbone_s"][rows, -1])
    assert not inside[-1]  # the run ended with the body out: the last error is not drawn
