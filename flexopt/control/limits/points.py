"""Limits on body points that depend on what the controller has been told or has seen, not on
its compiled model: the explored-space rule and the forbidden zones (SI units: m).

Both are evaluated in numpy at the step's "safety points" (body indices along the whole body,
settings.safety_points per module, with their positions P_i and AD Jacobians J_i from the
compiled kinematics) and both are rows of one shape, ``n_i' J_i dq <= h_i``: the first-order
change of a distance along its gradient n_i. The QP stacks them as hard rows with a slack of large
weight (priorities.SLACKED): a rule the robot cannot keep this step (a tip command that sweeps the
body off the path, a zone already entered) is then kept as well as it can be, and reported, while
every other hard limit stays exact. Their QP rows are these (their ``qp_rows(state)``, evaluated
at each step's :class:`~flexopt.control.step_state.StepState`), with the limit's measure at q.
"""
from __future__ import annotations

import numpy as np

from ...learning.explored import ExploredPath
from ...learning.swept import SweptSpace
from ..protocol import Limit, Rows
from ..zones import Zone


def _rows(normals: np.ndarray, J: np.ndarray, index: np.ndarray, h: np.ndarray, measure: float) -> Rows:
    """n_i' J_i for the selected points: (k, 3) x (k, 3, n_dof) -> (k, n_dof)."""
    return Rows(np.einsum("ki,kij->kj", normals, J[index]), h, points=index, measure=measure)


class ExploredLimit(Limit):
    """The explored-space rule: every safety point inside the patient, at least one body radius
    of arc length behind the tip, stays within ``delta`` (m) of the path the tip has explored.

    Linearised: with c_i the point of the path nearest to P_i, d_i = |P_i - c_i| and
    n_i = (P_i - c_i) / d_i, the row n_i' J_i dq <= delta - d_i (the distance to a segment is
    convex, so this is its tangent plane; the nearest point is re-found every step). A point on
    the path itself (d_i < 1 nm) has no direction: its row is left out for that step. The rows
    behind the tip's own radius are left out: the tip's body there is part of its own
    cross-section, which sweeps new space with every command the surgeon gives. ``path``: the
    explored path, or the swept space while the controller holds the body there; measure: the
    largest distance of a row's point from it (m)."""

    name = "explored"

    def __init__(self, path: ExploredPath | SweptSpace | None = None, delta: float = 0.0):
        self.path, self.delta = path, delta

    def qp_rows(self, state) -> Rows:
        P, J = state.safety
        return self.rows(self.path, P, J, state.safety_distance, state.tip_distance, self.delta, state.robot.radius)

    def rows(self, path: ExploredPath | SweptSpace, P: np.ndarray, J: np.ndarray, distance: np.ndarray,
             tip_distance: float, delta: float, radius: float) -> Rows:
        """Rows for safety points P (n, 3) m with Jacobians J (n, 3, n_dof) and signed
        distances from the trocar along the body ``distance`` (n,) m."""
        select = (distance > 0) & (tip_distance - distance >= radius)
        G, h, kept, measure = path.distance_rows(P, J, select, delta)
        return Rows(G, h, points=kept, measure=measure)


class ForbiddenLimit(Limit):
    """No body point inside the patient enters a forbidden zone grown by the body radius and a
    margin: for a zone's signed distance s (a lower bound, :mod:`flexopt.control.zones`) with
    gradient g at P_i, the row -g' J_i dq <= s(P_i) - radius - margin_i. The body between two
    safety points h apart is an arc; it can dip into the grown zone (whose surface bends with a
    radius of at least the body radius r) by the chord's sagitta h^2 / (8 r) plus the arc's own,
    h^2 kappa / 8 (kappa its curvature): ``margin`` holds both, so that the whole backbone, not
    just its samples, stays out. Rows are formed for the points within ``reach`` (m) of a zone
    only: a point farther away cannot reach it in one step (at a step: one module rest length).
    ``per_module``: the safety points per module; measure: the deepest entry into a grown zone.
    The tip is the last safety point: its rows, which the tip's hard equality would outrank,
    also stop a tip command that would cross them (:meth:`stop_tip`)."""

    name = "forbidden"

    def __init__(self, zones: tuple[Zone, ...] = (), per_module: int = 1):
        self.zones, self.per_module = tuple(zones), per_module

    def qp_rows(self, state) -> Rows:
        P, J = state.safety
        robot = state.robot
        return self.rows(list(self.zones), P, J, state.safety_distance, robot.radius, self._margin(state),
                         robot.rest_length)

    def rows(self, zones: list[Zone], P: np.ndarray, J: np.ndarray, distance: np.ndarray, radius: float,
             margin: np.ndarray, reach: float) -> Rows:
        """Rows for safety points P (n, 3) m with Jacobians J (n, 3, n_dof), signed distances
        from the trocar ``distance`` (n,) m and margins (n,) m, for every zone."""
        normals, index, h, measure = zone_half_spaces(zones, P, distance, radius, margin, reach)
        return _rows(normals, J, index, h, measure)

    def tip_half_spaces(self, state) -> tuple[np.ndarray, np.ndarray]:
        """(N (k, 3), room (k,) m): the rows of the tip, the last safety point, in the tip's own
        step u = J_tip dq (m): N u <= room, the rows n' J_tip dq <= room that the QP holds.
        The tip's hard equality J_tip dq = v dt meets them only if v dt does: the controller
        stops a command that would not at the boundary first (:func:`stop_at_boundary`)."""
        P, _ = state.safety
        robot = state.robot
        normals, index, h, _ = zone_half_spaces(list(self.zones), P, state.safety_distance, robot.radius,
                                                self._margin(state), robot.rest_length)
        tip = index == len(P) - 1
        return normals[tip], h[tip]

    def stop_tip(self, state) -> bool:
        """Whether the step's tip command would enter a zone; if so, it is stopped at the
        boundary (:func:`stop_at_boundary` on :meth:`tip_half_spaces`) in the state's command
        and in the tip rows, so that the tip's hard equality and these rows agree."""
        normals, room = self.tip_half_spaces(state)
        step, stopped = stop_at_boundary(state.tip_step, normals, room)
        if stopped:
            state.tip_step, state.tip_stopped = step, True
            state.rows["tip.b"][:] = step
        return stopped

    def _margin(self, state) -> np.ndarray:
        return sagitta_margin(state.robot.layout, state.q, state.compiled.safety, self.per_module,
                              state.robot.radius)


