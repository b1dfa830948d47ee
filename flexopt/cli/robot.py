"""``flexopt robot``: a robot model's kinematics at its initial configuration."""
from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from .options import Command


def register(command: Command) -> None:
    """Add the ``robot`` command."""
    p = command("robot", "print the kinematics of a robot model at its initial configuration")
    p.add_argument("model", help="a model name from models/ or a path to a model file")
    p.set_defaults(func=_robot)


def _robot(args: argparse.Namespace) -> None:
    from ..robot import load_robot

    robot = load_robot(args.model)
    q = robot.initial_configuration()
    spec = robot.spec
    carrier = (f"insertion {spec.insertion} m, pivot <= {spec.pivot} rad" if robot.arm is None
               else f"on the arm {spec.carrier.arm!r}")
    print(f"{spec.name}: {robot.n_modules} modules, n_dof = {robot.n_dof}, radius {robot.radius * 1e3:.1f} mm, "
          f"L0 {robot.rest_length * 1e3:.1f} mm, L in [{robot.rest_length * 1e3:.1f}, {robot.max_length * 1e3:.1f}] mm, "
          f"|theta| <= {robot.max_bending:.2f} rad, {carrier}")
    if robot.actuation is not None:
        _describe_actuation(robot)
    if robot.arm is not None:
        _describe_arm(robot, q)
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


def _describe_arm(robot: Any, q: np.ndarray) -> None:
    """The carrier arm of ``robot``: its URDF, base, shaft and each joint's limits and start."""
    arm, carrier = robot.arm, robot.spec.carrier
    rpy = ", ".join(f"{v:.4g}" for v in carrier.base_rotation)
    print(f"carrier arm {carrier.arm} ({arm.n_joints} joints, URDF {carrier.urdf}), flange {carrier.flange}, "
          f"shaft {arm.shaft_length * 1e3:.1f} mm; base at {list(carrier.base_position)} m, rpy [{rpy}] rad "
          f"in the trocar frame")
    print(f"{'joint':>16} {'lower [rad]':>12} {'upper [rad]':>12} {'speed [rad/s]':>14} {'q0 [rad]':>10}")
    for name, lo, hi, v, x in zip(arm.joint_names, arm.lower, arm.upper, arm.velocity, q[robot.layout.arm_joints]):
        print(f"{name:>16} {lo:12.4f} {hi:12.4f} {v:14.3f} {x:10.4f}")
    print(f"the controller keeps every joint {arm.position_margin:g} rad (m if prismatic) inside its limits, at most "
          f"{arm.velocity_margin:.0%} of its speed (carrier.position_margin, carrier.velocity_margin)")
    frames = arm.frames(q[robot.layout.arm_joints])
    print(f"flange at q0: {np.array2string(frames.p * 1e3, precision=2)} mm, shaft axis "
          f"{np.array2string(frames.R[:, 2], precision=4)}; the shaft's line passes "
          f"{arm.rcm_error(q[robot.layout.arm_joints]) * 1e3:.2g} mm from the port")


def _describe_actuation(robot: Any) -> None:
    """The actuation block of ``robot`` and the bend its actuators reach in every direction
    against the module's length (ActuationSpec.largest_bend), largest at mid length."""
    act, rest = robot.actuation, robot.rest_length
    force = (f"pressure <= {act.max_force:.4g} Pa" if act.type == "pneumatic"
             else f"tension <= {act.max_force:.4g} N")
    shortest, longest = act.length_range(rest)
    print(f"actuation: {act.type}, {act.chambers} {'chambers' if act.type == 'pneumatic' else 'tendons'} a module "
          f"at {act.offset * 1e3:.1f} mm from its axis, phase {act.phase:.4g} rad, strain [{act.strain[0]:g}, "
          f"{act.strain[1]:g}] (each in [{shortest * 1e3:.1f}, {longest * 1e3:.1f}] mm), {force}")
    lengths = np.linspace(rest, robot.max_length, 5)
    mid = lengths[2]
    print(f"largest bend in every direction at mid length ({mid * 1e3:.1f} mm): "
          f"{act.largest_bend(rest, mid):.2f} rad; the actuators' ranges bound the bend (in place of "
          f"|theta| <= {robot.max_bending:.2f} rad)")
    print("reach in every direction against the module's length:")
    print(f"{'L [mm]':>14} " + " ".join(f"{x * 1e3:6.1f}" for x in lengths))
    print(f"{'|theta| [rad]':>14} " + " ".join(f"{act.largest_bend(rest, x):6.2f}" for x in lengths))
