"""The oracle's step time and clearance against another revision's oracle, interleaved in one run.

    python benchmarks/oracle.py [--base REV] [--scenes insertion,corridor-2,pelvis] [--steps 600]
                                [--out benchmarks/oracle.json]

The other revision's ``flexopt/control/oracle.py`` (default: where this branch left main, git
merge-base HEAD main) is loaded from git as a module beside this checkout's (its relative
imports resolve to this checkout's package: only the oracle differs). Per scene two simulations
run side by side, one with each oracle, one step of each in turn (which goes first alternates),
so that both see the same machine load. ``--steps 0`` runs whole scenes. Per side: the median and
p99 of the controller's step time (ms), the smallest clearance of the body (mm), the largest tip
and trocar errors (m), the steps' statuses; for this checkout also how its steps were solved
(the warm SQP, or IPOPT warm, cold or relaxed). Writes JSON and prints a markdown table.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from flexopt.control.oracle import OracleController
from flexopt.sim.problem import load_problem, problems_dir
from flexopt.sim.simulator import Simulation

ROOT = Path(__file__).resolve().parent.parent
SCENES = ("insertion", "corridor-2", "pelvis")


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()


def base_oracle(rev: str) -> type:
    """The OracleController of ``rev``'s flexopt/control/oracle.py, as module
    flexopt.control._oracle_base."""
    source = git("show", f"{rev}:flexopt/control/oracle.py")
    name = "flexopt.control._oracle_base"
    spec = importlib.util.spec_from_loader(name, loader=None)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "flexopt.control"
    sys.modules[name] = module
    exec(compile(source, f"{rev}:flexopt/control/oracle.py", "exec"), module.__dict__)
    return module.OracleController


def side(sim: Simulation) -> dict:
    """The figures of one simulation's steps so far."""
    rows = sim.rows
    step = np.asarray(rows["step_time"]) * 1e3
    tip_error = np.linalg.norm(np.asarray(rows["tip"]) - np.asarray(rows["tip_ref"]), axis=1)
    out = {"steps": len(step), "median_ms": float(np.median(step)), "p99_ms": float(np.percentile(step, 99)),
           "max_ms": float(np.max(step)), "min_clearance_mm": float(np.nanmin(rows["clearance"]) * 1e3),
           "max_tip_error_m": float(np.max(tip_error)), "max_trocar_error_m": float(np.max(rows["trocar_error"])),
           "statuses": dict(Counter(rows["status"]))}
    if hasattr(sim.ctrl, "solves"):
        out["solves"] = dict(sim.ctrl.solves)
    return out


def run_scene(name: str, old_class: type, steps: int) -> dict:
    """One scene with both oracles, interleaved step by step (``steps`` = 0: the whole scene)."""
    problem = load_problem(problems_dir() / f"{name}.yaml")
    new = Simulation(problem, "oracle")
    old = Simulation(problem, "oracle")
    assert isinstance(new.ctrl, OracleController)
    old.ctrl = old_class(old.robot, old.settings, organs=new.ctrl.organs)
    old.ctrl.reset(old.q_measured)
    limit = steps or 10 ** 9
    start = time.perf_counter()
    while not (new.finished and old.finished) and max(new.steps, old.steps) < limit:
        pair = (old, new) if (old.steps + new.steps) % 4 < 2 else (new, old)
        for sim in pair:
            if not sim.finished and sim.steps < limit:
                sim.step()
    row = {"scene": name, "old": side(old), "new": side(new), "wall_s": time.perf_counter() - start}
    row["median_ratio"] = row["old"]["median_ms"] / row["new"]["median_ms"]
    row["p99_ratio"] = row["old"]["p99_ms"] / row["new"]["p99_ms"]
    return row


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default=None, help="the revision of the old oracle (default: git merge-base HEAD main)")
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated shipped scenes")
    parser.add_argument("--steps", type=int, default=600, help="steps per scene and side (0: whole scenes)")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "oracle.json"))
    args = parser.parse_args(argv)
    base = args.base or git("merge-base", "HEAD", "main")
    old_class = base_oracle(base)
    rows = []
    for name in args.scenes.split(","):
        rows.append(run_scene(name, old_class, args.steps))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    new_median = [r["new"]["median_ms"] for r in rows]
    result = {"base": git("rev-parse", base), "head": git("rev-parse", "HEAD"),
              "dirty": bool(git("status", "--porcelain", "--", "flexopt")), "steps": args.steps,
              "load_average": os.getloadavg(), "scenes": rows,
              "median_ratio_of_medians": float(np.median([r["median_ratio"] for r in rows])),
              "worst_new_median_ms": float(max(new_median))}
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print("| scene | steps | min clearance old / new (mm) | median old / new (ms) | p99 old / new (ms) | "
          "ratio | statuses old | statuses new | new solves |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        o, n = r["old"], r["new"]
        print(f"| {r['scene']} | {n['steps']} | {o['min_clearance_mm']:.2f} / {n['min_clearance_mm']:.2f} | "
              f"{o['median_ms']:.1f} / {n['median_ms']:.2f} | {o['p99_ms']:.1f} / {n['p99_ms']:.2f} | "
              f"{r['median_ratio']:.1f}x | {o['statuses']} | {n['statuses']} | {n.get('solves')} |")
    return result


if __name__ == "__main__":
    main()
