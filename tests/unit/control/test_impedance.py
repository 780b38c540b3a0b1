"""The impedance law of seed 000 eq. 2, checked against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semgpbd.control.impedance import (damping_from_ratio, impedance_torque, impedance_wrench,
                                       null_space_torque, operational_mass, orientation_error,
                                       pose_error, quat_conjugate, quat_multiply)

IDENTITY = (0.0, 0.0, 0.0, 1.0)


def about(axis, angle):
    """Quaternion (x, y, z, w) of a rotation by ``angle`` about the unit ``axis``."""
    a = np.asarray(axis, dtype=float)
    return (*(a * math.sin(angle / 2)), math.cos(angle / 2))


def test_zero_error_when_orientations_agree():
    np.testing.assert_array_equal(orientation_error(IDENTITY, IDENTITY), [0.0, 0.0, 0.0])
    q = about((0.6, 0.0, 0.8), 1.1)
    np.testing.assert_allclose(orientation_error(q, q), [0, 0, 0], atol=1e-12)


def test_quarter_turn_about_z_is_pi_over_2_about_z():
    err = orientation_error(about((0, 0, 1), math.pi / 2), IDENTITY)
    np.testing.assert_allclose(err, [0.0, 0.0, math.pi / 2], atol=1e-12)
    # the other way round: the actual orientation is ahead, the error points back
    np.testing.assert_allclose(orientation_error(IDENTITY, about((0, 0, 1), math.pi / 2)),
                               [0.0, 0.0, -math.pi / 2], atol=1e-12)


def test_double_cover_q_and_minus_q_give_the_same_error():
    qd = about((1, 0, 0), 0.3)
    minus = tuple(-v for v in qd)
    np.testing.assert_allclose(orientation_error(minus, IDENTITY), [0.3, 0, 0], atol=1e-12)
    np.testing.assert_allclose(orientation_error(qd, tuple(-v for v in IDENTITY)), [0.3, 0, 0], atol=1e-12)
    # the same rotation written with opposite signs is no error at all
    np.testing.assert_allclose(orientation_error(minus, qd), [0, 0, 0], atol=1e-12)


def test_error_takes_the_short_way_round():
    # 190° about x one way is 170° the other way
    err = orientation_error(about((1, 0, 0), math.radians(190)), IDENTITY)
    np.testing.assert_allclose(err, [-math.radians(170), 0, 0], atol=1e-9)
    err = orientation_error(about((1, 0, 0), math.radians(170)), IDENTITY)
    np.testing.assert_allclose(err, [math.radians(170), 0, 0], atol=1e-9)


def test_error_is_expressed_in_the_base_frame():
    # desired = a 90° base-frame turn about z applied on top of a tilted actual orientation
    qa = about((0, 1, 0), 0.5)
    qd = quat_multiply(about((0, 0, 1), math.pi / 2), qa)
    np.testing.assert_allclose(orientation_error(qd, qa), [0, 0, math.pi / 2], atol=1e-12)


def test_unnormalised_quaternions_are_normalised_and_bad_ones_refused():
    np.testing.assert_allclose(orientation_error([0, 0, 2 * math.sin(0.1), 2 * math.cos(0.1)], [0, 0, 0, 3]),
                               [0, 0, 0.2], atol=1e-12)
    with pytest.raises(ValueError, match="quaternion"):
        orientation_error([0, 0, 0, 0], IDENTITY)
    with pytest.raises(ValueError, match="quaternion"):
        orientation_error([0, 0, math.nan, 1], IDENTITY)
    with pytest.raises(ValueError, match="quaternion"):
        orientation_error([0, 0, 1], IDENTITY)


def test_quaternion_product_and_conjugate():
    qz = about((0, 0, 1), math.pi / 2)
    np.testing.assert_allclose(quat_multiply(qz, qz), about((0, 0, 1), math.pi), atol=1e-12)
    np.testing.assert_allclose(quat_multiply(qz, quat_conjugate(qz)), IDENTITY, atol=1e-12)


def test_pose_error_stacks_position_and_orientation():
    e = pose_error([0.5, 0.1, 0.3], about((0, 1, 0), 0.2), [0.4, 0.1, 0.35], IDENTITY)
    np.testing.assert_allclose(e, [0.1, 0.0, -0.05, 0.0, 0.2, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        pose_error([0, 0], IDENTITY, [0, 0, 0], IDENTITY)


def test_wrench_is_k_e_minus_d_xdot():
    k = [100.0, 200.0, 300.0, 10.0, 20.0, 30.0]
    d = [10.0, 10.0, 10.0, 1.0, 1.0, 1.0]
    e = [0.01, -0.02, 0.0, 0.1, 0.0, -0.1]
    xdot = [0.1, 0.0, -0.2, 0.0, 1.0, 0.0]
    np.testing.assert_allclose(impedance_wrench(e, xdot, k, d), [0.0, -4.0, 2.0, 1.0, -1.0, -3.0])


def test_torque_is_jacobian_transpose_wrench_plus_gravity():
    # a 2-joint toy: J maps joint 1 to x and rotation about z, joint 2 to y
    J = np.zeros((6, 2))
    J[0, 0], J[5, 0], J[1, 1] = 0.5, 1.0, 0.3
    g = [1.5, -2.0]
    k = [1000.0] * 3 + [50.0] * 3
    d = [20.0] * 3 + [1.0] * 3
    e = [0.002, 0.01, 0.0, 0.0, 0.0, 0.1]
    xdot = [0.05, 0.0, 0.0, 0.0, 0.0, 0.2]
    # F = [2 - 1, 10, 0, 0, 0, 5 - 0.2] = [1, 10, 0, 0, 0, 4.8]; tau = [0.5*1 + 4.8, 0.3*10] + g
    np.testing.assert_allclose(impedance_torque(J, g, e, xdot, k, d), [5.3 + 1.5, 3.0 - 2.0])
    with pytest.raises(ValueError, match="Jacobian"):
        impedance_torque(np.zeros((5, 2)), g, e, xdot, k, d)


def test_kinesthetic_gains_leave_only_gravity():
    J = np.arange(42.0).reshape(6, 7)
    g = np.linspace(-3, 3, 7)
    tau = impedance_torque(J, g, np.ones(6), np.ones(6), np.zeros(6), np.zeros(6))
    np.testing.assert_array_equal(tau, g)


def test_operational_mass_and_damping_ratio():
    lam = operational_mass(np.eye(6), np.diag([2.0, 2.0, 2.0, 0.5, 0.5, 0.5]))
    np.testing.assert_allclose(lam, np.diag([2.0, 2.0, 2.0, 0.5, 0.5, 0.5]), atol=1e-12)
    # d = 2 ζ sqrt(k Λ): k = 800, Λ = 2, ζ = 0.5 → 40; k = 200, Λ = 0.5 → 10
    d = damping_from_ratio([800.0] * 3 + [200.0] * 3, lam, 0.5)
    np.testing.assert_allclose(d, [40.0] * 3 + [10.0] * 3)
    np.testing.assert_array_equal(damping_from_ratio(np.zeros(6), lam, 1.0), np.zeros(6))
    with pytest.raises(ValueError, match="zeta"):
        damping_from_ratio(np.ones(6), lam, -1.0)


def test_null_space_torque_exerts_no_tcp_wrench():
    J = np.hstack([np.eye(6), np.zeros((6, 1))])  # joint 7 does not move the TCP
    np.testing.assert_allclose(null_space_torque(J, np.arange(1.0, 8.0)), [0, 0, 0, 0, 0, 0, 7.0], atol=1e-5)
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 7))
    t = null_space_torque(J, rng.normal(size=7))
    # J⁺ᵀ τ = (J Jᵀ)⁻¹ J τ = 0: no static wrench at the TCP
    np.testing.assert_allclose(np.linalg.solve(J @ J.T, J @ t), np.zeros(6), atol=1e-5)
    P = null_space_torque(J, np.eye(7))
    np.testing.assert_allclose(P @ P, P, atol=1e-5)  # a projector
