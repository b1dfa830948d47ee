"""The browser console: its loop without a browser (the target moves the tip, reset, the
controller switch, finite readouts), its meshes, its command line, and (slow) the page in
headless Chromium with WebGL, a button that moves the robot, checked on the server."""
from __future__ import annotations

import os
import shutil
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from flexopt.cli import main
from flexopt.console import ConsoleLoop
from flexopt.console.panel import readouts
from flexopt.console.scene import body_mesh, grid_mesh, merged
from flexopt.console.server import free_port
from flexopt.errors import ConfigError
from flexopt.sim import load_problem
from flexopt.viz.meshes import ellipsoid


#: A scene with an organ and a forbidden zone (from t = 0) off the tip's way.
ZONED = {"name": "zoned", "robot": "stiff-flop-2", "dt": 0.01,
         "obstacles": [{"type": "ellipsoid", "center": [0.05, 0.0, 0.12], "semi_axes": [0.02, 0.03, 0.03],
                        "rotation": [0.0, 0.0, 0.0]}],
         "tip_path": [{"to": [0.0, 0.0, 0.05], "duration": 2.0}],
         "forbidden": [{"type": "sphere", "center": [-0.06, 0.0, 0.05], "radius": 0.01}]}


@pytest.fixture(scope="module")
def loop():
    return ConsoleLoop(load_problem("insertion"))


def steps(loop: ConsoleLoop, n: int) -> None:
    for _ in range(n):
        loop.step()


def test_the_target_drives_the_tip_and_the_readouts_stay_finite(loop):
    loop.reset()
    start = loop.state()
    assert start.status == "at rest" and start.steps == 0
    np.testing.assert_allclose(start.target, [0.0, 0.0, 0.05])  # insertion's first target
    steps(loop, 300)  # 3 s: the reference covers the 50 mm at 20 mm/s
    inside = loop.state()
    assert np.linalg.norm(inside.tip - inside.target) < 2e-3
    loop.set_target([0.02, 0.0, 0.07])
    steps(loop, 200)
    moved = loop.state()
    assert np.linalg.norm(moved.tip - [0.02, 0.0, 0.07]) < 3e-3
    assert np.isfinite(moved.clearance) and moved.clearance > 0  # the body is inside, clear of the organs
    for m in moved.modules:
        assert m.min_length - 1e-9 <= m.length <= m.max_length + 1e-9
        assert 0.0 <= m.bending <= m.max_bending
    assert any(m.bending > 0.05 for m in moved.modules)  # reaching sideways bends the body
    assert len(moved.means) >= 1 and moved.covariances.shape == (len(moved.means), 4, 4)
    assert all(np.all(np.isfinite(a)) for a in (moved.tip, moved.backbone, moved.reference))
    assert len(loop.sim.rows["t"]) <= 2  # a console runs without end: it keeps no record


def test_a_target_not_a_finite_point_is_ignored(loop):
    loop.reset()
    before = loop.target.copy()
    loop.set_target([np.nan, 0.0, 0.1])
    loop.set_target([0.0, 0.1])
    np.testing.assert_array_equal(loop.target, before)


def test_reset_returns_to_the_rest_pose(loop):
    loop.reset()
    rest = loop.state()
    loop.set_target([0.01, 0.0, 0.04])
    steps(loop, 50)
    assert np.linalg.norm(loop.state().tip - rest.tip) > 5e-3
    loop.reset()
    again = loop.state()
    assert again.steps == 0 and again.t == 0.0 and not again.playing
    np.testing.assert_allclose(again.tip, rest.tip, atol=1e-12)
    np.testing.assert_allclose(again.target, rest.target)
    np.testing.assert_allclose(again.backbone, rest.backbone, atol=1e-12)


def test_the_controller_switch_runs_the_new_one_from_rest(loop):
    loop.reset()
    steps(loop, 30)
    loop.set_controller("pinv")
    state = loop.state()
    assert state.controller == "pinv" and state.steps == 0 and type(loop.sim.ctrl).__name__ == "PinvController"
    steps(loop, 100)
    assert loop.state().tip[2] > 0.01  # pinv drives the tip in too
    with pytest.raises(ConfigError, match="unknown controller 'nope'"):
        loop.set_controller("nope")
    loop.set_controller("qp")
    assert loop.state().controller == "qp"


