"""Reliability: the learned model survives restarts, bad input is refused in one line,
the controller stays within its hard limits under faults."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import flexopt
import flexopt.control.solvers as qp_module
import flexopt.control.state as state_module
from flexopt.control import ControllerState, controller_from_state, make_controller
from flexopt.control.limits import limit_violation
from flexopt.learning import OnlineGMM, gmr, lqr_track
from flexopt.robot.spec import models_dir
from flexopt.sim import load_problem
from flexopt.sim.checkpoint import read_checkpoint

from scenes import short_scene

DT = 0.01
EVERY = 25

#: A short scene of every segment kind: 792 steps of 20 ms, about 2 s of compute.
SCENE = short_scene("reliability", 0.04, (1.0, 6.0, 6.0, 1.0), 3)


def drive(ctrl, q, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` control steps of random tip velocities (m/s); (final q, every dq)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        result = ctrl.step(q, 0.02 * rng.normal(size=3) + [0, 0, 0.01], DT)
        q = q + result.dq
        out.append(result.dq)
    return q, np.array(out)


# ----------------------------------------------------------------------------- controller state
@pytest.mark.parametrize("name", ["qp", "pinv", "closest", "ik"])
def test_state_round_trip_gives_bit_identical_commands(tmp_path, name):
    robot = flexopt.load_robot("stiff-flop-2")
    ctrl = make_controller(name, robot, {"R": 0.05})
    q, _ = drive(ctrl, robot.initial_configuration(), 60, seed=1)
    path = ctrl.state().save(tmp_path / "state.npz")
    twin = controller_from_state(ControllerState.load(path))
    _, expected = drive(ctrl, q, 30, seed=2)
    _, got = drive(twin, q, 30, seed=2)
    assert np.array_equal(expected, got)
    assert twin.steps == ctrl.steps == 90


def test_restore_refuses_another_controller_or_settings():
    robot = flexopt.load_robot("stiff-flop-2")
    state = make_controller("qp", robot).state()
    with pytest.raises(flexopt.ConfigError, match="controller differs"):
        make_controller("pinv", robot).restore(state)
    with pytest.raises(flexopt.ConfigError, match="settings differs"):
        make_controller("qp", robot, {"R": 0.2}).restore(state)


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    robot = flexopt.load_robot("stiff-flop-2")
    ctrl = make_controller("qp", robot)
    drive(ctrl, robot.initial_configuration(), 5, seed=0)
    path = ctrl.state().save(tmp_path / "state.npz")
    before = path.read_bytes()
    drive(ctrl, robot.initial_configuration(), 5, seed=0)

    def crash_midway(fh, **arrays):  # half an archive on disk, then the process "dies"
        fh.write(b"PK\x03\x04 half-written")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(state_module.np, "savez", crash_midway)
    with pytest.raises(OSError):
        ctrl.state().save(path)
    monkeypatch.undo()
    monkeypatch.setattr(state_module.os, "replace", lambda *a: (_ for _ in ()).throw(OSError(5, "EIO")))
    with pytest.raises(OSError):
        ctrl.state().save(path)
    assert path.read_bytes() == before
    assert ControllerState.load(path).steps == 5
    assert [p.name for p in tmp_path.iterdir()] == ["state.npz"]  # no temporary left behind


def test_damaged_checkpoint_is_refused_in_one_line(tmp_path):
    path = tmp_path / "checkpoint.npz"
    path.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(flexopt.ConfigError, match="is not a complete checkpoint") as err:
        read_checkpoint(path)
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


# ----------------------------------------------------------------------------- kill and resume
def flexopt_run(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "flexopt", "run", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def wait_for_checkpoint(path: Path, proc: subprocess.Popen, steps: int) -> None:
    """Poll until the checkpoint at ``path`` holds at least ``steps`` steps (up to 300 s: a
    loaded machine imports and compiles slowly)."""
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the run ended before it could be interrupted"
        if path.exists() and read_checkpoint(path)[0]["steps"] >= steps:
            return
        time.sleep(0.005)
    raise AssertionError("no checkpoint within 300 s")


def assert_same_run(a: Path, b: Path) -> None:
    """trajectory.npz and metrics.json equal within 1e-12, step times aside."""
    with np.load(a / "trajectory.npz") as ta, np.load(b / "trajectory.npz") as tb:
        assert ta.files == tb.files
        for key in ta.files:
            if key == "step_time":
                continue
            if ta[key].dtype.kind == "f":
                np.testing.assert_allclose(tb[key], ta[key], rtol=0, atol=1e-12, err_msg=key)
            else:
                assert np.array_equal(ta[key], tb[key]), key

    def strip(m):
        return {k: strip(v) for k, v in m.items() if k != "step_time_ms"} if isinstance(m, dict) else m
    assert strip(json.loads((a / "metrics.json").read_text())) == strip(json.loads((b / "metrics.json").read_text()))


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """The scene file and an uninterrupted run of it (through the CLI)."""
    root = tmp_path_factory.mktemp("scene")
    problem = root / "scene.yaml"
    problem.write_text(yaml.safe_dump(SCENE))
    proc = flexopt_run(str(problem), "--out", str(root / "full"), "--checkpoint-every", str(EVERY))
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    return problem, root / "full"


@pytest.mark.slow
def test_sigkill_mid_run_then_resume_equals_uninterrupted(scene, tmp_path):
    problem, full = scene
    out = tmp_path / "killed"
    ckpt = out / "checkpoint.npz"
    proc = flexopt_run(str(problem), "--out", str(out), "--checkpoint-every", str(EVERY))
    wait_for_checkpoint(ckpt, proc, 8 * EVERY)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    meta, data = read_checkpoint(ckpt)  # whole: SIGKILL cannot interrupt the rename
    state = ControllerState.from_arrays(data, prefix="ctrl.")
    steps = meta["steps"]
    # learning lost is at most EVERY steps: the checkpoint is on the EVERY grid and its model
    # holds exactly the steps it records
    assert steps % EVERY == 0 and 8 * EVERY <= steps < 792
    assert state.steps == steps == meta["chunks"][-1][1]
    # each checkpoint wrote only the rows since the previous one (linear cost over a long run)
    assert [c[1] - c[0] for c in meta["chunks"]] == [EVERY] * (steps // EVERY)
    resumed = flexopt_run(str(problem), "--resume", str(out), "--checkpoint-every", str(EVERY))
    stdout, err = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, err
    assert f"at step {steps}" in stdout
    assert_same_run(full, out)


@pytest.mark.slow
def test_sigterm_stops_between_steps_and_resumes(scene, tmp_path):
    problem, full = scene
    out = tmp_path / "stopped"
    ckpt = out / "checkpoint.npz"
    proc = flexopt_run(str(problem), "--out", str(out), "--checkpoint-every", "100")
    wait_for_checkpoint(ckpt, proc, 200)  # the loop runs: the handler is installed
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "continue with --resume" in err and err.count("\n") == 1
    meta, _ = read_checkpoint(ckpt)  # written at the step the signal stopped, off the 100 grid
    assert 200 <= meta["steps"] < 792
    resumed = flexopt_run(str(problem), "--resume", str(out))
    _, err = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, err
    assert_same_run(full, out)


def test_resume_refuses_another_scene_or_controller(tmp_path, capsys):
    from flexopt.cli import main

    short = SCENE | {"name": "reliability-short", "tip_path": SCENE["tip_path"][:1]}  # 50 steps in
    problem, other, full = tmp_path / "scene.yaml", tmp_path / "other.yaml", tmp_path / "full"
    problem.write_text(yaml.safe_dump(short))
    other.write_text(yaml.safe_dump(dict(short, dt=0.01)))
    assert main(["run", str(problem), "--out", str(full), "--checkpoint-every", str(EVERY)]) == 0
    capsys.readouterr()
    for args, message in [([str(other), "--resume", str(full)], "was written for another scene"),
                          ([str(problem), "--resume", str(full), "--controller", "pinv"],
                           "was written by controller 'qp'"),
                          ([str(problem), "--resume", str(tmp_path)], "cannot be read")]:
        assert main(["run", *args]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err, err


# ----------------------------------------------------------------------------- bad input
def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.yaml"
    path.write_text(text)
    return path


def changed(change) -> str:
    data = yaml.safe_load(yaml.safe_dump(SCENE))
    change(data)
    return yaml.safe_dump(data)


@pytest.mark.parametrize("text, message", [
    (changed(lambda d: d.update(tip_path=3)), "tip_path must be a non-empty list of segments, got 3"),
    (changed(lambda d: d.update(obstacles=[[1, 2]])), "obstacles[0] must be a mapping, got [1, 2]"),
    (changed(lambda d: d["obstacles"][0].update(center=[1, 2])),
     "obstacles[0].center must be a list of 3 numbers, got [1, 2]"),
    (changed(lambda d: d.update(dt="0.01")), "dt must be a number, got '0.01'"),
    (changed(lambda d: d.update(dt=True)), "dt must be a number, got True"),
    (changed(lambda d: d["obstacles"][0].update(radius=False)), "obstacles[0].radius must be a number, got False"),
    (changed(lambda d: d["tip_path"].insert(0, {1: 2, "a": 3})),
     "tip_path[0] must have exactly one of to, explore, random, cut, retract, got keys ['1', 'a']"),
    (changed(lambda d: d["tip_path"].insert(0, {"to": [0, 0, 0.05], "via": [[1, 2]], "duration": 1})),
     "tip_path[0].via[0] must be a list of 3 numbers, got [1, 2]"),
    (changed(lambda d: d["tip_path"].insert(0, {"to": [0, 0, 0.9], "duration": 1})),
     "tip_path[0].to [0.0, 0.0, 0.9] is 0.9 m from the port, beyond the robot's reach (0.48 m): unreachable tip "
     "target; bring it nearer"),
    (changed(lambda d: d["tip_path"].insert(0, {"to": [0.06, 0, 0.08], "duration": 1})),
     "lies inside obstacles[0]: unreachable tip target"),
    (changed(lambda d: d["obstacles"].append({"type": "sphere", "center": [0, 0, 0], "radius": 0.01})),
     "obstacles[1] covers the trocar"),
    (changed(lambda d: d["tip_path"].insert(0, {"to": [0, 0, 0.05], "duration": 1e9})),
     "tip_path[0].duration 1e+09 s is more than 10000000 steps"),
    (changed(lambda d: d.update(controller={"gain": "high"})), "controller: gain must be a number, got 'high'"),
    (changed(lambda d: d.update(robot=None)), "robot must be a model name or a path, got None"),
    ("", "is empty (expected a mapping of fields)"),
    ("- 1\n- 2\n", "must hold a mapping of fields, got list"),
    ("name: [unclosed\n", "is not valid YAML at line 2"),
])
def test_bad_problem_file_is_one_line_naming_file_field_value(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(flexopt.ConfigError) as err:
        load_problem(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("target", ["dir", "missing"])
def test_cli_refuses_a_directory_or_missing_file_with_exit_2(tmp_path, target):
    path = tmp_path / "p.yaml"
    if target == "dir":
        path.mkdir()
    proc = subprocess.run([sys.executable, "-m", "flexopt", "run", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    reason = "Is a directory" if target == "dir" else "No such file or directory"
    assert proc.stderr == f"flexopt: error: {path}: cannot be read ({reason})\n"


@pytest.mark.parametrize("field, value, message", [
    ("modules", 2.0, "modules must be an integer, got 2.0"),
    ("modules", True, "modules must be an integer, got True"),
    ("pivot", 2, "pivot must be < 1.5708, got 2"),
])
def test_bad_model_file_is_refused(tmp_path, field, value, message):
    model = yaml.safe_load((models_dir() / "stiff-flop-2.yaml").read_text())
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(dict(model, **{field: value})))
    with pytest.raises(flexopt.ConfigError) as err:
        flexopt.load_robot(path)
    assert str(err.value) == f"{path}: {message}"


def api_calls():
    robot = flexopt.load_robot("stiff-flop-2")
    q = robot.initial_configuration()
    ctrl = make_controller("qp", robot)
    gmm = OnlineGMM(0.05, 1e-4)
    pri, mu, cov = np.ones(1), np.zeros((1, 4)), np.eye(4)[None]
    nan_q, short_q = q.copy(), q[:4]
    nan_q[3] = np.nan
    bad = {"nan": np.nan, "inf": np.inf}
    calls = []
    for label, value in bad.items():
        calls += [
            (f"point q {label}", lambda v=value: robot.point(np.where(np.arange(q.size) == 3, v, q), 1.0), "q"),
            (f"point sigma {label}", lambda v=value: robot.point(q, v), "sigma"),
            (f"jacobian sigma {label}", lambda v=value: robot.point_jacobian(q, [0.5, v]), "sigma"),
            (f"frame q {label}", lambda: robot.frame(nan_q, 1.0), "q"),
            (f"distance q {label}", lambda: robot.distance_from_trocar(nan_q, 1.0), "q"),
            (f"step q {label}", lambda: ctrl.step(nan_q, [0, 0, 0], DT), "q"),
            (f"step v {label}", lambda v=value: ctrl.step(q, [0, v, 0], DT), "tip_velocity"),
            (f"step dt {label}", lambda v=value: ctrl.step(q, [0, 0, 0], v), "dt"),
            (f"update {label}", lambda v=value: gmm.update([0, v, 0, 0]), "x"),
            (f"gmr {label}", lambda v=value: gmr(pri, mu, cov, [v], [0], [1, 2, 3]), "x_in"),
            (f"lqr {label}", lambda v=value: lqr_track(np.full((3, 2), v), np.stack([np.eye(2)] * 3), 0.01),
             "mu"),
        ]
    calls += [
        ("point q shape", lambda: robot.point(short_q, 1.0), "q"),
        ("sigma range", lambda: robot.point(q, 7.0), "sigma"),
        ("step v shape", lambda: ctrl.step(q, [0, 0], DT), "tip_velocity"),
        ("step dt bool", lambda: ctrl.step(q, [0, 0, 0], True), "dt"),
        ("backbone spacing", lambda: robot.backbone(q, np.nan), "spacing"),
        ("lqr sigma shape", lambda: lqr_track(np.zeros((3, 2)), np.eye(2), 0.01), "sigma"),
        ("gmr means shape", lambda: gmr(pri, mu[:, :2], cov, [0.0], [0], [1, 2, 3]), "covariances"),
    ]
    return calls


@pytest.mark.parametrize("label, call, argument", api_calls(), ids=[c[0] for c in api_calls()])
def test_api_refuses_nan_inf_and_shapes_naming_the_argument(label, call, argument):
    with pytest.raises(flexopt.InputError) as err:
        call()
    assert str(err.value).startswith(argument + " "), str(err.value)


# ----------------------------------------------------------------------------- faults
@pytest.fixture(scope="module")
def inserted():
    """stiff-flop-3 inserted 9 cm deep and bent a little: every body point uses the model."""
    robot = flexopt.load_robot("stiff-flop-3")
    ctrl = make_controller("qp", robot)
    q = robot.initial_configuration()
    for k in range(300):
        q = q + ctrl.step(q, [0.01 * np.sin(k / 20), 0.0, 0.03], DT).dq
    assert robot.distance_from_trocar(q, 3.0) > 0.08
    return robot, ctrl.state(), q


def fresh(inserted, backup=True, compiled=True):
    """The inserted controller, afresh; without its backup solver when ``backup`` is False (so
    that a fault injected into daqp reaches the fallback order); in CasADi's virtual machine when
    ``compiled`` is False (for steps of a size that no other test needs compiled)."""
    robot, state, q = inserted
    ctrl = controller_from_state(state, robot)
    if not backup:
        ctrl.settings = ctrl.settings.replace(backup_solver=None)
    if not compiled:
        ctrl.settings = ctrl.settings.replace(compiled=False)
    return robot, ctrl, q.copy()


def assert_safe(robot, q, result) -> None:
    assert np.all(np.isfinite(result.dq))
    assert limit_violation(robot, q + result.dq) <= 1e-9


def garbage(kind):
    """A backend (qp._solve_daqp) answering with garbage of one kind."""
    return {"none": lambda p: None,
            "nan": lambda p: np.full(len(p.c), np.nan),
            "huge": lambda p: np.full(len(p.c), 1e3),
            "zero-off-constraints": lambda p: np.zeros(len(p.c))}[kind]


@pytest.mark.parametrize("kind", ["none", "nan", "huge", "zero-off-constraints"])
def test_solver_garbage_gives_a_safe_flagged_command_then_recovers(inserted, monkeypatch, kind):
    robot, ctrl, q = fresh(inserted, backup=False)
    v = np.array([0.01, 0.0, 0.01])
    monkeypatch.setattr(qp_module, "_solve_daqp", garbage(kind))
    result = ctrl.step(q, v, DT)
    assert_safe(robot, q, result)
    # no usable answer: no motion, flagged (a zero answer is a feasible "execute none of the
    # command" of the tip-scaling stage, so it is reported as that)
    assert result.status in ("solver_failed", "tip_scaled") and result.scaled and np.all(result.dq == 0)
    monkeypatch.undo()
    result = ctrl.step(q, v, DT)
    assert_safe(robot, q, result)
    assert result.status == "optimal"


@pytest.mark.parametrize("fault", ["raise", "nan"])
def test_backend_exception_or_nan_is_a_solver_failure(inserted, monkeypatch, fault):
    robot, ctrl, q = fresh(inserted, backup=False)

    def backend(problem):
        if fault == "raise":
            raise RuntimeError("backend crashed")
        return np.full(len(problem.c), np.nan)
    monkeypatch.setattr(qp_module, "_solve_daqp", backend)
    result = ctrl.step(q, [0.0, 0.01, 0.0], DT)
    assert_safe(robot, q, result)
    assert result.status == "solver_failed"


def test_a_step_daqp_cannot_answer_is_the_backup_solvers(inserted, monkeypatch):
    """daqp reports some degenerate feasible problems infeasible (rows through one vertex); the
    backup solver answers them before the fallback order relaxes anything."""
    robot, ctrl, q = fresh(inserted)
    monkeypatch.setattr(qp_module, "_solve_daqp", lambda problem: None)
    result = ctrl.step(q, [0.0, 0.01, 0.0], DT)
    assert_safe(robot, q, result)
    assert result.status == "optimal" and result.tip_residual <= 1e-9


def degenerate_models(robot, q):
    tip = np.concatenate([[robot.distance_from_trocar(q, 3.0)], robot.point(q, 3.0)])
    lam, s2 = robot.rest_length, robot.radius ** 2
    return {
        "empty": OnlineGMM(lam, s2),
        "one component": OnlineGMM.from_mixture([1.0], tip[None], [s2 * np.eye(4)], 10, lam, s2),
        "far away": OnlineGMM.from_mixture([0.5, 0.5], [[5.0, 5, 5, 5], [-5.0, -5, 5, 5]],
                                           [s2 * np.eye(4)] * 2, 10, lam, s2),
        "near-singular": OnlineGMM.from_mixture([1.0], tip[None], [np.diag([s2, s2, s2, 1e-15])], 10, lam, s2),
        "tiny covariances": OnlineGMM.from_mixture([0.5, 0.5], [tip, tip + [0.02, 0, 0.01, 0]],
                                                   [1e-14 * np.eye(4)] * 2, 10, lam, 1e-14),
    }


@pytest.mark.parametrize("which", ["empty", "one component", "far away", "near-singular", "tiny covariances"])
def test_degenerate_model_gives_safe_commands(inserted, which):
    robot, ctrl, q = fresh(inserted)
    ctrl.model = degenerate_models(robot, q)[which]
    for k in range(5):
        result = ctrl.step(q, [0.01 * np.cos(k), 0.01, 0.0], DT)
        assert_safe(robot, q, result)
        assert result.status in ("optimal", "trocar_relaxed", "tip_scaled"), result.status
        q = q + result.dq


@pytest.mark.parametrize("pose", ["straight", "aligned", "straight-outside"])
def test_singular_jacobians_and_huge_commands(pose):
    robot = flexopt.load_robot("stiff-flop-3")
    q = robot.initial_configuration()
    if pose == "aligned":  # every module bent the same way: a planar arc
        q[2] = 0.05
        for ix, iy in robot.bending_indices:
            q[ix] = 0.5
    elif pose == "straight-outside":
        q[2] = robot.lower[2]
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    for v in ([0.05, 0, 0], [0, 0, 0], [1e6, -1e6, 1e6], [0, 0, -1e3]):
        result = ctrl.step(q, v, DT)
        assert_safe(robot, q, result)
        if np.linalg.norm(v) > 100:
            assert result.scaled and result.status == "tip_scaled"
    result = ctrl.step(q, [0, 0, 0.01], DT)  # and back to normal
    assert_safe(robot, q, result)
    assert not result.scaled


@pytest.mark.parametrize("noise", ["length", "bending", "tilt", "insertion", "everywhere"])
def test_measured_q_a_little_outside_is_brought_inside(inserted, noise):
    robot, ctrl, q = fresh(inserted, compiled=False)  # q[2] at its limit: a longer grid
    rng = np.random.default_rng(7)
    if noise == "length":
        q[robot.length_indices] = robot.upper[robot.length_indices] + 1e-4
    elif noise == "bending":
        q[robot.bending_indices[1]] = [robot.max_bending * 1.001, 0.0]
    elif noise == "tilt":
        q[:2] = [0.0, -robot.max_pivot * 1.001]
    elif noise == "insertion":
        q[2] = robot.upper[2] + 1e-4
    else:
        q = q + rng.normal(0, 1e-3, q.size)
        q[robot.length_indices] = robot.lower[robot.length_indices] - 1e-4
    assert limit_violation(robot, q) > 0
    result = ctrl.step(q, [0.01, 0, 0], DT)
    assert np.all(np.isfinite(result.dq))
    assert limit_violation(robot, q + result.dq) <= 1e-9
    q = q + result.dq
    result = ctrl.step(q, [0.01, 0, 0], DT)  # from inside again: the normal contract
    assert_safe(robot, q, result)


@pytest.mark.slow
def test_soak_smoke(tmp_path):
    out = tmp_path / "soak.json"
    proc = subprocess.run([sys.executable, str(Path(__file__).parents[1] / "benchmarks" / "soak.py"),
                           "--steps", "2000", "--out", str(out)], capture_output=True, text=True,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["steps"] == 2000 and report["nan_commands"] == 0 and report["limit_violations"] == 0
    assert report["K"]["final"] <= report["K"]["max"] < 200


def test_a_killed_writers_temporary_file_is_cleared_by_the_next_save(tmp_path):
    """SIGKILL between the temporary file and the rename leaves it behind; the next save removes
    it, and keeps a temporary file of a writer that is still running."""
    # a writer that no longer runs: a pid above Linux's largest (PID_MAX_LIMIT, 2^22), which no
    # process has (the pid of a child that has ended may be given to a new process meanwhile)
    dead = 2 ** 22 + 1
    orphan = tmp_path / f".state.npz.{dead}.{'0' * 32}.tmp"
    orphan.write_bytes(b"half a checkpoint")
    alive = tmp_path / f".state.npz.{os.getppid()}.{'1' * 32}.tmp"
    alive.write_bytes(b"another writer's")
    other = tmp_path / f".other.npz.{dead}.{'2' * 32}.tmp"
    other.write_bytes(b"not this file's")
    robot = flexopt.load_robot("stiff-flop-2")
    ctrl = make_controller("qp", robot)
    ctrl.reset(robot.initial_configuration())
    ctrl.state().save(tmp_path / "state.npz")
    assert not orphan.exists() and alive.exists() and other.exists()
    assert ControllerState.load(tmp_path / "state.npz").steps == 0
