"""The learned body shape of a saved run: GMR mean path, LQR curve and attractor points, computed
with the library (Controller.body_targets, the controllers' own Algorithm 3) from the final
mixture and the configuration of RunData.shape_step()."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control import make_controller
from ..robot import Robot
from .run import RunData


@dataclass
class LearnedShape:
    """gmr_mean (S, 3) m: GMR mean E[P | L] on the LQR grid; curve (S, 3) m: the LQR
    minimal-curvature curve; attractors (N, 3) m: the targets of the controlled points sigma (N,);
    step: the step index of the configuration used. Empty (0, 3) arrays when the tip is outside."""

    gmr_mean: np.ndarray
    curve: np.ndarray
    attractors: np.ndarray
    sigma: np.ndarray
    step: int


def learned_shape(run: RunData, step: int | None = None) -> LearnedShape:
    """The learned shape with the run's final mixture at the configuration of ``step``
    (default run.shape_step())."""
    step = run.shape_step() if step is None else step
    robot = Robot(run.spec)
    q = run.arrays["q"][step]
    bt = make_controller("pinv", robot, run.settings).body_targets(q, mixture=run.arrays)
    sigma = bt.sigma
    if len(bt.curve_s) < 2:
        empty = np.zeros((0, 3))
        return LearnedShape(empty, empty, empty, sigma[:0], step)
    inside = bt.delta > 0
    return LearnedShape(bt.gmr_mean, bt.curve, bt.target[inside], sigma[inside], step)
