"""Figures of saved runs: every PNG exists at its pixel size and is not blank, the GIF
moves, the HTML view is self-contained and renders in headless Chromium, compare draws the
controllers side by side, and the CLI wires it all."""
from __future__ import annotations

import json

import copy
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from flexopt.cli import main
from flexopt.control import ControllerSettings
from flexopt.control.controllers import make_controller
from flexopt.errors import ConfigError
from flexopt.sim import problem_from_dict, simulate
from flexopt.sim.compare import compare, run_dir_name
from flexopt.sim.metrics import write_run
from flexopt.viz import load_run, plot_comparison, plot_run
from flexopt.viz.animation import GIF_SIZE, write_gif
from flexopt.viz.comparison import COMPARE_CLEARANCE, COMPARE_LENGTHS, COMPARE_SCENE, LEGEND_WIDTH, PANEL_HEIGHT, PANEL_WIDTH
from flexopt.viz.plot import ANIMATION, CLEARANCE, HISTORY, LENGTHS, PORT, PRESSURES, REACH, RETRACTION, SCENE, VIDEO, VIEW
from flexopt.viz.scene import SCENE_SIZE
from flexopt.viz.series import CLEARANCE_SIZE, LENGTHS_SIZE
from flexopt.viz.shape import learned_shape
from flexopt.viz import animation
from flexopt.viz.history import LEGEND_WIDTH as HISTORY_LEGEND, PANEL_HEIGHT as HISTORY_HEIGHT
from flexopt.viz.history import PANEL_WIDTH as HISTORY_WIDTH, history_snapshots
from flexopt.learning import initial_model
from flexopt.robot import Robot
from flexopt.sim import Simulation
from flexopt.sim.export import csv_columns

HISTORY_PANEL = (HISTORY_WIDTH, HISTORY_HEIGHT, HISTORY_LEGEND)

from scenes import short_scene

# a short scene that enters, explores, moves at random, cuts and retracts (~300 steps, ~2 s)
TINY = short_scene("tiny", 0.09, (1.0, 0.6, 0.6, 0.4), 2)
NO_RETRACT = copy.deepcopy(TINY)
NO_RETRACT["tip_path"] = NO_RETRACT["tip_path"][:2]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    write_run(simulate(problem_from_dict(TINY), "qp"), out)
    return out


@pytest.fixture(scope="module")
def plotted(run_dir, tmp_path_factory) -> Path:
    """The folder of every figure of the run: the PNGs, the HTML view and the animation (5 frames
    at 5 fps, GIF and MP4)."""
    out = tmp_path_factory.mktemp("figures")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(animation, "FRAMES", 5)
        patch.setattr(animation, "FPS", 5)
        written = plot_run(run_dir, out, animate=True)
    assert {ANIMATION, VIDEO} <= {p.name for p in written}
    return out


