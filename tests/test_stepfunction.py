"""The compiled step function (issue 6) against the numpy reference path, and the compile cache.

Every controller test elsewhere runs the compiled path (the default) against independent oracles;
here the two paths are compared number for number on random robots, poses, commands and mixtures.
"""
from __future__ import annotations

import os
import warnings

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from flexopt import compiled
from flexopt.control import make_controller, stepfunction
from flexopt.control.trocar import trocar_sigma
from flexopt.learning import OnlineGMM

from test_controllers import DT, constraint_case, make_robot, random_configuration, random_mixture

TOL = 1e-9


def twins(name, robot, q, rng, **overrides):
    """The same controller twice, compiled and numpy, with the same random mixture."""
    pair = [make_controller(name, robot, compiled=flag, **overrides) for flag in (True, False)]
    mixture = random_mixture(robot, q, rng).to_dict()
    for ctrl in pair:
        ctrl.reset(q)
        ctrl.model = OnlineGMM.from_dict(mixture)  # each its own: a step updates the model
    return pair


def assert_close(a, b, what):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, what
    scale = max(1.0, float(np.max(np.abs(b[np.isfinite(b)]), initial=0.0)))
    np.testing.assert_allclose(a, b, rtol=0, atol=TOL * scale, err_msg=what)  # inf == inf


def assert_same_qp(fast, slow):
    for f in ("P", "c", "G", "h", "A", "b", "lb", "ub"):
        assert_close(getattr(fast, f), getattr(slow, f), f)
    assert fast.g_names == slow.g_names
    np.testing.assert_array_equal(fast.tube_points, slow.tube_points)


TARGET_FIELDS = ("delta", "P", "J", "target", "covariance", "error", "mahalanobis", "weight", "V",
                 "curve_s", "curve", "gmr_mean", "tangent")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_compiled_step_equals_numpy_path(data):
    robot, q, v, rng = constraint_case(data)
    fast, slow = twins("qp", robot, q, rng)
    p_fast, _, t_fast = fast.build(q, v, DT)
    p_slow, _, t_slow = slow.build(q, v, DT)
    assert_same_qp(p_fast, p_slow)
    for f in TARGET_FIELDS:
        assert_close(getattr(t_fast, f), getattr(t_slow, f), f)
    assert t_fast.learned_tip_distance == pytest.approx(t_slow.learned_tip_distance, abs=1e-9)
    for hard in (False,):  # the relaxed trocar and the tip-scaling stage share the same numbers
        assert_same_qp(fast.build(q, v, DT, trocar_hard=hard, scale_tip=True)[0],
                       slow.build(q, v, DT, trocar_hard=hard, scale_tip=True)[0])
    r_fast, r_slow = fast.step(q, v, DT), slow.step(q, v, DT)
    assert r_fast.status == r_slow.status
    assert_close(r_fast.dq, r_slow.dq, "dq")


@pytest.mark.parametrize("overrides", [
    dict(lateral_weight=0.0, distance_weight=0.0, length_weight=0.0, damping=0.0),
    dict(tube_bound=0.0, R=1.0, ds=0.004, nominal_elongation=0.2),
    dict(body_points=[0.25, 1.0, 1.9, 2.5], gain=50.0, polygon_sides=8),
])
def test_settings_reach_the_compiled_step(overrides):
    """Settings are inputs of the compiled functions: every one of them changes the QP as in numpy."""
    rng = np.random.default_rng(7)
    robot = make_robot(3)
    for _ in range(5):
        q = random_configuration(robot, rng, "random")
        fast, slow = twins("qp", robot, q, rng, **overrides)
        v = rng.normal(0, 0.02, 3)
        assert_same_qp(fast.build(q, v, DT)[0], slow.build(q, v, DT)[0])
        assert_close(fast.step(q, v, DT).dq, slow.step(q, v, DT).dq, "dq")


def test_pinv_compiled_equals_numpy():
    rng = np.random.default_rng(3)
    robot = make_robot(2)
    for mode in ("random", "straight", "limits"):
        q = random_configuration(robot, rng, mode)
        fast, slow = twins("pinv", robot, q, rng)
        v = rng.normal(0, 0.02, 3)
        assert_close(fast.step(q, v, DT).dq, slow.step(q, v, DT).dq, mode)


