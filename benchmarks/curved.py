"""What holding a curved user limit after the step costs: the step time with a ball limit, with
the correction (flexopt.control.correction) and with the first-order rows alone, on the same run.

A ball (5 cm radius) that the body's middle keeps out of, in the way of a tip command of
0.13 m/s on a slow sideways swing (3 modules of 5 cm, the body pushed against the ball for most
of the run). The run is made once with the correction; its configurations are then stepped again
by a second controller whose correction is the identity (the first-order step), fed the same
configurations, so that both time the same steps. Reported: the median and p99 step time of each,
the median over the steps the correction changed, the count of those steps, the worst g(q + dq)
over the optimal steps of each (m), the steps per status, and the time inside the correction
(its check of g at q + dq on every step, its QPs on the steps it changed; us).

    python benchmarks/curved.py --out benchmarks/curved.json
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from unittest import mock

import casadi as ca
import numpy as np

import flexopt
from flexopt.control import correction
from flexopt.robot import RobotSpec, pcc

from command import command_line

DT = 0.01  # s


class Ball(flexopt.Limit):
    """The body point at index ``sigma`` out of the ball (``center``, ``radius``; m), in CasADi."""

    name = "ball"

    def __init__(self, center, radius: float, sigma: float):
        self.center, self.radius, self.sigma = np.asarray(center, float), radius, sigma

    def constraint(self, robot, q):
        d = pcc.build_points_function(robot.layout, (self.sigma,))(q) - ca.DM(self.center)
        return self.radius - ca.sqrt(ca.dot(d, d))

    def outside(self, robot, q) -> float:
        """g at q in numpy, m."""
        return self.radius - float(np.linalg.norm(robot.point(q, self.sigma) - self.center))


def command(k: int) -> np.ndarray:
    """The tip's velocity at step k, m/s."""
    return np.array([-0.1309, -0.0729, -0.0077]) + np.array([-0.0472, -0.0049, 0.0048]) * np.sin(k / 15)


def scene() -> tuple[flexopt.Robot, np.ndarray, Ball]:
    """The robot, its start and the ball in the way of its middle (1 mm deep after 40 free steps)."""
    robot = flexopt.load_robot(RobotSpec(name="r3", modules=3, rest_length=0.05, radius=0.02, max_elongation=0.8,
                                         max_bending=3.0, nominal_elongation=0.4, insertion=(-0.4, 0.3), pivot=0.6))
    q0 = robot.initial_configuration()
    q0[robot.layout.insertion] = 0.05
    q0[robot.layout.bending[:, 0]] = [0.113, 0.417, -0.46]
    q0[robot.layout.bending[:, 1]] = [0.029, -0.041, -0.438]
    free = flexopt.make_controller("qp", robot)
    free.reset(q0)
    q = q0.copy()
    for k in range(40):
        q = q + free.step(q, command(k), DT).dq
    p0, p = robot.point(q0, 1.5), robot.point(q, 1.5)
    u = (p - p0) / np.linalg.norm(p - p0)
    return robot, q0, Ball(p + 0.049 * u, 0.05, 1.5)


def run(steps: int) -> dict:
    robot, q, ball = scene()
    held, first = (flexopt.make_controller("qp", robot, limits=[ball]) for _ in range(2))
    for ctrl in (held, first):
        ctrl.prepare()
        ctrl.reset(q)
    times = {"corrected": [], "first_order": []}
    worst = {"corrected": -np.inf, "first_order": -np.inf}
    statuses: dict[str, dict[str, int]] = {"corrected": {}, "first_order": {}}
    changed, inside = [], []
    hold = correction.hold

    def timed(*args):  # the correction's own time within the step, check included
        start = time.perf_counter()
        out = hold(*args)
        inside.append(time.perf_counter() - start)
        return out
    for k in range(steps):
        v = command(k)
        with mock.patch.object(correction, "hold", timed):
            start = time.perf_counter()
            result = held.step(q, v, DT)
            times["corrected"].append(time.perf_counter() - start)
        with mock.patch.object(correction, "hold", lambda state, x, *rest: (x, True)):  # first order alone
            start = time.perf_counter()
            plain = first.step(q, v, DT)
            times["first_order"].append(time.perf_counter() - start)
        changed.append(not np.array_equal(result.dq, plain.dq))
        for name, r in (("corrected", result), ("first_order", plain)):
            statuses[name][r.status] = statuses[name].get(r.status, 0) + 1
            if r.status == "optimal":
                worst[name] = max(worst[name], ball.outside(robot, q + r.dq))
        q = q + result.dq
    changed = np.array(changed)
    out = {}
    for name, t in times.items():
        t = np.array(t) * 1e6
        out[name] = {"median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99)),
                     "median_us_changed_steps": float(np.median(t[changed])) if changed.any() else None,
                     "worst_g_optimal_m": float(worst[name]), "statuses": statuses[name]}
    inside = np.array(inside) * 1e6
    out["correction_us"] = {"median": float(np.median(inside)), "median_changed_steps": float(np.median(inside[changed])),
                            "median_unchanged_steps": float(np.median(inside[~changed]))}
    out["steps"], out["changed_steps"] = steps, int(changed.sum())
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    result = {"command": command_line(argv),
              "machine": {"nproc": os.cpu_count(), "cpu": platform.processor() or platform.machine(),
                          "python": platform.python_version(), "load_average": os.getloadavg()},
              **run(args.steps)}
    text = json.dumps(result, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    sys.exit(main())
