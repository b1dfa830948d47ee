"""Kinematics against an independent closed form, AD Jacobians against finite differences, and the
trocar/carrier conventions of the public contract."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

import flexopt
from flexopt.robot import RobotSpec

MODELS = flexopt.available_models()


def make_robot(modules: int) -> flexopt.Robot:
    return flexopt.load_robot(RobotSpec(name=f"test-{modules}", modules=modules, rest_length=0.05,
                                        radius=0.02, max_elongation=0.8, max_bending=3.14,
                                        nominal_elongation=0.4, insertion=(-0.3, 0.3), pivot=0.6))


def random_q(robot: flexopt.Robot, rng: np.random.Generator, straight: bool = False) -> np.ndarray:
    q = rng.uniform(robot.lower, robot.upper)
    q[:2] *= 0.7  # keep the tilt within its (round) limit
    bend = robot.bending_indices
    q[bend] *= 0.7
    if straight:
        q[bend] = 0.0
    return q


def webster_jones(kappa: float, phi: float, length: float) -> np.ndarray:
    """Homogeneous transform of one constant-curvature arc (Webster & Jones 2010, eq. 9)."""
    c, s = np.cos(phi), np.sin(phi)
    ck, sk = np.cos(kappa * length), np.sin(kappa * length)
    if abs(kappa) < 1e-12:
        inplane = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, length], [0, 0, 0, 1.0]])
    else:
        inplane = np.array([[ck, 0, sk, (1 - ck) / kappa], [0, 1, 0, 0],
                            [-sk, 0, ck, sk / kappa], [0, 0, 0, 1.0]])
    rz = np.eye(4)
    rz[:2, :2] = [[c, -s], [s, c]]
    return rz @ inplane @ np.linalg.inv(rz)


def reference_frame(robot: flexopt.Robot, q: np.ndarray, sigma: float) -> np.ndarray:
    """The frame at body index sigma from the closed form, module by module."""
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec([q[0], q[1], 0.0]).as_matrix()
    t[:3, 3] = q[2] * t[:3, 2]
    for m in range(robot.n_modules):
        u = float(np.clip(sigma - m, 0.0, 1.0))
        tx, ty, length = q[3 + 3 * m: 6 + 3 * m]
        angle = np.hypot(tx, ty)
        kappa = angle / length
        phi = np.arctan2(ty, tx)
        t = t @ webster_jones(kappa, phi, u * length)
    return t


@pytest.mark.parametrize("modules", [1, 2, 3, 5])
def test_matches_webster_jones_closed_form(modules):
    robot = make_robot(modules)
    rng = np.random.default_rng(modules)
    for _ in range(20):
        q = random_q(robot, rng)
        for sigma in rng.uniform(0, modules, 4).tolist() + [0.0, float(modules)]:
            ref = reference_frame(robot, q, sigma)
            rot, pos = robot.frame(q, sigma)
            np.testing.assert_allclose(pos, ref[:3, 3], atol=1e-12)
            np.testing.assert_allclose(rot, ref[:3, :3], atol=1e-12)
            np.testing.assert_allclose(robot.point(q, sigma), ref[:3, 3], atol=1e-12)


def central_difference(robot, q, sigma, h=1e-6):
    jac = np.zeros((len(sigma), 3, robot.n_dof))
    for j in range(robot.n_dof):
        dq = np.zeros(robot.n_dof)
        dq[j] = h
        jac[:, :, j] = (robot.point(q + dq, sigma) - robot.point(q - dq, sigma)) / (2 * h)
    return jac


@pytest.mark.parametrize("straight", [False, True])
@pytest.mark.parametrize("modules", [2, 3, 6])
def test_ad_jacobian_matches_finite_differences(modules, straight):
    robot = make_robot(modules)
    rng = np.random.default_rng(10 + modules)
    sigma = np.linspace(0.0, modules, 2 * modules + 3)
    for _ in range(5):
        q = random_q(robot, rng, straight=straight)
        jac = robot.point_jacobian(q, sigma)
        fd = central_difference(robot, q, sigma)
        assert np.all(np.isfinite(jac))
        assert np.linalg.norm(jac - fd) <= 1e-6 * np.linalg.norm(fd)
        # per point too: the tip and each module end
        for i in range(len(sigma)):
            assert np.linalg.norm(jac[i] - fd[i]) <= 1e-6 * max(np.linalg.norm(fd[i]), 1e-3)


def test_straight_pose_has_nonzero_bending_sensitivity():
    robot = make_robot(2)
    q = robot.initial_configuration()
    jac = robot.point_jacobian(q, 2.0)
    # bending module 1 swings the tip by L1 / 2 + L2 per radian; module 2 by L2 / 2
    assert jac[0, 3] == pytest.approx(robot.nominal_length * 1.5, rel=1e-12)
    assert jac[1, 7] == pytest.approx(robot.nominal_length * 0.5, rel=1e-12)
    assert np.all(np.isfinite(jac))


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**31 - 1), st.booleans())
def test_rotations_are_orthonormal(modules, seed, straight):
    robot = make_robot(modules)
    rng = np.random.default_rng(seed)
    q = random_q(robot, rng, straight=straight)
    for sigma in rng.uniform(0, modules, 3):
        rot, _ = robot.frame(q, float(sigma))
        np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-12)


def test_sampled_module_length_equals_L():
    robot = make_robot(3)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = random_q(robot, rng)
        for m, length in enumerate(robot.module_lengths(q)):
            pts = robot.point(q, np.linspace(m, m + 1, 4001))
            chord = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
            assert chord == pytest.approx(length, rel=1e-6)


def test_continuity_between_modules():
    robot = make_robot(4)
    rng = np.random.default_rng(4)
    q = random_q(robot, rng)
    for m in range(1, robot.n_modules):
        rot_a, p_a = robot.frame(q, m - 1e-9)
        rot_b, p_b = robot.frame(q, m + 1e-9)
        np.testing.assert_allclose(p_a, p_b, atol=1e-9)
        np.testing.assert_allclose(rot_a[:, 2], rot_b[:, 2], atol=1e-8)  # tangent continuous


@pytest.mark.parametrize("name", MODELS)
def test_initial_configuration_puts_tip_at_trocar(name):
    robot = flexopt.load_robot(name)
    q = robot.initial_configuration()
    assert robot.within_limits(q)
    np.testing.assert_allclose(robot.point(q, float(robot.n_modules)), 0.0, atol=1e-15)
    assert robot.distance_from_trocar(q, robot.n_modules) == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(robot.module_lengths(q), robot.nominal_length)
    assert np.all(robot.point(q, np.arange(robot.n_modules))[:, 2] < 0)  # body outside


def test_insertion_and_pivot_semantics():
    robot = make_robot(2)
    rng = np.random.default_rng(7)
    q = random_q(robot, rng)
    axis = Rotation.from_rotvec([q[0], q[1], 0.0]).as_matrix()[:, 2]
    np.testing.assert_allclose(robot.carrier_axis(q), axis, atol=1e-14)
    np.testing.assert_allclose(robot.point(q, 0.0), q[2] * axis, atol=1e-14)
    # a straight robot crossing the trocar: the body point at distance 0 stays at the trocar
    # whatever the pivot: the carrier pivots about the port.
    q = robot.initial_configuration()
    q[2] = -0.09
    for px, py in rng.uniform(-0.4, 0.4, (5, 2)):
        q[0], q[1] = px, py
        sigma0 = robot.sigma_at_distance(q, 0.0)
        np.testing.assert_allclose(robot.point(q, sigma0), 0.0, atol=1e-14)
        assert robot.distance_from_trocar(q, sigma0) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("insertion", [-0.2, -0.05, 0.0, 0.07])
def test_backbone_sampling(insertion):
    robot = make_robot(3)
    rng = np.random.default_rng(11)
    q = random_q(robot, rng)
    q[2] = insertion
    spacing = robot.radius / 2
    points, s = robot.backbone(q, spacing)
    np.testing.assert_allclose(points[-1], robot.point(q, 3.0), atol=1e-15)
    assert np.all(np.diff(s) > 0)
    assert np.all(np.diff(s) <= spacing + 1e-15)  # along the curve
    assert np.all(np.linalg.norm(np.diff(points, axis=0), axis=1) <= spacing + 1e-15)
    assert s[-1] == pytest.approx(insertion + robot.module_lengths(q).sum())
    if insertion > 0:
        np.testing.assert_allclose(points[0], 0.0, atol=1e-15)  # starts at the trocar
        assert s[0] == 0.0
    else:
        assert s[0] == pytest.approx(insertion)


def test_batched_points_match_single_calls():
    robot = make_robot(3)
    q = random_q(robot, np.random.default_rng(5))
    sigma = np.array([0.0, 0.5, 1.7, 3.0])
    pts, jacs = robot.points_and_jacobians(q, sigma)
    for i, sg in enumerate(sigma):
        np.testing.assert_array_equal(pts[i], robot.point(q, sg))
        np.testing.assert_array_equal(jacs[i], robot.point_jacobian(q, sg))
    assert robot.point(q, sigma).shape == (4, 3)
    assert robot.point_jacobian(q, sigma).shape == (4, 3, robot.n_dof)


def test_bad_arguments_raise_named_input_errors():
    robot = make_robot(2)
    q = robot.initial_configuration()
    with pytest.raises(flexopt.InputError, match="q must have shape"):
        robot.point(q[:-1], 1.0)
    bad = q.copy()
    bad[4] = np.nan
    with pytest.raises(flexopt.InputError, match="q must be finite"):
        robot.point(bad, 1.0)
    with pytest.raises(flexopt.InputError, match="sigma must lie in"):
        robot.point(q, 2.5)
    with pytest.raises(flexopt.InputError, match="spacing"):
        robot.backbone(q, 0.0)


def test_fixed_points_match_point():
    robot = make_robot(3)
    q = random_q(robot, np.random.default_rng(8))
    sigma = (0.0, 0.3, 1.0, 1.5, 2.75, 3.0)
    np.testing.assert_allclose(robot.fixed_points(q, sigma), robot.point(q, np.array(sigma)), atol=1e-15)


def test_fixed_points_of_many_configurations_are_each_one_s():
    robot = make_robot(3)
    rng = np.random.default_rng(9)
    qs = np.stack([random_q(robot, rng) for _ in range(7)])
    sigma = (0.0, 0.3, 1.0, 2.75, 3.0)
    many = robot.fixed_points_of(qs, sigma)
    assert many.shape == (7, 5, 3)
    for q, points in zip(qs, many):
        np.testing.assert_allclose(points, robot.fixed_points(q, sigma), atol=1e-15)
    assert robot.fixed_points_of(qs[:0], sigma).shape == (0, 5, 3)
