"""Solve controller steps from a script: load a robot, make the default (QP) controller and run a
loop of steps on a simple kinematic robot, printing the tip residual and the active constraints.

    python examples/step_loop.py [MODEL]
"""
from __future__ import annotations

import sys

import numpy as np

import flexopt

robot = flexopt.load_robot(sys.argv[1] if len(sys.argv) > 1 else "stiff-flop-2")
ctrl = flexopt.make_controller("qp", robot)          # settings: flexopt.ControllerSettings
q = robot.initial_configuration()                     # tip at the trocar, body outside
ctrl.reset(q)                                         # the online model starts from this backbone
dt = 0.01                                             # s
print(f"{'t [s]':>6} {'tip residual [m]':>17} {'trocar [m]':>11} {'status':>15}  active limits")
for k in range(300):
    t = k * dt
    # the surgeon: in along the port axis, then sideways (m/s)
    v = np.array([0.0, 0.0, 0.03]) if t < 1.5 else np.array([0.02 * np.cos(2 * t), 0.01, 0.01])
    step = ctrl.step(q, v, dt)
    q = q + step.dq                                   # a perfect robot: apply the command
    if k % 30 == 0 or step.active:
        print(f"{t:6.2f} {step.tip_residual:17.2e} {step.trocar_residual:11.2e} {step.status:>15}  "
              f"{', '.join(step.active) or '-'}")
print("final tip", np.round(robot.point(q, robot.n_modules), 4), "m; module lengths",
      np.round(robot.module_lengths(q), 4), "m; mixture components", ctrl.model.n_components)
