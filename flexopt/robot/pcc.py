"""Piecewise-constant-curvature kinematics written once, symbolically, in CasADi (paper §3.2).

Everything is expressed with the smooth, singularity-free parametrisation of reference notes §1:
a module with bending vector (theta_x, theta_y) and length L, at fraction u of its length, is the
exponential of a twist with angular part u (-theta_y, theta_x, 0) and linear part (0, 0, L u):

    w = u^2 (theta_x^2 + theta_y^2),  A(w) = sin(sqrt w) / sqrt w,  B(w) = (1 - cos sqrt w) / w,
    R(u) = I + A K + B K^2,           p(u) = L u [theta_x u B, theta_y u B, A].

A and B are entire functions of w, evaluated from their Taylor series below ``SERIES_BELOW`` and in
closed form (on a guarded argument) above it, so values *and* automatic derivatives are finite and
exact at the straight pose, where the bending sensitivity is not zero.
"""
from __future__ import annotations

import math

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


def carrier_transform(q, layout: Layout):
    """(R, p) of the base of module 1 in the trocar frame: the carrier axis is e_z rotated by the
    rotation vector (pivot_x, pivot_y, 0); the base lies on it at signed distance ``insertion``."""
    ix, iy = layout.pivot
    rot = rotation(ca.vertcat(q[ix], q[iy], 0))
    return rot, q[layout.insertion] * rot[:, 2]


def frame_expr(q, sigma, layout: Layout):
    """Symbolic (R, p) of body index sigma in [0, M] (0 = base of module 1, M = tip).

    Module m is taken at u_m = clip(sigma - m, 0, 1): modules before sigma contribute their whole
    arc, those after it the identity, so one expression serves every sigma without branching.
    """
    rot, pos = carrier_transform(q, layout)
    for m in range(layout.n_modules):
        u = ca.fmin(ca.fmax(sigma - m, 0), 1)
        r_m, p_m = module_transform(*layout.module_coordinates(q, m), u)
        pos = pos + rot @ p_m
        rot = rot @ r_m
    return rot, pos


def build_functions(layout: Layout) -> dict[str, ca.Function]:
    """CasADi functions of one model size, built once: ``frame`` (q, sigma) -> (R, p) and
    ``point`` (q, sigma) -> (p, dp/dq) with the Jacobian by automatic differentiation."""
    q = ca.SX.sym("q", layout.n_dof)
    sigma = ca.SX.sym("sigma")
    rot, pos = frame_expr(q, sigma, layout)
    return {
        "frame": ca.Function("frame", [q, sigma], [rot, pos], ["q", "sigma"], ["R", "p"]),
        "point": ca.Function("point", [q, sigma], [pos, ca.jacobian(pos, q)],
                             ["q", "sigma"], ["p", "J"]),
    }



def module_stop(sigma: float, n_modules: int) -> tuple[int, float]:
    """(module m, fraction u in [0, 1]) of body index sigma, with u < 1 except at the tip."""
    m = min(int(sigma), n_modules - 1)
    return m, sigma - m


def module_ends(q, layout: Layout) -> list[tuple[ca.SX, ca.SX]]:
    """Frames (R, p) at the base and at the end of every module: the shared part of any set of
    body points (frame_expr's branch-free form costs M module transforms per point)."""
    rot, pos = carrier_transform(q, layout)
    ends = [(rot, pos)]
    for m in range(layout.n_modules):
        r_m, p_m = module_transform(*layout.module_coordinates(q, m), 1.0)
        pos = pos + rot @ p_m
        rot = rot @ r_m
        ends.append((rot, pos))
    return ends


def build_points_function(layout: Layout, sigma: tuple[float, ...]) -> ca.Function:
    """Positions only, P (3, n), of the fixed body indices ``sigma`` as a function of q (n_dof,):
    the backbone samples of the simulator, where no Jacobian is needed."""
    q = ca.SX.sym("q", layout.n_dof)
    ends = module_ends(q, layout)
    cols = []
    for s in sigma:
        m, u = module_stop(s, layout.n_modules)
        if u in (0.0, 1.0):
            cols.append(ends[m + int(u)][1])
        else:
            r0, p0 = ends[m]
            cols.append(p0 + r0 @ module_transform(*layout.module_coordinates(q, m), u)[1])
    return ca.Function("points", [q], [ca.densify(ca.horzcat(ca.SX(3, 0), *cols))], ["q"], ["P"])


def build_step_function(layout: Layout, sigma: tuple[float, ...], trocar_module: int | None) -> ca.Function:
    """Everything kinematic that a control step needs, in one compiled function (one call from
    Python costs ~30 us of overhead; through the buffer interface about 1 us).

    The controlled body indices ``sigma`` are constants of the function, and the trocar point
    lies in module ``trocar_module`` at a fraction u_t that is an input: then the whole modules
    before every point are computed once and shared, instead of once per point (frame_expr's
    branch-free form costs M module transforms per point). The values are those of frame_expr.
    ``trocar_module=None``: u_t is the trocar point's body index in [0, M] (frame_expr's form for
    that point alone), so one function serves every module.

    Inputs: q (n_dof,), u_t (1,). Outputs (CasADi column-major): P (3, n) positions (m), J (3 n,
    n_dof) their Jacobian (rows 3 i .. 3 i + 2 for point i), tip (3,), J_tip (3, n_dof), axis (3,)
    the carrier axis, R_t (3, 3), p_t (3,), J_t (3, n_dof): frame, position and Jacobian of the
    trocar point, T (3, n) the unit tangents at the points.
    """
    n_modules = layout.n_modules
    q = ca.SX.sym("q", layout.n_dof)
    u_t = ca.SX.sym("u_t")
    ends = module_ends(q, layout)  # frame at the base, then at the end of each module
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
    tip = ends[n_modules][1]
    rot_t, pos_t = frame_expr(q, u_t, layout) if trocar_module is None else at(trocar_module, u_t)
    every = ca.vertcat(ca.vec(points), tip, pos_t)
    jac = ca.densify(ca.jacobian(every, q))
    n3 = 3 * len(sigma)
    return ca.Function("step_kinematics", [q, u_t],
                       [ca.densify(points), jac[:n3, :], ca.densify(tip), jac[n3:n3 + 3, :],
                        ca.densify(axis), ca.densify(rot_t), ca.densify(pos_t), jac[n3 + 3:, :],
                        ca.densify(tangents)],
                       ["q", "u_t"], ["P", "J", "tip", "J_tip", "axis", "R_t", "p_t", "J_t", "T"])
