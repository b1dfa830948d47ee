"""The explored-space rule, the forbidden zones and the bending-energy task: the polyline index
against brute force, the rows against finite differences, the slack against an LP oracle, a zone
given mid-run, and the state they add to a controller."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from scipy.optimize import linprog

import flexopt
from flexopt.control import ControllerSettings, make_controller
from flexopt.control.limits.points import ExploredLimit, ForbiddenLimit, sagitta_margin
from flexopt.control.zones import zone_from_dict
from flexopt.learning.explored import ExploredPath
from flexopt.sim.problem import problem_from_dict
from flexopt.sim.metrics import write_run
from flexopt.sim.simulator import simulate
from test_controllers import DT, Limits, make_robot, random_configuration, random_mixture


def brute_force(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance of each point to the nearest segment of the polyline, over every segment."""
    if len(vertices) == 1:
        return np.linalg.norm(points - vertices[0], axis=1)
    a, b = vertices[:-1], vertices[1:]
    ab = b - a
    t = np.clip(((points[:, None] - a) * ab).sum(-1) / np.maximum((ab ** 2).sum(-1), 1e-300), 0, 1)
    return np.linalg.norm(points[:, None] - (a + t[..., None] * ab), axis=-1).min(1)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 3000), seed=st.integers(0, 2 ** 31))
def test_the_nearest_segment_is_found_as_brute_force_finds_it(n, seed):
    """Tree and tail together (any size) give the brute-force distance to within half the spacing
    (the long steps of this random walk are cut into vertices), never less, near the path and
    far from it (where a k-d tree prunes least)."""
    rng = np.random.default_rng(seed)
    path = ExploredPath(0.001)
    for p in np.cumsum(rng.normal(0, 0.002, (n, 3)), 0):
        path.add(p)
    v = path.vertices
    queries = v[rng.integers(0, len(v), 20)] + rng.normal(0, 0.003, (20, 3)) * rng.choice([1.0, 30.0], (20, 1))
    closest, d = path.nearest(queries)
    np.testing.assert_allclose(d, np.linalg.norm(queries - closest, axis=1), atol=1e-12)
    assert np.all(d <= brute_force(v, queries) + 0.0005)
    assert np.all(d >= brute_force(v, queries) - 1e-12)  # never nearer than the truth
    again = ExploredPath.from_dict(path.to_dict())
    assert np.array_equal(again.nearest(queries)[1], d)


def test_a_resting_tip_adds_no_vertex_and_bad_spacing_is_refused():
    path = ExploredPath(0.002, np.zeros((1, 3)))
    assert not path.add(np.array([0.0, 0.0, 0.001]))
    assert path.add(np.array([0.0, 0.0, 0.003]))
    assert len(path) == 3  # the 3 mm step cut in two pieces of at most 2 mm
    np.testing.assert_allclose(path.vertices[1], [0.0, 0.0, 0.0015])
    with pytest.raises(flexopt.InputError, match="spacing"):
        ExploredPath(0.0)
    with pytest.raises(flexopt.InputError, match=r"distance rows: .* must agree, got \(2, 3\), \(1, 3, 4\)"):
        path.distance_rows(np.zeros((2, 3)), np.zeros((1, 3, 4)), np.ones(2, bool), 0.001)


def explored_case(rng, modules=3):
    """A controller whose explored path is a wiggly line near its body at q."""
    robot = make_robot(modules)
    q = random_configuration(robot, rng, "random")
    q[robot.layout.insertion] = rng.uniform(-0.05, 0.1)
    ctrl = make_controller("qp", robot, explored_rule=True, compiled=False)  # a few steps per random size
    ctrl.reset(q)
    ctrl.model = random_mixture(robot, q, rng)
    sigma = np.linspace(0, modules, 60)
    for p in robot.point(q, sigma) + rng.normal(0, 0.01, (60, 3)):
        ctrl.explored.add(p)
    return robot, q, ctrl


