"""The kinematic model of a flexible robot on a trocar carrier: the public ``Robot`` API.

Conventions (public contract; SI units):
- World frame = trocar frame: origin at the trocar point, z axis pointing into the patient.
- q = [pivot_x, pivot_y, insertion, theta_x1, theta_y1, L1, ..., theta_xM, theta_yM, LM],
  n_dof = 3 + 3M (rad, rad, m, then rad, rad, m per module); its layout is ``Robot.layout``
  (:class:`flexopt.robot.configuration.Layout`), the only code that indexes q. A model with a
  ``carrier:`` arm has q = [arm joints, then the modules'] (``Robot.arm``, :mod:`.arm`).
- Body index sigma in [0, M]: 0 = base of module 1, m = end of module m, M = the tip.
"""
from __future__ import annotations

import threading
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import ConfigError, InputError
from ..compiled import Buffered
from ..validation import as_array
from . import pcc
from .actuation import ActuationSpec, actuator_lengths, strain_excess
from .arm import Arm, load_arm
from .configuration import Layout
from .spec import RobotSpec, load_spec
from .step import StepEvaluator, StepKinematics


@lru_cache(maxsize=None)
def _functions(layout: Layout) -> dict[str, ca.Function]:
    # The kinematics depend only on the layout (lengths are part of q): built once per size.
    return pcc.build_functions(layout)


@lru_cache(maxsize=256)
def _mapped(layout: Layout, kind: str, count: int) -> ca.Function:
    # One call evaluates every body point: CasADi's per-call overhead dominates small functions.
    return _functions(layout)[kind].map(count)


@lru_cache(maxsize=64)
def _points_function(layout: Layout, sigma: tuple[float, ...]) -> ca.Function:
    return pcc.build_points_function(layout, sigma)


