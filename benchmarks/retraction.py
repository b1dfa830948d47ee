"""The retraction's figures: every shipped scene with a retraction, and seeded corner
scenes on robots of 2, 3, 4, 5 and 8 modules written in the model-file format
(benchmarks/retraction/chain-*.yaml), each ending with the automatic retraction, with ``qp``,
along the recorded route (the default) or, with ``--along learned``, the paper's learned path.

    python benchmarks/retraction.py [--trials N] [--jobs J] [--along recorded|learned] [--out FILE.json]
                                    [--montecarlo FILE.json]

Per run: whether the whole body left through the port (``done``) without collision
(``success``), the trocar error's largest value while any part of the body was inside, the steps
with the trocar relaxed, the fraction of the retraction's steps with a module at a length limit,
and the largest second differences of the module lengths (m) and bending angles (rad) per step
(chattering). Per robot: the rates with 95 % Wilson intervals and the worst of each figure. The
scenes are `flexopt montecarlo --retract`'s (flexopt.sim.montecarlo), the same seeds: with
``--montecarlo`` the robots' runs are read from such a run's montecarlo.json instead of run again.
Writes JSON (default benchmarks/retraction.json) and prints a markdown table.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from command import command_line
from flexopt.sim.metrics import run_metrics
from flexopt.sim.montecarlo import RETRACTION_KEYS, montecarlo, wilson
from flexopt.sim.problem import load_problem, problems_dir
from flexopt.sim.simulator import simulate

HERE = Path(__file__).resolve().parent
CHAINS = [HERE / "retraction" / f"chain-{m}.yaml" for m in (2, 3, 4, 5, 8)]


def worst(runs: list[dict], key: str):
    values = [r[key] for r in runs if r.get(key) is not None]
    return max(values) if values else None


def robot_row(name: str, runs: list[dict]) -> dict:
    """The figures of a robot's retractions (their metrics.json ``retraction`` entries)."""
    n = len(runs)
    row = {"robot": name, "runs": n}
    for key in ("done", "success"):
        k = sum(bool(r[key]) for r in runs)
        row.update({key: k, f"{key}_ci": wilson(k, n)})
    row.update(trocar_relaxed_runs=sum((r["trocar_relaxed_steps"] or 0) > 0 for r in runs),
               **{f"worst_{key}": worst(runs, key) for key in
                  ("trocar_error_max", "length_limit_fraction", "max_length_second_difference",
                   "max_bending_second_difference", "tip_direction_error_max")})
    return row


def shipped_scenes(along: str) -> list[dict]:
    """Every shipped scene whose tip path ends with a retraction, run with qp, along ``along``."""
    rows = []
    for path in sorted(problems_dir().glob("*.yaml")):
        problem = load_problem(path).with_retraction_along(along)
        if problem.tip_path[-1].kind != "retract":
            continue
        m = run_metrics(simulate(problem, "qp"))
        rows.append(robot_row(f"{path.stem} ({problem.robot.name})",
                              [{k: m["retraction"].get(k) for k in RETRACTION_KEYS}]))
    return rows


def mm(x, digits=2):
    return "-" if x is None else f"{1e3 * x:.{digits}f}"


def markdown(rows: list[dict]) -> str:
    head = ("| scene or robot | runs | done [95 % CI] | success [95 % CI] | trocar relaxed (runs) | "
            "trocar max inside [mm] | at a length limit (worst, % of steps) | "
            "max second difference: lengths [mm] / bending [rad] |")
    lines = [head, "|" + "---|" * 8]
    for r in rows:
        ci = {k: f"{100 * r[k + '_ci'][0]:.0f}-{100 * r[k + '_ci'][1]:.0f} %" for k in ("done", "success")}
        lines.append(f"| {r['robot']} | {r['runs']} | {r['done']} [{ci['done']}] | {r['success']} [{ci['success']}] | "
                     f"{r['trocar_relaxed_runs']} | {mm(r['worst_trocar_error_max'])} | "
                     f"{100 * (r['worst_length_limit_fraction'] or 0):.1f} | "
                     f"{mm(r['worst_max_length_second_difference'])} / {r['worst_max_bending_second_difference']:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=100, help="corner scenes per robot")
    parser.add_argument("--jobs", type=int, default=-1)
    parser.add_argument("--speed", type=float, default=0.02, help="retraction speed, m/s")
    parser.add_argument("--along", default="recorded", choices=("recorded", "learned"))
    parser.add_argument("--out", default=str(HERE / "retraction.json"))
    parser.add_argument("--montecarlo", help="a montecarlo.json of `flexopt montecarlo --retract` on the chain-*.yaml "
                                             "models with qp, to summarise instead of running the robots again")
    args = parser.parse_args(argv)
    rows = shipped_scenes(args.along)
    if args.montecarlo:
        result = json.loads(Path(args.montecarlo).read_text())
    else:
        result = montecarlo([str(p) for p in CHAINS], ["qp"], args.trials, args.jobs, retract=args.speed,
                            retract_along=args.along)
    for path in CHAINS:
        runs = [r["retraction"] for r in result["runs"] if Path(r["robot"]).stem == path.stem and r["controller"] == "qp"]
        rows.append(robot_row(path.stem, runs))
    runs = [{"robot": Path(r["robot"]).stem, "seed": r["seed"], "min_clearance": r["min_clearance"],
             "collision_steps": r["collision_steps"], **r["retraction"]} for r in result["runs"]]
    out = {"command": command_line(argv), "trials": result["trials"], "speed": result["retract_speed"],
           "along": result.get("retract_along", "learned"), "rows": rows, "seconds": result.get("seconds"),
           "runs": runs}
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(markdown(rows))
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
