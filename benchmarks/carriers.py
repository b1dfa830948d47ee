"""The same scenes on the ideal carrier and on a carrier arm, side by side.

    python benchmarks/carriers.py [--scenes insertion,deep-panda] [--out benchmarks/carriers.json]

Each scene runs with the qp controller twice: with the 2-module STIFF-FLOP on the ideal pivot and
insertion (models/stiff-flop-2.yaml) and on the Franka Panda (models/stiff-flop-2-panda.yaml),
whichever of the two the scene names. Prints a Markdown table (the docs' benchmarks page) and writes the
metrics as JSON. Units in the table: mm, rad, rad/s, ms.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from command import command_line
from flexopt.robot import load_spec
from flexopt.sim.metrics import run_metrics
from flexopt.sim.problem import load_problem
from flexopt.sim.simulator import simulate

#: The two carriers of the same body: (label, model).
CARRIERS = (("ideal", "stiff-flop-2"), ("panda", "stiff-flop-2-panda"))
SCENES = ("insertion", "deep-panda")


def row(scene: str, label: str, m: dict) -> str:
    """One line of the table."""
    arm = m.get("arm")
    if arm is None:
        margins = "- | - | - | -"
    else:
        worst = min(range(len(arm["position_margin"])), key=lambda j: arm["position_margin"][j])
        rcm = arm["rcm_error_max"]
        margins = (f"{arm['shaft_crossing_steps']} | {'-' if rcm is None else f'{rcm * 1e3:.4f}'} | "
                   f"{arm['min_position_margin']:.3f} ({arm['joint_names'][worst]}) | {arm['min_velocity_margin']:.3f}")
    trocar = m["trocar_error_max"]  # while the body is inside: None when it never was
    return (f"| `{scene}` | {label} | {m['collision_steps']} | {m['min_clearance'] * 1e3:.2f} | "
            f"{m['tip_error']['max'] * 1e3:.4f} | {'-' if trocar is None else f'{trocar * 1e3:.4f}'} | {margins} | "
            f"{m['trocar_relaxed_steps']} | {m['step_time_ms']['median']:.2f} |")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated shipped scenes")
    parser.add_argument("--out", type=Path, help="write the metrics of every run as JSON to this file")
    args = parser.parse_args(argv)
    out: dict = {}
    lines = ["| scene | carrier | collision steps | min clearance [mm] | tip error max [mm] | "
             "trocar error max [mm] | shaft-crossing steps | shaft line to port, max [mm] | "
             "joint position margin, min [rad] | joint speed margin, min [rad/s] | trocar relaxed | "
             "step median [ms] |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for scene in args.scenes.split(","):
        problem = load_problem(scene)
        for label, model in CARRIERS:
            print(f"{scene} on {label}...", file=sys.stderr, flush=True)
            metrics = run_metrics(simulate(dataclasses.replace(problem, robot=load_spec(model))))
            out.setdefault(scene, {})[label] = metrics
            lines.append(row(scene, label, metrics))
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(json.dumps({"command": command_line(argv), **out}, indent=1))
    return out


if __name__ == "__main__":
    main()