def test_run_forever_steps_while_playing_and_stops(loop):
    loop.reset()
    stop, seen = threading.Event(), []

    def on_step():
        seen.append(loop.state().steps)
        if len(seen) == 5:
            stop.set()

    loop.play()
    worker = threading.Thread(target=loop.run_forever, args=(stop, on_step))
    worker.start()
    worker.join(timeout=60)
    assert not worker.is_alive() and seen == [1, 2, 3, 4, 5]
    loop.pause()
    assert not loop.playing


def test_readouts_give_each_module_against_its_limits(loop):
    loop.reset()
    text = readouts(loop.state())
    assert "body outside" in text  # at rest the body is outside: no clearance yet
    robot = loop.sim.robot
    L, lo, hi = (x * 1e3 for x in (robot.nominal_length, robot.rest_length, robot.max_length))
    assert f"| 1 | {L:.1f} | {lo:.1f}-{hi:.1f} | 0.0 | {np.degrees(robot.max_bending):.0f} |" in text
    assert "| 2 |" in text and "| 3 |" not in text
    steps(loop, 200)
    assert " mm" in readouts(loop.state()).split("**clearance** ")[1].split("\n")[0]


def test_on_a_model_with_chambers_the_readouts_give_them_against_their_range():
    from flexopt.sim.problem import problem_from_dict

    chambers = ConsoleLoop(problem_from_dict({**ZONED, "robot": "stiff-flop-2", "forbidden": []}))
    steps(chambers, 100)
    state = chambers.state()
    spec = chambers.sim.robot.actuation
    for m in state.modules:
        shortest, longest = spec.length_range(chambers.sim.robot.rest_length)
        assert m.actuator_range == (shortest, longest)
        assert shortest - 1e-9 <= m.actuators[0] <= m.actuators[1] <= longest + 1e-9
    text = readouts(state)
    assert "actuators (mm) | range (mm) |" in text
    assert f"{shortest * 1e3:.1f}-{longest * 1e3:.1f} |" in text.splitlines()[-1]


def test_meshes_keep_their_faces_while_the_body_moves(loop):
    v, f = grid_mesh(*ellipsoid(np.zeros(3), np.eye(3), n=8))
    assert v.shape == (8 * 5, 3) and f.shape == (2 * 7 * 4, 3) and f.max() < len(v)
    both_v, both_f = merged([(v, f), (v + 1, f)])
    assert len(both_v) == 2 * len(v) and both_f.max() == 2 * len(v) - 1
    loop.reset()
    rest = body_mesh(loop.state(), loop.sim.robot.radius)
    steps(loop, 150)  # 30 mm in at 20 mm/s
    inside = body_mesh(loop.state(), loop.sim.robot.radius)
    assert rest[0].shape == inside[0].shape and np.array_equal(rest[1], inside[1])
    assert inside[0][:, 2].max() > 0.025  # the tube follows the body in


def test_the_served_console_draws_zones_and_moves_the_handle_with_the_target():
    """The viser side without a browser: the scene's nodes, the handle and the typed target."""
    from flexopt.console.server import Console
    from flexopt.sim.problem import problem_from_dict

    with Console(problem_from_dict(ZONED), free_port()) as console:
        loop = console.loop
        assert "/zones" not in console.scene._nodes  # given to the controller at the first step
        loop.step()
        console.redraw()
        assert "/zones" in console.scene._nodes and "/explored" in console.scene._nodes
        assert len(loop.state().zones) == 1
        console.set_target([0.01, 0.0, 0.04])
        np.testing.assert_allclose(loop.target, [0.01, 0.0, 0.04])
        np.testing.assert_allclose(console.scene.handle.position, [0.01, 0.0, 0.04])
        np.testing.assert_allclose(console.panel.target.value, [10.0, 0.0, 40.0])
        console.panel.target.value = (0.0, 5.0, 30.0)  # typed in the field, in mm
        np.testing.assert_allclose(loop.target, [0.0, 0.005, 0.03])
        np.testing.assert_allclose(console.scene.handle.position, [0.0, 0.005, 0.03])
        zone = loop.forbid_at_target(0.004)
        assert zone.radius == 0.004 and len(loop.state().zones) == 2
        loop.lift_zones()
        console.redraw()
        assert loop.state().zones == () and "/zones" not in console.scene._nodes
        loop.set_controller("pinv")
        with pytest.raises(ConfigError, match="'pinv' takes no forbidden zones"):
            loop.forbid_at_target(0.004)


