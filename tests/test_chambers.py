"""The chambers' strain ranges as hard rows of the QP (limits.chambers): a module at rest or full
length cannot bend, the largest bend reachable in every direction is at mid range (an LP on the
step's own rows, against ActuationSpec.largest_bend), random steps keep every chamber in range,
and the robot's limit checks and projection know the chambers."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import linprog

import flexopt
from flexopt.control import make_controller
from flexopt.control.limits import ChamberLimit, limit_violation, project_to_limits
from flexopt.control.limits.pressure import MARGIN
from flexopt.errors import ConfigError
from flexopt.robot.spec import RobotSpec, load_spec

DT = 0.01
#: The shipped actuated models: the STIFF-FLOP robots with their three chambers a module, and a tendon robot.
STIFF_FLOP_2, STIFF_FLOP_3, TENDON_3 = "stiff-flop-2", "stiff-flop-3", "tendon-3"


def strain_excess(robot, q) -> float:
    """The largest strain by which a chamber of q lies outside its range (<= 0 inside)."""
    shortest, longest = robot.actuation.length_range(robot.rest_length)
    lengths = robot.actuator_lengths(q)
    return max((shortest - lengths).max(), (lengths - longest).max()) / robot.rest_length


def inserted(robot, lengths) -> np.ndarray:
    """Straight modules of ``lengths`` (m), the base 20 mm past the port."""
    q = robot.initial_configuration()
    q[robot.layout.lengths] = lengths
    q[robot.layout.insertion] = 0.02
    return q


def directions(count: int) -> np.ndarray:
    """``count`` unit tip commands: sideways all around, and along the axis both ways."""
    a = 2 * np.pi * np.arange(count - 2) / (count - 2)
    return np.vstack([np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)]), [[0, 0, 1], [0, 0, -1]]])


@pytest.mark.parametrize("actuated", [True, False])
def test_a_module_at_rest_or_full_length_cannot_bend(actuated):
    """Module 1 at L0 and module 2 at 1.8 L0, their lengths held (a length rate of 1e-12 m/s):
    whatever the tip is commanded, neither bends (chamber rows exact: 2 dL / d at most). The same
    robot without chambers bends them (its polygon allows 3.14 rad at any length)."""
    robot = flexopt.load_robot(STIFF_FLOP_3)
    if not actuated:
        robot = flexopt.load_robot(dataclasses.replace(robot.spec, actuation=None))
    q0 = inserted(robot, [robot.rest_length, robot.max_length, robot.nominal_length])
    largest = mid = 0.0
    for v in 0.05 * directions(10):
        ctrl = make_controller("qp", robot, compiled=False, length_rate=1e-12)
        ctrl.reset(q0)
        q = q0.copy()
        for _ in range(5):
            q = q + ctrl.step(q, v, DT).dq
        largest = max(largest, robot.bending_angles(q)[:2].max())
        mid = max(mid, robot.bending_angles(q)[2])
    assert mid > 1e-3  # the module at mid range bends
    if actuated:
        assert largest <= 1e-9
    else:
        assert largest > 1e-2


def reach(problem, index: tuple[int, int], count: int = 36) -> float:
    """The largest bend of the module at ``index`` that the hard rows and bounds of ``problem``
    allow in every direction: the least over ``count`` directions of the LP's largest step
    along it (scipy's HiGHS, independent of the QP's solver)."""
    n = problem.n_dq
    keep = problem.hard_rows
    g, h = problem.G[keep, :n], problem.h[keep]
    bounds = list(zip(problem.lb[:n], problem.ub[:n]))
    out = np.inf
    for a in 2 * np.pi * np.arange(count) / count:
        c = np.zeros(n)
        c[index[0]], c[index[1]] = -np.cos(a), -np.sin(a)
        res = linprog(c, A_ub=g, b_ub=h, bounds=bounds, method="highs")
        assert res.status == 0
        out = min(out, -res.fun)
    return out


def test_the_largest_bend_in_every_direction_is_at_mid_range():
    """From a straight module at length L, one step of the QP's hard level (rates opened) reaches
    ActuationSpec.largest_bend(L) in every direction: 0 at L0 and 1.8 L0, 2 rad at 1.4 L0, less
    the pressure limit's margin (without gravity the pressures are the strains scaled, and their
    rows keep MARGIN of the range inside its ends: MARGIN (hi - lo) L0 / d, 4 mrad here)."""
    robot = flexopt.load_robot(STIFF_FLOP_2)
    act = robot.actuation
    ctrl = make_controller("qp", robot, compiled=False, bending_rate=1e3, length_rate=1e-12)
    lengths = np.linspace(robot.rest_length, robot.max_length, 9)
    reached = []
    for length in lengths:
        q = inserted(robot, [length, robot.nominal_length])
        ctrl.reset(q)
        reached.append(reach(ctrl.build(q, np.zeros(3), DT), tuple(robot.layout.bending[0])))
    margin = MARGIN * (act.strain[1] - act.strain[0]) * robot.rest_length / act.offset
    expected = [max(act.largest_bend(robot.rest_length, length) - margin, 0.0) for length in lengths]
    np.testing.assert_allclose(reached, expected, atol=1e-6)
    assert int(np.argmax(reached)) == 4 and reached[4] == pytest.approx(2.0 - margin, abs=1e-6)
    assert reached[0] <= 1e-9 and reached[-1] <= 1e-9


def test_random_qp_steps_keep_every_chamber_in_range():
    """A seeded random run of 400 qp steps on stiff-flop-3 (a new fast tip command every 20 steps,
    the base inside): no chamber leaves its range by more than 1e-9 in strain, and the ranges
    bind (the run is pressed against them, as near as the pressure limit's margin lets it)."""
    robot = flexopt.load_robot(STIFF_FLOP_3)
    rng = np.random.default_rng(7)
    q = inserted(robot, [robot.nominal_length] * 3)
    ctrl = make_controller("qp", robot, compiled=False)
    ctrl.reset(q)
    worst, pressed = -np.inf, 0
    for k in range(400):
        if k % 20 == 0:
            v = rng.normal(size=3)
            v *= rng.uniform(0.05, 0.3) / np.linalg.norm(v)
        q = q + ctrl.step(q, v, DT).dq
        excess = strain_excess(robot, q)
        worst = max(worst, excess)
        pressed += excess > -MARGIN * (robot.actuation.strain[1] - robot.actuation.strain[0]) - 1e-6
    assert worst <= 1e-9
    assert pressed >= 20


def test_the_chamber_rows_are_the_map_exactly():
    """G dq <= h of the chamber rows is l(q + dq) within range, to rounding, for any dq (the map
    is linear): the rows' slack is the range's."""
    robot = flexopt.load_robot(STIFF_FLOP_3)
    rng = np.random.default_rng(3)
    q = inserted(robot, [0.06, 0.07, 0.08])
    q[robot.layout.bending.ravel()] = rng.uniform(-0.5, 0.5, 6)
    g, h = ChamberLimit(3).inequalities(robot, q, DT)
    shortest, longest = robot.actuation.length_range(robot.rest_length)
    for _ in range(20):
        dq = rng.normal(0, 0.01, robot.n_dof)
        lengths = robot.actuator_lengths(q + dq)  # (M, n)
        expected = np.concatenate([np.concatenate([longest - row, row - shortest]) for row in lengths])
        np.testing.assert_allclose(h - g @ dq, expected, atol=1e-15)


def test_projection_lands_inside_the_chambers_and_keeps_what_is_inside():
    robot = flexopt.load_robot(STIFF_FLOP_3)
    rng = np.random.default_rng(11)
    for _ in range(200):
        q = robot.initial_configuration()
        q[robot.layout.bending.ravel()] = rng.uniform(-3.5, 3.5, 6)
        q[robot.layout.lengths] = rng.uniform(0.04, 0.1, 3)
        inside = project_to_limits(robot, q)
        assert limit_violation(robot, inside) == 0.0 and robot.within_limits(inside)
        np.testing.assert_array_equal(project_to_limits(robot, inside), inside)
    q = inserted(robot, [0.07, 0.07, 0.07])
    q[robot.layout.bending.ravel()] = [0.3, -0.2, 1.0, 1.0, 0.0, 0.1]
    np.testing.assert_array_equal(project_to_limits(robot, q), q)  # inside: unchanged
    q[robot.layout.bending[0]] = [2.5, 0.0]  # the +x chamber 25 mm short of 70 mm: 5 mm past L0
    assert limit_violation(robot, q) == pytest.approx(0.1) and not robot.within_limits(q)
    np.testing.assert_allclose(project_to_limits(robot, q)[robot.layout.bending[0]], [2.0, 0.0])


def test_models_without_the_block_keep_the_bending_circle():
    robot = flexopt.load_robot("surgical-4")
    assert robot.actuation is None
    q = robot.initial_configuration()
    q[robot.layout.bending[0]] = [3.0, 1.0]
    assert limit_violation(robot, q) == pytest.approx(np.hypot(3.0, 1.0) - robot.max_bending)
    assert np.hypot(*project_to_limits(robot, q)[robot.layout.bending[0]]) == pytest.approx(robot.max_bending)


def test_the_shipped_actuated_models():
    for name in (STIFF_FLOP_2, STIFF_FLOP_3):
        act = flexopt.load_robot(name).actuation
        assert (act.type, act.chambers, act.offset, act.strain, act.max_force) == ("pneumatic", 3, 0.01, (0.0, 0.8),
                                                                                  1.5e5)
    tendon = flexopt.load_robot(TENDON_3)
    act = tendon.actuation
    assert act.type == "tendon" and act.strain[0] < 0 < tendon.spec.max_elongation < act.strain[1]
    # the tendons bound the bend at every backbone length, within the box of max_bending
    for length in (tendon.rest_length, tendon.nominal_length, tendon.max_length):
        assert 1.6 < act.largest_bend(tendon.rest_length, length) < tendon.max_bending


def test_a_range_without_the_nominal_length_is_refused():
    data = load_spec(STIFF_FLOP_2).to_dict()
    data["actuation"]["strain"] = [0.5, 0.8]
    with pytest.raises(ConfigError, match=r"^mine.yaml: actuation.strain \[0.5, 0.8\] must hold nominal_elongation "
                                          r"0.4 .*: widen the range$"):
        RobotSpec.from_dict(data, "mine.yaml")


@pytest.mark.slow
def test_the_insertion_scene_keeps_every_chamber_in_range(tmp_path):
    """The shipped insertion scene's qp run (stiff-flop-2, three chambers a module): its recorded
    ``actuator_lengths`` are the map of its recorded q, every chamber is within its range to 1e-9
    in strain, every pressure in [0, max], and the map's two identities hold to 1e-9 m (the
    chambers' mean is L, sqrt(2/n sum (l_i - L)^2) = d theta)."""
    from flexopt.cli.parser import main

    assert main(["run", "insertion", "--out", str(tmp_path / "run")]) == 0
    robot = flexopt.load_robot(STIFF_FLOP_2)
    act = robot.actuation
    with np.load(tmp_path / "run" / "trajectory.npz") as saved:
        q, lengths, pressures = saved["q"], saved["actuator_lengths"], saved["pressures"]
    assert lengths.shape == pressures.shape == (len(q), robot.n_modules, act.chambers)
    np.testing.assert_allclose(lengths, [robot.actuator_lengths(row) for row in q], atol=1e-12)
    shortest, longest = act.length_range(robot.rest_length)
    assert (shortest - lengths).max() / robot.rest_length <= 1e-9
    assert (lengths - longest).max() / robot.rest_length <= 1e-9
    assert pressures.min() >= 0.0 and pressures.max() <= act.max_force
    backbone = q[:, robot.layout.lengths]
    theta = np.hypot(q[:, robot.layout.bending[:, 0]], q[:, robot.layout.bending[:, 1]])
    assert np.abs(lengths.mean(axis=2) - backbone).max() <= 1e-9
    spread = np.sqrt(2 / act.chambers * ((lengths - backbone[..., None]) ** 2).sum(axis=2))
    assert np.abs(spread - act.offset * theta).max() <= 1e-9


def test_flexopt_robot_prints_the_actuation_and_the_reach(capsys):
    from flexopt.cli.parser import main

    assert main(["robot", STIFF_FLOP_2]) == 0
    out = capsys.readouterr().out
    assert ("actuation: pneumatic, 3 chambers a module at 10.0 mm from its axis, phase 0 rad, strain [0, 0.8] "
            "(each in [50.0, 90.0] mm), pressure <= 1.5e+05 Pa") in out
    assert "largest bend in every direction at mid length (70.0 mm): 2.00 rad" in out
    assert " |theta| [rad]   0.00   1.00   2.00   1.00   0.00" in out
    assert main(["robot", TENDON_3]) == 0
    assert "actuation: tendon, 3 tendons a module" in capsys.readouterr().out
    assert main(["robot", "surgical-4"]) == 0
    assert "actuation" not in capsys.readouterr().out


def test_the_oracle_keeps_the_chambers_in_its_program():
    """The oracle's NLP bounds every chamber's length by its range (one row a chamber, both
    bounds) in place of the bending circles, and its steps keep them, from a module 1 mm past
    rest length under a sideways tip command."""
    from flexopt.control.oracle import oracle_problem

    robot = flexopt.load_robot(STIFF_FLOP_2)
    lbg, ubg = oracle_problem(robot.layout, 0, robot.max_bending, robot.max_pivot, robot.actuation,
                              robot.rest_length)[4:6]
    shortest, longest = robot.actuation.length_range(robot.rest_length)
    assert np.sum((lbg == shortest) & (ubg == longest)) == robot.n_modules * robot.actuation.chambers
    q = inserted(robot, [robot.rest_length + 0.001, robot.nominal_length])
    ctrl = make_controller("oracle", robot)
    ctrl.reset(q)
    for _ in range(5):
        dq = ctrl.step(q, np.array([0.05, 0.0, 0.0]), DT).dq
        assert strain_excess(robot, q + dq) <= 1e-9
        q = q + dq
