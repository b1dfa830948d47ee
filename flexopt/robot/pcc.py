"""Piecewise-constant-curvature kinematics written once, symbolically, in CasADi (paper §3.2).

Everything is expressed with the smooth, singularity-free parametrisation of the bending vector:
a module with bending vector (theta_x, theta_y) and length L, at fraction u of its length, is the
exponential of a twist with angular part u (-theta_y, theta_x, 0) and linear part (0, 0, L u):

    w = u^2 (theta_x^2 + theta_y^2),  A(w) = sin(sqrt w) / sqrt w,  B(w) = (1 - cos sqrt w) / w,
    R(u) = I + A K + B K^2,           p(u) = L u [theta_x u B, theta_y u B, A].

A and B are entire functions of w, evaluated from their Taylor series below ``SERIES_BELOW`` and in
closed form (on a guarded argument) above it, so values *and* automatic derivatives are finite and
exact at the straight pose, where the bending sensitivity is not zero.

On an arm carrier (:mod:`flexopt.robot.arm`) the functions take one more input, ``carrier``: the
arm's flange pose and Jacobian as numbers (Pinocchio has no CasADi bindings in its pip wheel).
The soft part stays symbolic; the Jacobian columns of the arm's joints are those of a point
rigidly attached to the flange, J_v - [p - p_flange]x J_w (:func:`carrier_columns`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from .configuration import Layout

#: Below this w (rad^2) the Taylor series is used: its truncation error there is below 1e-16.
SERIES_BELOW = 1e-2
_A_SERIES = [(-1) ** k / math.factorial(2 * k + 1) for k in range(6)]
_B_SERIES = [(-1) ** k / math.factorial(2 * k + 2) for k in range(6)]


def _horner(w, coeffs):
    out = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        out = c + w * out
    return out


def arc_coefficients(w):
    """(A(w), B(w)) of the exponential map, smooth in w = angle^2 (rad^2), including w = 0.

    The closed form is evaluated on ``w_safe`` (1 where the series is used) so that its derivative
    never sees 0/0 ("double where"); B uses the half-angle form 2 sin^2(x/2) / x^2, exact near 0.
    """
    small = w < SERIES_BELOW
    w_safe = ca.if_else(small, 1.0, w)
    x = ca.sqrt(w_safe)
    a = ca.if_else(small, _horner(w, _A_SERIES), ca.sin(x) / x)
    b = ca.if_else(small, _horner(w, _B_SERIES), 2 * ca.sin(x / 2) ** 2 / w_safe)
    return a, b


def rotation(omega):
    """Rotation matrix exp([omega]x) of a rotation vector omega (3,), in rad."""
    k = ca.skew(omega)
    a, b = arc_coefficients(ca.dot(omega, omega))
    return ca.SX.eye(3) + a * k + b * (k @ k)


def module_transform(theta_x, theta_y, length, u):
    """(R, p) of the frame at fraction u in [0, 1] of one module, in the module's base frame (m)."""
    omega = ca.vertcat(-theta_y, theta_x, 0) * u
    k = ca.skew(omega)
    a, b = arc_coefficients(ca.dot(omega, omega))
    rot = ca.SX.eye(3) + a * k + b * (k @ k)
    pos = length * u * ca.vertcat(theta_x * u * b, theta_y * u * b, a)
    return rot, pos


@dataclass(frozen=True)
class CarrierSymbols:
    """The arm's input unpacked (:meth:`flexopt.robot.arm.Arm.carrier_vector`): flange rotation R
    (3, 3) and origin p (3,) in the trocar frame, its Jacobian J (6, n) (linear rows first), the
    watched points' heights z (k,) and their Jacobians Jz (k, n)."""

    R: ca.SX
    p: ca.SX
    J: ca.SX
    z: ca.SX
    Jz: ca.SX


def carrier_input(layout: Layout) -> list[ca.SX]:
    """The extra input of the functions of ``layout``: [] on the ideal carrier, [carrier] on an arm."""
    return [] if layout.arm is None else [ca.SX.sym("carrier", layout.arm.carrier_size)]


def unpack_carrier(carrier: ca.SX, layout: Layout) -> CarrierSymbols:
    """The parts of the arm's input vector (column-major matrices, as Arm.carrier_vector packs them)."""
    n, k = layout.arm.n_joints, layout.arm.n_watched
    j0 = 12 + 6 * n  # where J ends
    return CarrierSymbols(ca.reshape(carrier[0:9], 3, 3), carrier[9:12], ca.reshape(carrier[12:j0], 6, n),
                          carrier[j0:j0 + k], ca.reshape(carrier[j0 + k:j0 + k + k * n], k, n))


