"""The symbols that every task and limit is written in, named once.

A :class:`StepContext` is handed to each task's and limit's symbolic definition while the step
function is built (:mod:`flexopt.control.stepfunction`). It hands out CasADi symbols by name: q,
the kinematics of the controlled points, the tip and the body at the port (outputs of the
kinematics function), the learned reference at the points (outputs of the model function,
:mod:`flexopt.control.reference`), per-step numbers (the desired distances, gain dt) and
parameters (settings and robot constants). Each name becomes one input of the compiled
function, bound by that name to the array that holds it: no positional glue. Derived
quantities shared by several definitions (the body targets) are built once here.

Matrices travel row-major: an (r, c) matrix is stored as CasADi's column-major (c, r) transpose,
so that numpy reads it with a plain reshape(r, c). Units: SI (m, rad, s).
"""
from __future__ import annotations

from collections.abc import Mapping
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from ..robot import pcc
from ..robot.configuration import Layout


class StepContext:
    """Named symbols of one step of a robot with ``layout`` and controlled body indices ``sigma``."""

    def __init__(self, layout: Layout, sigma: tuple[float, ...]):
        self.layout = layout
        self.sigma = tuple(sigma)
        self.n_points = len(self.sigma)
        self.n_dof = layout.n_dof
        self._inputs: dict[str, ca.SX] = {}
        self._views: dict[str, ca.SX] = {}
        self.q = self.input("q", self.n_dof)

    # -- declaring inputs ------------------------------------------------------------------
    def input(self, name: str, rows: int, cols: int = 1) -> ca.SX:
        """The input ``name`` of shape (rows, cols) (created at its first use)."""
        if name not in self._views:
            sym = ca.SX.sym(name, cols, rows) if cols > 1 else ca.SX.sym(name, rows)
            self._inputs[name] = sym
            self._views[name] = sym.T if cols > 1 else sym
        view = self._views[name]
        assert view.shape == (rows, cols), (name, view.shape, rows, cols)
        return view

    def param(self, name: str) -> ca.SX:
        """A scalar parameter (a setting, a robot constant or a per-step number) by name."""
        return self.input(name, 1)

    @property
    def inputs(self) -> dict[str, ca.SX]:
        """The inputs declared so far, in order (the compiled function's inputs)."""
        return dict(self._inputs)

    # -- kinematics (outputs of the kinematics function) -----------------------------------
    @property
    def P(self) -> ca.SX:
        """(3, N) positions of the controlled points, m."""
        return self.input("P", self.n_points, 3).T

    def J(self, i: int) -> ca.SX:
        """(3, n_dof) Jacobian of controlled point i, m per unit of q."""
        return self.input("J", 3 * self.n_points, self.n_dof)[3 * i:3 * i + 3, :]

    @property
    def tangent(self) -> ca.SX:
        """(3, N) unit backbone tangents at the controlled points."""
        return self.input("tangent", self.n_points, 3).T

    @property
    def J_tip(self) -> ca.SX:
        """(3, n_dof) Jacobian of the tip, m per unit of q."""
        return self.input("J_tip", 3, self.n_dof)

    @property
    def axis(self) -> ca.SX:
        """(3,) unit carrier axis."""
        return self.input("axis", 3)

    # -- the carrier arm (numbers from Pinocchio: flexopt.robot.arm) -----------------------
    @cached_property
    def arm(self) -> pcc.CarrierSymbols:
        """The arm's flange pose and Jacobian and its watched points (pcc.CarrierSymbols); only
        on an arm carrier (the input ``carrier``)."""
        assert self.layout.arm is not None, "the ideal carrier has no arm"
        return pcc.unpack_carrier(self.input("carrier", self.layout.arm.carrier_size), self.layout)

    def no_rows(self) -> tuple[ca.SX, ca.SX]:
        """(A, b) with no rows: a task or limit that does not apply to this robot's carrier."""
        return ca.SX(0, self.n_dof), ca.SX(0, 1)

    def on_arm_joints(self, rows: ca.SX) -> ca.SX:
        """Rows (k, n_arm) on the arm's joints as rows (k, n_dof) on dq (zeros on the modules)."""
        return ca.horzcat(rows, ca.SX.zeros(rows.shape[0], self.n_dof - self.layout.n_carrier))

    def distance_row(self, sigma) -> list:
        """d distance(sigma) / dq (Layout.distance_row); on an arm its insertion row is
        d ((p_flange + shaft z) . z) / dq = z' J_v + (z x p_base)' J_w (z the shaft axis)."""
        if self.layout.arm is None:
            return self.layout.distance_row(sigma)
        arm = self.arm
        z = arm.R[:, 2]
        base = arm.p + self.layout.arm.shaft_length * z
        row = z.T @ arm.J[:3, :] + ca.cross(z, base).T @ arm.J[3:, :]
        return self.layout.distance_row(sigma, [row[j] for j in range(self.layout.n_carrier)])

    def port_point(self) -> tuple[ca.SX, ca.SX, ca.SX]:
        """The frame R_t (3, 3) of the body at the port (index sigma_t), the velocity of the point
        there, J_t - t d distance / dq (3, n_dof; t = R_t's z axis: as q moves, the material point
        at distance 0 changes), and its position p_t (3,), m (tasks.trocar, limits.slip)."""
        rot = self.input("R_t", 3, 3)
        moving = self.input("J_t", 3, self.n_dof) - rot[:, 2] @ ca.horzcat(*self.distance_row(self.param("sigma_t")))
        return rot, moving, self.input("p_t", 3)

    # -- per-step numbers ------------------------------------------------------------------
    @property
    def delta(self) -> ca.SX:
        """(N,) desired distances of the controlled points from the trocar (Algorithm 3), m."""
        return self.input("delta", self.n_points)

    @property
    def tip_distance(self) -> ca.SX:
        """The tip's signed distance from the trocar along the manipulator, m."""
        return self.param("L_tip")

    @property
    def gain_dt(self) -> ca.SX:
        """min(gain dt, 1): the fraction of a displacement applied in one step."""
        return self.param("gain_dt")

    # -- the learned reference (outputs of the model function) -----------------------------
    @property
    def on_curve(self) -> ca.SX:
        """(3, N) the LQR curve at the points' desired distances, m."""
        return self.input("on_curve", self.n_points, 3).T

    def reference_covariance(self, i: int) -> tuple[ca.SX, ca.SX]:
        """GMR covariance (3, 3) m^2 at point i's desired distance, and its inverse."""
        sig = self.input("sig", self.n_points, 9)
        prec = self.input("prec", self.n_points, 9)
        return ca.reshape(sig[i, :], 3, 3), ca.reshape(prec[i, :], 3, 3)

    @property
    def learned_distance(self) -> ca.SX:
        """E[L | P_tip]: the distance at which the demonstrated tip passed where it is now, m."""
        return self.param("learned")

    # -- shared derived quantities ---------------------------------------------------------
    @cached_property
    def body(self):
        """The body targets of Algorithm 3 at every controlled point (targets.BodyTargetTerms)."""
        from .targets import body_target_terms

        return body_target_terms(self)


