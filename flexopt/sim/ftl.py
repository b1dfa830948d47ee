"""How far the body strays from where its tip went: the follow-the-leader deviation of a run
(``ftl_deviation`` in trajectory.npz; units m).

Follow-the-leader deployment (Gilbert, Neimat and Webster 2015; Neumann and Burgner-Kahrs 2016
for extensible robots) keeps every body point on the curve the tip has traced: the body point at
distance s from the trocar (along the robot) lies where the tip was when the tip itself was at
distance s. The deviation measures how far a run is from that.

Definition, at step k. The *traced path* is the polyline through (s_0, p_0), (s_1, p_1), ...,
(s_k, p_k): p_0 = the trocar (the origin of the scene's frame) at s_0 = 0, where every path into
the patient starts, and p_j the tip recorded at step j (the last backbone sample, ``backbone[j,
-1]``) at s_j its distance from the trocar along the robot (``backbone_s[j, -1]``), straight
between consecutive samples and linear in s along each piece. The traced points *at distance s*
are the points of the pieces whose s-range holds s, one per piece, at the fraction (s - s_a) /
(s_b - s_a) of the piece (a piece along which s stays the same holds s all along: its points are
the whole piece). A body point is a backbone sample of step k with s > 0 (inside the patient,
past the trocar); its deviation is its distance from the *nearest* traced point at its own s,
over every time the tip was at that distance (a path that went back and forth at a depth has
several; the nearest in space is taken, so that the body may lie on any pass of the tip: all of
them are space the tip showed free). ``ftl_deviation[k]`` is the largest over the body points,
and 0 while none is past the trocar. It is finite on every step: the tip is the farthest body
point (its own s is the largest) and the traced path runs continuously in s from 0 to the tip's
current s, so every body point's s has a traced point.

It is computed after the run from the recorded ``backbone`` and ``backbone_s`` alone, exactly
(the same arithmetic a step-by-step computation would do); a step costs O(k log n) for k steps
so far and n backbone samples.
"""
from __future__ import annotations

import numpy as np


def ftl_deviation(backbone: np.ndarray, backbone_s: np.ndarray) -> np.ndarray:
    """(T,) m: each step's follow-the-leader deviation (module docstring) of the run whose
    backbone samples are ``backbone`` (T, n, 3) m at signed distances ``backbone_s`` (T, n) m
    from the trocar (negative outside); the last sample of a step is its tip."""
    backbone, backbone_s = np.asarray(backbone, float), np.asarray(backbone_s, float)
    steps = len(backbone)
    out = np.zeros(steps)
    if steps == 0:
        return out
    trace_s = np.concatenate([[0.0], backbone_s[:, -1]])
    trace_p = np.vstack([np.zeros((1, 3)), backbone[:, -1]])
    lo = np.minimum(trace_s[:-1], trace_s[1:])
    hi = np.maximum(trace_s[:-1], trace_s[1:])
    for k in range(steps):
        inside = backbone_s[k] > 0
        if not inside.any():
            continue
        order = np.argsort(backbone_s[k][inside], kind="stable")
        s, points = backbone_s[k][inside][order], backbone[k][inside][order]
        out[k] = _largest_deviation(s, points, trace_s[:k + 2], trace_p[:k + 2], lo[:k + 1], hi[:k + 1])
    return out


def _largest_deviation(s: np.ndarray, points: np.ndarray, trace_s: np.ndarray, trace_p: np.ndarray,
                       lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest over the body points (``points`` (n, 3) m at increasing distances ``s`` (n,)
    m) of the distance to the nearest traced point at the same distance; the traced path's
    pieces run from (trace_s[j], trace_p[j]) to (trace_s[j + 1], trace_p[j + 1]), their s-ranges
    [lo[j], hi[j]]."""
    first = np.searchsorted(s, lo, side="left")
    last = np.searchsorted(s, hi, side="right")
    count = last - first
    piece = np.repeat(np.arange(len(lo)), count)
    # the body points of each piece: first[j], first[j] + 1, ..., last[j] - 1
    body = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + np.repeat(first, count)
    a, b = trace_p[piece], trace_p[piece + 1]
    sa, sb = trace_s[piece], trace_s[piece + 1]
    ds = sb - sa
    flat = ds == 0
    frac = np.where(flat, 0.0, (s[body] - sa) / np.where(flat, 1.0, ds))
    if flat.any():  # s constant along the piece: the nearest point of the piece
        chord = b[flat] - a[flat]
        length2 = np.einsum("ij,ij->i", chord, chord)
        along = np.einsum("ij,ij->i", points[body[flat]] - a[flat], chord)
        frac[flat] = np.clip(along / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    gap = np.linalg.norm(points[body] - (a + frac[:, None] * (b - a)), axis=1)
    nearest = np.full(len(s), np.inf)
    np.minimum.at(nearest, body, gap)
    return float(nearest.max())
