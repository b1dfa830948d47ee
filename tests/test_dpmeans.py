"""Online DP-means mixture (paper Algorithm 1) and its initialisation (Algorithm 2)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flexopt.errors import FlexoptError, InputError
from flexopt.learning import OnlineGMM, initial_mixture, initial_model


class StraightRobot:
    """Stand-in for flexopt's Robot: a straight backbone along z, base `insertion` m inside."""

    n_modules = 2
    radius = 0.02
    rest_length = 0.05

    def backbone(self, q, spacing):
        length = self.n_modules * self.rest_length
        n = int(np.ceil(length / spacing)) + 1
        s = np.linspace(q - length, q, n)
        return np.column_stack([np.zeros(n), np.zeros(n), s]), s


def _assert_spd(covariances):
    assert np.array_equal(covariances, np.swapaxes(covariances, 1, 2))
    np.linalg.cholesky(covariances)


# ------------------------------------------------------------------ reference semantics (notes §2)
def test_reference_toy_stream():
    gmm = OnlineGMM(1.0, 1e-2)
    expected = {  # after each point: priors, means, variances, as printed in the notes
        2: ([1.0], [0.03333], [0.012222]),
        3: ([0.75, 0.25], [0.03333, 5.0], [0.012222, 0.01]),
        4: ([0.8, 0.2], [0.075, 5.0], [0.016875, 0.01]),
        5: ([0.66667, 0.33333], [0.075, 5.05], [0.016875, 0.0125]),
    }
    for n, x in enumerate([0.0, 0.1, 5.0, 0.2, 5.1], start=1):
        gmm.update([x])
        assert gmm.n_points == n
        if n in expected:
            pi, mu, var = expected[n]
            assert gmm.priors == pytest.approx(pi, abs=1e-5)
            assert gmm.means[:, 0] == pytest.approx(mu, abs=1e-5)
            assert gmm.covariances[:, 0, 0] == pytest.approx(var, abs=1e-6)
    assert gmm.dim == 1 and gmm.n_components == 2


def test_exact_counts_priors_and_statistics():
    gmm = OnlineGMM(1.0, 1e-2, exact_counts=True)
    for x in [0.0, 0.1, 5.0]:
        gmm.update([x])
    assert gmm.priors == pytest.approx([2 / 3, 1 / 3], abs=1e-15)
    assert gmm.counts.tolist() == [2.0, 1.0]
    # Exact running statistics: sample mean and sigma_hat + biased sample covariance.
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(50, 3))
    sigma_hat = np.diag([0.1, 0.2, 0.3])
    gmm = OnlineGMM(100.0, sigma_hat, exact_counts=True)
    for p in pts:
        gmm.update(p)
    assert gmm.n_components == 1
    np.testing.assert_allclose(gmm.means[0], pts.mean(0), rtol=0, atol=1e-13)
    np.testing.assert_allclose(gmm.covariances[0], sigma_hat + np.cov(pts.T, bias=True),
                               rtol=0, atol=1e-13)


@pytest.mark.parametrize("exact", [False, True])
def test_new_component_exactly_above_lam(exact):
    lam = 0.05
    oblique = np.array([1.0, 2.0, -2.0]) / 3.0
    axis = np.array([0.0, 1.0, 0.0])   # sqrt(lam^2) == lam exactly: the tie is testable
    for x, created in [((1 - 1e-9) * lam * oblique, False), (lam * axis, False),
                       ((1 + 1e-9) * lam * oblique, True)]:
        gmm = OnlineGMM(lam, 1e-4, exact_counts=exact)
        gmm.update(np.full(3, 0.01))
        k = gmm.update(x + 0.01)
        assert gmm.n_components == (2 if created else 1)
        assert k == (1 if created else 0)


def test_capacity_growth_does_not_change_numbers():
    rng = np.random.default_rng(2)
    pts = rng.uniform(0, 1, size=(300, 2))
    small, big = OnlineGMM(0.1, 1e-3, capacity=1), OnlineGMM(0.1, 1e-3, capacity=1024)
    for p in pts:
        assert small.update(p) == big.update(p)
    assert small.n_components > 10
    for name in ("priors", "means", "covariances", "counts"):
        assert np.array_equal(getattr(small, name), getattr(big, name))


