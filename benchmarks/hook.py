"""The body around an organ: qp and pinv on the shipped hook scenes and on a hook-family Monte
Carlo (flexopt.sim.scenegen.hook_scene), as one table: collision steps, min clearance and the
median and largest follow-the-leader deviation (flexopt.sim.ftl) per scene and controller.

    python benchmarks/hook.py --write-scenes      # problems/hook-2.yaml, problems/hook-3.yaml
    flexopt montecarlo --family hook --trials 50 --controllers qp,pinv --jobs 2 --out benchmarks/hook-50
    python benchmarks/hook.py [--montecarlo benchmarks/hook-50/montecarlo.json] [--jobs 2] [--out benchmarks/hook.json]

The shipped scenes are members of the family (SCENES: robot and seed), their numbers rounded to
0.1 mm; the second command prints the table in Markdown as docs/benchmarks.md shows it.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from command import command_line
from flexopt.robot import load_spec
from flexopt.sim import load_problem, simulate
from flexopt.sim.metrics import run_metrics
from flexopt.sim.montecarlo import mean_ci
from flexopt.sim.problem import problems_dir
from flexopt.sim.scenegen import hook_scene

HERE = Path(__file__).resolve().parent
#: The shipped hook scenes: name -> (robot, seed of the hook family).
SCENES = {"hook-2": ("stiff-flop-2", 0), "hook-3": ("stiff-flop-3", 9)}
CONTROLLERS = ("qp", "pinv")


def _round(values, digits: int = 4) -> list[float]:
    return [round(float(v), digits) for v in values]


def scene_yaml(name: str, robot: str, seed: int) -> str:
    """The problem file of the hook family's scene ``seed`` for ``robot`` (lengths to 0.1 mm)."""
    problem = hook_scene(load_spec(robot), seed)
    (organ,) = problem.obstacles
    lines = [f"name: {name}", "description: >",
             f"  A stretch-and-hook scene (the hook family of flexopt.sim.scenegen, seed {seed} for {robot}):",
             "  the tip goes in along the axis past an organ beside it, then hooks around the organ's far",
             f"  end and back ({problem.description.rsplit(', ', 1)[-1]}). A body that cuts the hook's corner",
             "  meets the organ.",
             f"robot: {robot}", f"dt: {problem.dt:g}", "obstacles:",
             f"  - {{type: ellipsoid, center: {_round(organ.center)}, semi_axes: {_round(organ.semi_axes)}, "
             f"rotation: {_round(organ.rotation)}}}", "tip_path:"]
    for s in problem.tip_path:
        if s.kind == "explore":
            lines.append(f"  - {{explore: {{amplitude: {round(s.amplitude, 4)}, cycles: {s.cycles:g}}}, duration: {s.duration:g}}}")
        else:
            via = f", via: {[_round(p) for p in s.via]}" if s.via else ""
            lines.append(f"  - {{to: {_round(s.target)}{via}, duration: {s.duration:g}}}")
    return "\n".join(lines + ["controller: {}", ""])


def _scene_run(name: str, controller: str) -> dict:
    m = run_metrics(simulate(load_problem(name), controller))
    return {"scene": name, "controller": controller, "steps": m["steps"], "collision_steps": m["collision_steps"],
            "min_clearance": m["min_clearance"], "ftl_deviation_median": m["ftl_deviation"]["median"],
            "ftl_deviation_max": m["ftl_deviation"]["max"]}


def family_rows(result: dict) -> list[dict]:
    """Per (robot, controller) of a hook Monte Carlo: runs colliding, collision steps (mean and
    95 % interval), min clearance (mean with interval, and the worst), the runs' median and
    largest ftl deviation (means with intervals)."""
    rows = []
    for s in result["summary"]:
        runs = [r for r in result["runs"] if r["robot"] == s["robot"] and r["controller"] == s["controller"]]
        rows.append({"scene": f"{len(runs)} hook scenes, {s['robot']}", "controller": s["controller"],
                     "runs_colliding": sum(r["collision_steps"] > 0 for r in runs),
                     "collision_steps": mean_ci([r["collision_steps"] for r in runs]),
                     "min_clearance": mean_ci([r["min_clearance"] for r in runs]),
                     "min_clearance_worst": min(r["min_clearance"] for r in runs),
                     "ftl_deviation_median": mean_ci([r["ftl_deviation_median"] for r in runs]),
                     "ftl_deviation_max": mean_ci([r["ftl_deviation_max"] for r in runs]), "runs": len(runs)})
    return rows


def markdown(scenes: list[dict], family: list[dict]) -> str:
    """The table: a shipped scene's figures as they are, a family's as mean [95 % CI]."""
    def ci(x: dict, scale: float, digits: int) -> str:
        return f"{scale * x['mean']:.{digits}f} [{scale * x['low']:.{digits}f}, {scale * x['high']:.{digits}f}]"
    out = ["| scene | controller | collision steps | min clearance [mm] | median ftl deviation [mm] | max ftl deviation [mm] |",
           "|---|---|---|---|---|---|"]
    for r in scenes:
        out.append(f"| `{r['scene']}` | {r['controller']} | {r['collision_steps']} of {r['steps']} | "
                   f"{1e3 * r['min_clearance']:.1f} | {1e3 * r['ftl_deviation_median']:.2f} | {1e3 * r['ftl_deviation_max']:.1f} |")
    for r in family:
        out.append(f"| {r['scene']} | {r['controller']} | {ci(r['collision_steps'], 1, 0)} "
                   f"({r['runs_colliding']}/{r['runs']} runs collide) | {ci(r['min_clearance'], 1e3, 1)} "
                   f"(worst {1e3 * r['min_clearance_worst']:.1f}) | {ci(r['ftl_deviation_median'], 1e3, 2)} | "
                   f"{ci(r['ftl_deviation_max'], 1e3, 1)} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--write-scenes", action="store_true", help="write the shipped hook scenes and stop")
    parser.add_argument("--montecarlo", help="a hook Monte Carlo's montecarlo.json to add to the table")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes (joblib)")
    parser.add_argument("--out", default=str(HERE / "hook.json"))
    args = parser.parse_args(argv)
    if args.write_scenes:
        for name, (robot, seed) in SCENES.items():
            path = problems_dir() / f"{name}.yaml"
            path.write_text(scene_yaml(name, robot, seed))
            print(f"written {path}")
        return {"scenes": list(SCENES)}
    from joblib import Parallel, delayed

    scenes = Parallel(n_jobs=args.jobs)(delayed(_scene_run)(n, c) for n in SCENES for c in CONTROLLERS)
    family = family_rows(json.loads(Path(args.montecarlo).read_text())) if args.montecarlo else []
    out = {"command": command_line(argv), "scenes": scenes, "family": family}
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(markdown(scenes, family))
    print(f"written {args.out}")
    return out


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
