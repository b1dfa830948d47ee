"""The compiled step function against independent oracles, and the compile cache.

Each quantity of a step is defined once, in CasADi (flexopt.control.tasks, .limits, .reference);
here it is checked against what it must equal by another route: the learning API (GMR of
flexopt.gmr, the LQR of flexopt.lqr_track, scipy's Riccati solution for eq. 9), finite
differences of the kinematics (trocar rows, tube rows), closed-form geometry (polygons) and the
definitions of Algorithm 3 written out here.
"""
from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import flexopt
from flexopt import compiled
from flexopt.control import make_controller, stepfunction
from flexopt.control.reference import GMR_REG
from flexopt.learning.explored import ExploredPath
from flexopt.learning import OnlineGMM

from test_controllers import DT, constraint_case, make_robot, random_configuration, random_mixture


def controller(name, robot, q, rng, **overrides):
    """A controller at q with a random mixture, in CasADi's virtual machine (the numbers of the
    compiled step: test_the_virtual_machine_gives_the_compiled_numbers), so that the many sizes
    evaluated once here each compile no C library."""
    ctrl = make_controller(name, robot, **{"compiled": False, **overrides})
    ctrl.reset(q)
    ctrl.model = random_mixture(robot, q, rng)
    return ctrl


def numbers(ctrl, q, v):
    """The step function's numbers at q for the command v (the model is left unchanged)."""
    m = ctrl.model
    return ctrl._step_function()(q, DT, v * DT, m.priors, m.means, m.covariances)


def oracle_targets(ctrl, robot, q):
    """Algorithm 3's targets by the learning API: GMR on a grid, lqr_track, then the definitions."""
    m, s = ctrl.model, ctrl.settings
    layout = robot.layout
    tip_distance = layout.tip_distance(q)
    delta = tip_distance - ctrl.nominal_length * (robot.n_modules - ctrl.sigma)
    axis = robot.carrier_axis(q)
    target = delta[:, None] * axis[None, :]
    cov = np.repeat((robot.radius ** 2 * np.eye(3))[None], len(delta), axis=0)
    inside = delta > 0
    curve = None
    if tip_distance > 0 and inside.any():
        ds = s.ds or robot.rest_length / 5
        grid = np.linspace(0.0, tip_distance, max(2, int(np.ceil(tip_distance / ds)) + 1))
        mu, sig = flexopt.gmr(m.priors, m.means, m.covariances, np.concatenate([grid, delta[inside]]), [0],
                              [1, 2, 3], reg=GMR_REG)
        curve = flexopt.lqr_track(mu[:len(grid)], sig[:len(grid)], grid[1], R=s.R,
                                  x0=np.concatenate([np.zeros(3), axis]), length_scale=robot.rest_length,
                                  infinite_horizon=s.infinite_horizon)
        target[inside] = curve.at(delta[inside])
        cov[inside] = sig[len(grid):]
    P = robot.point(q, ctrl.sigma)
    error = target - P
    maha = np.sqrt(np.einsum("ni,ni->n", error, np.linalg.solve(cov, error[..., None])[..., 0]))
    weight = 1 - np.exp(-0.5 * maha ** 2)
    V = (min(s.gain * DT, 1.0) * weight)[:, None] * error
    return dict(delta=delta, P=P, target=target, covariance=cov, error=error, mahalanobis=maha, weight=weight,
                V=V), curve