def assert_picture(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """The image exists, has ``size`` (width, height) px and is not blank: pixel values spread
    and many distinct colours. Returns its RGB pixels."""
    assert path.is_file(), path
    image = Image.open(path)
    if size is not None:
        assert image.size == size, (path.name, image.size)
    rgb = np.asarray(image.convert("RGB"))
    assert rgb.std() > 15, f"{path.name} looks blank (pixel std {rgb.std():.1f})"
    packed = (rgb[..., 0].astype(np.uint32) << 16) | (rgb[..., 1].astype(np.uint32) << 8) | rgb[..., 2]
    colours = len(np.unique(packed))  # one integer per colour (unique rows are 70x slower)
    assert colours > 64, f"{path.name} has only {colours} distinct colours"
    return rgb


@pytest.mark.parametrize("name, size", [(SCENE, SCENE_SIZE), (CLEARANCE, CLEARANCE_SIZE),
                                        (LENGTHS, LENGTHS_SIZE), (RETRACTION, SCENE_SIZE), (HISTORY, None)])
def test_each_figure_exists_at_its_size_and_is_not_blank(plotted, name, size):
    assert_picture(plotted / name, size)


def test_learned_shape_uses_the_last_configuration_before_retraction(run_dir):
    run = load_run(run_dir)
    assert run.spec.name == "stiff-flop-2"  # not a shipped problem: told by modules and radius
    shape = learned_shape(run)
    assert run.arrays["phase"][shape.step] == run.retract_phase - 1
    assert len(shape.curve) > 2 and shape.curve.shape == shape.gmr_mean.shape
    assert len(shape.attractors) >= 1 and np.all(np.isfinite(shape.attractors))
    np.testing.assert_allclose(shape.curve[0], 0.0, atol=1e-9)  # the LQR starts at the trocar


def test_no_retraction_figure_without_a_retract_phase(tmp_path):
    write_run(simulate(problem_from_dict(NO_RETRACT), "ik"), tmp_path / "run")
    written = plot_run(tmp_path / "run", tmp_path / "fig", html=False)
    # stiff-flop-2's chambers: their pressures and the reachable set too
    assert sorted(p.name for p in written) == sorted([SCENE, CLEARANCE, LENGTHS, HISTORY, PRESSURES, REACH])


def test_gif_has_several_frames(run_dir, tmp_path):
    path = write_gif(load_run(run_dir), tmp_path / "a.gif", frames=4, fps=5)
    image = Image.open(path)
    assert image.n_frames == 4 and image.size == GIF_SIZE
    first = np.asarray(image.convert("RGB"))
    image.seek(3)
    assert np.any(first != np.asarray(image.convert("RGB")))  # the body moved
    assert_picture(path)


def test_view_html_is_self_contained(plotted):
    text = (plotted / VIEW).read_text()
    assert "<script src=" not in text  # no CDN: plotly.js is inlined
    assert "plotly" in text.lower() and len(text) > 3_000_000
    assert text.count('"name":"') > 10  # frames of the time slider


def chromium() -> str:
    """The browser, or a skip (with its reason) when it is absent and cannot be installed here
    (not root); as root (CI: .ci/run installs it) its absence is a failure."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        how = "(Debian: apt-get update && apt-get install -y chromium; `make chromium` does it as root, as .ci/run does)"
        if os.geteuid() != 0:
            pytest.skip(f"chromium is not installed and this user cannot install it {how}")
        pytest.fail(f"chromium is not installed: the HTML view test needs it {how}")
    return exe


@pytest.mark.slow
def test_view_html_renders_in_headless_chromium(plotted, tmp_path):
    shot = tmp_path / "shot.png"
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run([chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                        "--disable-quic", "--no-first-run", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
                        f"--screenshot={shot}", "--window-size=900,700", (plotted / VIEW).as_uri()],
                       capture_output=True, timeout=120, check=True)
    rgb = assert_picture(shot, (900, 700))
    # plotly drew the scene: organs (reddish) and mixture ellipsoids (greenish) in the picture
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    assert np.sum((r - g > 40) & (r - b > 40)) > 500, "no organ surface in the screenshot"
    assert np.mean(np.all(rgb > 245, axis=-1)) < 0.9, "the screenshot is mostly white"


def test_compare_keeps_trial_zero_and_draws_the_controllers_side_by_side(tmp_path):
    problem = problem_from_dict(NO_RETRACT)
    result = compare(problem, ["qp", "ik"], trials=1, sweeps={"R": [0.1]}, runs_dir=tmp_path / "runs")
    assert set(result) == {"problem", "trials", "sweeps", "phase", "summary", "runs"}
    labels = [row["label"] for row in result["summary"]]
    assert all((tmp_path / "runs" / run_dir_name(label) / "trajectory.npz").is_file() for label in labels)
    plot_comparison(result, tmp_path / "runs", tmp_path, spec=problem.robot)
    assert_picture(tmp_path / COMPARE_SCENE, (2 * PANEL_WIDTH + LEGEND_WIDTH, PANEL_HEIGHT))
    assert_picture(tmp_path / COMPARE_CLEARANCE)
    assert_picture(tmp_path / COMPARE_LENGTHS)


def test_cli_plot_run_plot_and_compare_no_plot(run_dir, tmp_path):
    assert main(["plot", str(run_dir), "--out", str(tmp_path / "p"), "--no-html"]) == 0
    assert {p.name for p in (tmp_path / "p").iterdir()} == {SCENE, CLEARANCE, LENGTHS, RETRACTION, PORT, HISTORY,
                                                             PRESSURES, REACH}
    problem = tmp_path / "tiny.yaml"
    problem.write_text(yaml.safe_dump(NO_RETRACT))
    assert main(["run", str(problem), "--controller", "ik", "--out", str(tmp_path / "r"), "--plot"]) == 0
    assert (tmp_path / "r" / SCENE).is_file() and (tmp_path / "r" / VIEW).is_file()
    assert main(["compare", str(problem), "--controllers", "ik", "--out", str(tmp_path / "c"), "--no-plot"]) == 0
    assert not list((tmp_path / "c").glob("*.png")) and not (tmp_path / "c" / "runs").exists()
    assert main(["plot", str(tmp_path / "nothing")]) == 2


def test_a_run_carries_its_robot_and_settings(run_dir, tmp_path):
    run = load_run(run_dir)
    assert run.spec.name == "stiff-flop-2"
    assert run.settings == ControllerSettings.from_dict(json.loads((run_dir / "metrics.json").read_text())["settings"])
    assert load_run(run_dir, settings={"R": 0.01}).settings.R == 0.01  # a caller's override wins
    with np.load(run_dir / "trajectory.npz") as data:
        arrays = {k: v for k, v in data.items() if k != "robot"}
    np.savez(tmp_path / "trajectory.npz", **arrays)
    with pytest.raises(ConfigError, match="has no robot"):
        load_run(tmp_path)


def test_the_run_records_the_mixture_history(run_dir):
    run = load_run(run_dir)
    history = run.mixture_history
    steps = [s for s, _ in history]
    a = run.arrays
    ends = [int(np.flatnonzero(a["phase"] == i)[-1]) + 1 for i in range(len(run.phase_names))]
    every = Simulation.HISTORY_EVERY
    assert steps == sorted(set([0] + ends + list(range(every, len(a["t"]) + 1, every))))
    # the first snapshot is Algorithm 2's model from the initial backbone; the last is the final mixture
    robot = Robot(run.spec)
    lam, std = make_controller(run.metrics["controller"], robot, run.settings).resolution()
    first = initial_model(robot, robot.initial_configuration(), lam=lam, sigma_hat=std ** 2 * np.eye(4))
    np.testing.assert_array_equal(history[0][1]["gmm_means"], first.means)
    for key in ("gmm_priors", "gmm_means", "gmm_covariances"):
        np.testing.assert_array_equal(history[-1][1][key], a[key])
    sizes = [len(m["gmm_priors"]) for _, m in history]
    assert sizes == sorted(sizes) and sizes[-1] > sizes[0]  # DP-means only adds components
    picked = history_snapshots(run)
    assert picked[0] == 0 and steps[picked[-1]] <= run.shape_step() + 1 and len(picked) <= 4


def test_history_figure_has_one_panel_per_snapshot(plotted, run_dir):
    n = len(history_snapshots(load_run(run_dir)))
    assert n >= 3
    assert_picture(plotted / HISTORY, (HISTORY_PANEL[0] * n + HISTORY_PANEL[2], HISTORY_PANEL[1]))


def test_animate_writes_gif_and_mp4(plotted, run_dir, tmp_path, monkeypatch, capsys):
    pytest.importorskip("imageio_ffmpeg")
    import imageio_ffmpeg

    video = plotted / VIDEO
    assert video.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert frames == 5 and seconds == pytest.approx(1.0)
    assert Image.open(plotted / ANIMATION).n_frames == 5
    # without an encoder: the GIF only, and one line saying why
    monkeypatch.setattr(animation, "FRAMES", 5)
    monkeypatch.setattr(animation, "FPS", 5)
    monkeypatch.setattr(animation, "ffmpeg_exe", lambda: None)
    written = plot_run(run_dir, tmp_path / "no-mp4", html=False, animate=True)
    assert ANIMATION in {p.name for p in written} and VIDEO not in {p.name for p in written}
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"flexopt: {VIDEO} skipped: no MP4 encoder (pip install imageio-ffmpeg)"]


def test_export_csv_has_the_documented_columns_and_one_row_per_step(run_dir, tmp_path):
    import csv

    out = tmp_path / "table.csv"
    assert main(["export", str(run_dir), "--csv", "--out", str(out)]) == 0
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header == csv_columns(2)
    with np.load(run_dir / "trajectory.npz") as data:
        a = {k: data[k] for k in data.files}
    assert len(body) == len(a["t"])
    col = {name: [r[i] for r in body] for i, name in enumerate(header)}
    # the numbers read back are the saved floats, exactly; empty where a point is still outside
    np.testing.assert_array_equal(np.array(col["t"], float), a["t"])
    np.testing.assert_array_equal(np.array(col["q_L2"], float), a["q"][:, 8])
    np.testing.assert_array_equal(np.array(col["tip_z"], float), a["tip"][:, 2])
    base = np.array([float(x) if x else np.nan for x in col["clearance_base"]])
    np.testing.assert_array_equal(base, a["point_clearance"][:, 0])
    assert "" in col["clearance_base"] and np.isnan(a["point_clearance"][0, 0])
    assert col["phase_name"][0] == "0-to" and col["status"][0] == str(a["status"][0])
    assert set(col["limit_request"]) <= {"0", "1"}
    assert main(["export", str(run_dir)]) == 2
    assert main(["export", str(tmp_path / "nothing"), "--csv"]) == 2


def test_what_a_reader_stumbled_on(run_dir):
    from matplotlib.colors import to_rgb

    from flexopt.viz.comparison import compare_clearance_figure
    from flexopt.viz.html import view_figure
    from flexopt.viz.scene import scene_figure
    from flexopt.viz.series import CONTACT_STYLE, clearance_figure

    run = load_run(run_dir)
    # compare: no run drawn in the red of the limits, the contact line neutral and in the legend
    fig = compare_clearance_figure({"a": run, "b": run, "c": run, "d": run})
    data = [line for ax in fig.axes for line in ax.get_lines() if len(line.get_xdata()) > 2]
    assert len({line.get_color() for line in data}) == 4
    for line in data:
        r, g, b = to_rgb(line.get_color())
        assert not (r > 0.7 and g < 0.3 and b < 0.3), line.get_color()
    zeros = [line for ax in fig.axes for line in ax.get_lines() if np.all(np.asarray(line.get_ydata()) == 0)]
    assert zeros and all(to_rgb(z.get_color()) == to_rgb(CONTACT_STYLE["color"]) for z in zeros)
    assert "contact (0 mm)" in [t.get_text() for t in fig.legends[0].get_texts()]
    # late curves say when their point enters the patient
    labels = [t.get_text() for t in clearance_figure(run).legends[0].get_texts()]
    pc = run.arrays["point_clearance"]
    assert np.isnan(pc[:, 0]).all()
    assert "base point (sigma = 0), never inside" in labels  # the short run's base stays outside
    entered = np.flatnonzero(np.isfinite(pc[:, 1]))[0]
    assert entered > 0 and f"middle point (sigma = 1), inside from t = {run.arrays['t'][entered]:.2f} s" in labels
    # outside components explained; a handful of ticks per 3D axis
    fig = scene_figure(run)
    assert any("outside the patient (z < 0)" in t.get_text() for t in fig.legends[0].get_texts())
    ax = fig.axes[0]
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        lo, hi = sorted(axis.get_view_interval())
        assert 2 <= sum(lo <= t <= hi for t in axis.get_majorticklocs()) <= 8
    # the HTML view: axes ranges hold every drawn point, aspect from the data, camera backed off
    view = view_figure(run)
    scene = view.layout.scene
    assert scene.aspectmode == "data"
    pts = np.vstack([np.column_stack([np.ravel(c) for c in (t.x, t.y, t.z)]) for t in view.data if t.x is not None])
    for axis, column in zip((scene.xaxis, scene.yaxis, scene.zaxis), pts.T):
        assert axis.range[0] <= column.min() and column.max() <= axis.range[1]
    span = np.array([a.range[1] - a.range[0] for a in (scene.xaxis, scene.yaxis, scene.zaxis)])
    eye = np.array([scene.camera.eye.x, scene.camera.eye.y, scene.camera.eye.z])
    assert np.linalg.norm(eye) >= 1.25 * np.sqrt(3) * 0.8 * np.max(span / np.prod(span) ** (1 / 3)) - 1e-9


def test_a_missing_browser_skips_for_a_user_and_fails_for_root(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    with pytest.raises(pytest.skip.Exception, match="cannot install it"):
        chromium()
    monkeypatch.setattr(os, "geteuid", lambda: 0)
    with pytest.raises(pytest.fail.Exception, match="chromium is not installed"):
        chromium()
