"""The oracle's step time, how its steps were solved, and its clearance on the shipped scenes.

    python benchmarks/oracle.py [--scenes insertion,corridor-2,pelvis] [--steps 600]
                                [--out benchmarks/oracle.json]

Per scene one simulation with the ``oracle`` controller (flexopt.control.oracle: it knows the
organs; each step a warm-started SQP, IPOPT when that fails). ``--steps 0`` runs whole scenes.
Reported: the median, p99 and largest step time of the controller (ms), the smallest clearance of
the body (mm), the largest tip and trocar errors (m), the steps' statuses, and how the steps were
solved (``sqp``: the warm SQP; ``warm``, ``cold``, ``relaxed``: IPOPT warm-started, cold, or with
the command relaxed). Writes JSON and prints a markdown table.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from command import command_line
from flexopt.sim.problem import load_problem, problems_dir
from flexopt.sim.simulator import Simulation

ROOT = Path(__file__).resolve().parent.parent
SCENES = ("insertion", "corridor-2", "pelvis")


def figures(sim: Simulation) -> dict:
    """The figures of one simulation's steps so far."""
    rows = sim.rows
    step = np.asarray(rows["step_time"]) * 1e3
    tip_error = np.linalg.norm(np.asarray(rows["tip"]) - np.asarray(rows["tip_ref"]), axis=1)
    return {"steps": len(step), "median_ms": float(np.median(step)), "p99_ms": float(np.percentile(step, 99)),
            "max_ms": float(np.max(step)), "min_clearance_mm": float(np.nanmin(rows["clearance"]) * 1e3),
            "max_tip_error_m": float(np.max(tip_error)), "max_trocar_error_m": float(np.max(rows["trocar_error"])),
            "statuses": dict(Counter(rows["status"])), "solves": dict(sim.ctrl.solves)}


def run_scene(name: str, steps: int) -> dict:
    """One scene with the oracle (``steps`` = 0: the whole scene)."""
    sim = Simulation(load_problem(problems_dir() / f"{name}.yaml"), "oracle")
    limit = steps or 10 ** 9
    start = time.perf_counter()
    while not sim.finished and sim.steps < limit:
        sim.step()
    return {"scene": name, **figures(sim), "wall_s": time.perf_counter() - start}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated shipped scenes")
    parser.add_argument("--steps", type=int, default=600, help="steps per scene (0: whole scenes)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "oracle.json"))
    args = parser.parse_args(argv)
    rows = []
    for name in args.scenes.split(","):
        rows.append(run_scene(name, args.steps))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    result = {"command": command_line(argv), "steps": args.steps, "load_average": os.getloadavg(), "scenes": rows}
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print("| scene | steps | min clearance [mm] | median [ms] | p99 [ms] | statuses | solves |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scene']} | {r['steps']} | {r['min_clearance_mm']:.2f} | {r['median_ms']:.2f} | "
              f"{r['p99_ms']:.1f} | {r['statuses']} | {r['solves']} |")
    return result


if __name__ == "__main__":
    main()
