"""Lengths implausible in metres (flexopt.units): a robot or scene file written in millimetres is
refused in one line naming the file and the key, by the API, `flexopt robot` and `flexopt run`
(exit 2); ``allow_large: true`` lets a large robot or scene through."""
from __future__ import annotations

import json

import pytest
import yaml

import flexopt
from flexopt.cli import main
from flexopt.errors import ConfigError
from flexopt.sim import available_problems, load_problem
from flexopt.units import HINT

#: A 6-module arm of 22 mm modules, 7 mm radius, written in millimetres.
MILLIMETRES = dict(name="mm-arm", modules=6, rest_length=22, radius=7, max_elongation=0.8, max_bending=3.14,
                   nominal_elongation=0.4, insertion=[-250, 100], pivot=0.6)
METRES = dict(MILLIMETRES, rest_length=0.022, radius=0.007, insertion=[-0.25, 0.1])
SCENE = dict(name="mine", robot="stiff-flop-2", dt=0.01,
             obstacles=[{"type": "sphere", "center": [0.04, 0.0, 0.1], "radius": 0.02}],
             tip_path=[{"to": [0.0, 0.0, 0.05], "duration": 2.0},
                       {"explore": {"amplitude": 0.01, "cycles": 1}, "duration": 2.0}])


def write(tmp_path, name: str, data: dict) -> str:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return str(path)


def refusal(call, path: str, key: str) -> str:
    """The one-line message of the ConfigError ``call`` raises, checked for the file, the key
    and the hint."""
    with pytest.raises(ConfigError) as err:
        call()
    text = str(err.value)
    assert "\n" not in text and path in text and f"{key} " in text and HINT in text, text
    return text


def test_a_robot_in_millimetres_is_refused_by_the_api_and_both_commands(tmp_path, capsys):
    path = write(tmp_path, "mm.yaml", MILLIMETRES)
    text = refusal(lambda: flexopt.load_robot(path), path, "rest_length")
    assert text.startswith(f"{path}: rest_length 22 m is more than 1 m")
    assert main(["robot", path]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and path in err[0] and "rest_length" in err[0] and HINT in err[0]
    problem = write(tmp_path, "scene.yaml", dict(SCENE, robot="mm.yaml"))
    assert main(["run", problem, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and problem in err[0] and path in err[0] and "rest_length" in err[0] and HINT in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("change, key", [
    (dict(radius=7), "radius"),                                   # the radius alone in millimetres
    (dict(radius=0.03), "radius"),                                # thicker than a module is long
    (dict(insertion=[-250, 100]), "insertion[0]"),
    (dict(rest_length=1.5, radius=0.1, insertion=[-13, 1]), "rest_length"),
])
def test_each_implausible_robot_length_is_refused_naming_its_key(tmp_path, change, key):
    path = write(tmp_path, "m.yaml", dict(METRES, **change))
    refusal(lambda: flexopt.load_robot(path), path, key)


def test_an_arm_s_shaft_or_base_in_millimetres_is_refused(tmp_path):
    data = flexopt.load_robot("stiff-flop-2-panda").spec.to_dict()
    for carrier, key in (({"shaft_length": 300}, "carrier.shaft_length"),
                         ({"base": {"position": [-450, 0, 0], "rotation": [3.14159, 0, 0]}}, "carrier.base.position[0]")):
        path = tmp_path / "arm.yaml"
        path.write_text(json.dumps(dict(data, carrier={**data["carrier"], **carrier})))
        refusal(lambda: flexopt.load_robot(path), str(path), key)


def test_allow_large_accepts_a_large_robot(tmp_path):
    large = dict(METRES, modules=2, rest_length=1.5, radius=0.3, insertion=[-5.0, 1.0])
    path = write(tmp_path, "big.yaml", dict(large, allow_large=True))
    robot = flexopt.load_robot(path)
    assert robot.rest_length == 1.5 and robot.spec.allow_large
    assert flexopt.RobotSpec.from_dict(robot.spec.to_dict()) == robot.spec
    assert "allow_large" not in flexopt.load_robot("stiff-flop-2").spec.to_dict()
    with pytest.raises(ConfigError, match="allow_large must be true or false, got 'yes'"):
        flexopt.load_robot(write(tmp_path, "bad.yaml", dict(large, allow_large="yes")))


@pytest.mark.parametrize("change, key", [
    (dict(obstacles=[{"type": "sphere", "center": [40, 0, 100], "radius": 20}]), "obstacles[0].center[0]"),
    (dict(obstacles=[{"type": "ellipsoid", "center": [0.04, 0, 0.1], "semi_axes": [0.02, 30, 0.02]}]),
     "obstacles[0].semi_axes[1]"),
    (dict(tip_path=[{"to": [0, 0, 50], "duration": 2.0}]), "tip_path[0].to[2]"),
    (dict(tip_path=[{"to": [0, 0, 0.05], "via": [[0, 0, 0.02], [0, 20, 0.04]], "duration": 2.0}]),
     "tip_path[0].via[1][1]"),
    (dict(tip_path=[{"explore": {"amplitude": 10, "cycles": 1}, "duration": 2.0}]), "tip_path[0].explore.amplitude"),
    (dict(tip_path=[{"cut": {"direction": [1, 0, 0], "amplitude": 8, "cycles": 1}, "duration": 2.0}]),
     "tip_path[0].cut.amplitude"),
    (dict(tip_path=[{"random": {"count": 2, "radius": 15}, "duration": 2.0}]), "tip_path[0].random.radius"),
    (dict(forbidden=[{"type": "sphere", "center": [0.05, 0, 0.03], "radius": 5}]), "forbidden[0].radius"),
    (dict(forbidden=[{"type": "halfspace", "point": [0, 0, 120], "normal": [0, 0, 1]}]), "forbidden[0].point[2]"),
    (dict(sensing={"type": "shape", "noise": 0.5}), "sensing.noise"),
])
def test_each_implausible_scene_length_is_refused_naming_its_key(tmp_path, capsys, change, key):
    path = write(tmp_path, "p.yaml", dict(SCENE, **change))
    refusal(lambda: load_problem(path), path, key)
    assert main(["run", path, "--out", str(tmp_path / "out")]) == 2
    assert HINT in capsys.readouterr().err


def test_allow_large_in_the_problem_accepts_a_large_scene(tmp_path):
    far = {"type": "sphere", "center": [1.5, 0.0, 0.5], "radius": 0.3}  # beyond 1 m of the port
    path = write(tmp_path, "p.yaml", dict(SCENE, obstacles=[far]))
    refusal(lambda: load_problem(path), path, "obstacles[0].center[0]")
    problem = load_problem(write(tmp_path, "q.yaml", dict(SCENE, obstacles=[far], allow_large=True)))
    assert problem.obstacles[0].center == (1.5, 0.0, 0.5)


def test_every_shipped_model_and_problem_is_plausible_in_metres():
    for name in flexopt.available_models():
        assert not flexopt.robot.load_spec(name).allow_large
    for name in available_problems():
        assert load_problem(name).robot.name
