"""The actuators of a run on a model with an ``actuation`` block: each chamber's pressure (each
tendon's tension) over time, and each module's reachable (L, theta) set with the run's path in it.

The reachable set is the one every bending direction reaches with every chamber in its strain
range (:meth:`flexopt.robot.actuation.ActuationSpec.largest_bend`: d theta <= min(L - (1 + lo) L0,
(1 + hi) L0 - L)); a direction between two chambers reaches a little further, so a path may
cross its edge there.
"""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .canvas import MM, new_figure
from .run import RunData
from .series import shade_phases

PRESSURES_SIZE = (1000, 700)
REACH_SIZE = (1000, 420)
#: Points of the reachable set's edge.
EDGE_POINTS = 201


def pressures_figure(run: RunData) -> Figure:
    """One panel per module: its chambers' pressures (kPa; tendons: tensions, N) over time, with
    the range [0, max] dashed."""
    a, act = run.arrays, run.spec.actuation
    forces = a["pressures"]
    scale, unit = (1e-3, "kPa") if act.type == "pneumatic" else (1.0, "N")
    what = "pressure" if act.type == "pneumatic" else "tension"
    modules = forces.shape[1]
    fig = new_figure(*PRESSURES_SIZE)
    axes = fig.subplots(modules, 1, sharex=True, squeeze=False)[:, 0]
    for m, ax in enumerate(axes):
        shade_phases(ax, run)
        for i in range(forces.shape[2]):
            ax.plot(a["t"], forces[:, m, i] * scale, lw=1.2, label=f"chamber {i + 1}" if act.type == "pneumatic"
                    else f"tendon {i + 1}")
        for bound in (0.0, act.max_force * scale):
            ax.axhline(bound, color="#c00000", ls="--", lw=1)
        ax.set_ylabel(f"module {m + 1}\n{what} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{run.title}: {what}s (dashed: the range)", pad=16)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(a["t"][0], a["t"][-1])
    return fig


def reach_figure(run: RunData) -> Figure:
    """One panel per module: the (L, theta) set it reaches in every direction (shaded) and the
    run's commanded path through it (L in mm, theta in rad)."""
    a, spec = run.arrays, run.spec
    act = spec.actuation
    lo, hi = act.strain
    lengths = np.linspace((1 + lo) * spec.rest_length, (1 + hi) * spec.rest_length, EDGE_POINTS)
    edge = np.array([act.largest_bend(spec.rest_length, length) for length in lengths])
    fig = new_figure(*REACH_SIZE)
    axes = fig.subplots(1, spec.modules, sharey=True, squeeze=False)[0]
    for m, ax in enumerate(axes):
        ax.fill_between(lengths * MM, 0.0, edge, color="#dde6f0", label="reached in every direction")
        ax.plot(a["module_lengths"][:, m] * MM, a["bending"][:, m], color="#d95f02", lw=0.8, label="the run")
        ax.set_xlabel(f"L{m + 1} [mm]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("bending angle theta [rad]")
    axes[0].legend(loc="upper left", fontsize=7)
    fig.suptitle(f"{run.title}: each module's reachable (L, theta) and the run's path")
    return fig