def carrier_transform(q, layout: Layout, carrier=None):
    """(R, p) of the base of module 1 in the trocar frame: the carrier axis is e_z rotated by the
    rotation vector (pivot_x, pivot_y, 0); the base lies on it at signed distance ``insertion``.
    On an arm: the flange's frame, moved by shaft_length along its z axis."""
    if layout.arm is not None:
        arm = unpack_carrier(carrier, layout)
        return arm.R, arm.p + layout.arm.shaft_length * arm.R[:, 2]
    ix, iy = layout.pivot
    rot = rotation(ca.vertcat(q[ix], q[iy], 0))
    return rot, q[layout.insertion] * rot[:, 2]


def carrier_columns(points, layout: Layout, carrier) -> ca.SX:
    """(3 k, n_dof) the arm's Jacobian columns of k points (stacked (3 k,), m) rigidly carried by
    the flange, J_v - [p_i - p_flange]x J_w, and zeros on the modules' coordinates (their columns
    come from automatic differentiation)."""
    arm = unpack_carrier(carrier, layout)
    blocks = [arm.J[:3, :] - ca.skew(points[3 * i:3 * i + 3] - arm.p) @ arm.J[3:, :]
              for i in range(points.shape[0] // 3)]
    return ca.horzcat(ca.vertcat(*blocks), ca.SX.zeros(points.shape[0], layout.n_dof - layout.n_carrier))


def point_jacobian(points, q, layout: Layout, carrier=None) -> ca.SX:
    """d points / dq (dense, (3 k, n_dof)): AD on the modules' coordinates, plus the arm's columns."""
    jac = ca.densify(ca.jacobian(points, q))
    return jac if layout.arm is None else jac + carrier_columns(points, layout, carrier)


def angular_jacobian(rot, q, layout: Layout, carrier=None) -> ca.SX:
    """(3, n_dof) angular Jacobian W of the frame ``rot`` (3, 3), world axes: the frame turns by
    the rotation vector W dq (rad) for a step dq. Column j is vee(dR/dq_j R'), by automatic
    differentiation on the modules' coordinates; on an arm its joints' columns are the flange's
    angular rows (the body is carried rigidly by the flange)."""
    jac = ca.jacobian(ca.vec(rot), q)  # row 3 c + r: d R[r, c] / dq
    rows = []
    for a, b in ((2, 1), (0, 2), (1, 0)):  # vee(S) = (S[2, 1], S[0, 2], S[1, 0]), S = dR R'
        rows.append(sum(jac[3 * c + a, :] * rot[b, c] for c in range(3)))
    w = ca.densify(ca.vertcat(*rows))
    if layout.arm is None:
        return w
    arm = unpack_carrier(carrier, layout)
    return w + ca.horzcat(arm.J[3:, :], ca.SX.zeros(3, layout.n_dof - layout.n_carrier))


def frame_expr(q, sigma, layout: Layout, carrier=None):
    """Symbolic (R, p) of body index sigma in [0, M] (0 = base of module 1, M = tip).

    Module m is taken at u_m = clip(sigma - m, 0, 1): modules before sigma contribute their whole
    arc, those after it the identity, so one expression serves every sigma without branching.
    """
    rot, pos = carrier_transform(q, layout, carrier)
    for m in range(layout.n_modules):
        u = ca.fmin(ca.fmax(sigma - m, 0), 1)
        r_m, p_m = module_transform(*layout.module_coordinates(q, m), u)
        pos = pos + rot @ p_m
        rot = rot @ r_m
    return rot, pos


def build_functions(layout: Layout) -> dict[str, ca.Function]:
    """CasADi functions of one model size, built once: ``frame`` (q, sigma) -> (R, p) and
    ``point`` (q, sigma) -> (p, dp/dq) with the Jacobian by automatic differentiation (on an
    arm, both take the carrier input last)."""
    q = ca.SX.sym("q", layout.n_dof)
    sigma = ca.SX.sym("sigma")
    extra = carrier_input(layout)
    rot, pos = frame_expr(q, sigma, layout, *extra)
    jac = ca.jacobian(pos, q) if layout.arm is None else point_jacobian(pos, q, layout, *extra)
    names = ["q", "sigma"] + ["carrier"] * len(extra)
    return {
        "frame": ca.Function("frame", [q, sigma, *extra], [rot, pos], names, ["R", "p"]),
        "point": ca.Function("point", [q, sigma, *extra], [pos, jac], names, ["p", "J"]),
    }



def module_stop(sigma: float, n_modules: int) -> tuple[int, float]:
    """(module m, fraction u in [0, 1]) of body index sigma, with u < 1 except at the tip."""
    m = min(int(sigma), n_modules - 1)
    return m, sigma - m


def module_ends(q, layout: Layout, carrier=None) -> list[tuple[ca.SX, ca.SX]]:
    """Frames (R, p) at the base and at the end of every module: the shared part of any set of
    body points (frame_expr's branch-free form costs M module transforms per point)."""
    rot, pos = carrier_transform(q, layout, carrier)
    ends = [(rot, pos)]
    for m in range(layout.n_modules):
        r_m, p_m = module_transform(*layout.module_coordinates(q, m), 1.0)
        pos = pos + rot @ p_m
        rot = rot @ r_m
        ends.append((rot, pos))
    return ends


def build_points_function(layout: Layout, sigma: tuple[float, ...]) -> ca.Function:
    """Positions only, P (3, n), of the fixed body indices ``sigma`` as a function of q (n_dof,):
    the backbone samples of the simulator, where no Jacobian is needed (on an arm: (q, carrier))."""
    q = ca.SX.sym("q", layout.n_dof)
    extra = carrier_input(layout)
    ends = module_ends(q, layout, *extra)
    cols = []
    for s in sigma:
        m, u = module_stop(s, layout.n_modules)
        if u in (0.0, 1.0):
            cols.append(ends[m + int(u)][1])
        else:
            r0, p0 = ends[m]
            cols.append(p0 + r0 @ module_transform(*layout.module_coordinates(q, m), u)[1])
    return ca.Function("points", [q, *extra], [ca.densify(ca.horzcat(ca.SX(3, 0), *cols))],
                       ["q"] + ["carrier"] * len(extra), ["P"])


def build_step_function(layout: Layout, sigma: tuple[float, ...], trocar_module: int | None) -> ca.Function:
    """Everything kinematic that a control step needs, in one compiled function (one call from
    Python costs ~30 us of overhead; through the buffer interface about 1 us).

    The controlled body indices ``sigma`` are constants of the function, and the trocar point
    lies in module ``trocar_module`` at a fraction u_t that is an input: then the whole modules
    before every point are computed once and shared, instead of once per point (frame_expr's
    branch-free form costs M module transforms per point). The values are those of frame_expr.
    ``trocar_module=None``: u_t is the trocar point's body index in [0, M] (frame_expr's form for
    that point alone), so one function serves every module. On an arm with
    ``trocar_module=None``, a negative u_t asks for the point of the shaft's line nearest the
    trocar instead (frame: the flange's): no soft body crosses the port, and the remote centre
    of motion is the constraint there.

    Inputs: q (n_dof,), u_t (1,), and on an arm the carrier (last). Outputs (CasADi column-major): P (3, n) positions (m), J (3 n,
    n_dof) their Jacobian (rows 3 i .. 3 i + 2 for point i), tip (3,), J_tip (3, n_dof), axis (3,)
    the carrier axis, R_t (3, 3), p_t (3,), J_t (3, n_dof): frame, position and Jacobian of the
    trocar point, T (3, n) the unit tangents at the points, R_tip (3, 3) the tip's frame (its z
    axis the backbone's tangent) and W_tip (3, n_dof) its angular Jacobian (angular_jacobian).
    """
    n_modules = layout.n_modules
    q = ca.SX.sym("q", layout.n_dof)
    u_t = ca.SX.sym("u_t")
    extra = carrier_input(layout)
    ends = module_ends(q, layout, *extra)  # frame at the base, then at the end of each module
    axis = ends[0][0][:, 2]

    def at(m: int, u) -> tuple[ca.SX, ca.SX]:
        if not isinstance(u, ca.SX) and u in (0.0, 1.0):
            return ends[m + int(u)]
        r0, p0 = ends[m]
        r_m, p_m = module_transform(*layout.module_coordinates(q, m), u)
        return r0 @ r_m, p0 + r0 @ p_m

    frames = [at(*module_stop(s, n_modules)) for s in sigma]
    points = ca.horzcat(ca.SX(3, 0), *[f[1] for f in frames])
    tangents = ca.horzcat(ca.SX(3, 0), *[f[0][:, 2] for f in frames])
    rot_tip, tip = ends[n_modules]
    rot_t, pos_t = frame_expr(q, u_t, layout, *extra) if trocar_module is None else at(trocar_module, u_t)
    if layout.arm is not None and trocar_module is None:
        arm = unpack_carrier(extra[0], layout)
        z = arm.R[:, 2]
        on_shaft = u_t < 0
        rot_t = ca.if_else(on_shaft, arm.R, rot_t)
        pos_t = ca.if_else(on_shaft, arm.p - (arm.p.T @ z) * z, pos_t)
    every = ca.vertcat(ca.vec(points), tip, pos_t)
    jac = point_jacobian(every, q, layout, *extra)
    n3 = 3 * len(sigma)
    return ca.Function("step_kinematics", [q, u_t, *extra],
                       [ca.densify(points), jac[:n3, :], ca.densify(tip), jac[n3:n3 + 3, :],
                        ca.densify(axis), ca.densify(rot_t), ca.densify(pos_t), jac[n3 + 3:, :],
                        ca.densify(tangents), ca.densify(rot_tip), angular_jacobian(rot_tip, q, layout, *extra)],
                       ["q", "u_t"] + ["carrier"] * len(extra),
                       ["P", "J", "tip", "J_tip", "axis", "R_t", "p_t", "J_t", "T", "R_tip", "W_tip"])
