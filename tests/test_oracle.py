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
from flexopt.sim.simulator import simulate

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


def test_the_oracle_meets_the_command_within_every_limit(runs):
    problem, records = runs
    a = records["oracle"].arrays
    robot = Robot(problem.robot)
    assert max(limit_violation(robot, q) for q in a["q"]) <= 1e-9
    assert set(a["status"]) <= {"optimal", "limits_relaxed"}
    assert np.max(np.linalg.norm(a["tip"] - a["tip_ref"], axis=1)) < 5e-5
    assert np.max(a["trocar_error"]) < 1e-4


def test_the_oracle_keeps_at_least_the_clearance_of_the_controllers_blind_to_the_organs(runs):
    _, records = runs
    clear = {c: np.nanmin(r.arrays["clearance"]) for c, r in records.items()}
    print(clear)
    assert clear["oracle"] > 0 and clear["oracle"] >= max(clear["qp"], clear["ik"]) - 1e-4, clear


def test_only_the_oracle_is_told_the_organs():
    robot = Robot(problem_from_dict(SCENE).robot)
    with pytest.raises(flexopt.ConfigError, match="only the oracle knows them"):
        make_controller("qp", robot, organs=[object()])
