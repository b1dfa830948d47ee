"""A run's summary says what it measured: the worst tip error and the steps beyond the problem's
tolerance, every status a step gave (stored whole, through checkpoints too), the relaxed levels
and the worst clearances. Faults are injected between the controller and the simulator: what the
controller reported must reach trajectory.npz, metrics.json and the printed summary unchanged."""
from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np
import pytest

import flexopt.control.solvers as qp_module
from flexopt.cli.summary import summary
from flexopt.sim.checkpoint import resume, save_checkpoint
from flexopt.sim.metrics import status_counts, write_run
from flexopt.sim.problem import problem_from_dict
from flexopt.sim.simulator import Simulation

#: Statuses of several reasons, some far longer than any fixed width a string array might get.
INJECTED = ("solver_failed", "tip_scaled+zone_blocked",
            "limits_relaxed+limit_unheld+a_reason_much_longer_than_twenty_four_characters",
            "trocar_relaxed")


def scene(duration: float = 1.0) -> dict:
    """stiff-flop-2 going 3 cm in and sideways beside one organ, dt = 20 ms."""
    return {"name": "summary", "robot": "stiff-flop-2", "dt": 0.02,
            "obstacles": [{"type": "sphere", "center": [0.05, 0.0, 0.06], "radius": 0.015}],
            "tip_path": [{"to": [0.0, 0.0, 0.03], "duration": duration},
                         {"to": [0.01, 0.0, 0.04], "duration": duration}]}


def inject(sim: Simulation, every: int = 7, freeze: range = range(0)) -> list[str]:
    """Make the controller of ``sim`` report INJECTED's statuses in turn every ``every``-th step,
    and command nothing on the steps of ``freeze`` (the tip stops while its reference goes on);
    returns the list the statuses of every step will be appended to."""
    step, given = sim.ctrl.step, []

    def faulty(*args, **kwargs):
        result = step(*args, **kwargs)
        k = len(given)
        if k % every == every - 1:
            result = dataclasses.replace(result, status=INJECTED[(k // every) % len(INJECTED)])
        if k in freeze:
            result = dataclasses.replace(result, dq=np.zeros_like(result.dq))
        given.append(result.status)
        return result
    sim.ctrl.step = faulty
    return given


def test_every_status_reaches_the_summary_whole_through_a_checkpoint(tmp_path):
    problem = problem_from_dict(scene())
    sim = Simulation(problem, "qp")
    given = inject(sim)
    for _ in range(40):
        sim.step()
    save_checkpoint(sim, tmp_path / "checkpoint.npz")
    resumed = resume(tmp_path / "checkpoint.npz", problem, "qp")
    given_after = inject(resumed)
    record = resumed.run()
    statuses = record.arrays["status"]
    assert statuses.tolist()[:40] == given[:40]
    assert len(statuses) == 100 and set(INJECTED) <= set(statuses.tolist())
    metrics = write_run(record, tmp_path / "run")
    stored = np.load(tmp_path / "run" / "trajectory.npz")["status"]
    assert stored.tolist() == statuses.tolist() == given[:40] + given_after
    whole = Counter(stored.tolist())
    assert metrics["statuses"] == dict(whole)
    assert metrics["non_optimal_steps"] == sum(n for s, n in whole.items() if s != "optimal")
    reasons = Counter(r for s in stored.tolist() for r in s.split("+"))
    assert metrics["status_reasons"] == dict(reasons)
    assert metrics["relaxed_steps"]["limits"] == reasons["limits_relaxed"] > 0
    text = summary(metrics)
    for reason, n in reasons.items():
        assert f"{reason} {n}" in text
    assert f"not optimal {metrics['non_optimal_steps']}" in text


def test_a_solver_fault_is_counted_as_the_step_reported_it(monkeypatch, tmp_path):
    """The backend crashes on some steps: each is a solver_failed step in the summary."""
    problem = problem_from_dict(scene(0.4))
    sim = Simulation(problem, "qp")
    sim.ctrl.settings = sim.ctrl.settings.replace(backup_solver=None)
    solve, calls = qp_module._solve_daqp, []

    def backend(p):
        calls.append(sim.steps)
        if sim.steps % 5 == 3:
            raise RuntimeError("backend crashed")
        return solve(p)
    monkeypatch.setattr(qp_module, "_solve_daqp", backend)
    record = sim.run()
    failed = sum(1 for k in range(sim.steps) if k % 5 == 3)
    metrics = write_run(record, tmp_path)
    assert metrics["status_reasons"]["solver_failed"] == failed > 0
    assert f"solver_failed {failed}" in summary(metrics)


def test_the_steps_beyond_the_tip_tolerance_are_counted_and_printed(tmp_path):
    """The robot stops for 20 steps while the reference goes on: the tip falls several mm behind;
    the summary says on how many steps it was beyond 2 mm, as a brute-force count finds."""
    problem = problem_from_dict(scene())
    sim = Simulation(problem, "qp")
    inject(sim, every=10 ** 6, freeze=range(10, 30))
    metrics = write_run(sim.run(), tmp_path)
    a = np.load(tmp_path / "trajectory.npz")
    err = np.linalg.norm(a["tip"] - a["tip_ref"], axis=1)
    beyond = int(np.sum(err > 0.002))
    assert beyond >= 5 and metrics["tip_beyond_tolerance_steps"] == beyond
    assert metrics["tip_error"]["max"] == pytest.approx(err.max())
    assert f"beyond 2.0 mm on {beyond} steps" in summary(metrics)
    # the problem's own tolerance
    looser = problem_from_dict({**scene(), "tip_tolerance": 0.02})
    assert looser.tip_tolerance == 0.02


def test_a_status_of_several_reasons_counts_in_each():
    whole, reasons = status_counts(np.array(["optimal", "tip_scaled+zone_blocked", "zone_blocked", "optimal"]))
    assert whole == {"optimal": 2, "tip_scaled+zone_blocked": 1, "zone_blocked": 1}
    assert reasons == {"optimal": 2, "zone_blocked": 2, "tip_scaled": 1}


def test_a_bad_tip_tolerance_is_refused_in_one_line():
    from flexopt.errors import ConfigError

    with pytest.raises(ConfigError, match="tip_tolerance"):
        problem_from_dict({**scene(), "tip_tolerance": -1.0})