def test_properties_are_copies():
    gmm = OnlineGMM(1.0, 1.0)
    gmm.update([0.0, 0.0])
    gmm.means[0, 0] = 99.0
    gmm.covariances[0, 0, 0] = 99.0
    assert gmm.means[0, 0] == 0.0 and gmm.covariances[0, 0, 0] == 1.0


# ------------------------------------------------------------------ persistence
@pytest.mark.parametrize("exact", [False, True])
def test_save_load_round_trip_is_bit_identical(tmp_path, exact):
    rng = np.random.default_rng(3)
    pts = rng.uniform(-0.1, 0.1, size=(200, 4))
    gmm = OnlineGMM(0.05, 4e-4, exact_counts=exact)
    for p in pts[:150]:
        gmm.update(p)
    path = gmm.save(tmp_path / "model")
    assert path.suffix == ".npz"
    for copy in (OnlineGMM.load(path), OnlineGMM.from_dict(gmm.to_dict())):
        assert copy.exact_counts == exact and copy.lam == gmm.lam and copy.n_points == gmm.n_points
        for p in [None] + list(pts[150:]):
            if p is not None:
                assert copy.update(p) == gmm.update(p)
            for name in ("priors", "means", "covariances", "counts", "sigma_hat"):
                assert np.array_equal(getattr(copy, name), getattr(gmm, name))
        gmm = OnlineGMM.load(path)   # back to the saved state for the second copy


def test_round_trip_before_first_point(tmp_path):
    gmm = OnlineGMM(0.5, 2.0)
    copy = OnlineGMM.load(gmm.save(tmp_path / "empty.npz"))
    assert copy.dim is None and copy.n_points == 0 and copy.priors.shape == (0,)
    copy.update([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(copy.covariances[0], 2.0 * np.eye(3))


# ------------------------------------------------------------------ initialisation (Algorithm 2)
def test_initial_mixture_on_straight_backbone():
    robot = StraightRobot()
    points, s = robot.backbone(0.03, 0.01)
    xi = np.column_stack([s, points])
    r2 = robot.radius ** 2
    sigma0 = np.diag([0.0, r2, r2, r2])
    priors, means, covs = initial_mixture(xi, 2, sigma0)
    assert priors.shape == (2,) and priors.sum() == pytest.approx(1.0, abs=1e-15)
    _assert_spd(covs)
    groups = np.array_split(np.arange(len(s)), 2)
    for i, g in enumerate(groups):
        assert priors[i] == len(g) / len(s)
        np.testing.assert_allclose(means[i], xi[g].mean(0))
        assert covs[i, 0, 0] == pytest.approx(np.var(s[g]), abs=1e-11)   # no r^2 on L
        assert covs[i, 1, 1] == pytest.approx(r2, abs=1e-11)
    assert means[0, 0] < means[1, 0]   # ordered along the backbone
    # One point per group: zero spread, still SPD thanks to the floor.
    _, _, covs = initial_mixture(xi, len(s), sigma0)
    _assert_spd(covs)


def test_initial_model_from_robot():
    robot = StraightRobot()
    gmm = initial_model(robot, 0.03)
    points, s = robot.backbone(0.03, robot.radius / 2)
    assert gmm.n_components == robot.n_modules and gmm.dim == 4
    assert gmm.n_points == len(s) and gmm.lam == robot.rest_length
    np.testing.assert_array_equal(gmm.sigma_hat, robot.radius ** 2 * np.eye(4))
    assert gmm.counts.sum() == len(s)
    # The tip joins the last component; a point far beyond lam starts a new one.
    tip = np.array([0.03, 0.0, 0.0, 0.03])
    assert gmm.update(tip) == 1
    assert gmm.update(tip + [0.2, 0.0, 0.1, 0.2]) == 2
    exact = initial_model(robot, 0.03, exact_counts=True)
    np.testing.assert_array_equal(exact.counts, [len(g) for g in np.array_split(np.arange(len(s)), 2)])


def test_from_mixture_continues_learning():
    priors, means, covs = np.array([0.5, 0.5]), np.array([[0.0], [1.0]]), np.full((2, 1, 1), 0.01)
    gmm = OnlineGMM.from_mixture(priors, means, covs, 10, 0.5, 0.01)
    gmm.update([0.1])
    assert gmm.n_points == 11 and gmm.n_components == 2
    # Reference rule: pi* = 0.5 + 1/11, mean = (0.5 * 0 + 0.1/11) / pi*.
    pi_star = 0.5 + 1 / 11
    assert gmm.means[0, 0] == pytest.approx(0.1 / 11 / pi_star, rel=1e-14)
    assert gmm.priors == pytest.approx(np.array([pi_star, 0.5]) / (1 + 1 / 11), rel=1e-14)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("call, name", [
    (lambda: OnlineGMM(0.0, 1.0), "lam"),
    (lambda: OnlineGMM(-1.0, 1.0), "lam"),
    (lambda: OnlineGMM(float("nan"), 1.0), "lam"),
    (lambda: OnlineGMM(1.0, -1.0), "sigma_hat"),
    (lambda: OnlineGMM(1.0, np.array([[1.0, 2.0], [2.0, 1.0]])), "sigma_hat"),
    (lambda: OnlineGMM(1.0, np.array([[1.0, 0.5], [0.0, 1.0]])), "sigma_hat"),
    (lambda: OnlineGMM(1.0, np.eye(2)).update([0.0, np.nan]), "x"),
    (lambda: OnlineGMM(1.0, np.eye(2)).update([0.0, 1.0, 2.0]), "x"),
    (lambda: initial_mixture(np.zeros((3, 2)), 4, np.zeros((2, 2))), "n_components"),
    (lambda: initial_mixture(np.zeros((3, 2)), 2, -np.eye(2)), "sigma0"),
    (lambda: OnlineGMM.from_mixture([1.0], [[0.0]], [[[-1.0]]], 1, 1.0, 1.0), "covariances"),
])
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(InputError, match=name) as info:
        call()
    assert isinstance(info.value, FlexoptError)


# ------------------------------------------------------------------ properties of long streams
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), dim=st.integers(1, 4), exact=st.booleans(),
       lam=st.floats(0.05, 1.0), n=st.integers(100, 400))