def assert_close(a, b, what, tol=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, what
    scale = max(1.0, float(np.max(np.abs(b), initial=0.0)))
    np.testing.assert_allclose(a, b, rtol=0, atol=tol * scale, err_msg=what)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_targets_are_algorithm_3_on_the_lqr_curve(data):
    """Targets lie on the LQR curve of the GMR of the mixture (at the points' desired distances),
    and every derived number follows Algorithm 3's definitions."""
    robot, q, v, rng = constraint_case(data)
    horizon = data.draw(st.booleans(), label="infinite_horizon")
    ctrl = controller("qp", robot, q, rng, infinite_horizon=horizon)
    targets = numbers(ctrl, q, v).targets
    expected, curve = oracle_targets(ctrl, robot, q)
    for name, value in expected.items():
        assert_close(getattr(targets, name), value, name, 1e-8 if horizon else 1e-9)
    if curve is not None:
        assert_close(targets.curve, curve.x, "curve", 1e-8 if horizon else 1e-9)
        np.testing.assert_allclose(targets.curve[0], 0.0, atol=1e-12)  # it starts at the trocar
    # the reverse regression E[L | P_tip]
    tip = robot.point(q, float(robot.n_modules))
    m = ctrl.model
    mu_l, _ = flexopt.gmr(m.priors, m.means, m.covariances, tip[None], [1, 2, 3], [0])
    assert targets.learned_tip_distance == pytest.approx(mu_l[0, 0], rel=1e-9, abs=1e-12)


def test_pull_points_toward_the_targets():
    robot = make_robot(2)
    q = robot.initial_configuration()
    q[2] = 0.02
    ctrl = make_controller("pinv", robot)
    ctrl.reset(q)
    q_off = q.copy()
    q_off[robot.layout.bending[0, 0]] = 0.4  # bend module 1: its points leave the learned straight path
    t = ctrl.step(q_off, np.zeros(3), DT).targets
    assert np.all(np.einsum("ni,ni->n", t.V, t.target - t.P) > 0)  # V points to the target
    assert np.all((t.weight > 0) & (t.weight <= 1))


def _central(f, q, eps=1e-6):
    cols = []
    for j in range(len(q)):
        dq = np.zeros(len(q))
        dq[j] = eps
        cols.append((f(q + dq) - f(q - dq)) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("modules", [2, 3, 5])
def test_trocar_rows_are_the_motion_of_the_body_at_the_port(modules):
    """N' d/dq P(q, sigma_t(q)) by central differences of the kinematics, and N' P_t."""
    robot = make_robot(modules)
    rng = np.random.default_rng(modules)
    checked = 0
    for _ in range(40):
        q = random_configuration(robot, rng, "random")
        q[robot.layout.insertion] = -rng.uniform(0.2, 0.95) * robot.layout.tip_distance(q) + q[robot.layout.insertion]
        sigma = robot.layout.trocar_sigma(q)
        if sigma is None or abs(sigma - round(sigma)) < 1e-3:  # a module end: one-sided only
            continue
        ctrl = controller("qp", robot, q, rng)
        rows = numbers(ctrl, q, np.zeros(3)).rows
        rot, point = robot.frame(q, sigma)
        normals = rot[:, :2]
        jac = _central(lambda x: robot.point(x, robot.sigma_at_distance(x, 0.0)), q)
        np.testing.assert_allclose(rows["trocar.A"], normals.T @ jac, atol=1e-7)
        np.testing.assert_allclose(rows["trocar.b"], -normals.T @ point, atol=1e-12)
        # the slip bound: |t' P_t + t' dP_t/dq dq| <= trocar_slip as two rows
        slip, room = rot[:, 2] @ point, ctrl.settings.trocar_slip
        np.testing.assert_allclose(rows["trocar_slip.G"], [rot[:, 2] @ jac, -rot[:, 2] @ jac], atol=1e-7)
        np.testing.assert_allclose(rows["trocar_slip.h"], [room - slip, room + slip], atol=1e-12)
        checked += 1
    assert checked >= 10


def test_tube_rows_are_the_gradient_of_the_mahalanobis_distance():
    rng = np.random.default_rng(8)
    robot = make_robot(3)
    for _ in range(10):
        q = random_configuration(robot, rng, "random")
        q[robot.layout.insertion] = 0.03
        ctrl = controller("qp", robot, q, rng)
        n = numbers(ctrl, q, np.zeros(3))
        t, rows = n.targets, n.rows
        for i in range(len(t.sigma)):
            prec = np.linalg.inv(t.covariance[i])

            def maha(x):
                e = t.target[i] - robot.point(x, t.sigma[i])
                return np.sqrt(e @ prec @ e)
            np.testing.assert_allclose(rows["tube.G"][i], _central(maha, q), atol=1e-6)
            assert rows["tube.h"][i] == pytest.approx(ctrl.settings.tube_bound - maha(q), abs=1e-9)


def test_polygons_are_inscribed_and_admit_the_current_value():
    rng = np.random.default_rng(12)
    robot = make_robot(3)
    sides = 16
    for mode in ("random", "limits", "straight"):
        q = random_configuration(robot, rng, mode)
        problem = controller("qp", robot, q, rng, polygon_sides=sides).build(q, np.zeros(3), DT)
        for name, pairs, radius in (("tilt", [robot.layout.pivot], robot.max_pivot),
                                    ("bending", robot.layout.bending, robot.max_bending)):
            block = problem.g_rows[name]
            g, h = problem.G[block, :problem.n_dq], problem.h[block]
            assert np.all(h >= 0)  # dq = 0 is admissible
            for k, (ix, iy) in enumerate(pairs):
                side = slice(k * sides, (k + 1) * sides)
                normals = g[side][:, [ix, iy]]
                np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
                # the polygon's vertices (where two sides meet) lie on the circle
                for a in range(sides):
                    b = (a + 1) % sides
                    vertex = np.linalg.solve(normals[[a, b]], (h[side] + normals @ q[[ix, iy]])[[a, b]])
                    assert np.linalg.norm(vertex) == pytest.approx(radius, rel=1e-9)


def test_bounds_keep_the_box_and_rates_and_bring_a_measured_q_back():
    robot = make_robot(2)
    q = robot.initial_configuration()
    lengths = robot.layout.lengths
    q[lengths[0]] = robot.max_length + 1e-3  # outside its box
    rows = numbers(controller("qp", robot, q, np.random.default_rng(0)), q, np.zeros(3)).rows
    lb, ub = rows["bounds.lb"], rows["bounds.ub"]
    assert lb[lengths[0]] == ub[lengths[0]] == pytest.approx(-1e-3)  # back in one step
    s = make_controller("qp", robot).settings
    j = robot.layout.insertion
    assert ub[j] == pytest.approx(min(robot.upper[j] - q[j], s.insertion_rate * DT))
    assert lb[j] == pytest.approx(max(robot.lower[j] - q[j], -s.insertion_rate * DT))


def test_padding_is_exact(monkeypatch):
    """Larger capacities (more zero-prior components, more zero-weight grid stages) change nothing."""
    rng = np.random.default_rng(11)
    robot = make_robot(3)
    q = random_configuration(robot, rng, "random")
    q[2] = 0.05  # deep inside: a long grid
    ctrl = controller("qp", robot, q, rng)
    tight = numbers(ctrl, q, np.zeros(3))
    m = ctrl.model
    k, t = stepfunction.capacities(m.n_components, len(tight.targets.curve_s))
    assert k >= m.n_components and t >= len(tight.targets.curve_s)
    monkeypatch.setattr(stepfunction, "capacities", lambda k_, t_: (4 * k, t + 32))
    loose = numbers(ctrl, q, np.zeros(3))
    for f in ("target", "covariance", "weight", "V", "curve", "gmr_mean"):
        np.testing.assert_allclose(getattr(loose.targets, f), getattr(tight.targets, f), rtol=0, atol=1e-12)
    np.testing.assert_allclose(loose.rows["cost.A"], tight.rows["cost.A"], rtol=0, atol=1e-15)


def test_capacities_cover_the_sizes():
    assert stepfunction.capacities(1, 2) == (8, 16)
    assert stepfunction.capacities(8, 16) == (8, 16)
    assert stepfunction.capacities(9, 17) == (16, 32)
    assert stepfunction.capacities(200, 40) == (256, 48)


def test_learned_path_is_the_lqr_curve_of_the_mixture():
    """Controller.learned_path: the retraction's path, from the port along the learned curve."""
    rng = np.random.default_rng(13)
    robot = make_robot(3)
    q = random_configuration(robot, rng, "random")
    q[2] = 0.04
    ctrl = controller("qp", robot, q, rng)
    m = ctrl.model
    path = ctrl.learned_path(q)
    tip_distance = robot.layout.tip_distance(q)
    ds = robot.rest_length / 5
    grid = np.linspace(0, tip_distance, max(2, int(np.ceil(tip_distance / ds)) + 1))
    mu, sig = flexopt.gmr(m.priors, m.means, m.covariances, grid, [0], [1, 2, 3], reg=GMR_REG)
    curve = flexopt.lqr_track(mu, sig, grid[1], R=ctrl.settings.R, length_scale=robot.rest_length,
                              x0=np.concatenate([np.zeros(3), robot.carrier_axis(q)]))
    for s in np.linspace(0, tip_distance, 17):
        np.testing.assert_allclose(path(s), curve.at(s), atol=1e-9)
    np.testing.assert_allclose(path(0.0), 0.0, atol=1e-12)
    np.testing.assert_allclose(path(-0.03), -0.03 * robot.carrier_axis(q), atol=1e-15)
    # a path of another mixture, as a retraction that keeps the one of its start
    other = random_mixture(robot, q, rng)
    path2 = ctrl.learned_path(q, {"gmm_priors": other.priors, "gmm_means": other.means,
                                  "gmm_covariances": other.covariances})
    assert np.linalg.norm(path2(tip_distance / 2) - path(tip_distance / 2)) > 1e-6


def square():
    x = ca.SX.sym("x", 2)
    return ca.Function("flexopt_test_square", [x], [x * x])


def test_compiled_functions_are_cached_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXOPT_CACHE", str(tmp_path))
    fun = compiled.compile_c(square())
    assert isinstance(fun, ca.Function)
    assert len(list(tmp_path.glob("flexopt_test_square-*.so"))) == 1
    np.testing.assert_allclose(np.asarray(fun([2.0, 3.0])).ravel(), [4.0, 9.0])
    again = compiled.compile_c(square())
    assert len(list(tmp_path.glob("flexopt_test_square-*.so"))) == 1  # loaded, not rebuilt
    np.testing.assert_allclose(np.asarray(again([1.5, -1.0])).ravel(), [2.25, 1.0])


def test_without_a_compiler_the_virtual_machine_runs_it(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fun = compiled.compile_c(square())
    assert any("virtual machine" in str(w.message) for w in caught)
    np.testing.assert_allclose(np.asarray(fun([2.0, 3.0])).ravel(), [4.0, 9.0])
    monkeypatch.setenv("FLEXOPT_NO_COMPILE", "1")
    monkeypatch.delenv("CC")
    for f in (square(),):
        assert compiled.compile_c(f) is f


def test_the_virtual_machine_gives_the_compiled_numbers():
    """settings.compiled=False: the same functions, evaluated by CasADi instead of as C."""
    rng = np.random.default_rng(5)
    robot = make_robot(2)
    q = random_configuration(robot, rng, "random")
    v = rng.normal(0, 0.02, 3)
    mixture = random_mixture(robot, q, rng).to_dict()
    steps = []
    for flag in (True, False):
        ctrl = make_controller("qp", robot, compiled=flag)
        ctrl.reset(q)
        ctrl.model = OnlineGMM.from_dict(mixture)
        steps.append(ctrl.step(q, v, DT).dq)
    assert_close(steps[1], steps[0], "dq")


@pytest.mark.slow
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
    model is used by the next build (each compared with a fresh controller given that model)."""
    rng = np.random.default_rng(9)
    robot = make_robot(3)
    q = random_configuration(robot, rng, "random")
    ctrl = controller("qp", robot, q, rng)
    v = rng.normal(0, 0.02, 3)

    def fresh(model):
        other = make_controller("qp", robot, compiled=False)
        other.reset(q)
        other.model = OnlineGMM.from_dict(model)
        if ctrl.explored is not None:  # the step uses it too
            other.explored = ExploredPath.from_dict(ctrl.explored.to_dict())
        return other
    for _ in range(3):
        expected = fresh(ctrl.model.to_dict()).step(q, v, DT).dq
        assert_close(ctrl.step(q, v, DT).dq, expected, "dq")
    other = random_mixture(robot, q, rng).to_dict()
    ctrl.model = OnlineGMM.from_dict(other)
    assert_close(ctrl.build(q, v, DT).P, fresh(other).build(q, v, DT).P, "P")
