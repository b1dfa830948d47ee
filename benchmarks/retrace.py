"""The recorded route's costs (flexopt.sim.retrace): what keeping the shapes costs a
simulated step (ShapeHistory.add), and how long planning the route takes at the retraction's
start over operations of 1 000 to 100 000 steps that dwell in one place (the bending a random
walk, the case where shortcuts are many), on a shipped 3-module model.

    python benchmarks/retrace.py [--model stiff-flop-3] [--steps 1000,10000,100000] [--out benchmarks/retrace.json]

Medians of repeated timings, in the same run. Units: s, us.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from command import command_line
from flexopt.robot import Robot, load_spec
from flexopt.sim.retrace import RecordedRoute, ShapeHistory

HERE = Path(__file__).resolve().parent


def dwelling(robot: Robot, steps: int, seed: int = 0) -> np.ndarray:
    """``steps`` configurations: inserted to half the body, then every bending coordinate a
    random walk of 0.004 rad a step within +-0.5 rad (rad, m)."""
    rng = np.random.default_rng(seed)
    q = robot.initial_configuration()
    q[robot.layout.insertion] += 0.5 * robot.n_modules * robot.nominal_length
    bending = robot.layout.bending.ravel()
    out = np.repeat(q[None], steps, axis=0)
    walk = np.clip(np.cumsum(rng.normal(0.0, 0.004, (steps, len(bending))), axis=0), -0.5, 0.5)
    out[:, bending] = walk
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", default="stiff-flop-3")
    parser.add_argument("--steps", default="1000,10000,100000")
    parser.add_argument("--out", default=str(HERE / "retrace.json"))
    args = parser.parse_args(argv)
    robot = Robot(load_spec(args.model))
    k = 4  # the controller's default safety points a module
    sigma = tuple(np.arange(k * robot.n_modules + 1) / k)
    link = robot.radius / 8  # swept_delta's default
    rows = []
    for n in [int(x) for x in args.steps.split(",")]:
        history = dwelling(robot, n)
        shapes = ShapeHistory(robot, sigma, link)
        start = time.perf_counter()
        for i, q in enumerate(history):
            shapes.add(i, q)
        add_us = 1e6 * (time.perf_counter() - start) / n
        kept = history[shapes.rows]
        times = []
        for _ in range(3):
            start = time.perf_counter()
            route = RecordedRoute.plan(robot, kept, history[-1], sigma, link)
            times.append(time.perf_counter() - start)
        rows.append({"steps": n, "kept": len(shapes.rows), "add_us": add_us, "plan_s": float(np.median(times)),
                     "waypoints": len(route.waypoints), "arc_m": route.length})
        print(f"{n:>7} steps: {len(shapes.rows):>6} kept, add {add_us:.1f} us a step, plan {np.median(times):.3f} s, "
              f"{len(route.waypoints)} waypoints, {route.length:.3f} m of arc")
    out = {"command": command_line(argv), "model": args.model, "link_m": link, "safety_points": len(sigma), "rows": rows}
    Path(args.out).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
