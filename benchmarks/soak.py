"""Soak test: many control steps on a scene with no drift; K, NaNs and memory over time.

The tip is inserted to 6 cm (2 s), then circles its working point (RADIUS, period 2 s) for the
rest of the run: after the first period it only revisits the space it has already explored.
The configuration is integrated with the controller's dq (clamped to the hard limits, as the
simulator does). Reported: the mixture size K over time (bounded: no new components once the
space is explored), commands with NaN or inf, commands that break a hard limit, peak RSS and the
RSS growth per 10k steps (least-squares slope after the first 10 %), and step times.

    python benchmarks/soak.py                    # 100k steps, a few minutes
    python benchmarks/soak.py --steps 2000       # smoke run
"""
from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

import flexopt
from flexopt.control.limits import limit_violation, project_to_limits

from command import command_line

DT = 0.01  # s
RADIUS = 0.03  # m, of the periodic circle: wider than lambda = L0, so K grows, then stops


def rss_mb() -> float:
    """Resident set size now, MB (Linux /proc)."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2 ** 20


def tip_reference(t: float, centre: np.ndarray) -> np.ndarray:
    """Insertion for 2 s, then a circle of RADIUS (period 2 s) through ``centre`` (m): periodic,
    so the space it visits stops growing after the first period."""
    if t < 2.0:
        return centre * t / 2.0
    w = 2 * np.pi * (t - 2.0) / 2.0
    ramp = min((t - 2.0) / 1.0, 1.0)
    return centre + ramp * RADIUS * np.array([np.cos(w) - 1.0, np.sin(w), 0.3 * np.sin(2 * w)])


def soak(steps: int, model: str, controller: str, samples: int) -> dict:
    """Run ``steps`` control steps; returns the report (see the module docstring)."""
    robot = flexopt.load_robot(model)
    ctrl = flexopt.make_controller(controller, robot)
    q = robot.initial_configuration()
    tip = robot.point(q, float(robot.n_modules))
    centre = np.array([0.0, 0.0, 0.06])
    every = max(1, steps // samples)
    k_series, rss_series, at = [], [], []
    nan_commands = violations = 0
    times = np.empty(steps)
    statuses: dict[str, int] = {}
    for i in range(steps):
        t = i * DT
        ref_now, ref_next = tip_reference(t, centre), tip_reference(t + DT, centre)
        v = (ref_next - ref_now) / DT + 10.0 * (ref_now - tip)  # feed-forward + feedback, m/s
        start = time.perf_counter()
        result = ctrl.step(q, v, DT)
        times[i] = time.perf_counter() - start
        statuses[result.status] = statuses.get(result.status, 0) + 1
        if not np.all(np.isfinite(result.dq)):
            nan_commands += 1
            continue
        wanted = q + result.dq
        if limit_violation(robot, wanted) > 1e-9:
            violations += 1
            wanted = project_to_limits(robot, wanted)
        q = wanted
        tip = robot.point(q, float(robot.n_modules))
        if (i + 1) % every == 0 or i + 1 == steps:
            at.append(i + 1)
            k_series.append(ctrl.model.n_components)
            rss_series.append(rss_mb())
    at_arr, rss = np.array(at), np.array(rss_series)
    tail = at_arr >= 0.1 * steps
    slope = float(np.polyfit(at_arr[tail], rss[tail], 1)[0] * 1e4) if tail.sum() >= 2 else 0.0
    return {
        "steps": steps, "model": model, "controller": controller, "dt_s": DT,
        "K": {"final": k_series[-1], "max": max(k_series),
              "at_10_percent": k_series[int(np.argmax(tail))] if tail.any() else k_series[-1],
              "series": {"step": at, "K": k_series}},
        "nan_commands": nan_commands, "limit_violations": violations, "statuses": statuses,
        "final_tip_error_m": float(np.linalg.norm(tip - tip_reference(steps * DT, centre))),
        "memory_mb": {"peak_rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "first": rss_series[0], "last": rss_series[-1],
                      "growth_per_10k_steps": slope, "series": rss_series},
        "step_time_ms": {"median": float(np.median(times) * 1e3),
                         "p99": float(np.percentile(times, 99) * 1e3), "max": float(times.max() * 1e3)},
        "wall_s": float(times.sum()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="control steps (default 100000)")
    parser.add_argument("--model", default="stiff-flop-3")
    parser.add_argument("--controller", default="qp")
    parser.add_argument("--samples", type=int, default=100, help="points of the K and memory series")
    parser.add_argument("--out", default="benchmarks/soak.json", help="JSON report")
    args = parser.parse_args(argv)
    report = {"command": command_line(argv), **soak(args.steps, args.model, args.controller, args.samples)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1))
    m = report["memory_mb"]
    print(f"{report['steps']} steps of {args.controller} on {args.model}: K final {report['K']['final']}, "
          f"max {report['K']['max']}; NaN commands {report['nan_commands']}; limit violations "
          f"{report['limit_violations']}; RSS {m['first']:.1f} -> {m['last']:.1f} MB (peak {m['peak_rss']:.1f}), "
          f"growth {m['growth_per_10k_steps']:+.3f} MB / 10k steps; step median "
          f"{report['step_time_ms']['median']:.2f} ms, p99 {report['step_time_ms']['p99']:.2f} ms; "
          f"statuses {report['statuses']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
