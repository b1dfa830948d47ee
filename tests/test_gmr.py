"""Gaussian mixture regression (paper Appendix A, eqs. 13-16)."""
from __future__ import annotations

import numpy as np
import pytest
from gmr import GMM
from hypothesis import given, settings, strategies as st

from flexopt.errors import InputError
from flexopt.learning import GMRModel, gmr


def random_mixture(rng, k, d):
    a = rng.normal(size=(k, d, d))
    covs = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(d)
    means = rng.normal(scale=2.0, size=(k, d))
    priors = rng.uniform(0.1, 1.0, k)
    return priors / priors.sum(), means, covs


def random_split(rng, d):
    perm = rng.permutation(d)
    n_in = int(rng.integers(1, d))
    return np.sort(perm[:n_in]), np.sort(perm[n_in:])


def brute_force(priors, means, covs, x, i_in, i_out):
    """Eqs. 13-16 written plainly: loops, explicit inverses, eq. 16's covariance as printed."""
    mus, sigmas = [], []
    for xq in x:
        h, mu_i, sig_i = [], [], []
        for p, m, c in zip(priors, means, covs):
            s_in = c[np.ix_(i_in, i_in)]
            s_oi = c[np.ix_(i_out, i_in)]
            inv = np.linalg.inv(s_in)
            e = xq - m[i_in]
            pdf = np.exp(-0.5 * e @ inv @ e) / np.sqrt(np.linalg.det(2 * np.pi * s_in))
            h.append(p * pdf)
            mu_i.append(m[i_out] + s_oi @ inv @ e)
            sig_i.append(c[np.ix_(i_out, i_out)] - s_oi @ inv @ s_oi.T)
        h = np.array(h) / np.sum(h)
        mu = sum(hi * mi for hi, mi in zip(h, mu_i))
        sigma = sum(hi * (si + np.outer(mi, mi)) for hi, mi, si in zip(h, mu_i, sig_i)) - np.outer(mu, mu)
        mus.append(mu)
        sigmas.append(sigma)
    return np.array(mus), np.array(sigmas)


def random_case(seed: int, k: int, d: int, queries: int):
    """A random mixture, input/output split and queries near its means, with gmr's answer."""
    rng = np.random.default_rng(seed)
    priors, means, covs = random_mixture(rng, k, d)
    i_in, i_out = random_split(rng, d)
    x = means[rng.integers(0, k, queries)][:, i_in] + rng.normal(size=(queries, i_in.size))
    mu, sigma = gmr(priors, means, covs, x, i_in, i_out, reg=0.0)
    return priors, means, covs, i_in, i_out, x, mu, sigma


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(1, 8), d=st.integers(2, 5))
def test_matches_brute_force_conditioning(seed, k, d):
    priors, means, covs, i_in, i_out, x, mu, sigma = random_case(seed, k, d, 7)
    mu_ref, sigma_ref = brute_force(priors, means, covs, x, i_in, i_out)
    scale = np.max(np.abs(mu_ref)) + 1.0
    np.testing.assert_allclose(mu, mu_ref, rtol=1e-9, atol=1e-9 * scale)
    np.testing.assert_allclose(sigma, sigma_ref, rtol=1e-9, atol=1e-9 * scale ** 2)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), k=st.integers(1, 6), d=st.integers(2, 5))