class Robot:
    """Kinematics of an M-module extensible PCC robot on a pivoting, inserting carrier.

    Built from a :class:`RobotSpec`; see :func:`load_robot`. All lengths in metres, angles in
    radians. Points are evaluated by compiled CasADi functions with AD Jacobians.
    """

    def __init__(self, spec: RobotSpec):
        self.spec = spec
        self.n_modules: int = spec.modules
        #: The carrier arm (None: the ideal pivot and insertion).
        self.arm: Arm | None = None if spec.carrier is None else load_arm(spec.carrier)
        #: Where each coordinate of q is (the configuration's layout).
        self.layout = layout = Layout(spec.modules) if self.arm is None else Layout.on_arm(spec.modules, self.arm)
        self.n_dof: int = layout.n_dof
        self.radius: float = spec.radius
        self.rest_length: float = spec.rest_length
        self.max_length: float = spec.rest_length * (1.0 + spec.max_elongation)
        self.nominal_length: float = spec.rest_length * (1.0 + spec.nominal_elongation)
        self.max_bending: float = spec.max_bending
        #: Each module's chambers or tendons (None: the arc parameters are commanded directly).
        self.actuation: ActuationSpec | None = spec.actuation
        lower, upper = np.empty(layout.n_dof), np.empty(layout.n_dof)
        if self.arm is None:
            self.max_pivot: float = spec.pivot
            lower[list(layout.pivot)], upper[list(layout.pivot)] = -spec.pivot, spec.pivot
            lower[layout.insertion], upper[layout.insertion] = spec.insertion
        else:  # the URDF's joint limits less the arm's position margin; its joints tilt the shaft
            self.max_pivot = 0.0
            lower[layout.arm_joints], upper[layout.arm_joints] = self.arm.held_lower, self.arm.held_upper
        lower[layout.bending.ravel()], upper[layout.bending.ravel()] = -spec.max_bending, spec.max_bending
        lower[layout.lengths], upper[layout.lengths] = spec.rest_length, self.max_length
        #: Box limits of q (n_dof,) (an arm's joints: Arm.held_lower, held_upper). The bending limit |theta_m| <= max_bending and the tilt limit
        #: |(pivot_x, pivot_y)| <= pivot are not boxes: see bending_angles and pivot_angle.
        self.lower: np.ndarray = lower
        self.upper: np.ndarray = upper
        self._length_idx, self._bending_idx = layout.lengths, layout.bending
        self._fun = _functions(layout)
        # the evaluators own preallocated buffers: one set per thread
        self._local = threading.local()

    def __repr__(self) -> str:
        return f"Robot({self.spec.name!r}, modules={self.n_modules})"

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def max_insertion(self) -> float:
        """The farthest the base of module 1 goes into the patient, m: the insertion's upper
        bound, or on an arm the shaft's length (the flange stays outside)."""
        return self.upper[self.layout.insertion] if self.arm is None else self.arm.shaft_length

    def carrier_inputs(self, q: np.ndarray) -> tuple[np.ndarray, ...]:
        """The extra inputs of the compiled kinematics at q: none on the ideal carrier, the
        arm's carrier vector (Arm.carrier_vector, from Pinocchio) on an arm."""
        if self.arm is None:
            return ()
        return (self.arm.carrier_vector(q[:self.layout.n_carrier]),)

    # -- indices into q ---------------------------------------------------------------------
    @property
    def length_indices(self) -> np.ndarray:
        """Indices of L_1..L_M in q (a fresh array: callers may modify it)."""
        return self._length_idx.copy()

    @property
    def bending_indices(self) -> np.ndarray:
        """(M, 2) indices of (theta_x, theta_y) of each module in q (a fresh array)."""
        return self._bending_idx.copy()

    # -- checks -----------------------------------------------------------------------------
    def check_q(self, q, name: str = "q") -> np.ndarray:
        """q as a finite (n_dof,) array, or InputError naming the argument."""
        return as_array(name, q, (self.n_dof,))

    def _sigma(self, sigma) -> tuple[np.ndarray, bool]:
        arr = np.asarray(sigma, dtype=float)
        scalar = arr.ndim == 0
        arr = as_array("sigma", np.atleast_1d(arr), (None,))
        if arr.size and (arr.min() < 0 or arr.max() > self.n_modules):
            bad = arr[(arr < 0) | (arr > self.n_modules)][0]
            raise InputError(f"sigma must lie in [0, {self.n_modules}] (body index), got {bad:g}")
        return arr, scalar

    # -- configurations ---------------------------------------------------------------------
    def initial_configuration(self) -> np.ndarray:
        """The paper's start: straight modules at nominal length, tip exactly at the trocar, body
        outside (insertion = -M L_nominal), carrier along the trocar axis (an arm: found by
        Arm.initial_joints from its home pose)."""
        q = np.zeros(self.n_dof)
        q[self.layout.lengths] = self.nominal_length
        if self.arm is None:
            q[self.layout.insertion] = -self.n_modules * self.nominal_length
        else:
            q[self.layout.arm_joints] = _initial_joints(self.arm, self.n_modules * self.nominal_length)
        return q

    def module_lengths(self, q) -> np.ndarray:
        """(M,) module lengths L_m, m."""
        return self.check_q(q)[self.length_indices]

    def bending_angles(self, q) -> np.ndarray:
        """(M,) bending angles |theta_m| = hypot(theta_x, theta_y), rad."""
        q = self.check_q(q)
        return np.hypot(q[self._bending_idx[:, 0]], q[self._bending_idx[:, 1]])

    def actuator_lengths(self, q) -> np.ndarray:
        """(M, n) each module's chamber (or tendon) lengths, m, by the exact map of
        :func:`flexopt.robot.actuation.actuator_lengths`; a ConfigError on a model without actuation."""
        if self.actuation is None:
            raise ConfigError(f"robot {self.name}: has no actuation block: add one to the model file "
                              f"to have chamber lengths")
        q = self.check_q(q)
        return actuator_lengths(self.actuation, q[self._bending_idx], q[self._length_idx])

    def pivot_angle(self, q) -> float:
        """Tilt of the carrier axis from the trocar axis, |(pivot_x, pivot_y)|, rad (0 on an arm,
        whose joint limits are boxes)."""
        q = self.check_q(q)
        return float(np.hypot(*q[list(self.layout.pivot)])) if self.arm is None else 0.0

    def within_limits(self, q, tol: float = 0.0) -> bool:
        """Whether q satisfies every hard limit (box, bending, tilt) within ``tol``; on an
        actuated model every chamber in its strain range (within ``tol`` in strain) in place of
        the bending circles."""
        q = self.check_q(q)
        if self.actuation is None:
            bend = bool(np.all(self.bending_angles(q) <= self.max_bending + tol))
        else:
            bend = strain_excess(self.actuation, self.rest_length, q[self._bending_idx], q[self._length_idx]) <= tol
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol) and bend
                    and self.pivot_angle(q) <= self.max_pivot + tol)

    # -- kinematics -------------------------------------------------------------------------
    def point(self, q, sigma) -> np.ndarray:
        """Position (m) of body index sigma: (3,) for a scalar sigma, (n, 3) for an array."""
        q = self.check_q(q)
        s, scalar = self._sigma(sigma)
        p, _ = _mapped(self.layout, "point", s.size)(q, s[None, :], *self.carrier_inputs(q))
        p = np.asarray(p).T
        return p[0] if scalar else p

    def point_jacobian(self, q, sigma) -> np.ndarray:
        """d point / d q: (3, n_dof) for a scalar sigma, (n, 3, n_dof) for an array (m per unit
        of q: m/rad for angles, dimensionless for lengths)."""
        q = self.check_q(q)
        s, scalar = self._sigma(sigma)
        _, jac = _mapped(self.layout, "point", s.size)(q, s[None, :], *self.carrier_inputs(q))
        jac = np.asarray(jac).reshape(3, s.size, self.n_dof).transpose(1, 0, 2)
        return jac[0] if scalar else jac

    def points_and_jacobians(self, q, sigma) -> tuple[np.ndarray, np.ndarray]:
        """Both of the above for an array of sigma in one compiled call: ((n, 3), (n, 3, n_dof))."""
        q = self.check_q(q)
        s, _ = self._sigma(sigma)
        p, jac = _mapped(self.layout, "point", s.size)(q, s[None, :], *self.carrier_inputs(q))
        return np.asarray(p).T, np.asarray(jac).reshape(3, s.size, self.n_dof).transpose(1, 0, 2)

    def step_kinematics(self, q, sigma, trocar_sigma: float = 0.0) -> StepKinematics:
        """Everything kinematic of a control step in one compiled call: the points and Jacobians
        of the body indices ``sigma`` (n,), the tip, the carrier axis and the frame, point and
        Jacobian at the body index ``trocar_sigma`` (the same numbers as point_jacobian, frame
        and carrier_axis give, to round-off)."""
        q = self.check_q(q)
        s, _ = self._sigma(sigma)
        t, _ = self._sigma(trocar_sigma)
        return self.step_kinematics_unchecked(q, tuple(s.tolist()), float(t[0]))

    def step_kinematics_unchecked(self, q: np.ndarray, sigma: tuple[float, ...],
                                  trocar_sigma: float) -> StepKinematics:
        """:meth:`step_kinematics` without the argument checks, for the control loop: q a finite
        (n_dof,) array, sigma a tuple of body indices in [0, M], trocar_sigma in [0, M]."""
        m, u = pcc.module_stop(trocar_sigma, self.n_modules)
        key = (sigma, m)
        cache = self._local.__dict__
        evaluator = cache.get(key)
        if evaluator is None:  # built once per body-point set and trocar module (~30 ms)
            evaluator = cache[key] = StepEvaluator(self.layout, *key)
        return evaluator(q, u, *self.carrier_inputs(q))

    def fixed_points(self, q: np.ndarray, sigma: tuple[float, ...]) -> np.ndarray:
        """(n, 3) positions (m) of a fixed tuple of body indices, for loops that ask for the same
        set at every step (the simulator's backbone samples): built once per set, evaluated
        through buffers. q must be a finite (n_dof,) array and sigma in [0, M] (not checked)."""
        cache = self._local.__dict__
        key = ("points", sigma)
        evaluator = cache.get(key)
        if evaluator is None:
            evaluator = cache[key] = Buffered(_points_function(self.layout, sigma))
        return evaluator(q, *self.carrier_inputs(q))[0].reshape(len(sigma), 3).copy()

    def fixed_points_of(self, qs: np.ndarray, sigma: tuple[float, ...]) -> np.ndarray:
        """(N, n, 3) positions (m) of the fixed body indices ``sigma`` at each of the finite
        configurations ``qs`` (N, n_dof), in one mapped compiled call (a run's recorded shapes,
        flexopt.sim.retrace: 20 000 of them one by one took 5 s). Not checked, as fixed_points."""
        qs = np.asarray(qs, float).reshape(-1, self.n_dof)
        if not len(qs):
            return np.zeros((0, len(sigma), 3))
        inputs = [qs.T]
        if self.arm is not None:
            inputs.append(np.stack([self.arm.carrier_vector(q[:self.layout.n_carrier]) for q in qs], axis=1))
        mapped = _points_function(self.layout, sigma).map(len(qs))
        out = np.asarray(mapped(*inputs))  # (3, n N): point j of q i in column i n + j
        return out.T.reshape(len(qs), len(sigma), 3)

    def frame(self, q, sigma: float) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), p (3,)) of the backbone frame at body index sigma; R[:, 2] is the tangent."""
        q = self.check_q(q)
        s, scalar = self._sigma(sigma)
        if not scalar:
            raise InputError(f"sigma must be a scalar for frame(), got shape {s.shape}")
        rot, pos = self._fun["frame"](q, s[0], *self.carrier_inputs(q))
        return np.asarray(rot), np.asarray(pos).ravel()

    def carrier_axis(self, q) -> np.ndarray:
        """Unit vector (3,) of the carrier axis in the trocar frame: e_z rotated by the rotation
        vector w = (pivot_x, pivot_y, 0), which is (sinc|w| w_y, -sinc|w| w_x, cos|w|) (the third
        column of the exponential map, in closed form: no compiled call needed). On an arm: the
        flange's z axis, along which the shaft runs."""
        q = self.check_q(q)
        if self.arm is not None:
            return self.arm.frames(q[self.layout.arm_joints]).R[:, 2].copy()
        wx, wy = q[list(self.layout.pivot)]
        angle = float(np.hypot(wx, wy))
        sinc = np.sinc(angle / np.pi)  # sin(angle) / angle, 1 at 0
        return np.array([sinc * wy, -sinc * wx, np.cos(angle)])

    def distance_from_trocar(self, q, sigma) -> np.ndarray | float:
        """Signed distance (m) from the trocar along the manipulator to body index sigma: insertion
        plus arc length from the base; negative outside the patient. The paper's L (§4.1)."""
        q = self.check_q(q)
        s, scalar = self._sigma(sigma)
        d = self.layout.distance(q, s)
        return float(d[0]) if scalar else d

    def sigma_at_distance(self, q, distance) -> np.ndarray | float:
        """Inverse of distance_from_trocar along the soft body: the body index whose signed
        distance from the trocar is ``distance`` (m), clipped to [0, M]."""
        q = self.check_q(q)
        d = np.atleast_1d(np.asarray(distance, dtype=float))
        edges = self.layout.insertion_of(q) + np.concatenate([[0.0], np.cumsum(q[self.layout.lengths])])
        sigma = np.interp(d, edges, np.arange(self.n_modules + 1.0))
        return float(sigma[0]) if np.ndim(distance) == 0 else sigma

    def backbone(self, q, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Centre-line samples from the inner end of the body to the tip.

        Includes the rigid shaft between the trocar and the base when the base is inside
        (insertion > 0), then every module; the last sample is the tip. No two neighbours are
        farther apart than ``spacing`` (m) along the curve (hence in space). Returns
        (points (S, 3) in m, s (S,) signed distances from the trocar in m).
        """
        q = self.check_q(q)
        if not (np.isfinite(spacing) and spacing > 0):
            raise InputError(f"spacing must be a positive length in m, got {spacing!r}")
        sig = [np.array([float(self.n_modules)])]
        for m, length in enumerate(q[self.length_indices]):
            n = max(1, int(np.ceil(length / spacing)))
            sig.insert(m, m + np.arange(n) / n)
        sigma = np.concatenate(sig)
        points = self.point(q, sigma)
        s = self.distance_from_trocar(q, sigma)
        insertion = self.layout.insertion_of(q)
        if insertion > 0:
            n = int(np.ceil(insertion / spacing))
            t = np.linspace(0.0, insertion, n + 1)[:-1]
            axis = self.carrier_axis(q)[None, :]
            # on an arm the shaft need not pass exactly through the port: from the base back
            shaft = t[:, None] * axis if self.arm is None else points[0] + (t - insertion)[:, None] * axis
            points = np.vstack([shaft, points])
            s = np.concatenate([t, s])
        return points, s


@lru_cache(maxsize=16)
def _initial_joints(arm: Arm, base_distance: float) -> np.ndarray:
    # the search takes a few ms; a model is checked once when loaded (RobotSpec), so it succeeds
    return arm.initial_joints(base_distance)


def load_robot(name_or_path: str | Path | RobotSpec) -> Robot:
    """Load a robot: a shipped model name (see ``models/``), a path to a model file, or a spec.

    Raises ConfigError listing the available models for an unknown name, or naming the file, the
    field and the value for an invalid file.
    """
    spec = name_or_path if isinstance(name_or_path, RobotSpec) else load_spec(name_or_path)
    return Robot(spec)