def test_padding_is_exact(monkeypatch):
    """Larger capacities (more zero-prior components, more zero-weight grid stages) change nothing."""
    rng = np.random.default_rng(11)
    robot = make_robot(3)
    q = random_configuration(robot, rng, "random")
    q[2] = 0.05  # deep inside: a long grid
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    ctrl.model = random_mixture(robot, q, rng)
    m = ctrl.model
    step = stepfunction.CompiledStep(robot, ctrl.settings, ctrl.sigma, ctrl.nominal_length)
    args = (q, DT, trocar_sigma(robot, q), m.priors, m.means, m.covariances, True)
    tight = step(*args)
    k, t = stepfunction.capacities(m.n_components, len(tight.targets.curve_s))
    assert k >= m.n_components and t >= len(tight.targets.curve_s)
    monkeypatch.setattr(stepfunction, "capacities", lambda k_, t_: (4 * k, t + 32))
    loose = step(*args)
    for f in TARGET_FIELDS:
        np.testing.assert_allclose(getattr(loose.targets, f), getattr(tight.targets, f), rtol=0, atol=1e-12)
    np.testing.assert_allclose(loose.rows[0], tight.rows[0], rtol=0, atol=1e-15)


def test_capacities_cover_the_sizes():
    assert stepfunction.capacities(1, 2) == (8, 16)
    assert stepfunction.capacities(8, 16) == (8, 16)
    assert stepfunction.capacities(9, 17) == (16, 32)
    assert stepfunction.capacities(200, 40) == (256, 48)


def square():
    x = ca.SX.sym("x", 2)
    return ca.Function("flexopt_test_square", [x], [x * x])


def test_compiled_functions_are_cached_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXOPT_CACHE", str(tmp_path))
    fun = compiled.compile_c(square())
    libraries = list(tmp_path.glob("flexopt_test_square-*.so"))
    assert len(libraries) == 1
    stamp = libraries[0].stat().st_mtime_ns
    again = compiled.compile_c(square())
    assert list(tmp_path.glob("*.so")) == libraries and libraries[0].stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(np.array(fun([3.0, -2.0])).ravel(), [9.0, 4.0])
    np.testing.assert_array_equal(np.array(again([3.0, -2.0])).ravel(), [9.0, 4.0])
    assert not list(tmp_path.glob("tmp*"))  # the build folder is gone


def test_without_a_compiler_the_virtual_machine_runs_it(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.warns(RuntimeWarning, match="compiling flexopt_test_square failed"):
        fun = compiled.compile_c(square())
    assert not list(tmp_path.glob("*.so"))
    np.testing.assert_array_equal(np.array(fun([3.0, -2.0])).ravel(), [9.0, 4.0])
    monkeypatch.setenv("FLEXOPT_NO_COMPILE", "1")
    f = square()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled.compile_c(f) is f


def test_the_virtual_machine_gives_the_compiled_numbers(monkeypatch):
    """FLEXOPT_NO_COMPILE: the same functions, evaluated by CasADi instead of the C compiler."""
    rng = np.random.default_rng(5)
    robot = make_robot(2)
    q = random_configuration(robot, rng, "random")
    v = rng.normal(0, 0.02, 3)
    fast = twins("qp", robot, q, rng)[0]
    model = fast.model.to_dict()
    expected = fast.step(q, v, DT).dq
    monkeypatch.setenv("FLEXOPT_NO_COMPILE", "1")
    stepfunction._compiled.cache_clear()
    try:
        vm = make_controller("qp", robot)
        vm.reset(q)
        vm.model = OnlineGMM.from_dict(model)
        assert_close(vm.step(q, v, DT).dq, expected, "dq")
    finally:
        stepfunction._compiled.cache_clear()
        os.environ.pop("FLEXOPT_NO_COMPILE", None)


def test_prepare_leaves_nothing_to_compile_in_the_loop():
    rng = np.random.default_rng(2)
    robot = make_robot(2)
    ctrl = make_controller("qp", robot)
    ctrl.prepare(max_components=16)
    prepared = set(ctrl._compiled._models)
    before = compiled.compilations()
    q = robot.initial_configuration()
    ctrl.reset(q)
    for q2 in np.linspace(robot.lower[2], robot.upper[2], 25):  # every grid length
        q[2] = q2
        ctrl.model = random_mixture(robot, q, rng)  # 2 to 11 components
        ctrl.step(q, rng.normal(0, 0.02, 3), DT)
    assert set(ctrl._compiled._models) == prepared  # no size the loop needed was missing
    assert compiled.compilations() == before


def test_numbers_follow_the_model_at_an_unchanged_q():
    """Two steps from the same q: the second uses the model the first one updated; a replaced
    model is used by the next build."""
    rng = np.random.default_rng(9)
    robot = make_robot(3)
    q = random_configuration(robot, rng, "random")
    fast, slow = twins("qp", robot, q, rng)
    v = rng.normal(0, 0.02, 3)
    for _ in range(3):
        assert_close(fast.step(q, v, DT).dq, slow.step(q, v, DT).dq, "dq")
    other = random_mixture(robot, q, rng).to_dict()
    fast.model, slow.model = OnlineGMM.from_dict(other), OnlineGMM.from_dict(other)
    assert_same_qp(fast.build(q, v, DT)[0], slow.build(q, v, DT)[0])
