"""Tracking LQR along the arc length (paper eqs. 3-9, reference notes §4)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.linalg import solve_discrete_are

from flexopt.errors import InputError
from flexopt.learning import lqr_batch, lqr_track


def random_problem(rng, t, d, scale=0.05):
    mu = np.cumsum(rng.normal(scale=scale / 3, size=(t, d)), axis=0)
    a = rng.normal(scale=scale / 3, size=(t, d, d))
    sigma = a @ np.swapaxes(a, 1, 2) + (scale / 10) ** 2 * np.eye(d)
    x0 = np.concatenate([rng.normal(scale=scale / 5, size=d), rng.normal(size=d)])
    return mu, sigma, x0


def smooth_reference(s):
    """A curve of about 0.1 m with a corner-like bend, std 5 mm around it."""
    mu = np.column_stack([0.02 * np.tanh((s - 0.05) / 0.01), 0.01 * np.sin(s / 0.03), s])
    sigma = np.broadcast_to(0.005 ** 2 * np.eye(3), (len(s), 3, 3))
    return mu, sigma


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), t=st.integers(2, 30), d=st.integers(1, 3),
       matrix_r=st.booleans(), ell=st.sampled_from([1.0, 0.05]))
def test_recursion_equals_batch_least_squares(seed, t, d, matrix_r, ell):
    rng = np.random.default_rng(seed)
    mu, sigma, x0 = random_problem(rng, t, d)
    if matrix_r:
        a = rng.normal(size=(d, d))
        r = a @ a.T + 0.01 * np.eye(d)
    else:
        r = float(rng.uniform(1e-3, 1.0))
    ds = 0.005
    rec = lqr_track(mu, sigma, ds, R=r, x0=x0, length_scale=ell)
    bat = lqr_batch(mu, sigma, ds, R=r, x0=x0, length_scale=ell)
    np.testing.assert_allclose(rec.x, bat.x, rtol=0, atol=1e-8 * (np.abs(bat.x).max() + 1e-3))
    np.testing.assert_allclose(rec.dx, bat.dx, rtol=0, atol=1e-8 * (np.abs(bat.dx).max() + 1.0))
    np.testing.assert_allclose(rec.u, bat.u, rtol=0, atol=1e-8 * (np.abs(bat.u).max() + 1.0))


def test_long_horizon_gain_is_the_algebraic_riccati_gain():
    d, ds, r = 3, 0.01, 0.1
    rng = np.random.default_rng(7)
    a = rng.normal(size=(d, d))
    sigma = 0.01 * (a @ a.T + np.eye(d))   # closed-loop decay length ~0.2 m << horizon 6 m
    t = 600
    res = lqr_track(np.tile([0.1, -0.2, 0.3], (t, 1)), np.broadcast_to(sigma, (t, d, d)), ds, R=r)
    eye, zero = np.eye(d), np.zeros((d, d))
    a_mat = np.block([[eye, ds * eye], [zero, eye]])
    b_mat = np.vstack([0.5 * ds ** 2 * eye, ds * eye])
    q_bar = np.block([[np.linalg.inv(sigma) * ds, zero], [zero, zero]])
    s_inf = solve_discrete_are(a_mat, b_mat, q_bar, r * ds * eye)
    gain = np.linalg.solve(b_mat.T @ s_inf @ b_mat + r * ds * eye, b_mat.T @ s_inf @ a_mat)
    np.testing.assert_allclose(res.gains[0], gain, rtol=1e-8, atol=1e-8 * np.abs(gain).max())
    # On the reference from the start, the optimal curve stays on it.
    np.testing.assert_allclose(res.x, np.tile([0.1, -0.2, 0.3], (t, 1)), atol=1e-12)


def test_default_initial_state_and_constant_reference():
    mu = np.tile([0.0, 0.01, 0.02], (50, 1))
    sigma = np.broadcast_to(1e-4 * np.eye(3), (50, 3, 3))
    res = lqr_track(mu, sigma, 0.002, length_scale=0.05)
    np.testing.assert_array_equal(res.x[0], mu[0])
    np.testing.assert_array_equal(res.dx[0], 0.0)
    np.testing.assert_allclose(res.x, mu, atol=1e-15)
    assert res.s == pytest.approx(0.002 * np.arange(50)) and res.u.shape == (49, 3)


def test_ds_invariance():
    length, ell = 0.1, 0.05
    fine_s = np.linspace(0.0, length, 401)
    mu_fine, _ = smooth_reference(fine_s)
    x0 = np.concatenate([mu_fine[0], [0.0, 0.0, 1.0]])
    curves = []
    for n in (41, 81, 161):
        s = np.linspace(0.0, length, n)
        mu, sigma = smooth_reference(s)
        curves.append(lqr_track(mu, sigma, s[1] - s[0], R=0.1, x0=x0, length_scale=ell).at(fine_s))
    deviation = np.abs(curves[-1] - mu_fine).max()
    assert deviation > 1e-3   # the smoothing is visible (about 4 mm): the test is not trivial
    change_1 = np.abs(curves[0] - curves[1]).max()
    change_2 = np.abs(curves[1] - curves[2]).max()
    assert change_1 < 0.02 * deviation   # halving ds moves the curve by tens of micrometres
    assert change_2 < 0.75 * change_1    # and converges as ds shrinks (first order)


@pytest.mark.parametrize("infinite", [False, True])
def test_length_scale_semantics(infinite):
    rng = np.random.default_rng(8)
    mu, sigma, x0 = random_problem(rng, 25, 3)
    ds, ell, c = 0.004, 0.05, 7.0
    base = lqr_track(mu, sigma, ds, x0=x0, length_scale=ell, infinite_horizon=infinite)
    x0c = np.concatenate([c * x0[:3], x0[3:]])
    scaled = lqr_track(c * mu, c * c * sigma, c * ds, x0=x0c, length_scale=c * ell,
                       infinite_horizon=infinite)
    np.testing.assert_allclose(scaled.x, c * base.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(scaled.dx, base.dx, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(scaled.u, base.u / c, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(scaled.s, c * base.s, rtol=1e-14)
    # R is in units of length_scale: with ell = 1 the same problem weighs curvature differently.
    other = lqr_track(mu, sigma, ds, x0=x0, length_scale=1.0, infinite_horizon=infinite)
    assert np.abs(other.x - base.x).max() > 1e-6


def test_infinite_horizon_tracks_reference():
    t, ds = 200, 0.002
    mu = np.column_stack([np.full(t, 0.01), np.zeros(t), ds * np.arange(t)])
    sigma = np.broadcast_to(0.002 ** 2 * np.eye(3), (t, 3, 3))
    x0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    res = lqr_track(mu, sigma, ds, x0=x0, length_scale=0.05, infinite_horizon=True)
    assert np.all(np.isfinite(res.x))
    assert abs(res.x[-1, 0] - 0.01) < 1e-4          # the lateral offset is reached
    assert np.all(np.abs(res.x[:, 0]) < 0.0125)      # without a large overshoot
    fin = lqr_track(mu, sigma, ds, x0=x0, length_scale=0.05)
    assert abs(fin.x[t // 2, 0] - 0.01) < 1e-4


def test_at_interpolates_the_discrete_curve():
    rng = np.random.default_rng(9)
    mu, sigma, x0 = random_problem(rng, 20, 2)
    ds = 0.01
    res = lqr_track(mu, sigma, ds, x0=x0, s0=-0.05)
    np.testing.assert_allclose(res.at(res.s), res.x, atol=1e-15)
    np.testing.assert_allclose(res.at(res.s[3] + ds * (1 - 1e-12)), res.x[4], atol=1e-12)
    np.testing.assert_array_equal(res.at(-1.0), res.x[0])
    np.testing.assert_array_equal(res.at(10.0), res.x[-1])
    mid = res.at(res.s[5] + ds / 2)
    assert mid.shape == (2,)
    np.testing.assert_allclose(mid, res.x[5] + res.dx[5] * ds / 2 + res.u[5] * ds ** 2 / 8)


@pytest.mark.parametrize("kwargs, name", [
    (dict(sigma=-np.ones((5, 2, 2))), "sigma"),
    (dict(sigma=np.ones((4, 2, 2))), "sigma"),
    (dict(ds=0.0), "ds"),
    (dict(ds=float("nan")), "ds"),
    (dict(R=-1.0), "R"),
    (dict(R=np.array([[1.0, 2.0], [2.0, 1.0]])), "R"),
    (dict(x0=np.zeros(2)), "x0"),
    (dict(length_scale=0.0), "length_scale"),
    (dict(mu=np.zeros((1, 2)), sigma=np.ones((1, 2, 2))), "mu"),
])
def test_bad_input(kwargs, name):
    args = dict(mu=np.zeros((5, 2)), sigma=np.broadcast_to(np.eye(2), (5, 2, 2)), ds=0.01)
    args.update(kwargs)
    with pytest.raises(InputError, match=name):
        lqr_track(args.pop("mu"), args.pop("sigma"), args.pop("ds"), **args)