@pytest.mark.parametrize("seed", range(4))
def test_explored_and_forbidden_rows_are_the_first_order_change_of_their_distances(seed):
    rng = np.random.default_rng(seed)
    robot, q, ctrl = explored_case(rng)
    sigma, layout = ctrl.safety_sigma, robot.layout
    distance = layout.distance(q, sigma)
    zone = zone_from_dict({"type": "ellipsoid", "center": list(robot.point(q, 1.5) + [0.03, 0, 0]),
                           "semi_axes": [0.01, 0.02, 0.015], "rotation": [0.3, 0.2, 0.1]})
    P, J = robot.point(q, sigma), np.stack([robot.point_jacobian(q, s) for s in sigma])
    margin = sagitta_margin(layout, q, sigma, ctrl.settings.safety_points, robot.radius)
    explored = ExploredLimit().rows(ctrl.explored, P, J, distance, layout.tip_distance(q), ctrl.delta, robot.radius)
    forbidden = ForbiddenLimit().rows([zone], P, J, distance, robot.radius, margin, 1.0)
    assert len(explored.h) and len(forbidden.h)
    eps = 1e-6
    before = ctrl.explored.nearest(P[explored.points])
    for j in range(robot.n_dof):
        dq = np.zeros(robot.n_dof)
        dq[j] = eps
        plus, minus = robot.point(q + dq, sigma), robot.point(q - dq, sigma)
        # explored: distance to the point the row was made for, central differences
        change = (np.linalg.norm(plus[explored.points] - before[0], axis=1)
                  - np.linalg.norm(minus[explored.points] - before[0], axis=1)) / 2
        np.testing.assert_allclose(explored.G[:, j] * eps, change, rtol=1e-5, atol=1e-13)
        # forbidden: minus the change of the zone's distance (the margin is a constant of the step)
        change = (zone.signed_distance(plus[forbidden.points])[0] - zone.signed_distance(minus[forbidden.points])[0]) / 2
        np.testing.assert_allclose(forbidden.G[:, j] * eps, -change, rtol=1e-5, atol=1e-13)
    np.testing.assert_allclose(explored.h, ctrl.delta - before[1])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31))
def test_the_explored_slack_is_zero_whenever_the_rule_can_be_kept(seed):
    """An LP (HiGHS) over the hard rows with the explored rows at zero slack decides (as for
    the tube): when it finds a step, the QP's slack is 0; when it finds none, the slack is > 0."""
    rng = np.random.default_rng(seed)
    robot, q, ctrl = explored_case(rng, int(rng.integers(2, 5)))
    v = rng.normal(size=3) * 0.01
    if "explored" in ctrl.build(q, v, DT).g_rows:
        assert_explored_slack_as_the_lp_says(ctrl, q, v)


def assert_explored_slack_as_the_lp_says(ctrl, q, v):
    """The LP (HiGHS) over the hard rows with the explored rows at zero slack decides: when it
    finds a step, the QP's explored slack is 0; when it finds none, > 0. Returns the step."""
    problem = ctrl.build(q, v, DT)
    limits, n, rows = Limits(problem), problem.n_dq, problem.g_rows["explored"]
    res = linprog(np.zeros(n), A_ub=np.vstack([limits.G, problem.G[rows, :n]]),
                  b_ub=np.concatenate([limits.h, problem.h[rows]]) - 1e-7, A_eq=problem.A[:, :n], b_eq=problem.b,
                  bounds=list(zip(limits.lb + 1e-7, limits.ub - 1e-7)), method="highs")
    result = ctrl.step(q, v, DT)
    if result.status == "optimal" and res.status == 0:
        assert result.explored_slack <= 1e-9, result.explored_slack
    elif result.status == "optimal" and res.status == 2:  # infeasible: the slack makes the step possible
        assert result.explored_slack > 0
    return result


def test_the_explored_slack_is_reported_when_the_body_is_off_the_path():
    robot = make_robot(2)
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.03  # the whole body inside
    ctrl = make_controller("qp", robot, explored_rule=True)
    ctrl.reset(q)  # the path: the trocar point alone
    bent = q.copy()
    bent[robot.layout.bending[0, 0]] = 1.2
    result = ctrl.step(bent, np.zeros(3), DT)
    assert result.status == "optimal"
    assert result.explored_distance > 0.05 and result.explored_slack > 0.01


