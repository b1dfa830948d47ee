"""One run of benchmarks/retraction.py replayed: a corner scene of a chain robot (the same seed,
speed and route as the benchmark's), its smallest clearance phase by phase (mm, negative: into an
organ), so that a failing retraction can be told apart from a way in that already touched.

    python benchmarks/retraction_seed.py ROBOT SEED [--speed M_S] [--along recorded|learned]
                                         [--set KEY=VALUE ...]

ROBOT is a chain model's name (chain-2 ... chain-8, benchmarks/retraction/); --set changes qp's
settings, e.g. ``--set lam=0.04 --set sample_std=0.006`` for chain-2 at the paper's resolution.
"""
from __future__ import annotations

import argparse
import sys

from flexopt.cli import parse_settings
from flexopt.errors import ConfigError
from flexopt.sim.metrics import run_metrics
from flexopt.sim.montecarlo import trial_problem
from flexopt.sim.simulator import simulate
from retraction import HERE


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("robot")
    parser.add_argument("seed", type=int)
    parser.add_argument("--speed", type=float, default=0.02, help="retraction speed, m/s")
    parser.add_argument("--along", default="recorded", choices=("recorded", "learned"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    try:
        settings = parse_settings(args.set)
    except ConfigError as exc:
        parser.error(str(exc))
    path = HERE / "retraction" / f"{args.robot}.yaml"
    if not path.is_file():
        parser.error(f"robot {args.robot!r}: no {path}")
    problem = trial_problem(str(path), args.seed, retract=args.speed, along=args.along)
    m = run_metrics(simulate(problem, "qp", settings or None))
    clearance = {name: phase["min_clearance"] for name, phase in m["phases"].items()}
    shown = ", ".join(f"{name} {c * 1e3:.2f}" for name, c in clearance.items() if c is not None)
    print(f"{args.robot} seed {args.seed}: min clearance [mm] {shown}; whole run {m['min_clearance'] * 1e3:.2f}; "
          f"retraction done {m['retraction']['done']}, success {m['retraction']['success']}")
    return clearance


if __name__ == "__main__":
    main(sys.argv[1:])