def zone_half_spaces(zones: list[Zone], P: np.ndarray, distance: np.ndarray, radius: float, margin: np.ndarray,
                     reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(normals (k, 3), point index (k,), room (k,) m, the deepest entry m) of the points of P
    (n, 3) m inside the patient (``distance`` (n,) m > 0) within ``reach`` (m) of a zone grown
    by ``radius`` and ``margin`` (n,) m: the point's motion p keeps out to first order while
    normals' p <= room (ForbiddenLimit)."""
    normals, index, h, measure = [np.zeros((0, 3))], [np.zeros(0, int)], [np.zeros(0)], 0.0
    inside = np.flatnonzero(distance > 0)
    for zone in zones:
        s, g = zone.signed_distance(P[inside])
        room = s - radius - margin[inside]
        if len(room):
            measure = max(measure, float(-room.min()))
        near = np.flatnonzero(room < reach)
        normals.append(-g[near])
        index.append(inside[near])
        h.append(room[near])
    return np.concatenate(normals), np.concatenate(index), np.concatenate(h), measure


#: How far (m) a tip step may cross its zone rows before it is stopped: the tolerance to which
#: the hard curved limits are held after a step (a closer cross is not a change of the command).
STOP_TOL = 1e-9


def stop_at_boundary(step: np.ndarray, normals: np.ndarray, room: np.ndarray) -> tuple[np.ndarray, bool]:
    """(the tip step, whether it was stopped): ``step`` (3,) m when it keeps ``normals`` (k, 3)
    @ u <= ``room`` (k,) m to STOP_TOL, else the nearest step that keeps them (its Euclidean
    projection: the component into each zone removed, the motion along the boundary kept, so
    that the tip slides on the zone instead of halting). Between zones that leave no common
    step, the projection on the deepest-crossed row alone (its slack takes the rest)."""
    excess = normals @ step - room
    if not len(room) or excess.max() <= STOP_TOL:
        return step, False
    worst = int(np.argmax(excess))
    n = normals[worst]
    projected = step - n * (excess[worst] / (n @ n))
    if (normals @ projected - room).max() <= STOP_TOL:
        return projected, True
    from qpsolvers import solve_qp  # (imported at the first such step: it imports every backend)

    nearest = solve_qp(np.eye(3), -step, normals, room, solver="daqp")
    return (projected if nearest is None else nearest), True


def sagitta_margin(layout, q: np.ndarray, sigma: np.ndarray, per_module: int, radius: float) -> np.ndarray:
    """(n,) m: how far the backbone between consecutive safety points (``per_module`` a module,
    at body indices ``sigma``) can dip toward a surface that bends with radius >= ``radius``:
    h^2 / 8 (1 / radius + kappa_m), h = L_m / per_module the spacing, kappa_m = |theta_m| / L_m
    the curvature of the point's module (ForbiddenLimit)."""
    module = np.clip(np.ceil(sigma).astype(int) - 1, 0, layout.n_modules - 1)
    lengths = q[layout.lengths]
    theta = np.hypot(q[layout.bending[:, 0]], q[layout.bending[:, 1]])
    h = lengths / per_module
    per = h ** 2 / 8.0 * (1.0 / radius + theta / lengths)
    return per[module]
