"""Fuzz: generated problem files are a valid Problem or one clean ConfigError, never
another exception; generated command streams on random robots give finite commands within every
hard limit."""
from __future__ import annotations

import copy

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

import flexopt
from flexopt.control import make_controller
from flexopt.control.limits import limit_violation
from flexopt.robot import RobotSpec
from flexopt.sim import Problem, load_problem, problem_from_dict

VALID = {
    "name": "fuzz", "robot": "stiff-flop-2", "dt": 0.02,
    "obstacles": [{"type": "sphere", "center": [0.06, 0.0, 0.08], "radius": 0.02},
                  {"type": "ellipsoid", "center": [-0.05, 0.0, 0.1], "semi_axes": [0.02, 0.03, 0.02],
                   "rotation": [0.1, 0.0, 0.3]}],
    "tip_path": [{"to": [0.0, 0.0, 0.04], "via": [[0.0, 0.01, 0.02]], "duration": 0.6},
                 {"explore": {"amplitude": 0.01, "cycles": 1}, "duration": 0.6},
                 {"random": {"count": 2, "radius": 0.01, "seed": 3}, "duration": 0.6},
                 {"cut": {"direction": [1, 0, 0], "amplitude": 0.005, "cycles": 1}, "duration": 0.4},
                 {"retract": {"speed": 0.05}}],
    "controller": {"R": 0.1},
    "feedback_gain": 10.0,
    "description": "fuzz base",
}

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.one_of(st.text(max_size=6), st.integers()),
                                                                       inner, max_size=4)),
                      max_leaves=12)


def paths(node, prefix=()):
    """Every (path, container) position inside the nested mapping/list ``node``."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield prefix + (key,)
            yield from paths(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield prefix + (i,)
            yield from paths(value, prefix + (i,))


@st.composite
def mutated_problems(draw):
    """The valid problem with 0-3 mutations: a value replaced by anything, a key deleted, an
    unknown key added, a number scaled or negated, or a list emptied."""
    data = copy.deepcopy(VALID)
    for _ in range(draw(st.integers(0, 3))):
        where = draw(st.sampled_from(list(paths(data)) or [("name",)]))
        parent = data
        try:
            for step in where[:-1]:
                parent = parent[step]
            key = where[-1]
            current = parent[key]
        except (KeyError, IndexError, TypeError):
            continue
        action = draw(st.sampled_from(["replace", "delete", "add", "scale", "empty"]))
        if action == "replace":
            parent[key] = draw(values)
        elif action == "delete":
            del parent[key]
        elif action == "add" and isinstance(current, dict):
            current[draw(st.text(min_size=1, max_size=6))] = draw(values)
        elif action == "scale" and isinstance(current, (int, float)) and not isinstance(current, bool):
            parent[key] = current * draw(st.sampled_from([-1, 0, 1e-9, 1e3, 1e12]))
        elif action == "empty" and isinstance(current, (list, dict)):
            parent[key] = type(current)()
    return data


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_problems())
def test_problem_mappings_are_a_problem_or_a_clean_config_error(data):
    try:
        problem = problem_from_dict(data, source="fuzz.yaml")
    except flexopt.ConfigError as exc:
        message = str(exc)
        assert message.startswith("fuzz.yaml: ") and "\n" not in message, message
        return
    assert isinstance(problem, Problem) and problem.dt > 0 and problem.tip_path


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(values)
def test_any_yaml_document_is_a_problem_or_a_clean_config_error(tmp_path_factory, document):
    path = tmp_path_factory.mktemp("fuzz") / "p.yaml"
    path.write_text(yaml.safe_dump(document))
    try:
        load_problem(path)
    except flexopt.ConfigError as exc:
        assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc), str(exc)


def robots():
    return st.builds(
        lambda m, rest, radius, bend, pivot: flexopt.load_robot(RobotSpec(
            name="fuzz", modules=m, rest_length=rest, radius=radius, max_elongation=0.8,
            max_bending=bend, nominal_elongation=0.4, insertion=(-0.3, 0.3), pivot=pivot)),
        st.integers(2, 5), st.sampled_from([0.02, 0.05]), st.sampled_from([0.006, 0.02]),
        st.sampled_from([1.5, 3.0]), st.sampled_from([0.3, 0.6]))


velocities = st.one_of(
    st.just((0.0, 0.0, 0.0)),
    st.tuples(*[st.floats(-0.05, 0.05)] * 3),
    st.tuples(*[st.sampled_from([-1e6, -3.0, 0.0, 3.0, 1e6])] * 3),
    st.tuples(*[st.floats(-1e3, 1e3)] * 3))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robots(), st.lists(st.tuples(velocities, st.sampled_from([1e-4, 0.001, 0.01, 0.05, 0.2])),
                          min_size=1, max_size=12))
def test_command_streams_give_finite_commands_within_the_limits(robot, stream):
    ctrl = make_controller("qp", robot, compiled=False)  # a few steps per drawn robot
    q = robot.initial_configuration()
    for v, dt in stream:
        result = ctrl.step(q, np.array(v), dt)
        assert np.all(np.isfinite(result.dq))
        assert limit_violation(robot, q + result.dq) <= 1e-9, result.status
        q = q + result.dq
