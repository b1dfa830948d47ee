"""The learned model's resolution follows the demonstrated geometry: qp groups tip
samples within a body radius and spreads each by a quarter of one, so the learned tube around a
single pass of the tip stays inside the tube its own cross-section swept; the paper's grouping
within one module length does not."""
from __future__ import annotations

import numpy as np
import pytest

from flexopt.control import ControllerSettings
from flexopt.control.controllers import make_controller
from flexopt.learning import OnlineGMM, gmr
from flexopt.robot import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot("stiff-flop-3")


def test_defaults_per_controller(robot):
    r, L0 = robot.radius, robot.rest_length
    assert make_controller("qp", robot, compiled=False).resolution() == (r, r / 4)
    assert make_controller("pinv", robot).resolution() == (L0, r / 2)  # the paper's (§5.1)
    given = ControllerSettings(lam=0.03, sample_std=0.002)
    assert make_controller("qp", robot, given).resolution() == (0.03, 0.002)


def one_pass(L0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A tip's single pass (1 mm samples): straight in 1.2 L0 along z, then a quarter circle of
    radius 1.5 L0 toward x, then straight on. Returns (s (S,) m, points (S, 3) m, unit tangents)."""
    ds = 1e-3
    straight = np.arange(0.0, 1.2 * L0, ds)
    rho = 1.5 * L0
    angles = np.arange(0.0, np.pi / 2, ds / rho)
    after = np.arange(ds, 1.2 * L0, ds)
    p = [np.column_stack([0 * straight, 0 * straight, straight])]
    t = [np.tile([0.0, 0.0, 1.0], (len(straight), 1))]
    top = 1.2 * L0
    p.append(np.column_stack([rho * (1 - np.cos(angles)), 0 * angles, top + rho * np.sin(angles)]))
    t.append(np.column_stack([np.sin(angles), 0 * angles, np.cos(angles)]))
    p.append(np.column_stack([rho + after, 0 * after, top + rho + 0 * after]))
    t.append(np.tile([1.0, 0.0, 0.0], (len(after), 1)))
    points, tangents = np.vstack(p), np.vstack(t)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    return s, points, tangents


def lateral_tube(robot, lam: float, std: float, tube_bound: float) -> tuple[float, float]:
    """(largest lateral half-width of the tube, largest distance of the GMR mean from the pass),
    m, over the pass's inner points, for a mixture learned from the pass alone."""
    s, points, tangents = one_pass(robot.rest_length)
    model = OnlineGMM(lam, std ** 2 * np.eye(4))
    for si, pi in zip(s, points):
        model.update(np.concatenate([[si], pi]))
    inner = slice(len(s) // 10, -len(s) // 10)  # the ends have samples on one side only
    mu, sigma = gmr(model.priors, model.means, model.covariances, s[inner, None], [0], [1, 2, 3])
    widths = []
    for cov, n in zip(sigma, tangents[inner]):
        across = np.eye(3) - np.outer(n, n)
        widths.append(tube_bound * np.sqrt(np.linalg.eigvalsh(across @ cov @ across).max()))
    return max(widths), float(np.linalg.norm(mu - points[inner], axis=1).max())


def test_qp_tube_stays_inside_what_the_tip_swept(robot):
    r = robot.radius
    bound = ControllerSettings().tube_bound
    lam, std = make_controller("qp", robot, compiled=False).resolution()
    width, off = lateral_tube(robot, lam, std, bound)
    assert width <= r  # the tip's cross-section swept radius r around its centre
    assert off <= r / 4  # the mean follows the bend
    paper_width, _ = lateral_tube(robot, *make_controller("pinv", robot).resolution(), bound)
    assert paper_width > 1.5 * r