ZONE_SCENE = dict(name="zone", robot="stiff-flop-2", dt=0.01, obstacles=[],
                  tip_path=[{"to": [0.0, 0.0, 0.06], "duration": 3.0}, {"to": [0.05, 0.0, 0.06], "duration": 5.0}],
                  forbidden=[{"type": "sphere", "center": [0.025, 0.0, 0.03], "radius": 0.003, "from": 3.0}])


def zone_entry(record, zone, radius, after: float) -> float:
    """Deepest entry (m, > 0 inside) of the body (every backbone sample inside the patient) into
    ``zone`` grown by ``radius``, over the steps after ``after`` s."""
    a = record.arrays
    deepest = -np.inf
    for t, points, s in zip(a["t"], a["backbone"], a["backbone_s"]):
        if t > after and (s >= 0).any():
            deepest = max(deepest, float(radius - zone.signed_distance(points[s >= 0])[0].min()))
    return deepest


def test_a_zone_given_mid_run_is_never_entered_after_it_was_given(tmp_path):
    """The tip goes sideways; the body would sweep through the zone (it does without it); with the
    zone given at 3 s, no backbone sample (the dense ones, not only the controller's points)
    enters it from then on, and the tip still follows its command."""
    problem = problem_from_dict(ZONE_SCENE)
    zone = problem.forbidden[0][1]
    radius = problem.robot.radius
    without = simulate(dataclasses.replace(problem, forbidden=()), "qp")
    assert zone_entry(without, zone, radius, 3.0) > 0.002
    with_zone = simulate(problem, "qp")
    assert zone_entry(with_zone, zone, radius, 3.0) < 0
    a = with_zone.arrays
    assert np.all(a["forbidden_slack"] <= 1e-9)
    assert np.max(np.linalg.norm(a["tip"] - a["tip_ref"], axis=1)) < 1e-4
    write_run(with_zone, tmp_path)  # the run file carries the point limits' columns
    with np.load(tmp_path / "trajectory.npz") as saved:
        for column in ("explored_slack", "explored_distance", "forbidden_slack"):
            assert np.array_equal(saved[column], a[column])


def test_zones_and_the_explored_path_survive_a_saved_state():
    rng = np.random.default_rng(5)
    robot, q, ctrl = explored_case(rng)
    ctrl.forbid({"type": "sphere", "center": list(robot.point(q, 2.0) + [0.05, 0, 0]), "radius": 0.01})
    ctrl.forbid({"type": "halfspace", "point": [0.0, 0.0, 0.5], "normal": [0.0, 0.0, 1.0]})
    v = np.array([0.01, 0.0, 0.01])
    ctrl.step(q, v, DT)
    state = ctrl.state()
    other = make_controller("qp", robot, ctrl.settings)
    other.restore(dataclasses.replace(state))
    again = flexopt.control.state.ControllerState.from_arrays(state.to_arrays())
    third = make_controller("qp", robot, ctrl.settings)
    third.restore(again)
    expected = ctrl.step(q, v, DT).dq
    assert np.array_equal(other.step(q, v, DT).dq, expected)
    assert np.array_equal(third.step(q, v, DT).dq, expected)
    assert third.zones == ctrl.zones
    ctrl.allow(ctrl.zones[0])
    assert len(ctrl.zones) == 1
    with pytest.raises(flexopt.ConfigError, match="is not forbidden"):
        ctrl.allow({"type": "sphere", "center": [0, 0, 0], "radius": 1.0})


@pytest.mark.parametrize("zone, message", [
    ({"type": "cube", "center": [0, 0, 0.1]}, r"forbidden\[0\]\.type must be one of sphere, ellipsoid, halfspace"),
    ({"type": "sphere", "center": [0, 0, 0.1], "radius": -1, "from": 1}, r"forbidden\[0\]\.radius must be > 0"),
    ({"type": "sphere", "center": [0, 0, 0.1], "radius": 0.01, "form": 1}, r"forbidden\[0\]\.form: unknown key; did you mean from\?"),
    ({"type": "halfspace", "point": [0, 0, 0.1], "normal": [0, 0, 0]}, r"forbidden\[0\]\.normal must not be the zero vector"),
])
def test_bad_zones_in_a_problem_file_are_refused_in_one_line(zone, message):
    data = dict(ZONE_SCENE, forbidden=[zone])
    with pytest.raises(flexopt.ConfigError, match=message) as err:
        problem_from_dict(data, source="scene.yaml")
    assert "\n" not in str(err.value)


