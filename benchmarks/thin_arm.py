"""The thin 6-module arm (22 mm modules, 7 mm radius, E = 1 MPa, three chambers a module) on the
Cosserat rod with 1 g sideways, driven by its chamber pressures, with and without the gravity
feedforward (flexopt.robot.pressure): its straight pose's sag, and a whole scene past two organs.

    python benchmarks/thin_arm.py [--out FILE.json] [--damping-rate R]

The statics: the arm straight at nominal length with its base at the port (a horizontal
cantilever under its weight), settled for 1 s with the pressures of the command held: the tip's
distance from the commanded arc's. The scene (examples/problems/thin-arm-organs.yaml) runs with ``qp``:
collisions, the smallest clearance, the tip error, the steps beyond the problem's tip tolerance
and how many of them are marked ``cannot_follow``, the status reasons, the largest trocar error
and the steps the trocar was relaxed, the largest actuation error and the commanded pressures'
range. ``--damping-rate`` sets the rod's plant.damping_rate
(1/s; default the plant's own, 6 w1). Writes JSON (default benchmarks/thin_arm.json) and prints it.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from command import command_line

from flexopt.robot import Robot
from flexopt.robot.pressure import ActuatorModel
from flexopt.robot.spec import load_spec
from flexopt.sim import Simulation, load_problem
from flexopt.sim.metrics import run_metrics
from flexopt.sim.plant import BackboneSampler, PlantSettings, make_plant

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "examples" / "problems" / "thin-arm-organs.yaml"


def static_sag(plant: PlantSettings) -> dict[str, float]:
    """The straight arm's tip from its commanded arc after 1 s, m, with and without the feedforward."""
    robot = Robot(load_spec(str(ROOT / "examples" / "models" / "thin-arm-6.yaml")))
    q = robot.initial_configuration()
    q[robot.layout.insertion] = 0.0
    out = {}
    for name, gravity in (("feedforward", plant.gravity), ("none", None)):
        forces = ActuatorModel(robot, gravity)(q)[1]
        rod = make_plant(robot, plant, 0.01, BackboneSampler(robot), q, forces)
        for _ in range(100):
            body = rod.step(q, forces)
        out[name] = float(np.linalg.norm(body.points[-1] - robot.point(q, robot.n_modules)))
    return out


def scene_figures(problem, feedforward: bool) -> dict:
    record = Simulation(problem, feedforward=feedforward).run()
    a, metrics = record.arrays, run_metrics(record)
    err = np.linalg.norm(a["tip"] - a["tip_ref"], axis=1)
    beyond = err > problem.tip_tolerance
    marked = np.array(["cannot_follow" in s for s in a["status"]])
    return {"steps": int(len(err)), "collision_steps": metrics["collision_steps"],
            "min_clearance": metrics["min_clearance"], "tip_error_max": float(err.max()),
            "tip_error_rms": float(np.sqrt(np.mean(err ** 2))), "beyond_tolerance_steps": int(beyond.sum()),
            "beyond_tolerance_unmarked_steps": int((beyond & ~marked).sum()),
            "cannot_follow_steps": int(marked.sum()), "status_reasons": metrics["status_reasons"],
            "trocar_error_max": metrics["trocar_error_max"], "trocar_relaxed_steps": metrics["trocar_relaxed_steps"],
            "actuation_error_max": float(a["actuation_error"].max()),
            "pressure_range": [float(a["pressures"].min()), float(a["pressures"].max())]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "thin_arm.json"))
    parser.add_argument("--damping-rate", type=float, default=None)
    args = parser.parse_args(argv)
    problem = load_problem(SCENE)
    if args.damping_rate is not None:
        problem = dataclasses.replace(problem, plant=dataclasses.replace(problem.plant, damping_rate=args.damping_rate))
    data = {"command": command_line(argv), "plant": problem.plant.to_dict(), "tip_tolerance": problem.tip_tolerance,
            "static_sag": static_sag(problem.plant),
            "scene": {name: scene_figures(problem, ff) for name, ff in (("feedforward", True), ("none", False))}}
    Path(args.out).write_text(json.dumps(data, indent=2) + "\n")
    print(json.dumps(data, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
