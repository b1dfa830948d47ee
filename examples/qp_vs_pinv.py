"""Feed the ``qp`` and ``pinv`` controllers the same command stream and show how each handles
the limits. The robot here is a kinematic one that clamps q to its box (as the hardware would):
``pinv`` has no limit handling, so its commands get clamped and its tip drifts from the command;
``qp`` keeps every limit itself and tells when it had to scale the command.

    python examples/qp_vs_pinv.py [MODEL]
"""
from __future__ import annotations

import sys

import numpy as np

import flexopt
from flexopt.control.limits import limit_violation, project_to_limits

robot = flexopt.load_robot(sys.argv[1] if len(sys.argv) > 1 else "stiff-flop-2")
dt = 0.01
steps = 600
rng = np.random.default_rng(0)
commands = [np.array([0.0, 0.0, 0.04])] * 150 + [rng.normal(0, 0.03, 3) for _ in range(steps - 150)]

print(f"{'controller':>10} {'limit requests':>15} {'scaled steps':>13} {'tip error rms [mm]':>19} "
      f"{'tip error max [mm]':>19} {'trocar max [mm]':>16}")
for name in ("qp", "pinv"):
    ctrl = flexopt.make_controller(name, robot)
    q = robot.initial_configuration()
    ctrl.reset(q)
    tip_ref = robot.point(q, robot.n_modules)
    requests = scaled = 0
    tip_err, trocar = [], []
    for v in commands:
        step = ctrl.step(q, v, dt)
        wanted = q + step.dq
        requests += limit_violation(robot, wanted) > 1e-12   # the command would break a limit
        scaled += step.scaled
        q = project_to_limits(robot, wanted)                 # physics: the robot clamps
        tip_ref = tip_ref + v * dt
        tip_err.append(np.linalg.norm(robot.point(q, robot.n_modules) - tip_ref))
        trocar.append(step.trocar_residual)
        tip_ref = robot.point(q, robot.n_modules)            # the surgeon steers from where it is
    e = np.array(tip_err) * 1e3
    print(f"{name:>10} {requests:15d} {scaled:13d} {np.sqrt(np.mean(e ** 2)):19.3f} {e.max():19.3f} "
          f"{max(trocar) * 1e3:16.3f}")
