"""Outside the shipped envelope, say so. Bad input is refused before any work, in one
line (CLI exit status 2); the command line behaves as users expect."""
from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import flexopt
from flexopt.cli import build_parser, main
from flexopt.robot import RobotSpec
from flexopt.sim import load_problem, problem_from_dict
from flexopt.sim.problem import available_problems
from flexopt.sim.surgeon import check_tip_path

SHIPPED = Path(__file__).parents[1] / "problems"


def shipped(name: str) -> dict:
    return yaml.safe_load((SHIPPED / f"{name}.yaml").read_text())


def write(tmp_path: Path, data: dict, name: str = "p.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def refused(capsys, argv: list[str]) -> str:
    """Run the CLI, expect exit status 2 and one line on stderr; return that line."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("flexopt: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


# ----------------------------------------------------------------------------- tip path
@pytest.mark.parametrize("name", available_problems())
def test_every_shipped_problem_passes_the_checks(name):
    problem = load_problem(name)
    for trial in range(5):  # compare --trials 5 reseeds the random phases by the trial
        check_tip_path(problem.with_seed_offset(trial))


def test_a_straight_move_through_an_organ_is_refused(tmp_path, capsys):
    data = shipped("obstacle-cutting")
    data["tip_path"][2] = {"to": [0.0, 0.0, 0.23], "duration": 12.0}  # straight through the sphere
    err = refused(capsys, ["run", str(write(tmp_path, data)), "--out", str(tmp_path / "r")])
    assert "tip_path[2] (to) takes the tip into obstacles[0] at t = 3.79 s into the segment" in err
    assert not (tmp_path / "r").exists()


def test_a_random_radius_beyond_the_free_space_is_refused(tmp_path, capsys):
    data = shipped("random-motion")
    data["tip_path"][3]["random"]["radius"] = 0.2
    err = refused(capsys, ["run", str(write(tmp_path, data)), "--out", str(tmp_path / "r")])
    assert "tip_path[3].random.radius 0.2 m is larger than the free space around its start" in err
    assert "to obstacles[1]" in err


# ----------------------------------------------------------------------------- control period
def test_a_control_period_beyond_the_bound_is_refused_saying_why(tmp_path, capsys):
    data = dict(shipped("insertion"), dt=0.5)
    err = refused(capsys, ["run", str(write(tmp_path, data))])
    assert "dt must be <= 0.05 s, got 0.5: bending_rate 4 rad/s x dt must be <= 0.2 rad" in err
    # the gains bind when the rates are lower
    data = dict(data, dt=0.2, feedback_gain=20.0, controller={"bending_rate": 0.1, "pivot_rate": 0.1})
    with pytest.raises(flexopt.ConfigError, match=r"dt must be <= 0.05 s, got 0.2: the surgeon's feedback_gain 20/s"):
        problem_from_dict(data)
    problem_from_dict(dict(data, dt=0.05))


# ----------------------------------------------------------------------------- robot models
MODEL = {"name": "m", "modules": 9, "rest_length": 0.025, "radius": 0.01, "max_elongation": 0.8,
         "max_bending": 3.14, "nominal_elongation": 0.4, "insertion": [-0.3, 0.3], "pivot": 0.6}


@pytest.mark.parametrize("change, message", [
    ({"modules": 9}, "modules must be <= 8, got 9"),
    ({"modules": 1}, "modules must be >= 2, got 1"),
    ({"modules": 8, "rest_length": 0.03},
     "insertion[0] must be <= -0.336 m (the body, 8 modules at nominal length, starts outside"),
    ({"modules": 2, "insertion": [-0.3, -0.2]}, "insertion[1] must be >= -0.07 m"),
])
def test_models_outside_the_envelope_are_refused(tmp_path, capsys, change, message):
    path = write(tmp_path, dict(MODEL, **change), "m.yaml")
    assert message in refused(capsys, ["robot", str(path)])


def test_the_largest_model_in_the_envelope_starts_outside_with_its_tip_at_the_trocar(tmp_path):
    spec = RobotSpec.from_dict(dict(MODEL, modules=8))
    robot = flexopt.Robot(spec)
    q = robot.initial_configuration()
    assert robot.within_limits(q)
    assert abs(robot.point(q, 8.0)).max() < 1e-12


# ----------------------------------------------------------------------------- messages
def test_a_mistyped_key_names_the_closest_valid_one(tmp_path, capsys):
    data = shipped("insertion")
    data["obstacls"] = data.pop("obstacles")
    assert "obstacls: unknown key; did you mean obstacles?" in refused(capsys, ["run", str(write(tmp_path, data))])
    with pytest.raises(flexopt.ConfigError, match=r"rest_lenght: unknown key; did you mean rest_length\?"):
        RobotSpec.from_dict({**{k: v for k, v in MODEL.items() if k != "rest_length"},
                             "rest_length": 0.02, "rest_lenght": 0.02})
    with pytest.raises(flexopt.ConfigError, match=r"insertion_rat: unknown key; did you mean insertion_rate\?"):
        flexopt.ControllerSettings.from_dict({"insertion_rat": 1})


def test_numbers_in_messages_print_as_numbers(tmp_path, capsys):
    data = shipped("insertion")
    data["tip_path"].append({"cut": {"direction": [0, 0, 0], "amplitude": 0.01, "cycles": 1}, "duration": 1.0})
    err = refused(capsys, ["run", str(write(tmp_path, data))])
    assert "direction must not be zero, got [0.0, 0.0, 0.0]" in err and "np." not in err
    with pytest.raises(flexopt.ConfigError) as exc:
        flexopt.make_controller("qp", flexopt.load_robot("stiff-flop-2"), body_points=[0.5, 7.0])
    assert str(exc.value).endswith("got [0.5, 7.0]")


# ----------------------------------------------------------------------------- compiling
def square(name: str):
    import casadi as ca

    x = ca.SX.sym("x", 2)
    return ca.Function(name, [x], [x * x])


def test_a_killed_compiler_is_not_reported_as_a_missing_one(tmp_path, monkeypatch):
    from flexopt import compiled

    monkeypatch.setenv("FLEXOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "sh -c 'kill -KILL $$' sh")
    with pytest.warns(RuntimeWarning) as caught:
        f = square("flexopt_test_killed")
        assert compiled.compile_c(f) is f
    message = str(caught[0].message)
    assert "killed by signal SIGKILL" in message and "Install a C compiler" not in message
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.warns(RuntimeWarning, match="Install a C compiler or set CC"):
        compiled.compile_c(square("flexopt_test_missing"))
    monkeypatch.setenv("CC", "sh -c 'kill -INT $$' sh")  # Ctrl-C reaches the compiler too
    with pytest.raises(KeyboardInterrupt):
        compiled.compile_c(square("flexopt_test_interrupted"))
    assert not list(tmp_path.glob("*.so"))


def sleeping_compiler(ready: Path) -> str:
    """$CC of a compiler that says it has started (it creates ``ready``), then sleeps 30 s."""
    return f"sh -c 'touch {shlex.quote(str(ready))}; exec sleep 30' sh"


def wait_until_compiling(ready: Path, proc: subprocess.Popen) -> None:
    """Until the child's compiler has started (its imports done, the compile under way); a
    loaded machine takes seconds to import flexopt, so no fixed wait is long enough."""
    deadline = time.monotonic() + 120
    while not ready.exists():
        assert proc.poll() is None, "the child ended before its compiler started"
        assert time.monotonic() < deadline, "the child's compiler did not start within 120 s"
        time.sleep(0.01)


def test_ctrl_c_stops_a_long_compile_and_propagates(tmp_path):
    script = ("import casadi as ca, flexopt.compiled as c\n"
              "x = ca.SX.sym('x')\n"
              "try:\n"
              "    c.compile_c(ca.Function('flexopt_test_slow', [x], [x]))\n"
              "except KeyboardInterrupt:\n"
              "    print('interrupted')\n")
    ready = tmp_path / "compiling"
    env = dict(os.environ, FLEXOPT_CACHE=str(tmp_path / "cache"), CC=sleeping_compiler(ready))
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, text=True)
    wait_until_compiling(ready, proc)
    start = time.monotonic()
    proc.send_signal(signal.SIGINT)  # to flexopt alone: it stops the compiler itself
    out, _ = proc.communicate(timeout=20)
    assert out.strip() == "interrupted" and time.monotonic() - start < 10
    assert not list((tmp_path / "cache").glob("*.so"))


def test_a_long_compile_prints_its_estimate_and_progress(tmp_path, monkeypatch, capsys):
    from flexopt import compiled

    # the fit: the largest step function of the envelope (8 modules) is announced, the smallest not
    assert compiled.compile_estimate(690_000) > compiled.ANNOUNCE > compiled.compile_estimate(74_000)
    monkeypatch.setenv("FLEXOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "sh -c 'sleep 0.4; exec cc \"$@\"' sh")
    monkeypatch.setattr(compiled, "ANNOUNCE", 0.0)
    monkeypatch.setattr(compiled, "PROGRESS_EVERY", 0.1)
    before = compiled.compile_seconds()
    compiled.compile_c(square("flexopt_test_announced"))
    assert compiled.compile_seconds() >= before + 0.4  # the compiler's sleep counts (a run's summary says it)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("flexopt: compiling flexopt_test_announced (") and "about" in err[0]
    assert err[1].startswith("flexopt: compiling flexopt_test_announced: ")
    assert err[-1].startswith("flexopt: compiled flexopt_test_announced in ")


# ----------------------------------------------------------------------------- output folders
@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A 2-second scene (a few hundred steps of ik) and its file."""
    from scenes import short_scene

    root = tmp_path_factory.mktemp("small")
    return write(root, short_scene("small", 0.04, (0.6, 0.6, 0.6, 0.4), 2), "small.yaml")


def test_a_previous_run_is_not_overwritten_without_force(small, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default folder: runs/small-ik
    assert main(["run", str(small), "--controller", "ik"]) == 0
    folder = tmp_path / "runs" / "small-ik"
    (folder / "scene.png").write_text("a figure of this run")  # as --plot writes it (test_viz)
    capsys.readouterr()
    err = refused(capsys, ["run", str(small), "--controller", "ik"])
    assert "runs/small-ik already holds a previous run" in err and "--force" in err
    (folder / "notes.txt").write_text("mine")
    assert main(["run", str(small), "--controller", "ik", "--force"]) == 0
    # the new data, and no figure of the old run beside it; the user's own file stays
    assert (folder / "metrics.json").exists() and not (folder / "scene.png").exists()
    assert (folder / "notes.txt").read_text() == "mine"


def test_compare_and_montecarlo_refuse_a_previous_result_without_force(small, tmp_path, capsys):
    out = tmp_path / "c"
    argv = ["compare", str(small), "--controllers", "ik", "--out", str(out), "--no-plot"]
    assert main(argv) == 0
    stale = out / "runs" / "ik"
    stale.mkdir(parents=True)
    (stale / "metrics.json").write_text("{}")
    (out / "compare_scene.png").write_text("old figure")
    capsys.readouterr()
    assert "already holds a previous compare (comparison.json" in refused(capsys, argv)
    assert main(argv + ["--force"]) == 0
    assert (out / "comparison.json").exists() and not (out / "compare_scene.png").exists()
    assert not (out / "runs").exists()
    mc = tmp_path / "mc"
    mc.mkdir()
    (mc / "montecarlo.json").write_text("{}")
    err = refused(capsys, ["montecarlo", "--trials", "1", "--robots", "surgical-4", "--out", str(mc)])
    assert "already holds a previous montecarlo" in err


def test_the_output_names_are_those_the_commands_write():
    from flexopt import outputs
    from flexopt.viz import comparison, plot

    assert {plot.SCENE, plot.CLEARANCE, plot.LENGTHS, plot.RETRACTION, plot.VIEW, plot.ANIMATION} <= set(outputs.RUN)
    assert {comparison.COMPARE_SCENE, comparison.COMPARE_CLEARANCE, comparison.COMPARE_LENGTHS} <= set(outputs.COMPARE)


# ----------------------------------------------------------------------------- resume
def test_resume_needs_only_the_folder_and_names_differing_settings(small, tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", str(small), "--out", str(out), "--set", "R=0.01", "--checkpoint-every", "20"]) == 0
    capsys.readouterr()
    assert main(["run", "--resume", str(out)]) == 0  # problem, controller and --set from the checkpoint
    assert "resumed" in capsys.readouterr().out
    err = refused(capsys, ["run", "--resume", str(out), "--set", "R=0.1"])
    assert err.endswith("was written with other controller settings (R: 0.01 vs 0.1; checkpoint vs now)")
    assert "run: name a problem" in refused(capsys, ["run"])


# ----------------------------------------------------------------------------- command line
def test_set_values_are_blamed_on_the_command_line(small, tmp_path, capsys):
    err = refused(capsys, ["run", str(small), "--set", "R=abc", "--out", str(tmp_path / "r")])
    assert err == "flexopt: error: --set R=abc: R must be a number, got 'abc'"
    err = refused(capsys, ["compare", str(small), "--set", "R=1,abc", "--out", str(tmp_path / "c")])
    assert err == "flexopt: error: --set R=1,abc: R must be a number, got 'abc'"
    err = refused(capsys, ["run", str(small), "--set", "gian=3", "--out", str(tmp_path / "r")])
    assert err.endswith("--set gian=3: gian: unknown key; did you mean gain?")
    err = refused(capsys, ["run", str(small), "--set", "bending_rate=100", "--out", str(tmp_path / "r")])
    assert "with --set bending_rate=100: dt must be <= 0.002 s" in err
    assert not (tmp_path / "r").exists() and not (tmp_path / "c").exists()


def test_a_missing_path_is_a_missing_file(tmp_path, capsys):
    missing = tmp_path / "nope.yaml"
    assert refused(capsys, ["robot", str(missing)]).endswith(f"{missing}: cannot be read (No such file or directory)")
    data = dict(shipped("insertion"), robot="../nope.yaml")
    assert "nope.yaml: cannot be read (No such file or directory)" in refused(capsys, ["run", str(write(tmp_path, data))])


def test_version_help_and_list(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"flexopt {flexopt.__version__}"
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "simulated surgeon" in text and "montecarlo" in text and "The ``flexopt`` command line" not in text
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        text = parser.format_help()
        for action in parser._actions:
            assert action.help, (name, action.dest)  # every option says what it does
            if action.default not in (None, False, [], argparse.SUPPRESS):
                assert f"(default: {action.default})" in " ".join(text.split()), (name, action.dest)
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "(default: 100)" in capsys.readouterr().out
    expected = {"problems": available_problems(), "robots": flexopt.available_models(),
                "controllers": ["qp", "pinv", "closest", "ik"], "settings": ["lam", "R", "solver"]}
    for what, names in expected.items():
        assert main(["list", what]) == 0
        listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
        assert set(names) <= set(listed), (what, listed)


def test_output_into_a_closed_pipe_ends_quietly():
    for command in ("list settings", "robot stiff-flop-2"):
        for reader, lines in (("head -1", 1), ("head -n 0", 0)):  # head -n 0: closed before any write
            proc = subprocess.run(f"{sys.executable} -m flexopt {command} | {reader}", shell=True,
                                  capture_output=True, text=True)
            assert proc.stdout.count("\n") == lines and proc.stderr == "", proc.stderr


def interrupted_compile(problem: Path, tmp_path: Path) -> tuple[int, str]:
    """Ctrl-C while ``flexopt run problem`` compiles its first function: the exit status and stderr."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    ready = tmp_path / "compiling"
    env = dict(os.environ, FLEXOPT_CACHE=str(tmp_path / "cache"), CC=sleeping_compiler(ready))
    proc = subprocess.Popen([sys.executable, "-m", "flexopt", "run", str(problem), "--out", str(tmp_path / "r")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    wait_until_compiling(ready, proc)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the whole process group
    _, err = proc.communicate(timeout=20)
    return proc.returncode, err


def interrupted_lines(err: str) -> list[str]:
    """stderr's lines after the compile's own line (a compile says so: "flexopt: compiling ...")."""
    lines = err.splitlines()
    assert len(lines) == 2 and lines[0].startswith("flexopt: compiling flexopt_"), err
    return lines[1:]


def test_ctrl_c_during_a_compile_inside_a_run_ends_it_saying_so(small, tmp_path):
    # a model without actuation compiles its step in the first step
    spec = flexopt.load_robot("stiff-flop-2").spec.to_dict()
    del spec["actuation"]
    robot = write(tmp_path, {**spec, "name": "boxed"}, "boxed.yaml")
    boxed = write(tmp_path, {**yaml.safe_load(small.read_text()), "robot": str(robot)}, "boxed-scene.yaml")
    status, err = interrupted_compile(boxed, tmp_path / "boxed")
    assert status == 130 and interrupted_lines(err) == ["flexopt: interrupted in step 1; no checkpoint was written yet"]
    # stiff-flop-2's chambers: the step is compiled while the run is set up, told the plant's gravity
    status, err = interrupted_compile(small, tmp_path / "chambers")
    assert status == 130 and interrupted_lines(err) == ["flexopt: interrupted before step 1, setting up the run; "
                                                        "no checkpoint was written yet"]