def test_the_bending_energy_task_spreads_a_bend_over_the_modules():
    """One module carries the whole bend; with the tip held (zero command), steps with the shape
    task lower the bending energy sum theta^2 / L (the carrier and the other modules take over)
    far below what the other tasks alone leave; the tip stays where it was."""
    robot = make_robot(3)
    q0 = robot.initial_configuration()
    q0[robot.layout.insertion] = 0.02
    q0[robot.layout.lengths] = 0.07
    q0[robot.layout.bending[2, 0]] = 1.2
    tip0 = robot.point(q0, 3.0)

    def settle(weight):
        ctrl = make_controller("qp", robot, shape_weight=weight, tube_bound=0.0)
        q = q0.copy()
        ctrl.reset(q)
        for _ in range(200):
            q = q + ctrl.step(q, np.zeros(3), DT).dq
        assert np.linalg.norm(robot.point(q, 3.0) - tip0) < 1e-3
        bends = np.hypot(q[robot.layout.bending[:, 0]], q[robot.layout.bending[:, 1]])
        return bends, float(np.sum(bends ** 2 / q[robot.layout.lengths]))

    kept, energy0 = settle(0.0)
    spread, energy = settle(1.0)
    assert energy < 0.3 * energy0 and spread.max() < 0.5 * kept.max(), (kept, spread)


def test_near_the_port_the_rule_agrees_with_the_trocar():
    """The body enters on the trocar axis, where the tip went first: the explored path begins at
    the port and runs along the axis, so a straight insertion, then a turn off the axis, keeps
    the rule with zero slack at every step while the trocar holds exactly (never relaxed) and
    the tip follows its command."""
    problem = problem_from_dict(dict(
        name="port", robot="stiff-flop-3", dt=0.01, obstacles=[],
        tip_path=[{"to": [0.0, 0.0, 0.12], "duration": 4.0},
                  {"to": [0.03, 0.0, 0.16], "duration": 3.0}]))
    record = simulate(problem, "qp", {"explored_rule": True})
    a = record.arrays
    # the rule binds (a point at delta from the path) and is kept (at r / 40 it is slacked by 3 mm)
    delta = record.problem.robot.radius / 4
    assert a["explored_slack"].max() == 0.0 and a["explored_distance"].max() >= 0.99 * delta
    assert (a["status"] == "optimal").all()
    assert np.nanmax(a["trocar_error"]) <= 1e-6
    assert np.linalg.norm(a["tip"] - a["tip_ref"], axis=1).max() <= 5e-5


@pytest.mark.slow
def test_a_slacked_rule_does_not_slide_the_body_through_the_port():
    """benchmarks/explored-near-port (a 4-module body exploring 5 cm inside the port, written
    from the README alone): with the rule on, its slack bent the two modules outside the patient
    and the body point at distance 0 slid 15 mm out of the port. The trocar's slip bound
    (tasks.trocar) keeps it within trocar_slip along the body, plus the normal rows' second-order
    residual (measured: 0.52 mm over the whole run for the default bound of 0.5 mm)."""
    from pathlib import Path

    from flexopt.sim.metrics import run_metrics
    from flexopt.sim.problem import load_problem

    problem = load_problem(Path(__file__).parents[1] / "benchmarks" / "explored-near-port" / "scene.yaml")
    problem = dataclasses.replace(problem, tip_path=problem.tip_path[:3])  # to the slip, and on
    record = simulate(problem, "qp", {"explored_rule": True})
    m = run_metrics(record)
    assert record.arrays["explored_slack"].max() > 0  # the rule was slacked: the case of the bug
    assert m["trocar_error_max"] <= ControllerSettings().trocar_slip + 0.05e-3
