"""The ``flexopt`` command line. Errors a user can fix print as one line and exit with status 2."""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

import numpy as np

from .errors import FlexoptError


def _cmd_robot(args: argparse.Namespace) -> None:
    from .robot import load_robot

    robot = load_robot(args.model)
    q = robot.initial_configuration()
    spec = robot.spec
    print(f"{spec.name}: {robot.n_modules} modules, n_dof = {robot.n_dof}, radius {robot.radius * 1e3:.1f} mm, "
          f"L0 {robot.rest_length * 1e3:.1f} mm, L in [{robot.rest_length * 1e3:.1f}, {robot.max_length * 1e3:.1f}] mm, "
          f"|theta| <= {robot.max_bending:.2f} rad, insertion {spec.insertion} m, pivot <= {spec.pivot} rad")
    print("initial configuration q0 =", np.array2string(q, precision=4))
    sigma = np.arange(robot.n_modules + 1.0)
    pts = robot.point(q, sigma)
    dist = robot.distance_from_trocar(q, sigma)
    print(f"{'sigma':>6} {'x [mm]':>9} {'y [mm]':>9} {'z [mm]':>9} {'s from trocar [mm]':>19}")
    for sg, p, d in zip(sigma, pts, dist):
        print(f"{sg:6.1f} {p[0] * 1e3:9.2f} {p[1] * 1e3:9.2f} {p[2] * 1e3:9.2f} {d * 1e3:19.2f}")
    jac = robot.point_jacobian(q, float(robot.n_modules))
    print(f"tip Jacobian rank at q0: {np.linalg.matrix_rank(jac)} (of 3), "
          f"smallest singular value {np.linalg.svd(jac, compute_uv=False)[-1]:.4f} m")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flexopt", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("robot", help="print the kinematics of a robot model at its initial configuration")
    p.add_argument("model", help="a model name from models/ or a path to a model file")
    p.set_defaults(func=_cmd_robot)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except FlexoptError as exc:
        print(f"flexopt: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
