"""Where the body has been (flexopt.learning.swept) and the retraction's hold to it: the index
against brute force, the thinning per trace, the rows and their slack against an LP oracle, the
state a controller keeps of it, and the hold during a retraction."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import flexopt
from flexopt.control import make_controller
from flexopt.control.state import ControllerState
from flexopt.learning.swept import SweptSpace
from flexopt.robot import load_spec
from flexopt.sim.scenegen import random_scene
from flexopt.sim.simulator import Simulation
from test_controllers import DT, make_robot, random_configuration, random_mixture
from test_explored import assert_explored_slack_as_the_lp_says
from test_retraction import CHAINS


@settings(max_examples=30, deadline=None)
@given(steps=st.integers(1, 400), traces=st.integers(1, 12), seed=st.integers(0, 2 ** 31))
def test_the_nearest_vertex_is_the_brute_force_one_and_a_trace_keeps_what_moved(steps, traces, seed):
    rng = np.random.default_rng(seed)
    space = SweptSpace(0.001, traces)
    walk = np.cumsum(rng.normal(0, 0.0007, (steps, traces, 3)), 0)
    inside = rng.random((steps, traces)) < 0.8
    kept, cells = [], set()
    last = np.full((traces, 3), np.nan)
    for points, mask in zip(walk, inside):
        # what a trace keeps: inside, a spacing from its own last vertex (the first always), and in
        # a cell of side spacing / sqrt 3 that holds none of its own vertices yet
        far = mask & ~(np.linalg.norm(points - last, axis=1) < 0.001)
        new = []
        for i in np.flatnonzero(far):
            cell = (i, *np.floor(points[i] / (0.001 / np.sqrt(3))).astype(int))
            if cell not in cells:
                cells.add(cell)
                new.append(i)
        kept.extend(points[new])
        last[new] = points[new]
        assert space.add(points, mask) == len(new)
    assert np.array_equal(space.vertices, np.reshape(kept, (-1, 3)))
    if inside.any():  # every position inside is within a spacing of a kept vertex
        seen = walk[inside]
        assert np.linalg.norm(seen[:, None] - space.vertices[None], axis=-1).min(1).max() <= 0.001 + 1e-12
    queries = rng.normal(0, 0.01, (25, 3)) + walk[-1, 0]
    closest, d = space.nearest(queries)
    if len(space):
        brute = np.linalg.norm(queries[:, None] - space.vertices[None], axis=-1).min(1)
        np.testing.assert_allclose(d, brute, atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(queries - closest, axis=1), d, atol=1e-15)
    else:
        assert np.array_equal(d, np.zeros(25))  # nothing known: nothing is off
    again = SweptSpace.from_dict(space.to_dict())
    assert np.array_equal(again.nearest(queries)[1], d)
    more = walk[-1] + 0.01
    assert again.add(more, np.ones(traces, bool)) == space.add(more, np.ones(traces, bool))
    assert np.array_equal(again.vertices, space.vertices)


def test_a_body_that_comes_back_where_it_has_been_adds_nothing():
    """A periodic motion (the soak's case) grows the cloud in its first period only: the cloud
    holds the volume swept, not the time spent in it."""
    space = SweptSpace(0.001, 3)
    w = np.linspace(0, 20 * 2 * np.pi, 10000)  # 20 periods of 500 steps
    circle = 0.02 * np.stack([np.cos(w), np.sin(w), np.zeros_like(w)], 1)
    body = circle[:, None] + np.array([[0, 0, 0.01], [0, 0, 0.02], [0, 0, 0.03]])
    counts = []
    for k, points in enumerate(body):
        space.add(points, np.ones(3, bool))
        if (k + 1) % 500 == 0:
            counts.append(len(space))
    # one vertex a cell at most, and the cells are those the body passes through; the per-trace
    # thinning alone keeps counts[0] more vertices every period (3750 in the last ten)
    visited = {tuple(c) for c in np.floor(body.reshape(-1, 3) / (0.001 / np.sqrt(3))).astype(int)}
    assert counts[0] > 300 and len(space) <= len(visited)
    assert counts[-1] - counts[9] < counts[0]


def test_a_body_that_follows_itself_keeps_each_trace_as_on_a_single_pass():
    """The retraction's case: where one safety point passes where another has been, the cells
    are each trace's own, so the follower keeps as many vertices as the leader did; a space saved
    before the traces were kept counts every vertex in every trace's cells."""
    space = SweptSpace(0.001, 2)
    path = np.stack([np.zeros(400), np.zeros(400), np.linspace(0.0, 0.1, 400)], 1)
    for k in range(len(path)):
        space.add(np.stack([path[k], path[max(k - 20, 0)]]), np.ones(2, bool))
    traces = space.to_dict()["traces"]
    leader, follower = (space.vertices[traces == i] for i in (0, 1))
    # the follower stops 20 samples short of the leader: it has the leader's vertices up to there
    assert len(leader) > 80
    np.testing.assert_array_equal(follower, leader[leader[:, 2] <= path[-21, 2]])
    legacy = {key: value for key, value in space.to_dict().items() if key != "traces"}
    ahead = np.stack([leader[-1], leader[-1]])  # the follower jumps to the leader's last vertex
    assert SweptSpace.from_dict(legacy).add(ahead, np.ones(2, bool)) == 0
    assert SweptSpace.from_dict(space.to_dict()).add(ahead, np.ones(2, bool)) == 1


def test_a_body_at_rest_adds_nothing_and_bad_spacing_or_points_are_refused():
    space = SweptSpace(0.002, 2)
    points = np.array([[0.0, 0.0, 0.01], [0.0, 0.0, 0.02]])
    assert space.add(points, np.array([True, False])) == 1  # outside the patient: not kept
    assert space.add(points, np.array([True, True])) == 1  # the first trace has not moved
    assert space.add(points + [0.0, 0.001, 0.0], np.array([True, True])) == 0
    assert len(space) == 2
    with pytest.raises(flexopt.InputError, match="spacing"):
        SweptSpace(-1.0, 2)
    with pytest.raises(flexopt.InputError, match="add takes the 2 traces' points"):
        space.add(points[:1], np.array([True]))  # (its kernel indexes the traces unchecked)
    assert len(space) == 2


def held_case(rng, modules=3):
    """A controller that has swept a noisy copy of its body around q, held to it."""
    robot = make_robot(modules)
    q = random_configuration(robot, rng, "random")
    q[robot.layout.insertion] = rng.uniform(0.0, 0.1)
    ctrl = make_controller("qp", robot, compiled=False)  # a few steps per random size
    ctrl.reset(q)
    ctrl.model = random_mixture(robot, q, rng)
    sigma = ctrl.safety_sigma
    for _ in range(30):
        ctrl.swept.add(robot.point(q, sigma) + rng.normal(0, 0.003, (len(sigma), 3)), np.ones(len(sigma), bool))
    ctrl.hold_to_swept()
    return robot, q, ctrl


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31))
def test_the_held_rows_have_zero_slack_whenever_they_can_be_kept(seed):
    """An LP (HiGHS) over the hard rows with the held rows at zero slack decides (as for the
    explored-space rule): when it finds a step, the QP's slack is 0; when it finds none, > 0."""
    rng = np.random.default_rng(seed)
    robot, q, ctrl = held_case(rng, int(rng.integers(2, 5)))
    v = rng.normal(size=3) * 0.01
    assert "explored" in ctrl.build(q, v, DT).g_rows  # held, the rule's rows are there without explored_rule
    result = assert_explored_slack_as_the_lp_says(ctrl, q, v)
    assert result.explored_distance > 0  # the noisy copy: the body is off it somewhere


