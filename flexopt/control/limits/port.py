"""Straight at the port: a module reaches the trocar straight (the retraction).

A constant-curvature module cannot slide through a point-like port bent: the part outside would
have to swing about the arc's centre, which the carrier's pivot about the port cannot do for
long. So while the body leaves, every module is straightened *before* its base reaches the
port, planned ahead, by a cone in (bending, distance):

    |theta_m| <= max_bending * d_m / horizon,

d_m the distance of module m's base from the trocar along the manipulator (m), ``horizon`` the
distance over which the cone opens to the whole bending range (m). Linearised in the step, it
couples the two: the base may approach the port only as fast as the module straightens, and it
reaches the port straight; a base at or past the port keeps its module straight (rows on the
bending alone: the cone's linearisation would forbid the base to pass the port). Where q lies
outside the cone (a retraction that starts bent near or across the port), it may get no further
outside (inside: its excess over the cone may not grow; past the port: its bending may not
grow): the rows are feasible from any q. The module lengths are kept inside the middle of their range
(``length_margin`` of it from either limit; where q is already beyond, it may not go further),
so that the body does not shorten its modules to their limits in place of leaving. What the body
cannot do in time, the tip's planned motion waits for: a planned command is slowed before the
trocar gives way (flexopt.control.priorities).

Rows: per module, the inscribed polygon of the bending limits (limits.polygon), vertex toward
the current bending, n' (theta + dtheta) <= cos(pi / K) (c (d + J_d dq) + e), c = max_bending /
horizon, e the excess allowed at q; then the length band: the limit's QP rows (``qp_rows(state)``,
numbers at each step). The retraction adds it to the controller and removes it again. Units: m,
rad, s.
"""
from __future__ import annotations

import numpy as np

from ..context import distance_rows
from ..protocol import Limit


#: Room (rad, m) left on the rows that fix a value where it is (see below).
SLACK = 1e-10
#: A base this close to the port (m) is at it: the trocar's rows hold a base there only to the
#: solver's precision, and the cone's linearisation at a base 1e-7 m inside forbids it to pass
#: (0 <= c (d + J_d dq) with the module straight): a retraction on an arm stalled there.
AT_PORT = 1e-5
#: A cone this narrow (rad) is a straight module: a polygon of a radius near 0 is K rows through
#: nearly one point (a module past the port at 1e-10 rad, left by the solver's precision, made
#: every solver fail on steps an LP finds feasible), so such a module gets a box instead.
STRAIGHT = 1e-6
#: Room (rad) of a straight module's box about 0: with SLACK's 1e-10, a module past the port held
#: straight pinned the trocar's rows too (both fix the body at the port), a sliver 3e-10 thick
#: that every solver refused on LP-feasible steps (chain-8 seed 23); 1e-8 rad is 0.5 nm at 50 mm.
STRAIGHT_ROOM = 1e-8


class StraightAtPortLimit(Limit):
    """The cone |theta_m| <= max_bending d_m / horizon for every module m and the length band
    (see the module docstring); ``horizon`` (m, > 0), ``length_margin`` a fraction of the length
    range in [0, 0.5), ``sides`` of the polygons; ``bending_cap`` (M,) rad, if given, closes the
    cone at each module's cap (the retraction's: the most it bent on the way in, which the way
    out, reversed, never needs to pass; held to the swept space without it, a 2-module body
    curled its last module to the bending limit to fit inside what it had swept, and stalled;
    kept after the hold is let go, it stalled 5- and 8-module bodies instead)."""

    name = "straight_at_port"

    def __init__(self, horizon: float, sides: int = 16, length_margin: float = 0.05, bending_cap=None):
        if not horizon > 0:
            raise ValueError(f"horizon must be > 0 m, got {horizon!r}")
        if not 0 <= length_margin < 0.5:
            raise ValueError(f"length_margin must be in [0, 0.5), got {length_margin!r}")
        self.horizon, self.sides = float(horizon), int(sides)
        self.length_margin = float(length_margin)
        self.bending_cap = None if bending_cap is None else np.asarray(bending_cap, float)

    def qp_rows(self, state) -> tuple[np.ndarray, np.ndarray]:
        robot, q = state.robot, state.q
        layout, sides, n = robot.layout, self.sides, robot.n_modules
        bending = q[layout.bending]  # (M, 2)
        angle = np.hypot(bending[:, 0], bending[:, 1])
        slope = robot.max_bending / self.horizon
        base = layout.distance(q, np.arange(n, dtype=float))
        rows_d = distance_rows(robot, q, tuple(range(n)))  # (M, n_dof): d d_m / dq
        phase = np.arctan2(bending[:, 1], bending[:, 0])
        side = 2 * np.pi * np.arange(sides) / sides + np.pi / sides
        normals = np.stack([np.cos(phase[:, None] + side), np.sin(phase[:, None] + side)], axis=-1)  # (M, K, 2)
        cos_k = np.cos(np.pi / sides)
        g = np.zeros((n, sides, robot.n_dof))
        for m, (ix, iy) in enumerate(layout.bending):
            g[m, :, ix], g[m, :, iy] = normals[m, :, 0], normals[m, :, 1]
        # a base at or past the port: straight (radius 0), whatever the base then does; inside,
        # the cone couples the base's approach to the straightening
        inside = base > AT_PORT
        g -= (cos_k * slope) * (rows_d * inside[:, None])[:, None, :]
        # what q holds beyond the cone, inside or past the port (a retraction that starts with a
        # module across the port bent): it may not grow. Not forced to shrink: past the port that
        # would move the tip sideways, against the tip's own task
        cone = slope * base if self.bending_cap is None else np.minimum(slope * base, self.bending_cap)
        reach = np.where(inside, np.maximum(angle, cone), angle)
        h = cos_k * reach[:, None] - np.einsum("mkc,mc->mk", normals, bending)
        # a module (nearly) straight, to stay so: +-(theta + dtheta) <= max(|theta|,
        # STRAIGHT_ROOM) per coordinate (its bending may not grow), not a polygon of a radius
        # near 0: K rows through one point, or rows that repeat the trocar's (a straight module
        # at the port), are degenerate vertices that an active-set solver may report
        # infeasible; the room keeps the rows off the solution they fix
        straight = reach <= STRAIGHT
        g, h = g[~straight].reshape(-1, robot.n_dof), h[~straight].ravel()
        if straight.any():
            cols = layout.bending[straight].ravel()
            pairs = np.zeros((2 * len(cols), robot.n_dof))
            pairs[np.arange(len(cols)), cols] = 1.0
            pairs[len(cols) + np.arange(len(cols)), cols] = -1.0
            room = np.maximum(np.abs(q[cols]), STRAIGHT_ROOM)
            g = np.vstack([g, pairs])
            h = np.concatenate([h, room - q[cols], room + q[cols]])
        # the length band: L + dL <= max(upper - margin, L) and -(L + dL) <= -min(lower + margin, L)
        lengths = q[layout.lengths]
        margin = self.length_margin * (robot.max_length - robot.rest_length)
        band = np.zeros((2 * n, robot.n_dof))
        band[np.arange(n), layout.lengths] = 1.0
        band[n + np.arange(n), layout.lengths] = -1.0
        band_h = SLACK + np.concatenate([np.maximum(robot.max_length - margin, lengths) - lengths,
                                         lengths - np.minimum(robot.rest_length + margin, lengths)])
        return np.vstack([g, band]), np.concatenate([h, band_h])