@lru_cache(maxsize=16)
def _distance_rows_function(layout: Layout, sigma: tuple[float, ...]) -> ca.Function:
    ctx = StepContext(layout, ())
    rows = ca.vertcat(*[ca.horzcat(*ctx.distance_row(s)) for s in sigma])
    return ca.Function("flexopt_distance_rows", list(ctx.inputs.values()), [ca.densify(rows)], list(ctx.inputs),
                       ["rows"])


def distance_rows(robot, q: np.ndarray, sigma: tuple[float, ...]) -> np.ndarray:
    """(len(sigma), n_dof) d distance(sigma_i) / dq at q: :meth:`StepContext.distance_row`
    evaluated (on an arm with the carrier's numbers of q)."""
    fun = _distance_rows_function(robot.layout, tuple(float(s) for s in sigma))
    inputs = {"q": q}
    if "carrier" in fun.name_in():
        inputs["carrier"] = robot.carrier_inputs(q)[0]
    return np.asarray(fun(**inputs)["rows"]).reshape(len(sigma), robot.n_dof)


def robot_constants(robot) -> dict[str, float | np.ndarray]:
    """The robot's numbers that the compiled rows read by name (m, rad): its limits and sizes,
    and on an actuated model the chambers' map and range (limits.chambers: ``chamber_dirs``
    (n, 2) row-major, the columns of ActuationSpec.length_matrix on the bending, m/rad;
    ``chamber_low``, ``chamber_high``, m)."""
    out: dict[str, float | np.ndarray] = {"radius": robot.radius, "length_scale": robot.rest_length,
                                          "max_pivot": robot.max_pivot, "max_bending": robot.max_bending}
    if robot.actuation is not None:
        out["chamber_dirs"] = robot.actuation.length_matrix[:, :2].ravel()
        out["chamber_low"], out["chamber_high"] = robot.actuation.length_range(robot.rest_length)
    return out


def row_major(expr: ca.SX) -> ca.SX:
    """``expr`` laid out so that numpy reads it with reshape(rows, cols) (dense)."""
    return ca.densify(expr.T if expr.shape[1] > 1 else expr)


class Outputs(Mapping):
    """A function's flat outputs by name, read as numpy arrays of their shapes (vectors stay
    1-D): views into one ``block`` (a copy of the function's outputs), ``layout`` giving each
    name's (start, stop, (rows, cols)) in it; each view is made when first asked for (a step
    reads a few of them)."""

    __slots__ = ("_block", "_layout", "_read")

    def __init__(self, block: np.ndarray, layout: dict[str, tuple[int, int, tuple[int, int]]]):
        self._block, self._layout, self._read = block, layout, {}

    def __getitem__(self, name: str) -> np.ndarray:
        arr = self._read.get(name)
        if arr is None:
            start, stop, shape = self._layout[name]
            arr = self._block[start:stop]
            if shape[1] > 1:
                arr = arr.reshape(shape)
            self._read[name] = arr
        return arr

    def __iter__(self):
        return iter(self._layout)

    def __len__(self) -> int:
        return len(self._layout)