def test_held_the_space_is_frozen_and_the_state_keeps_it_and_the_hold():
    rng = np.random.default_rng(3)
    robot, q, ctrl = held_case(rng)
    v = np.array([0.01, 0.0, 0.01])
    n = len(ctrl.swept)
    ctrl.step(q, v, DT)
    assert len(ctrl.swept) == n  # held: the body's new places are not where it has been
    state = ControllerState.from_arrays(ctrl.state().to_arrays())
    assert state.held and np.array_equal(state.swept["vertices"], ctrl.swept.vertices)
    other = make_controller("qp", robot, ctrl.settings)
    other.restore(dataclasses.replace(state))
    expected = ctrl.step(q, v, DT).dq
    assert np.array_equal(other.step(q, v, DT).dq, expected)
    ctrl.hold_to_swept(False)
    assert "explored" not in ctrl.build(q, v, DT).g_rows
    ctrl.step(q, v, DT)
    assert len(ctrl.swept) > n  # let go, it grows again


def test_an_unheld_controller_records_its_safety_points_inside_the_patient():
    robot = make_robot(3)
    ctrl = make_controller("qp", robot)
    q = robot.initial_configuration()
    ctrl.reset(q)
    for _ in range(20):
        q = q + ctrl.step(q, np.array([0.0, 0.0, 0.02]), DT).dq
    v = ctrl.swept.vertices
    assert len(v) > 0 and not ctrl.held
    inside = robot.layout.distance(q, ctrl.safety_sigma) > 0
    # the tip's last sample is among them (the step adds the q it was given, as the model does)
    assert inside[-1] and np.min(np.linalg.norm(v - robot.point(q, ctrl.safety_sigma[-1]), axis=1)) < 2 * ctrl.swept.spacing


