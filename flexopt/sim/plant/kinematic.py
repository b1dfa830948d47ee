"""The PCC body of a configuration, sampled: BackboneSampler, and the kinematic plant built on it.

The samples have a fixed count S (for stacking over time): a stretch of the carrier axis behind
the base, then every module at a fixed number of samples. The kinematic plant (the default) is
the controller's own piecewise-constant-curvature model, exactly as commanded; a rod
(flexopt.sim.plant.rod) is sampled at the same body indices. Units: m, rad.
"""
from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from ...compiled import Buffered
from ...robot import Robot, pcc
from ...robot.configuration import Layout
from .base import BodySample, Plant


@lru_cache(maxsize=64)
def _sample_function(layout: Layout, sigma: tuple[float, ...]) -> ca.Function:
    """(q, sigma_port) -> (P (3, n) at the fixed body indices ``sigma``, the point at
    sigma_port): the expressions of Robot.fixed_points and Robot.point, so the same numbers, in
    one compiled call instead of two (one of them through CasADi's slow generic call path)."""
    q = ca.SX.sym("q", layout.n_dof)
    s = ca.SX.sym("sigma")
    extra = pcc.carrier_input(layout)  # an arm's flange (Arm.carrier_vector)
    points = pcc.build_points_function(layout, sigma)(q, *extra)
    return ca.Function("samples", [q, s, *extra], [points, pcc.frame_expr(q, s, layout, *extra)[1]])


class BackboneSampler:
    """Backbone samples with a fixed count S (for stacking over time): a stretch of the carrier
    axis from L0 outside the port (or behind the base, when it is outside) up to the base, then
    every module at a fixed number of samples; spacing <= radius / 2, last sample = tip.
    One buffered compiled call evaluates them with the base, middle and tip points and the point
    of the body at the port (its buffers make a sampler one thread's)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        spacing = robot.radius / 2
        self.layout = layout = robot.layout
        ins_max = max(robot.max_insertion, 0.0)
        self.n_shaft = int(np.ceil((ins_max + robot.rest_length) / spacing)) + 1
        self.n_module = int(np.ceil(robot.max_length / spacing))
        m = robot.n_modules
        self.sigma = np.concatenate([np.arange(m * self.n_module) / self.n_module, [float(m)]])
        self.track_sigma = np.array([0.0, m / 2, float(m)])  # base, middle, tip
        fixed = np.concatenate([self.sigma, self.track_sigma])
        self._fixed = tuple(fixed.tolist())
        # distance from the trocar of fixed body indices: insertion + U @ lengths (as in
        # Robot.distance_from_trocar), U the fraction of each module before the index
        self._fraction = np.clip(fixed[:, None] - np.arange(m)[None, :], 0.0, 1.0)
        self.size = self.n_shaft + len(self.sigma)
        self._lengths = layout.lengths
        self._module_ends = np.arange(m + 1.0)
        self._shaft_steps = np.arange(float(self.n_shaft))
        self._samples = Buffered(_sample_function(layout, self._fixed))

    def __call__(self, q: np.ndarray) -> BodySample:
        """The body at q, a finite (n_dof,) configuration within the limits (not checked)."""
        robot, n = self.robot, len(self.sigma)
        insertion = self.layout.insertion_of(q)
        lengths = q[self._lengths]
        crossing = insertion < 0 < insertion + lengths.sum()
        # the port's body index, as Robot.sigma_at_distance(q, 0.0)
        port_sigma = float(np.interp(0.0, insertion + np.concatenate([[0.0], np.cumsum(lengths)]),
                                     self._module_ends)) if crossing else 0.0
        carrier = robot.carrier_inputs(q)
        pts, port = self._samples(q, port_sigma, *carrier)
        pts = pts.reshape(-1, 3)
        s_fixed = insertion + self._fraction @ lengths
        return self.assemble(q, pts[:n], s_fixed[:n], port if crossing else None, pts[n:].copy(),
                             s_fixed[n:] >= 0)

    def assemble(self, q: np.ndarray, soft: np.ndarray, s_soft: np.ndarray, port: np.ndarray | None,
                 track: np.ndarray, track_inside: np.ndarray) -> BodySample:
        """The body sample of a soft body given at the body indices ``self.sigma`` (soft (n, 3)
        m, their signed distances from the trocar s_soft (n,) m) behind the carrier shaft of q:
        ``port`` is the body's point at distance 0 when the soft body crosses the port (else
        None), track (3, 3) the base, middle and tip points and track_inside which are inside.
        A PCC body (``__call__``) and a rod (flexopt.sim.plant.rod) are sampled alike."""
        robot, n_shaft = self.robot, self.n_shaft
        insertion = self.layout.insertion_of(q)
        # np.linspace(start, insertion, n_shaft + 1)[:-1], by its own arithmetic
        start = min(0.0, insertion) - robot.rest_length
        s_shaft = self._shaft_steps * ((insertion - start) / n_shaft) + start
        points = np.empty((self.size, 3))
        if robot.arm is None:
            np.multiply(s_shaft[:, None], _carrier_axis(*q[list(self.layout.pivot)]), out=points[:n_shaft])
        else:  # the shaft's line from the base back: it passes through the port only as closely as the RCM holds
            axis = robot.carrier_axis(q)
            np.multiply((s_shaft - insertion)[:, None], axis, out=points[:n_shaft])
            points[:n_shaft] += soft[0]
        points[n_shaft:] = soft
        s = np.concatenate([s_shaft, s_soft])
        first = int(np.searchsorted(s, 0.0))  # s increases along the body: s >= 0 from here on
        if port is not None:
            trocar_error = math.sqrt(port.dot(port))  # np.linalg.norm's own formula
        elif robot.arm is None:  # the rigid shaft crosses the port at the trocar point, or nothing does
            port, trocar_error = _ORIGIN, 0.0
        else:  # the shaft's line at the port: the remote centre of motion's error
            port = soft[0] - insertion * axis
            trocar_error = math.sqrt(port.dot(port))
        if 0 < first < len(s) and s[first] > 0:  # start exactly at the port crossing
            inside = np.empty((len(s) - first + 1, 3))
            inside[0] = port
            inside[1:] = points[first:]
        else:
            inside = points[first:]
        return BodySample(points, s, inside, track, track_inside, trocar_error)


_ORIGIN = np.zeros(3)


def _carrier_axis(wx: float, wy: float) -> np.ndarray:
    """Robot.carrier_axis for the tilt (wx, wy) without the argument check, by the same
    operations (np.sinc's included: it costs more than the rest on a scalar)."""
    angle = float(np.hypot(wx, wy))
    x = angle / np.pi
    y = np.pi * (x if x != 0 else 1e-20)
    sinc = np.sin(y) / y
    return np.array([sinc * wy, -sinc * wx, np.cos(angle)])


class KinematicPlant(Plant):
    """The controller's own PCC model, exactly as commanded (the default): the body is the PCC
    body of the command, sampled by ``sampler``."""

    def __init__(self, sampler: BackboneSampler):
        self.sampler = sampler

    def reset(self, q: np.ndarray) -> BodySample:
        return self.sampler(q)

    def step(self, q: np.ndarray, forces: np.ndarray | None = None) -> BodySample:
        """The PCC body of q: it takes the commanded shape whatever the actuators' ``forces``."""
        return self.sampler(q)
