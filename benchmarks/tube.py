"""How wide the learned tube is across the body, against the tube the tip's own cross-section
swept (radius r), on the shipped scenes (the tube should never be wider than what the samples
show): for every controlled point inside the patient at every step of a ``qp`` run, the lateral
half-width tube_bound * sqrt(largest eigenvalue of Sigma projected across the backbone tangent),
in body radii, and against what the tip's samples show there (their farthest across the
tangent, among those learned within r, or 2 r (a component's reach in distance: DP-means keeps
its samples within lam = r of its mean), of the point's distance, plus r); with qp's resolution (its default: lam = r, sample_std = r / 4) and with the
paper's (lam = L0, sample_std = r / 2).

    python benchmarks/tube.py [--scenes insertion,...] [--out benchmarks/tube.json]

Median, 95th percentile and largest, and the share of point-steps wider than r.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from command import command_line
from flexopt.sim import Simulation, load_problem

HERE = Path(__file__).resolve().parent
SCENES = ("insertion", "random-motion", "obstacle-cutting", "pelvis", "corridor-2", "corridor-3", "corridor-4")


class Widths(Simulation):
    """A simulation that keeps, for each step's inside points, the lateral tube half-width / r
    and its ratio to what the samples show there: the farthest across the tangent, from the
    point's target, of the tip samples learned at a distance from the trocar within r of the
    point's, plus r (the tip's cross-section)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.widths: list[float] = []
        self.shown: dict[float, list[float]] = {1.0: [], 2.0: []}
        self._samples: list[np.ndarray] = []  # [L, P] as the controller learns them (m)

    def advance(self, *args, **kwargs):
        robot = self.ctrl.robot
        self._samples.append(np.concatenate([[robot.layout.tip_distance(self.q_measured)], self.tip]))
        step = super().advance(*args, **kwargs)
        targets, bound, r = step.targets, self.ctrl.settings.tube_bound, robot.radius
        if targets is None:
            return step
        samples = np.asarray(self._samples)
        for delta, cov, tangent, target in zip(targets.delta, targets.covariance, targets.tangent, targets.target):
            if delta <= 0:
                continue
            across = np.eye(3) - np.outer(tangent, tangent)
            width = bound * float(np.sqrt(np.linalg.eigvalsh(across @ cov @ across).max()))
            self.widths.append(width / r)
            for window, shown in self.shown.items():
                near = samples[np.abs(samples[:, 0] - delta) <= window * r, 1:]
                spread = float(np.linalg.norm((near - target) @ across, axis=1).max()) if len(near) else 0.0
                shown.append(width / (spread + r))
        return step


def summary(sim: Widths) -> dict:
    w = np.asarray(sim.widths)
    out = {"median_r": float(np.median(w)), "p95_r": float(np.percentile(w, 95)), "max_r": float(w.max()),
           "share_wider_than_r": float((w > 1.0).mean()), "point_steps": int(len(w))}
    for window, shown in sim.shown.items():
        shown = np.asarray(shown)
        out[f"shown_within_{window:g}r"] = {"max_ratio": float(shown.max()), "share_wider": float((shown > 1.0).mean())}
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--out", default=str(HERE / "tube.json"))
    args = parser.parse_args(argv)
    rows = []
    for scene in args.scenes.split(","):
        problem = load_problem(scene)
        spec = problem.robot
        row = {"scene": scene, "robot": spec.name}
        for label, settings in (("qp", {}), ("paper", {"lam": spec.rest_length, "sample_std": spec.radius / 2})):
            sim = Widths(problem, "qp", settings)
            sim.run()
            row[label] = summary(sim)
        rows.append(row)
        print(f"{scene}: lateral tube / r, qp's resolution median {row['qp']['median_r']:.2f} "
              f"p95 {row['qp']['p95_r']:.2f} max {row['qp']['max_r']:.2f} (wider than r: "
              f"{100 * row['qp']['share_wider_than_r']:.0f} %); the paper's median {row['paper']['median_r']:.2f} "
              f"max {row['paper']['max_r']:.2f} ({100 * row['paper']['share_wider_than_r']:.0f} %)", flush=True)
        for window in ("1", "2"):
            qp, paper = row["qp"][f"shown_within_{window}r"], row["paper"][f"shown_within_{window}r"]
            print(f"  against what the samples within {window} r of the distance show: qp's at most "
                  f"{qp['max_ratio']:.2f} of it (wider at {100 * qp['share_wider']:.1f} % of point-steps), the "
                  f"paper's {paper['max_ratio']:.2f} ({100 * paper['share_wider']:.1f} %)", flush=True)
    out = {"command": command_line(argv), "rows": rows}
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(f"written {args.out}")
    return out


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
