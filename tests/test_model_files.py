"""Model files: every shipped model loads; bad ones are refused in one line naming file, field, value."""
from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

import flexopt

GOOD = dict(name="x", modules=2, rest_length=0.05, radius=0.02, max_elongation=0.8,
            max_bending=3.14, nominal_elongation=0.4, insertion=[-0.3, 0.3], pivot=0.6)


def test_shipped_models():
    assert {"stiff-flop-2", "stiff-flop-3", "surgical-4"} <= set(flexopt.available_models())
    sizes = {name: flexopt.load_robot(name) for name in ("stiff-flop-2", "stiff-flop-3", "surgical-4")}
    assert sizes["stiff-flop-2"].n_dof == 9 and sizes["stiff-flop-3"].n_dof == 12
    assert sizes["surgical-4"].n_modules == 4 and sizes["surgical-4"].radius == pytest.approx(0.006)


def test_spec_round_trip():
    spec = flexopt.RobotSpec.from_dict(GOOD)
    assert flexopt.RobotSpec.from_dict(spec.to_dict()) == spec


@pytest.mark.parametrize("field, value, message", [
    ("rest_length", -1, "rest_length must be > 0, got -1"),
    ("modules", 0, "modules must be >= 2, got 0"),
    ("modules", 2.5, "modules must be an integer, got 2.5"),
    ("radius", "big", "radius must be a number, got 'big'"),
    ("nominal_elongation", 0.9, "nominal_elongation must be <= 0.8, got 0.9"),
    ("insertion", [0.3, -0.3], "insertion[1] must be > 0.3, got -0.3"),
    ("insertion", 0.3, "insertion must be a list [min, max] in m, got 0.3"),
    ("pivot", float("nan"), "pivot must be finite, got nan"),
    ("colour", "red", "colour: unknown key; known: "),
])
def test_bad_field_names_file_field_value(tmp_path, field, value, message):
    data = dict(GOOD, **{field: value})
    path = tmp_path / "x.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(flexopt.ConfigError) as err:
        flexopt.load_robot(path)
    assert str(err.value).startswith(f"{path}: ")
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_field(tmp_path):
    data = dict(GOOD)
    del data["radius"]
    path = tmp_path / "x.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(flexopt.ConfigError, match=r"x.yaml: radius is missing \(required\): add it$"):
        flexopt.load_robot(path)


def test_unknown_model_lists_available():
    with pytest.raises(flexopt.ConfigError, match="stiff-flop-2"):
        flexopt.load_robot("no-such-robot")


def test_cli_bad_model_exits_2_with_one_line(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text(yaml.safe_dump(dict(GOOD, rest_length=-1)))
    proc = subprocess.run([sys.executable, "-m", "flexopt", "robot", str(path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"flexopt: error: {path}: rest_length must be > 0, got -1"
    assert "Traceback" not in proc.stderr


def test_cli_prints_kinematics():
    proc = subprocess.run([sys.executable, "-m", "flexopt", "robot", "stiff-flop-2"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "tip Jacobian rank at q0: 3" in proc.stdout


def test_exponents_without_a_sign_are_numbers_in_every_file_and_on_the_command_line(tmp_path):
    """YAML 1.2 floats: ``youngs_modulus: 1.0e6`` (the README's own example) and ``--set
    sample_std=5e-3`` are numbers; PyYAML's 1.1 rules alone read them as text."""
    from flexopt.cli import _parse_value
    from flexopt.validation import read_yaml

    path = tmp_path / "f.yaml"
    path.write_text("a: 1.0e6\nb: 5e-3\nc: 12\nd: 1.0.0\n")
    assert read_yaml(path) == {"a": 1e6, "b": 5e-3, "c": 12, "d": "1.0.0"}
    assert _parse_value("5e-3") == 5e-3 and _parse_value("[0, 0, 1e1]") == [0, 0, 10.0]
