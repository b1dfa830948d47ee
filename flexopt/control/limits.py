"""Hard limits of a configuration step, as linear constraints on dq (SI units).

The box limits of q and the per-step rate bounds become bounds lb <= dq <= ub; the bending limit
|theta_m| <= max_bending and the carrier tilt limit |(pivot_x, pivot_y)| <= pivot are round, and are
linearised by an inscribed regular polygon (conservative: inside the polygon is inside the circle)
turned to have a vertex at the current point.
Bounds are clipped so that the current configuration is always admissible (reference notes §5).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..robot import Robot
from .settings import ControllerSettings


@dataclass
class StepLimits:
    """Linear limits on a step: lb <= dq <= ub and G dq <= h (names label the rows of G)."""

    lb: np.ndarray
    ub: np.ndarray
    G: np.ndarray
    h: np.ndarray
    names: list[str]


def rate_bounds(robot: Robot, settings: ControllerSettings, dt: float) -> np.ndarray:
    """(n_dof,) largest |dq| per step of dt seconds."""
    rates = [settings.pivot_rate, settings.pivot_rate, settings.insertion_rate]
    rates += [settings.bending_rate, settings.bending_rate, settings.length_rate] * robot.n_modules
    return np.array(rates) * dt


def _circle_rows(n_dof: int, idx: tuple[int, int], radius: float, current: np.ndarray,
                 sides: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of the regular polygon inscribed in the circle |x + dx| <= radius on the pair idx,
    turned so that one vertex lies in the direction of the current x: then x itself is always
    inside (the polygon holds the segment from the centre to each vertex), even on the circle."""
    phase = np.arctan2(current[1], current[0]) + np.pi / sides
    angles = phase + 2 * np.pi * np.arange(sides) / sides
    normals = np.stack([np.cos(angles), np.sin(angles)], 1)
    rows = np.zeros((sides, n_dof))
    rows[:, idx[0]] = normals[:, 0]
    rows[:, idx[1]] = normals[:, 1]
    # clip at 0: a point on the circle sits on the polygon's vertex up to rounding
    rhs = np.maximum(radius * np.cos(np.pi / sides) - normals @ current, 0.0)
    return rows, rhs


def step_limits(robot: Robot, q: np.ndarray, settings: ControllerSettings, dt: float) -> StepLimits:
    """All hard limits of a step dq taken from q."""
    step = rate_bounds(robot, settings, dt)
    lb = np.maximum(robot.lower - q, -step)
    ub = np.minimum(robot.upper - q, step)
    # a coordinate outside its box (noise on the measured q) is brought back in one step
    # whatever the rate bound: being inside the limits comes first.
    out_low, out_high = lb > 0, ub < 0
    lb[out_high] = ub[out_high] = robot.upper[out_high] - q[out_high]
    lb[out_low] = ub[out_low] = robot.lower[out_low] - q[out_low]
    lb = np.minimum(lb, ub)
    rows, rhs = [], []
    pairs = [((0, 1), robot.max_pivot)] + [(tuple(ix), robot.max_bending) for ix in robot.bending_indices]
    for idx, radius in pairs:
        g, h = _circle_rows(robot.n_dof, idx, radius, q[list(idx)], settings.polygon_sides)
        rows.append(g)
        rhs.append(h)
    return StepLimits(lb, ub, np.vstack(rows), np.concatenate(rhs), limit_names(robot, settings.polygon_sides))


def limit_names(robot: Robot, sides: int) -> list[str]:
    """Names of the rows of StepLimits.G: the tilt polygon, then each module's bending polygon."""
    return [name for name in ["tilt"] + [f"bending{m + 1}" for m in range(robot.n_modules)]
            for _ in range(sides)]


def limit_violation(robot: Robot, q: np.ndarray) -> float:
    """Largest violation of any hard limit at q (0 inside): box in q's units, circles in rad."""
    # checked by the callers' step; computed directly because it runs several times a step
    # (q[3::3], q[4::3]: every module's theta_x, theta_y, by the layout of q)
    box = max(float((robot.lower - q).max()), float((q - robot.upper).max()))
    bend = float(np.hypot(q[3::3], q[4::3]).max()) - robot.max_bending
    tilt = math.hypot(q[0], q[1]) - robot.max_pivot
    return max(box, bend, tilt, 0.0)


def project_to_limits(robot: Robot, q: np.ndarray) -> np.ndarray:
    """The nearest-by-coordinates configuration inside every hard limit (clip the box, shrink
    bending and tilt vectors radially onto their circles)."""
    out = np.clip(q, robot.lower, robot.upper)
    for idx, radius in [((0, 1), robot.max_pivot)] + [(tuple(ix), robot.max_bending)
                                                     for ix in robot.bending_indices]:
        v = out[list(idx)]
        norm = np.hypot(*v)
        if norm > radius:
            out[list(idx)] = v * (radius / norm)
    return out


def active_limits(robot: Robot, q: np.ndarray, dq: np.ndarray, limits: StepLimits,
                  tol: float = 1e-9) -> list[str]:
    """Names of the limits that bind the step dq (bounds at their value, polygon rows at h)."""
    labels = _dof_names(robot.n_modules)
    names = [labels[j] for j in np.flatnonzero((dq <= limits.lb + tol) | (dq >= limits.ub - tol))]
    slack = limits.h - limits.G @ dq
    names += sorted({limits.names[i] for i in np.flatnonzero(slack <= tol)})
    return names


def robot_dof_names(robot: Robot) -> list[str]:
    """Names of the coordinates of q."""
    return list(_dof_names(robot.n_modules))


@lru_cache(maxsize=None)
def _dof_names(n_modules: int) -> tuple[str, ...]:
    names = ["pivot_x", "pivot_y", "insertion"]
    for m in range(1, n_modules + 1):
        names += [f"theta_x{m}", f"theta_y{m}", f"L{m}"]
    return tuple(names)
