"""Run time of whole runs on the Cosserat-rod plant (issue 16), one shipped scene per shipped robot.

    python benchmarks/plant.py [--out FILE.json] [--duration S] [--scenes insertion,obstacle-cutting,pelvis]

Each scene runs with ``qp`` on the rod plant's defaults (1e6 Pa, 1 g sideways, shape sensing with
0.5 mm noise and one period of delay). The rod's kernels are compiled by numba (or loaded from its
disk cache) and the controller's step function prepared before the clock starts, so the wall time
is the run's own: controller, rod, sensing and bookkeeping. ``--duration`` cuts each scene's tip
path to its first S seconds (a quick check; the figures in the README are of whole scenes).
Writes JSON (default benchmarks/plant.json) and prints wall time / simulated time per scene.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from importlib.metadata import version
from pathlib import Path

import flexopt
from flexopt.sim import Simulation, load_problem
from flexopt.sim.plant import PlantSettings


def _cut(problem, duration: float | None):
    """The problem's tip path up to ``duration`` s (None: whole)."""
    if duration is None:
        return problem
    path, left = [], duration
    for segment in problem.tip_path:
        if left <= 0 or segment.duration is None:
            break
        path.append(dataclasses.replace(segment, duration=min(segment.duration, left)))
        left -= segment.duration
    return dataclasses.replace(problem, tip_path=tuple(path))


def measure(name: str, duration: float | None) -> dict:
    problem = _cut(load_problem(name), duration).with_plant(PlantSettings(type="elastica"))
    warm = Simulation(problem, "qp")  # numba and the step function compiled or loaded here
    warm.step()
    sim = Simulation(problem, "qp")
    start = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - start
    simulated = sim.t
    plant = sim.plant
    return {"scene": name, "robot": problem.robot.name, "simulated_s": simulated, "wall_s": wall,
            "wall_per_simulated": wall / simulated, "steps": sim.steps, "elements": plant.n_elements,
            "substeps_per_period": plant.substeps, "time_step_s": plant.time_step,
            "ms_per_control_step": 1e3 * wall / sim.steps, "plant": problem.plant.to_dict(),
            "sensing": problem.sensing_settings().to_dict()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).with_name("plant.json")))
    parser.add_argument("--duration", type=float, help="cut each scene to its first S seconds")
    parser.add_argument("--scenes", default="insertion,obstacle-cutting,pelvis",
                        help="shipped scenes (default: one per shipped robot)")
    args = parser.parse_args()
    rows = [measure(name, args.duration) for name in args.scenes.split(",")]
    result = {"machine": {"nproc": os.cpu_count(), "cpu": platform.processor() or platform.machine(),
                          "python": platform.python_version(), "flexopt": flexopt.__version__,
                          "pyelastica": version("pyelastica")}, "runs": rows}
    Path(args.out).write_text(json.dumps(result, indent=2))
    for r in rows:
        print(f"{r['scene']:17s} {r['robot']:13s} {r['elements']:3d} elements x {r['substeps_per_period']:3d} "
              f"steps per period: {r['wall_s']:6.1f} s for {r['simulated_s']:5.1f} s simulated "
              f"({r['wall_per_simulated']:.2f}x)")
    print(f"written {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