@pytest.mark.slow
def test_the_retraction_holds_the_body_and_lets_it_go_when_it_stalls_or_ends():
    """Corner scenes on a model written from the README (as test_retraction's). Held from the
    retraction's first step; let go for good when the tip has stalled for Simulation.STALL or when
    it ends. Of these two seeds, one stalls along the learned path (at the paper's resolution of
    the learned model, which they were found with) and one is let go at its end; which one does
    moves with every change of the controller, so both are run and each kind must occur once.
    While held with zero slack, the next step is within swept_delta of where the body has been,
    to second order."""
    spec = load_spec(CHAINS / "chain-3.yaml")
    kinds = set()
    for seed in (2, 5):
        problem = random_scene(spec, seed, dt=0.02, random_motions=0, retract=0.02).with_retraction_along("learned")
        sim = Simulation(problem, "qp", {"lam": spec.rest_length, "sample_std": spec.radius / 2})
        held = []
        sim.run(lambda s: held.append(s.ctrl.held))
        held, phase = np.asarray(held), np.asarray(sim.rows["phase"])
        retracting = phase == phase.max()
        assert sim.retraction["done"] and sim.retraction["success"]
        assert not held[~retracting].any() and held[retracting][0] and not held[-1]
        first_free = np.flatnonzero(retracting & ~held)[0]
        assert not held[first_free:].any()  # let go for good
        if first_free < len(held) - 1:  # before the end: after a stall, not before
            scale = np.asarray(sim.rows["tip_scaled"])
            steps = int(round(Simulation.STALL / problem.dt))
            assert scale[first_free - steps + 1:first_free + 1].all()
            kinds.add("stall")
        else:
            kinds.add("end")
        distance, slack = np.asarray(sim.rows["explored_distance"]), np.asarray(sim.rows["explored_slack"])
        assert distance[retracting].max() > 0 and distance[~retracting].max() == 0
        kept = (retracting & held & (slack <= 1e-9))[:-1]
        assert kept.sum() > 0.5 * (retracting & held).sum()
        # a distance is convex: its tangent row is a lower bound, and the step may end beyond
        # delta by the second-order term (|lateral step|^2 / 2d), which the next step's rows take
        # back; largest measured: 1.86 delta, at a tip-scaled step of seed 5's stall
        after = distance[1:][kept]
        assert np.mean(after <= sim.ctrl.swept_delta + 1e-4) >= 0.9 and after.max() <= 2 * sim.ctrl.swept_delta
    assert kinds == {"stall", "end"}


def test_the_retraction_never_bends_a_module_past_the_most_it_bent_on_the_way_in():
    """StraightAtPortLimit's bending_cap closes the cone at each module's cap: a step toward more
    bending than the cap is refused, the zero step is admitted, and a module already past its
    cap may not bend further."""
    from flexopt.control.limits.port import StraightAtPortLimit

    robot = make_robot(3)
    q = robot.initial_configuration()
    lay = robot.layout
    q[lay.insertion] = 3 * robot.rest_length  # every base well inside: the cone is wide open
    q[lay.bending[0, 0]], q[lay.bending[1, 0]] = 0.2, 0.5
    cap = np.array([0.3, 0.4, 0.3])
    for limit, refused in ((StraightAtPortLimit(robot.rest_length), False), (StraightAtPortLimit(robot.rest_length, bending_cap=cap), True)):
        g, h = limit.inequalities(robot, q, DT)
        assert np.all(h >= 0)  # the zero step
        more = np.zeros(robot.n_dof)
        more[lay.bending[0, 0]] = 0.15  # module 1 to 0.35 rad: past its cap of 0.3
        assert np.any(g @ more > h) == refused
        grow = np.zeros(robot.n_dof)
        grow[lay.bending[1, 0]] = 0.01  # module 2 is past its cap already: it may not grow
        assert np.any(g @ grow > h) == refused
        back = -grow
        assert np.all(g @ back <= h + 1e-12)
