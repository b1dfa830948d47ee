"""Sensing: the configuration the controller receives, measured on the plant's true body.

``exact`` passes the kinematic plant's q through. ``shape`` measures the backbone at every
clearance sample (the soft body's samples of the BackboneSampler) and ``trackers``
at the module ends, each coordinate with Gaussian noise of standard deviation ``noise`` m; the
module coordinates of q are then the PCC fit to those points (least squares, warm-started at
the previous fit), the carrier's coordinates are its own (a rigid, encoded carrier), and the
result is projected onto the limits (a loaded rod can stretch past the model's range). A delay of
d control periods hands the controller the measurement taken d periods earlier.
"""
from __future__ import annotations

from collections import deque
from functools import lru_cache
import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from ...compiled import Buffered
from ...control.limits import project_to_limits
from ...robot import Robot, pcc
from ...robot.configuration import Layout
from .base import BodySample
from .kinematic import BackboneSampler
from .settings import SensingSettings


@lru_cache(maxsize=32)
def _fit_function(layout: Layout, sigma: tuple[float, ...]) -> ca.Function:
    """q -> (P (3 n,) the PCC points at body indices sigma, stacked; J (3 n, n_dof) dP/dq). On an
    arm the carrier input follows q; the fit moves the modules only, so the arm's columns (zero
    here) are never used."""
    q = ca.SX.sym("q", layout.n_dof)
    extra = pcc.carrier_input(layout)
    points = ca.vec(pcc.build_points_function(layout, sigma)(q, *extra))
    return ca.Function("fit", [q, *extra], [points, ca.densify(ca.jacobian(points, q))],
                       ["q"] + ["carrier"] * len(extra), ["P", "J"])


class Sensor:
    """The sensing model of ``settings`` for ``robot``; ``sampler`` is the run's
    BackboneSampler (its soft samples are the points a shape sensor measures)."""

    def __init__(self, robot: Robot, settings: SensingSettings, sampler: BackboneSampler):
        self.robot, self.settings = robot, settings
        layout = robot.layout
        n_shaft, n_module = sampler.n_shaft, sampler.n_module
        if settings.type == "trackers":  # sampler.sigma holds every module end m at m n_module
            rows = n_module * np.arange(1, robot.n_modules + 1)
        else:
            rows = np.arange(len(sampler.sigma))
        self._rows = n_shaft + rows
        self._fit = Buffered(_fit_function(layout, tuple(sampler.sigma[rows].tolist())))
        self._free = np.concatenate([np.arange(layout.module(m).start, layout.module(m).stop)
                                     for m in range(robot.n_modules)])
        self._rng = np.random.default_rng(settings.seed)
        self._queue: deque[np.ndarray] = deque(maxlen=settings.delay + 1)
        self._last: np.ndarray | None = None

    def reset(self, body: BodySample, q: np.ndarray) -> np.ndarray:
        """The first measurement, also what a delayed sensor reports until its first reading
        arrives (the robot is known at rest at the start)."""
        self._last = q.copy()
        self._queue.clear()
        first = self._read(body, q)
        self._queue.extend([first] * (self.settings.delay + 1))
        return first

    def measure(self, body: BodySample, q: np.ndarray) -> np.ndarray:
        """The configuration the controller receives after a control period whose true body is
        ``body`` and whose command was q (n_dof,)."""
        self._queue.append(self._read(body, q))
        return self._queue[0]

    def _read(self, body: BodySample, q: np.ndarray) -> np.ndarray:
        if self.settings.type == "exact":
            return q.copy()
        measured = body.points[self._rows]
        if self.settings.noise > 0:
            measured = measured + self._rng.normal(0.0, self.settings.noise, measured.shape)
        return self.fit(measured.ravel(), q)

    def fit(self, measured: np.ndarray, q: np.ndarray) -> np.ndarray:
        """The PCC configuration whose points best match ``measured`` (3 n,) m, the carrier's
        coordinates those of q, within the limits."""
        full = q.copy()
        free = self._free
        full[free] = self._last[free]
        carrier = self.robot.carrier_inputs(q)  # an arm's flange at q's joints (none on the ideal carrier)

        def residual(x: np.ndarray) -> np.ndarray:
            full[free] = x
            return self._fit(full, *carrier)[0] - measured

        def jacobian(x: np.ndarray) -> np.ndarray:
            full[free] = x
            return self._fit(full, *carrier)[1].reshape(-1, len(measured)).T[:, free]

        x = least_squares(residual, full[free], jac=jacobian, method="lm", xtol=1e-12, ftol=1e-12).x
        full[free] = x
        self._last = project_to_limits(self.robot, full)
        return self._last.copy()
