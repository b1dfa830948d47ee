"""Run time of whole runs on the Cosserat-rod plant, one shipped scene per shipped robot,
and the rod's static figures (sag against Euler-Bernoulli, the rest pose against the PCC body).

    python benchmarks/plant.py [--out FILE.json] [--duration S] [--scenes insertion,obstacle-cutting,pelvis]

Each scene runs with ``qp`` on the rod plant's defaults (1e6 Pa, 1 g sideways, shape sensing with
0.5 mm noise and one period of delay). The rod's kernels are compiled by numba (or loaded from its
disk cache) and the controller's step function prepared before the clock starts, so the wall time
is the run's own: controller, rod, sensing and bookkeeping. ``--duration`` cuts each scene's tip
path to its first S seconds (a quick check; the stored figures are of whole scenes).
The statics: each shipped robot straight at rest length and at nominal length, base 10 mm inside
the port, settled under 1 g sideways, its tip's sag against a cantilever's w l^4 / (8 E I) (w the
load per current length, l the current length); and a bent stiff-flop-2 pose started at rest
without gravity, the largest distance of its sampled body from the PCC body.
Writes JSON (default benchmarks/plant.json) and prints both.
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
import numpy as np

from command import command_line

from flexopt.robot import load_robot
from flexopt.sim import Simulation, load_problem
from flexopt.sim.metrics import run_metrics
from flexopt.sim.plant import PlantSettings, make_plant
from flexopt.sim.simulator import BackboneSampler

G = 9.81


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
    figures = run_metrics(sim.run())
    wall = time.perf_counter() - start
    simulated = sim.t
    plant = sim.plant
    return {"scene": name, "robot": problem.robot.name, "simulated_s": simulated, "wall_s": wall,
            "wall_per_simulated": wall / simulated, "steps": sim.steps, "elements": plant.n_elements,
            "substeps_per_period": plant.substeps, "time_step_s": plant.time_step,
            "ms_per_control_step": 1e3 * wall / sim.steps, "collision_steps": figures["collision_steps"],
            "min_clearance_m": figures["min_clearance"], "model_error_max_m": figures["model_error"]["max"],
            "plant": problem.plant.to_dict(),
            "sensing": problem.sensing_settings().to_dict()}


def _pose(robot, elongation: float, bends=()) -> np.ndarray:
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.01
    q[robot.layout.lengths] = robot.rest_length * (1 + elongation)
    for m, bend in enumerate(bends):
        q[robot.layout.bending[m]] = bend
    return q


def statics() -> dict:
    """The sag of every shipped robot and the rest-pose error (see the module docstring)."""
    sag = []
    for name, elongation, elements in [(n, e, None) for n in ("stiff-flop-2", "stiff-flop-3", "surgical-4")
                                       for e in (0.0, 0.4)] + [("stiff-flop-2", 0.0, 9)]:
        robot = load_robot(name)
        q = _pose(robot, elongation)
        settings = PlantSettings(type="elastica", gravity=(0.0, G, 0.0), elements_per_module=elements)
        plant = make_plant(robot, settings, 0.01, BackboneSampler(robot), q)  # settles under gravity
        body = plant.step(q)
        e, r = 1 + elongation, robot.radius
        length = robot.n_modules * robot.rest_length * e
        beam = settings.density * np.pi * r ** 2 / e * G * length ** 4 / (8 * settings.youngs_modulus * np.pi * r ** 4 / 4)
        tip_sag = float(body.points[-1][1] - robot.point(q, float(robot.n_modules))[1])
        sag.append({"robot": name, "elongation": elongation, "elements_per_module": plant.n, "sag_m": tip_sag,
                    "euler_bernoulli_m": beam, "ratio": tip_sag / beam})
    robot = load_robot("stiff-flop-2")
    q = _pose(robot, 0.5, [(0.6, -0.4), (-0.9, 0.5)])
    sampler = BackboneSampler(robot)
    plant = make_plant(robot, PlantSettings(type="elastica", gravity=(0.0, 0.0, 0.0)), 0.01, sampler, q)
    rest = float(np.linalg.norm(plant.body(q).points - sampler(q).points, axis=1).max())
    return {"sag": sag, "rest_pose_error_m": rest}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).with_name("plant.json")))
    parser.add_argument("--duration", type=float, help="cut each scene to its first S seconds")
    parser.add_argument("--scenes", default="insertion,obstacle-cutting,pelvis",
                        help="shipped scenes (default: one per shipped robot)")
    args = parser.parse_args()
    rows = [measure(name, args.duration) for name in args.scenes.split(",")]
    still = statics()
    result = {"command": command_line(), "machine": {"nproc": os.cpu_count(), "cpu": platform.processor() or platform.machine(),
                          "python": platform.python_version(), "flexopt": flexopt.__version__,
                          "pyelastica": version("pyelastica")}, "runs": rows, "statics": still}
    Path(args.out).write_text(json.dumps(result, indent=2))
    for r in rows:
        print(f"{r['scene']:17s} {r['robot']:13s} {r['elements']:3d} elements x {r['substeps_per_period']:3d} "
              f"steps per period: {r['wall_s']:6.1f} s for {r['simulated_s']:5.1f} s simulated "
              f"({r['wall_per_simulated']:.2f}x); {r['collision_steps']} collision steps, min clearance "
              f"{1e3 * r['min_clearance_m']:.1f} mm")
    for r in still["sag"]:
        print(f"sag {r['robot']:13s} L = {1 + r['elongation']:.1f} L0, {r['elements_per_module']} elements a module: "
              f"{1e3 * r['sag_m']:5.1f} mm, Euler-Bernoulli {1e3 * r['euler_bernoulli_m']:5.1f} mm ({r['ratio']:.2f}x)")
    print(f"rest pose: {1e6 * still['rest_pose_error_m']:.1f} um from the PCC body")
    print(f"written {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
