"""The layout of the configuration vector q: the one place that knows where each coordinate is.

q = [carrier coordinates, then (theta_x, theta_y, L) per module]. The carrier part is named, so
that a carrier with other joints (a 7-joint arm) changes this object only: tasks and limits ask
for ``layout.lengths`` or ``layout.module(m)``, never for ``q[5 + 3 m]``. The default carrier is
the ideal one of the paper's simulator: a pivot about the trocar point (pivot_x, pivot_y, rad) and
an insertion along the carrier axis (m). With an arm (:mod:`flexopt.robot.arm`) the carrier
coordinates are its joints; the insertion is then not a coordinate but a function of them
(:meth:`Layout.insertion_of`, numerically, through Pinocchio), and its row of d insertion / dq
comes from the arm's Jacobian. Every accessor works on numpy arrays and on CasADi symbols alike
(the arm's, on numbers only). Units: rad and m.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .arm import Arm

#: Coordinates of the ideal carrier, in their order in q.
IDEAL_CARRIER = ("pivot_x", "pivot_y", "insertion")
#: Coordinates of one module, in their order in q (rad, rad, m).
MODULE_COORDINATES = ("theta_x", "theta_y", "L")


@dataclass(frozen=True)
class Layout:
    """Named slices of q for a robot of ``n_modules`` modules on the ideal carrier, or on ``arm``
    (whose joint names are then ``carrier``)."""

    n_modules: int
    carrier: tuple[str, ...] = IDEAL_CARRIER
    arm: "Arm | None" = None

    @classmethod
    def on_arm(cls, n_modules: int, arm: "Arm") -> "Layout":
        """The layout of ``n_modules`` modules carried by ``arm``: q = [arm joints, modules]."""
        return cls(n_modules, arm.joint_names, arm)

    @property
    def n_carrier(self) -> int:
        """Number of carrier coordinates at the start of q."""
        return len(self.carrier)

    @property
    def n_dof(self) -> int:
        """Length of q."""
        return self.n_carrier + 3 * self.n_modules

    # -- indices ---------------------------------------------------------------------------
    @cached_property
    def pivot(self) -> tuple[int, ...]:
        """Indices of the carrier tilt (pivot_x, pivot_y), rad: a rotation vector about the port;
        empty on an arm (its joints tilt the shaft)."""
        if self.arm is not None:
            return ()
        return self.carrier.index("pivot_x"), self.carrier.index("pivot_y")

    @cached_property
    def insertion(self) -> int:
        """Index of the insertion: the signed position of the base of module 1 along the carrier
        axis, m (negative while the base is outside the patient). An arm has none: see
        :meth:`insertion_of`."""
        if self.arm is not None:
            raise TypeError("an arm carrier has no insertion coordinate: use Layout.insertion_of(q)")
        return self.carrier.index("insertion")

    @property
    def arm_joints(self) -> slice:
        """Slice of the arm's joints in q (empty on the ideal carrier)."""
        return slice(0, self.n_carrier if self.arm is not None else 0)

    def insertion_of(self, q: np.ndarray) -> float:
        """The insertion at q (numbers), m: the coordinate of the ideal carrier, or on an arm the
        signed position of the base of module 1 along the shaft (Arm.insertion)."""
        if self.arm is None:
            return q[self.insertion]
        return self.arm.insertion(q[:self.n_carrier])

    def module(self, m: int) -> slice:
        """Slice of module m's (theta_x, theta_y, L) in q (m from 0)."""
        start = self.n_carrier + 3 * m
        return slice(start, start + 3)

    @cached_property
    def lengths(self) -> np.ndarray:
        """(M,) indices of the module lengths L_m (m)."""
        return self.n_carrier + 2 + 3 * np.arange(self.n_modules)

    @cached_property
    def bending(self) -> np.ndarray:
        """(M, 2) indices of each module's bending vector (theta_x, theta_y), rad."""
        first = self.n_carrier + 3 * np.arange(self.n_modules)
        return np.stack([first, first + 1], 1)

    @cached_property
    def bending_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """The columns of :attr:`bending` as two contiguous index arrays (theta_x's, theta_y's)."""
        return np.ascontiguousarray(self.bending[:, 0]), np.ascontiguousarray(self.bending[:, 1])

    @cached_property
    def angles(self) -> np.ndarray:
        """Indices of every angle of q (pivot or the arm's joints, and bending, rad): the
        coordinates that a length scale turns into metres (damping, reporting)."""
        arm = list(range(self.n_carrier)) if self.arm is not None else []
        return np.sort(np.concatenate([list(self.pivot), arm, self.bending.ravel()]).astype(int))

    @cached_property
    def names(self) -> tuple[str, ...]:
        """Names of the coordinates of q: the carrier's, then theta_x1, theta_y1, L1, ..."""
        return self.carrier + tuple(f"{c}{m + 1}" for m in range(self.n_modules) for c in MODULE_COORDINATES)

    # -- values (numpy arrays or CasADi symbols) ---------------------------------------------
    def module_coordinates(self, q, m: int):
        """(theta_x, theta_y, L) of module m."""
        s = self.module(m)
        return q[s.start], q[s.start + 1], q[s.start + 2]

    def tip_distance(self, q):
        """Signed distance of the tip from the trocar along the manipulator (the paper's L of a
        tip sample, §5.1): insertion plus every module length, m."""
        if isinstance(q, np.ndarray):
            return float(self.insertion_of(q) + q[self.lengths].sum())
        total = q[self.insertion]
        for index in self.lengths:
            total = total + q[int(index)]
        return total

    def distance_row(self, sigma, insertion_row=None) -> list:
        """d distance(sigma) / dq as a list of n_dof entries (numbers, or CasADi expressions for
        a symbolic sigma): 1 on the insertion, the fraction clip(sigma - m, 0, 1) of each module
        on its length. ``distance(q, sigma) = distance_row(sigma) . q`` exactly. On an arm the
        insertion is no coordinate: ``insertion_row`` (n_carrier entries, d insertion / d joints)
        takes its place."""
        row: list = [0.0] * self.n_dof
        if self.arm is None:
            row[self.insertion] = 1.0
        else:
            row[:self.n_carrier] = [insertion_row[j] for j in range(self.n_carrier)]
        for m, index in enumerate(self.lengths):
            if isinstance(sigma, (int, float)):
                row[int(index)] = float(min(max(sigma - m, 0.0), 1.0))
            else:
                import casadi as ca

                row[int(index)] = ca.fmin(ca.fmax(sigma - m, 0), 1)
        return row

    def distance(self, q: np.ndarray, sigma) -> np.ndarray:
        """Signed distance (m) from the trocar along the manipulator to body indices sigma
        (array), numerically: insertion plus the arc length from the base."""
        s = np.atleast_1d(np.asarray(sigma, float))
        fraction = np.clip(s[:, None] - np.arange(self.n_modules)[None, :], 0.0, 1.0)
        return self.insertion_of(q) + fraction @ q[self.lengths]

    def trocar_sigma(self, q: np.ndarray) -> float | None:
        """The body index of the body at the port (distance 0), or None when no soft body crosses
        it (the base is inside, so the rigid shaft pivots about the port, or the tip has not
        entered yet). Module ends e_m = insertion + L_1 + ... + L_m are scanned for the first one
        past the port, then interpolated as np.interp does (a scalar loop: it runs every step)."""
        insertion = float(self.insertion_of(q))
        if insertion >= 0:
            return None
        done, before = 0.0, insertion
        for m, length in enumerate(q[self.lengths].tolist()):  # Python floats: numpy's sums
            done += length
            after = insertion + done
            if after > 0.0:
                return float((1.0 / (after - before)) * (0.0 - before) + m)
            if after == 0.0 and m + 1 < self.n_modules:  # exactly at an inner module end
                return float(m + 1)
            before = after
        return None
