"""The actuation block and the exact configuration-to-actuator map (Webster & Jones): the map's
sign-free identities for every phase, its closed-form inverse, the CasADi form against numpy, the
reach of a module whose chambers only lengthen, and bad blocks refused in one line."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import flexopt
from flexopt.errors import ConfigError
from flexopt.robot.actuation import ActuationSpec, actuator_lengths, configuration_of
from flexopt.robot.spec import RobotSpec, load_spec

BLOCK = {"type": "pneumatic", "chambers": 3, "offset": 0.01, "phase": 0.0, "strain": [0.0, 0.8],
         "pressure": {"max": 1.5e5}}


def spec_with(**changes) -> RobotSpec:
    data = load_spec("stiff-flop-2").to_dict()
    data["actuation"] = {**BLOCK, **changes}
    return RobotSpec.from_dict(data, "mine.yaml")


@given(chambers=st.integers(3, 8), phase=st.floats(-7, 7), offset=st.floats(0.001, 0.019),
       bending=st.lists(st.floats(-3, 3), min_size=2, max_size=2), length=st.floats(0.05, 0.09))
def test_the_map_s_identities_and_inverse_hold_for_every_phase(chambers, phase, offset, bending, length):
    act = spec_with(chambers=chambers, phase=phase, offset=offset).actuation
    b = np.array([bending])
    lengths = actuator_lengths(act, b, np.array([length]))[0]
    assert lengths.mean() == pytest.approx(length, abs=1e-12)
    spread = np.sqrt(2 / chambers * np.sum((lengths - length) ** 2))
    assert spread == pytest.approx(offset * np.hypot(*bending), abs=1e-12)
    back, back_length = configuration_of(act, lengths)
    np.testing.assert_allclose(back, bending, atol=1e-12)
    assert back_length == pytest.approx(length, abs=1e-12)


def test_the_inside_of_the_bend_is_the_shortest_chamber():
    """Bent toward +x (pcc: the tip moves to +x), the chamber at phase 0 (on +x) is the inside."""
    act = spec_with().actuation
    robot = flexopt.load_robot(spec_with())
    q = robot.initial_configuration()
    q[robot.layout.bending[0]] = [0.5, 0.0]
    assert robot.point(q, 1)[0] > 0
    lengths = robot.actuator_lengths(q)[0]
    assert np.argmin(lengths) == 0 and lengths[0] == pytest.approx(robot.nominal_length - act.offset * 0.5)


def test_the_casadi_map_is_the_numpy_one():
    act = spec_with(chambers=4, phase=0.7).actuation
    b, length = ca.SX.sym("b", 3, 2), ca.SX.sym("L", 3)
    f = ca.Function("f", [b, length], [actuator_lengths(act, b, length)])
    rng = np.random.default_rng(1)
    bv, lv = rng.normal(size=(3, 2)), rng.uniform(0.05, 0.09, 3)
    np.testing.assert_allclose(np.array(f(bv, lv)), actuator_lengths(act, bv, lv), atol=1e-15)


def test_a_module_at_rest_or_full_length_cannot_bend_and_bends_most_at_mid_range():
    act = spec_with().actuation
    assert act.largest_bend(0.05, 0.05) == 0.0 and act.largest_bend(0.05, 0.09) == pytest.approx(0.0, abs=1e-12)
    lengths = np.linspace(0.05, 0.09, 41)
    bends = [act.largest_bend(0.05, x) for x in lengths]
    assert lengths[int(np.argmax(bends))] == pytest.approx(0.07)
    assert max(bends) == pytest.approx(2.0)  # d = 10 mm, L0 = 50 mm, e = 0.8: 2 rad at 70 mm


def test_the_block_round_trips_through_the_model_file():
    data = load_spec("stiff-flop-2").to_dict()
    data["actuation"] = {"type": "tendon", "chambers": 4, "offset": 0.015, "strain": [-0.1, 0.9],
                         "tension": {"max": 20.0}}
    spec = RobotSpec.from_dict(data, "mine.yaml")
    assert RobotSpec.from_dict(spec.to_dict(), "mine.yaml") == spec and spec.actuation.max_force == 20.0


@pytest.mark.parametrize("change, message", [
    ({"chambers": 2}, "actuation.chambers must be >= 3"),
    ({"offset": 0.02}, "actuation.offset 0.02 m must be less than the body's radius"),
    ({"strain": [0.5, 0.5]}, "actuation.strain .* is empty"),
    ({"pressure": {"max": 0}}, "actuation.pressure.max must be > 0"),
    ({"type": "hydraulic"}, "actuation.type must be one of pneumatic, tendon"),
    ({"pressure": {"max": 1e5, "area": 1}}, "area"),
    ({"stiffness": 3}, "stiffness"),
])
def test_a_bad_block_is_refused_in_one_line_naming_the_key(change, message):
    with pytest.raises(ConfigError, match=message) as info:
        spec_with(**change)
    assert "mine.yaml" in str(info.value) and "\n" not in str(info.value)


def test_a_model_without_the_block_has_no_chambers():
    robot = flexopt.load_robot("surgical-4")
    assert robot.actuation is None
    with pytest.raises(ConfigError, match="no actuation block"):
        robot.actuator_lengths(robot.initial_configuration())