def test_matches_gmr_package(seed, k, d):
    priors, means, covs, i_in, i_out, x, mu, sigma = random_case(seed, k, d, 5)
    reference = GMM(n_components=k, priors=priors, means=means, covariances=covs)
    for q in range(len(x)):
        cond = reference.condition(i_in, x[q])
        mu_ref = cond.priors @ cond.means
        spread = cond.means - mu_ref
        sigma_ref = np.einsum("k,kij->ij", cond.priors, cond.covariances) \
            + np.einsum("k,ka,kb->ab", cond.priors, spread, spread)
        # The output dimensions of gmr's conditional are the remaining ones, in increasing order.
        np.testing.assert_allclose(mu[q], mu_ref, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(sigma[q], sigma_ref, rtol=1e-7, atol=1e-9)


def test_finite_far_from_the_data():
    rng = np.random.default_rng(4)
    priors, means, covs = random_mixture(rng, 5, 4)
    covs[:, 0, :] = covs[:, :, 0] = 0.0
    covs[:, 0, 0] = 0.01                   # L independent of P, std 0.1 for every component
    std = 0.1
    x = np.array([means[:, 0].max() + 1e3 * std, means[:, 0].min() - 1e3 * std])
    mu, sigma, h = gmr(priors, means, covs, x, [0], [1, 2, 3], return_weights=True)
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(sigma)) and np.all(np.isfinite(h))
    np.testing.assert_allclose(h.sum(1), 1.0, rtol=0, atol=1e-15)
    # Equal input covariances: the nearest mean takes all the weight.
    assert np.argmax(h[0]) == np.argmax(means[:, 0]) and h[0].max() == pytest.approx(1.0)
    assert np.argmax(h[1]) == np.argmin(means[:, 0]) and h[1].max() == pytest.approx(1.0)
    np.testing.assert_allclose(mu[0], means[np.argmax(means[:, 0]), 1:], atol=1e-12)
    np.linalg.cholesky(sigma)


def test_model_is_reusable_and_input_shapes():
    rng = np.random.default_rng(5)
    priors, means, covs = random_mixture(rng, 6, 4)
    model = GMRModel.from_mixture(priors, means, covs, [0], [1, 2, 3], reg=1e-6)
    x = np.linspace(-3, 3, 11)
    mu1, sig1 = model(x)
    mu2, sig2 = model(x[:, None])
    mu3, sig3 = gmr(priors, means, covs, x, 0, [1, 2, 3], reg=1e-6)
    assert mu1.shape == (11, 3) and sig1.shape == (11, 3, 3)
    np.testing.assert_array_equal(mu1, mu2)
    np.testing.assert_array_equal(mu1, mu3)
    np.testing.assert_array_equal(sig1, sig3)
    # reg is added to the output covariance.
    _, sig0 = gmr(priors, means, covs, x, [0], [1, 2, 3], reg=0.0)
    np.testing.assert_allclose(sig1 - sig0, np.broadcast_to(1e-6 * np.eye(3), sig0.shape), atol=1e-14)


def test_zero_prior_components_are_ignored():
    rng = np.random.default_rng(6)
    priors, means, covs = random_mixture(rng, 4, 3)
    with_zero = np.concatenate([priors, [0.0]])
    means_z = np.vstack([means, [[0.0, 100.0, 100.0]]])
    covs_z = np.concatenate([covs, np.eye(3)[None]])
    x = np.linspace(-2, 2, 5)
    np.testing.assert_allclose(gmr(with_zero, means_z, covs_z, x, [0], [1, 2])[0],
                               gmr(priors, means, covs, x, [0], [1, 2])[0], rtol=1e-14)


@pytest.mark.parametrize("kwargs, name", [
    (dict(in_dims=[0], out_dims=[0, 1]), "overlap"),
    (dict(in_dims=[3], out_dims=[1]), "in_dims"),
    (dict(in_dims=[0], out_dims=[]), "out_dims"),
    (dict(x_in=np.array([0.0, np.nan])), "x_in"),
    (dict(x_in=np.zeros((2, 2))), "x_in"),
    (dict(covariances=-np.ones((2, 3, 3))), "covariances"),
    (dict(priors=np.array([-0.5, 1.5])), "priors"),
    (dict(reg=-1.0), "reg"),
])
def test_bad_input(kwargs, name):
    args = dict(priors=np.array([0.5, 0.5]), means=np.zeros((2, 3)),
                covariances=np.broadcast_to(np.eye(3), (2, 3, 3)), x_in=np.zeros(2), in_dims=[0],
                out_dims=[1, 2])
    args.update(kwargs)
    with pytest.raises(InputError, match=name):
        gmr(args.pop("priors"), args.pop("means"), args.pop("covariances"), args.pop("x_in"),
            args.pop("in_dims"), args.pop("out_dims"), **args)
