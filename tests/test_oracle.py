"""The oracle: the command exact, every limit kept, and more clearance than the controllers that
do not know the organs, on a small scene."""
from __future__ import annotations

import numpy as np
import pytest

import flexopt
from flexopt.control import make_controller
from flexopt.control.limits import limit_violation
from flexopt.robot import Robot
from flexopt.sim.problem import problem_from_dict
from flexopt.sim.simulator import Simulation, simulate

# a small corridor: in, sideways over the organ, down beside it; the tip keeps >= 10 mm from it,
# a body that cuts the corner comes nearer
SCENE = dict(name="oracle-small", robot="stiff-flop-2", dt=0.01,
             obstacles=[{"type": "sphere", "center": [0.0, 0.0, 0.09], "radius": 0.015}],
             tip_path=[{"to": [0.0, 0.0, 0.04], "duration": 1.5}, {"to": [0.045, 0.0, 0.04], "duration": 1.5},
                       {"to": [0.045, 0.0, 0.10], "duration": 2.0}])


@pytest.fixture(scope="module")
def runs():
    problem = problem_from_dict(SCENE)
    return problem, {c: simulate(problem, c) for c in ("oracle", "qp", "ik")}


def check_command_and_limits(problem, arrays) -> None:
    robot = Robot(problem.robot)
    assert max(limit_violation(robot, q) for q in arrays["q"]) <= 1e-9
    assert set(arrays["status"]) <= {"optimal", "limits_relaxed"}
    assert np.max(np.linalg.norm(arrays["tip"] - arrays["tip_ref"], axis=1)) < 5e-5
    assert np.max(arrays["trocar_error"]) < 1e-4


@pytest.mark.slow
def test_the_oracle_meets_the_command_within_every_limit(runs):
    problem, records = runs
    check_command_and_limits(problem, records["oracle"].arrays)


#: The scene's first segment, in: a command that can be met at every step. (Later about a third
#: of the scene's steps cannot be met exactly, by either solver: the tip and trocar relaxed.)
FIRST = dict(SCENE, tip_path=SCENE["tip_path"][:1])


@pytest.mark.slow
def test_the_warm_sqp_solves_nearly_every_step_whose_command_can_be_met():
    # the fast path: IPOPT only as the fallback (it was 5-10x slower a step)
    problem = problem_from_dict(FIRST)
    sim = Simulation(problem, "oracle")
    check_command_and_limits(problem, sim.run().arrays)
    assert sim.ctrl.solves["sqp"] >= 0.9 * sim.steps, sim.ctrl.solves


@pytest.mark.slow
def test_the_warm_sqp_reaches_the_optimum_ipopt_reaches_from_the_same_start():
    problem = problem_from_dict(SCENE)
    sim = Simulation(problem, "oracle")
    ctrl, sqp = sim.ctrl, sim.ctrl._sqp
    solve, compared = sqp.solve, []

    def both(z, lam, p, lbz, ubz, crossing):
        out = solve(z, lam, p, lbz, ubz, crossing)
        if out is not None and sim.steps % 10 == 0:
            n = len(z)
            ipopt = ctrl._solver(x0=np.concatenate([z, np.zeros(6)]), p=p, lbx=np.concatenate([lbz, np.zeros(6)]),
                                 ubx=np.concatenate([ubz, np.zeros(6)]), lbg=ctrl._lbg, ubg=ctrl._ubg)
            if ctrl._solver.stats()["success"]:
                f, g = (np.array(a) for a in sqp._values(out[0], p))
                compared.append((float(f[0]), float(ipopt["f"]), float(np.max(sqp.violation(g))),
                                 float(np.max(np.abs(out[0][:n] - np.asarray(ipopt["x"]).ravel()[:n])))))
        return out

    sqp.solve = both
    while not sim.finished and sim.steps < 300:
        sim.step()
    f_sqp, f_ipopt, violation, _ = np.array(compared).T
    assert len(compared) >= 10
    assert np.all(violation <= 1e-10)
    assert np.all(f_sqp <= f_ipopt + 1e-8), np.max(f_sqp - f_ipopt)


@pytest.mark.slow
def test_without_the_sqp_ipopt_alone_meets_the_command():
    problem = problem_from_dict(FIRST)
    sim = Simulation(problem, "oracle")
    sim.ctrl._sqp.solve = lambda *args: None  # every step falls back
    check_command_and_limits(problem, sim.run().arrays)
    assert "sqp" not in sim.ctrl.solves and sum(sim.ctrl.solves.values()) == sim.steps


@pytest.mark.slow
def test_the_oracle_keeps_at_least_the_clearance_of_the_controllers_blind_to_the_organs(runs):
    _, records = runs
    clear = {c: np.nanmin(r.arrays["clearance"]) for c, r in records.items()}
    print(clear)
    assert clear["oracle"] > 0 and clear["oracle"] >= max(clear["qp"], clear["ik"]) - 1e-4, clear


def test_only_the_oracle_is_told_the_organs():
    robot = Robot(problem_from_dict(SCENE).robot)
    with pytest.raises(flexopt.ConfigError, match="only the oracle knows them"):
        make_controller("qp", robot, organs=[object()])