def test_console_cli_refuses_a_taken_port_in_one_line(capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["console", "insertion", "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"--port {port}: 127.0.0.1:{port} is in use" in err and "choose another port" in err


@pytest.mark.parametrize("argv, message", [
    (["--port", "70000"], "--port must be within 1-65535"),
    (["--controller", "nope"], "--controller: unknown controller 'nope'"),
    (["--set", "nokey=1"], "nokey"),
])
def test_console_cli_refuses_bad_flags_in_one_line(capsys, argv, message):
    assert main(["console", "insertion", "--port", str(free_port()), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err


def test_console_cli_refuses_a_missing_problem(capsys, tmp_path):
    assert main(["console", str(tmp_path / "none.yaml"), "--port", str(free_port())]) == 2
    assert "none.yaml" in capsys.readouterr().err


def test_console_has_help(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["console", "--help"])
    assert exit.value.code == 0
    out = capsys.readouterr().out
    assert "--port" in out and "--controller" in out and "127.0.0.1" in out


def browser_ready() -> None:
    """Skip where chromium or chromedriver is absent and cannot be installed (not root); as
    root (CI: .ci/run runs `make chromium`) their absence is a failure."""
    missing = [exe for exe in ("chromium", "chromedriver") if shutil.which(exe) is None]
    if missing:
        how = "(Debian: apt-get install -y chromium chromium-driver; `make chromium` does it as root, as .ci/run does)"
        if os.geteuid() != 0:
            pytest.skip(f"{', '.join(missing)} not installed and this user cannot install it {how}")
        pytest.fail(f"{', '.join(missing)} not installed: the console's browser test needs it {how}")


def pixel(camera, point) -> tuple[float, float]:
    """Where ``point`` (3,) m is on a viser client's view, in px from its top left: the client's
    camera (its pose in the world, OpenCV axes: x right, y down, z ahead; vertical fov)."""
    from scipy.spatial.transform import Rotation

    w, x, y, z = camera.wxyz
    seen = Rotation.from_quat([x, y, z, w]).as_matrix().T @ (np.asarray(point) - camera.position)
    focal = camera.image_height / 2 / np.tan(camera.fov / 2)
    return camera.image_width / 2 + focal * seen[0] / seen[2], camera.image_height / 2 + focal * seen[1] / seen[2]


@pytest.mark.slow
def test_the_console_renders_in_headless_chromium_and_its_handle_field_and_buttons_work(tmp_path):
    browser_ready()
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    from flexopt.console.browser import chromium, wait_for_view
    from flexopt.console.server import Console

    with Console(load_problem("insertion"), free_port()) as console:
        driver = chromium(tmp_path / "profile")
        try:
            driver.set_page_load_timeout(30)
            driver.get(console.url)
            view = wait_for_view(driver, timeout=60)
            assert view["webgl"] and view["coloured"] > 0.02, view  # the 3-D view drew the scene
            shown = driver.find_element(By.TAG_NAME, "body").text
            assert "WebGL unavailable" not in shown and "Play" in shown  # viser's warning, its GUI
            assert console.server.get_clients()  # the page connected over the websocket
            rest = console.loop.state()
            assert rest.steps == 0 and not rest.playing
            # drag the handle's z arrow (into the patient) 50 px down the screen, as a person would
            camera = next(iter(console.server.get_clients().values())).camera
            canvas = max(driver.find_elements(By.TAG_NAME, "canvas"), key=lambda e: e.size["width"] * e.size["height"])
            arrow = rest.target + [0.0, 0.0, 0.5 * 5 * console.loop.sim.robot.radius]  # half way along it
            x, y = pixel(camera, arrow)
            ActionChains(driver).move_to_element_with_offset(canvas, int(x - canvas.size["width"] / 2),
                                                             int(y - canvas.size["height"] / 2)) \
                .click_and_hold().move_by_offset(0, 25).move_by_offset(0, 25).release().perform()
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and console.loop.target[2] <= rest.target[2] + 5e-3:
                time.sleep(0.2)
            dragged = console.loop.target
            assert dragged[2] > rest.target[2] + 5e-3  # deeper
            np.testing.assert_allclose(dragged[:2], rest.target[:2], atol=1e-9)  # along the arrow only
            np.testing.assert_allclose(console.panel.target.value, dragged * 1e3, atol=0.01)  # the field follows
            # the target typed in the page (mm) reaches the loop and the handle
            field = "//*[normalize-space(text())='Tip target (mm)']/ancestor::*[.//input][1]//input"
            depth = driver.find_elements(By.XPATH, field)[2]
            depth.send_keys(Keys.CONTROL, "a")
            depth.send_keys("35", Keys.ENTER)
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and console.loop.target[2] != 0.035:
                time.sleep(0.2)
            np.testing.assert_allclose(console.loop.target, [0.0, 0.0, 0.035])
            np.testing.assert_allclose(console.scene.handle.position, [0.0, 0.0, 0.035])
            driver.find_element(By.XPATH, "//button[normalize-space()='Play']").click()
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and np.linalg.norm(console.loop.state().tip - rest.tip) < 0.02:
                time.sleep(0.2)
            moved = console.loop.state()
            assert moved.playing and moved.steps > 0
            assert np.linalg.norm(moved.tip - rest.tip) >= 0.02  # the robot went in toward the target
            assert abs(moved.tip[0]) < 2e-3 and abs(moved.tip[1]) < 2e-3  # along the port's axis, as asked
            driver.find_element(By.XPATH, "//button[normalize-space()='Reset']").click()
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and console.loop.state().steps != 0:
                time.sleep(0.2)
            back = console.loop.state()
            assert back.steps == 0 and not back.playing
            np.testing.assert_allclose(back.tip, rest.tip, atol=1e-12)
        finally:
            driver.quit()


@pytest.mark.slow
def test_the_console_command_serves_the_page_and_stops_on_sigterm():
    """The command as a person runs it: what it waits for, the URL, the page, a clean stop."""
    import signal
    import subprocess
    import sys
    import urllib.request

    port = free_port()
    flexopt = Path(sys.executable).with_name("flexopt")
    proc = subprocess.Popen([str(flexopt), "console", "insertion", "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        lines = []
        reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
        reader.start()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not any(line.startswith("flexopt console: http") for line in lines):
            time.sleep(0.2)
        assert lines and lines[0].startswith("building the qp controller of insertion"), lines
        assert any(line.startswith(f"flexopt console: http://127.0.0.1:{port} (ready in ") for line in lines), lines
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=30) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
        reader.join(timeout=10)
        assert "flexopt console: stopped\n" in lines
    finally:
        if proc.poll() is None:
            proc.kill()


def test_a_failing_step_pauses_the_loop_and_says_why(loop, monkeypatch):
    loop.reset()
    stop = threading.Event()

    def broken():
        stop.set()
        raise ConfigError("the step failed here")

    monkeypatch.setattr(loop, "step", broken)
    loop.play()
    worker = threading.Thread(target=loop.run_forever, args=(stop,))
    worker.start()
    worker.join(timeout=30)
    assert not worker.is_alive() and not loop.playing and loop.error == "the step failed here"
    assert "**error:** the step failed here" in readouts(loop.state(), loop.error)
    loop.play()
    assert loop.error == ""
    loop.pause()


@pytest.mark.slow
def test_the_docs_screenshot_command_writes_the_picture(tmp_path):
    """examples/console_screenshot.py, which makes docs/img/console.png, into a scratch file."""
    import subprocess
    import sys

    from matplotlib.image import imread

    from flexopt.console.browser import coloured_share

    browser_ready()
    shot = tmp_path / "console.png"
    script = Path(__file__).resolve().parents[1] / "examples" / "console_screenshot.py"
    done = subprocess.run([sys.executable, str(script), "--out", str(shot)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    pixels = imread(shot)[..., :3]
    assert pixels.shape[1] == 1280  # the script's window width
    assert coloured_share(pixels) > 0.05  # the scene and the panel, not a blank page
