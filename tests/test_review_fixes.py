"""Checks of small contracts: a built-in task or limit with no place in the priorities is an
error (never a silent drop), observe() before reset() starts the model, a restore that does not
match names the first differing setting."""
from __future__ import annotations

import numpy as np
import pytest

from flexopt.errors import ConfigError


@pytest.mark.parametrize("table", ["TASKS", "LIMITS"])
def test_a_built_in_with_no_place_in_the_priorities_is_an_error(monkeypatch, table):
    from flexopt.control import tasks_function as tf
    from flexopt.robot.configuration import Layout

    unplaced = type("Unplaced", (), {"name": "unplaced"})()
    monkeypatch.setattr(tf, table, getattr(tf, table) + (unplaced,))
    with pytest.raises(ConfigError, match="'unplaced' has no place in the priorities"):
        tf.tasks_function.__wrapped__(Layout(2), (0.5, 1.0), 16)


@pytest.mark.parametrize("name", ["qp", "pinv"])
def test_observe_before_reset_starts_the_model_as_a_step_does(name):
    import flexopt
    from test_controllers import make_robot

    robot = make_robot(2)
    q = robot.initial_configuration()
    started = flexopt.make_controller(name, robot)
    started.reset(q)
    fresh = flexopt.make_controller(name, robot)
    xi = fresh.observe(fresh.step_state(q))
    assert np.array_equal(xi, started.observe(q))
    assert np.array_equal(fresh.model.means, started.model.means) and fresh.steps == started.steps == 1


def test_a_restore_onto_other_settings_names_the_first_differing_key():
    import flexopt
    from test_controllers import make_robot

    robot = make_robot(2)
    saved = flexopt.make_controller("pinv", robot, gain=2.0).state()
    with pytest.raises(ConfigError, match=r"settings differs from this controller's: 'gain': 2\.0 in the state, "
                                          r"1\.0 here$"):
        flexopt.make_controller("pinv", robot, gain=1.0).restore(saved)