def test_long_random_streams(seed, dim, exact, lam, n):
    rng = np.random.default_rng(seed)
    # A random walk with occasional jumps: streams that both refine and explore.
    steps = rng.normal(scale=lam / 4, size=(n, dim))
    steps[rng.random(n) < 0.05] *= 20
    pts = np.cumsum(steps, axis=0)
    gmm = OnlineGMM(lam, (lam / 10) ** 2, exact_counts=exact)
    for p in pts:
        before = gmm.means
        k = gmm.update(p)
        d_min = np.min(np.linalg.norm(before - p, axis=1)) if len(before) else np.inf
        # The creation rule, exactly: a new component iff every mean is farther than lam.
        assert (k == len(before)) == (d_min > lam)
        if k == len(before):
            assert np.array_equal(gmm.means[k], p)
    covs = gmm.covariances
    _assert_spd(covs)
    assert abs(gmm.priors.sum() - 1.0) <= 1e-12 and np.all(gmm.priors > 0)
    # Means are convex combinations of the points: inside the bounding box of the data.
    assert np.all(gmm.means >= pts.min(0) - 1e-12) and np.all(gmm.means <= pts.max(0) + 1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), dim=st.integers(1, 4), exact=st.booleans(),
       n_sites=st.integers(1, 12), n=st.integers(50, 300))
def test_components_bounded_by_covering_balls(seed, dim, exact, n_sites, n):
    """Points visit sites 3 lam apart with jitter of radius < lam/2: the explored region is
    covered by one lam-ball per visited site, and the rule gives exactly one component per site
    (a threshold below lam or a wrong distance would split sites; one above 2 lam could merge them)."""
    lam = 0.05
    rng = np.random.default_rng(seed)
    sites = 3 * lam * np.stack([np.arange(n_sites)] + [rng.integers(-2, 3, n_sites)] * (dim - 1), 1) \
        if dim > 1 else 3 * lam * np.arange(n_sites)[:, None]
    visit = rng.integers(0, n_sites, n)
    jitter = rng.normal(size=(n, dim))
    jitter *= (rng.uniform(0, 0.49 * lam, n) / np.linalg.norm(jitter, axis=1))[:, None]
    gmm = OnlineGMM(lam, (lam / 10) ** 2, exact_counts=exact)
    for i, e in zip(visit, jitter):
        gmm.update(sites[i] + e)
    assert gmm.n_components == len(np.unique(visit))
