"""Tasks, limits and priorities of the body QP: the extension point (a limit written
outside the package), the tube's slack against an LP, the tip-distance task, the closest-point
baseline's choice, the stationary LQR in a controller, and the fallback order."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import flexopt
from flexopt.control import make_controller, priorities
from flexopt.control.limits import limit_violation
from flexopt.learning import OnlineGMM

from test_controllers import DT, Limits, algorithm_3, make_robot, random_configuration, random_mixture


class HalfSpace:
    """A limit written outside the package: the body point at sigma stays in the half-space
    through its current position whose outward normal is ``normal`` (linearised: n' J dq <= 0)."""

    def __init__(self, sigma: float, normal, name: str = "half_space"):
        self.sigma, self.normal, self.name = sigma, np.asarray(normal, float), name

    def inequalities(self, robot, q, dt):
        return self.normal[None, :] @ robot.point_jacobian(q, self.sigma), np.zeros(1)


def test_a_user_limit_holds_on_every_optimal_step_with_the_tip_met():
    robot = make_robot(3)
    rng = np.random.default_rng(21)
    sigma = robot.n_modules / 2
    checked = 0
    for trial in range(12):
        q = random_configuration(robot, rng, "random")
        limit = HalfSpace(sigma, rng.normal(size=3))
        ctrl = make_controller("qp", robot, limits=[limit])
        ctrl.reset(q)
        ctrl.model = random_mixture(robot, q, rng)
        for _ in range(50):
            v = rng.normal(size=3) * rng.choice([0.005, 0.03, 0.2])
            g, h = limit.inequalities(robot, q, DT)
            before = robot.point(q, sigma)
            result = ctrl.step(q, v, DT)
            if result.status == "optimal":
                assert float((g @ result.dq - h)[0]) <= 1e-9
                assert result.tip_residual <= 1e-9
                # the point itself moves into the half-space to second order in the step
                moved = robot.point(q + result.dq, sigma) - before
                # (second-order term bounded by the body's length times |dq|^2)
                assert limit.normal @ moved <= robot.n_modules * robot.max_length * np.linalg.norm(result.dq) ** 2
                checked += 1
            assert limit_violation(robot, q + result.dq) <= 1e-9
            q = q + result.dq
    assert checked >= 200


def test_the_same_limit_removed_no_longer_binds():
    robot = make_robot(3)
    rng = np.random.default_rng(22)
    q = random_configuration(robot, rng, "random")
    q[robot.layout.insertion] = 0.02
    v = np.array([0.02, 0.0, 0.01])
    mixture = random_mixture(robot, q, rng).to_dict()

    def step(ctrl):
        ctrl.reset(q)
        ctrl.model = OnlineGMM.from_dict(mixture)
        return ctrl.step(q, v, DT)
    ctrl = make_controller("qp", robot)
    free = step(ctrl).dq
    # forbid the way the middle of the body moves in the free step
    limit = HalfSpace(1.5, robot.point_jacobian(q, 1.5) @ free, "no_sweep")
    ctrl.add_limit(limit)
    held = step(ctrl)
    g, h = limit.inequalities(robot, q, DT)
    assert held.status == "optimal" and held.tip_residual <= 1e-9
    assert float((g @ held.dq - h)[0]) <= 1e-9 and "no_sweep" in held.active
    ctrl.remove_limit(limit)
    np.testing.assert_allclose(step(ctrl).dq, free, atol=1e-12)
    with pytest.raises(flexopt.ConfigError, match="not one of this controller's limits"):
        ctrl.remove_limit(limit)
    with pytest.raises(flexopt.ConfigError, match="has no constraint"):
        ctrl.add_limit(object())
    with pytest.raises(flexopt.ConfigError, match="takes no limits"):
        make_controller("pinv", robot, limits=[limit])


class Impossible:
    """A limit that dq = 0 breaks already (h < 0 on a row that only the insertion moves)."""

    name = "impossible"

    def inequalities(self, robot, q, dt):
        g = np.zeros((1, robot.n_dof))
        g[0, robot.layout.insertion] = 1.0
        return g, np.array([-1.0])  # the insertion would have to step back a metre


def test_an_infeasible_user_limit_is_relaxed_and_reported():
    robot = make_robot(2)
    q = robot.initial_configuration()
    ctrl = make_controller("qp", robot, limits=[Impossible()])
    ctrl.reset(q)
    result = ctrl.step(q, np.array([0.0, 0.0, 0.01]), DT)
    assert result.status == "limits_relaxed"
    assert result.relaxed == ["impossible"]
    assert limit_violation(robot, q + result.dq) <= 1e-9  # the built-in limits still hold
    assert np.all(np.isfinite(result.dq))


def test_a_limit_returning_bad_rows_is_refused_in_one_line():
    class Bad:
        def inequalities(self, robot, q, dt):
            return np.zeros((2, 3)), np.zeros(2)
    robot = make_robot(2)
    ctrl = make_controller("qp", robot, limits=[Bad()])
    with pytest.raises(flexopt.InputError, match=r"limit 'Bad': inequalities must return G of shape \(k, 9\)"):
        ctrl.step(robot.initial_configuration(), np.zeros(3), DT)


def test_the_tube_slack_is_zero_whenever_the_tube_can_be_kept():
    """An LP (HiGHS) over the hard rows with the tube rows at zero slack decides; the QP's slack
    must then be 0 (the linear term of the slack penalty makes it exact); otherwise positive."""
    robot = make_robot(3)
    rng = np.random.default_rng(31)
    seen = {True: 0, False: 0}
    for _ in range(80):
        q = random_configuration(robot, rng, "random")
        q[robot.layout.insertion] = rng.uniform(0.0, 0.1)  # the body inside: no trocar rows
        # the explored-space rule off: its own slack is tested in test_explored.py
        ctrl = make_controller("qp", robot, tube_bound=float(rng.uniform(0.3, 1.5)), explored_rule=False)
        ctrl.reset(q)
        ctrl.model = random_mixture(robot, q, rng)
        v = rng.normal(size=3) * 0.01
        problem = ctrl.build(q, v, DT)
        if "tube" not in problem.g_rows:
            continue
        limits = Limits(problem)
        n, rows = problem.n_dq, problem.g_rows["tube"]
        g_all = np.vstack([limits.G, problem.G[rows, :n]])
        h_all = np.concatenate([limits.h, problem.h[rows]]) - 1e-7
        eq = problem.eq_rows
        res = linprog(np.zeros(n), A_ub=g_all, b_ub=h_all, A_eq=problem.A[:, :n], b_eq=problem.b,
                      bounds=list(zip(limits.lb + 1e-7, limits.ub - 1e-7)), method="highs")
        result = ctrl.step(q, v, DT)
        if result.status != "optimal":
            continue
        feasible = res.status == 0
        seen[feasible] += 1
        if feasible:
            assert result.tube_slack <= 1e-9, result.tube_slack
        assert "trocar" not in eq
    assert seen[True] >= 5


def test_the_tube_slack_is_reported_when_the_tube_cannot_be_kept():
    robot = make_robot(2)
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.03
    ctrl = make_controller("qp", robot, tube_bound=1.0)
    ctrl.reset(q)  # the learned body is straight along the axis
    bent = q.copy()
    bent[robot.layout.bending[0, 0]] = 1.2  # far outside the tube: one step cannot come back
    result = ctrl.step(bent, np.zeros(3), DT)
    assert result.status == "optimal" and result.tube_slack > 0.1


def test_the_tip_distance_task_drives_the_tip_distance_to_the_learned_one():
    robot = make_robot(3)
    rng = np.random.default_rng(41)
    for _ in range(5):
        q = random_configuration(robot, rng, "random")
        q[robot.layout.insertion] = 0.02
        ctrl = make_controller("qp", robot, distance_weight=1e8, tube_bound=0.0)
        ctrl.reset(q)
        ctrl.model = random_mixture(robot, q, rng)
        m = ctrl.model
        tip = robot.point(q, float(robot.n_modules))
        learned = flexopt.gmr(m.priors, m.means, m.covariances, tip[None], [1, 2, 3], [0])[0][0, 0]
        problem = ctrl.build(q, np.zeros(3), DT)
        a_ls, b_ls = problem.cost_rows
        row = problem.cost_blocks["tip_distance"]
        gain_dt = min(ctrl.settings.gain * DT, 1.0)
        distance = robot.layout.tip_distance(q)
        assert b_ls[row][0] == pytest.approx(1e4 * gain_dt * (learned - distance), rel=1e-9, abs=1e-12)
        fd = np.array([(robot.layout.tip_distance(q + 1e-6 * e) - robot.layout.tip_distance(q - 1e-6 * e)) / 2e-6
                        for e in np.eye(robot.n_dof)])
        np.testing.assert_allclose(a_ls[row][0], 1e4 * fd, atol=1e-3)
        result = ctrl.step(q, np.zeros(3), DT)
        wanted = gain_dt * (learned - distance)
        step = robot.layout.tip_distance(q + result.dq) - distance
        if not result.active:  # nothing binds: the heavy task is met
            assert step == pytest.approx(wanted, rel=1e-3, abs=1e-9)
        else:
            assert step * wanted >= 0  # toward it, as far as the limits allow


def test_closest_attracts_each_point_to_the_nearest_demonstration():
    robot = make_robot(2)
    rng = np.random.default_rng(51)
    q = random_configuration(robot, rng, "random")
    q[robot.layout.insertion] = 0.01
    ctrl = make_controller("closest", robot)
    ctrl.reset(q)
    for _ in range(20):  # some tip samples beside the initial backbone
        ctrl.step(q + rng.normal(0, 1e-3, robot.n_dof) * (robot.upper > robot.lower), rng.normal(size=3) * 0.01, DT)
    demos = ctrl.state().demos
    v = np.array([0.01, -0.005, 0.0])
    result = ctrl.step(q, v, DT)
    sigma = ctrl.sigma
    P, J = robot.point(q, sigma), robot.point_jacobian(q, sigma)
    delta = robot.layout.tip_distance(q) - ctrl.nominal_length * (robot.n_modules - sigma)
    query = np.column_stack([delta, P])
    nearest = demos[np.argmin(((query[:, None, :] - demos[None, :, :]) ** 2).sum(-1), axis=1), 1:]
    V = min(ctrl.settings.gain * DT, 1.0) * (nearest - P)
    expected = algorithm_3(robot.point_jacobian(q, float(robot.n_modules)), v * DT, J, V)
    np.testing.assert_allclose(result.dq, expected, atol=1e-12)


def test_the_stationary_lqr_option_steps_inside_the_limits():
    robot = make_robot(3)
    rng = np.random.default_rng(61)
    q = random_configuration(robot, rng, "random")
    q[robot.layout.insertion] = 0.03
    finite, stationary = (make_controller("qp", robot, infinite_horizon=flag, compiled=False) for flag in (False, True))
    mixture = random_mixture(robot, q, rng).to_dict()
    results = []
    for ctrl in (finite, stationary):
        ctrl.reset(q)
        ctrl.model = OnlineGMM.from_dict(mixture)
        results.append(ctrl.step(q, np.array([0.0, 0.01, 0.0]), DT))
    for r in results:
        assert r.tip_residual <= 1e-9 and limit_violation(robot, q + r.dq) <= 1e-9
    assert not np.allclose(results[0].targets.curve, results[1].targets.curve)  # eq. 9 is another curve


def test_the_fallback_order_is_the_priorities_table():
    names = [a.status for a in priorities.FALLBACK if not a.planned_only]
    assert names == ["optimal", "orientation_relaxed", "trocar_relaxed", "tip_scaled", "limits_relaxed"]
    assert all("orientation" in a.relax for a in priorities.FALLBACK[1:])
    # a planned command (the retraction) is slowed before the port gives way
    first_trocar = next(i for i, a in enumerate(priorities.FALLBACK) if "trocar" in a.relax)
    assert any(a.planned_only and a.scale_tip for a in priorities.FALLBACK[:first_trocar])
    assert any(a.planned_only and "user" in a.relax for a in priorities.FALLBACK[:first_trocar])
    soft = dict(priorities.SOFT)
    assert soft["follow_the_leader"] == "lateral_weight" and soft["body"] == 1.0


def test_a_built_in_limit_is_also_a_user_limit_with_the_same_rows():
    from flexopt.control.limits import BendingLimit, TiltLimit, TubeLimit

    robot = make_robot(3)
    rng = np.random.default_rng(71)
    q = random_configuration(robot, rng, "limits")
    ctrl = make_controller("qp", robot)
    ctrl.reset(q)
    problem = ctrl.build(q, np.zeros(3), DT)
    for limit in (TiltLimit(16), BendingLimit(16)):
        g, h = limit.inequalities(robot, q, DT)
        block = problem.g_rows[limit.name]
        np.testing.assert_allclose(g, problem.G[block, :problem.n_dq], atol=1e-15)
        np.testing.assert_allclose(h, problem.h[block], atol=1e-15)
    # passed as a user limit it changes nothing: the same rows twice
    twice = make_controller("qp", robot, limits=[TiltLimit(16)])
    twice.reset(q)
    v = np.array([0.01, 0.02, 0.0])
    np.testing.assert_allclose(twice.step(q, v, DT).dq, ctrl.step(q, v, DT).dq, atol=1e-12)
    with pytest.raises(flexopt.ConfigError, match="limit 'tube' needs the step's"):
        TubeLimit().inequalities(robot, q, DT)
