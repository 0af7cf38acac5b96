"""Analytic identities of the joint- and operational-space dynamics (eqs. 1-5, 7, 9)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from conftest import random_states


@pytest.fixture(scope="module")
def states(puma):
    # away from the wrist singularity so J is well conditioned
    return random_states(puma, 50, seed=2, min_abs_q5=0.2)


@pytest.fixture(scope="module")
def M_dot(puma):
    """Ṁ(q, dq) by automatic differentiation of the symbolic M along dq."""
    q, dq = ca.SX.sym("q", 6), ca.SX.sym("dq", 6)
    M = puma.functions["M"](q)
    return ca.Function("M_dot", [q, dq], [ca.reshape(ca.jtimes(ca.vec(M), q, dq), 6, 6)])


def _regular(puma, states):
    return [s for s in states if puma.jacobian_condition(s[0]) < 1e3]


def test_inertia_symmetric_positive_definite(puma, states):
    for q, *_ in states:
        M = puma.M(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


def test_m_dot_equals_c_plus_c_transpose(puma, M_dot, states):
    for q, dq, *_ in states:
        C = puma.C(q, dq)
        assert np.max(np.abs(np.array(M_dot(q, dq)) - (C + C.T))) < 1e-12


def test_operational_inertia_two_ways(puma, states):
    for q, *_ in _regular(puma, states):
        J, M = puma.J(q), puma.M(q)
        other = np.linalg.inv(J @ np.linalg.solve(M, J.T))
        Mx = puma.Mx(q)
        assert np.max(np.abs(Mx - other)) <= 1e-9 * np.max(np.abs(other))
        assert np.linalg.eigvalsh(Mx).min() > 0


def test_mx_dot_minus_two_bx_is_skew(puma, states):
    for q, dq, *_ in _regular(puma, states):
        N = puma.Mx_dot(q, dq) - 2 * puma.Bx(q, dq)
        scale = np.max(np.abs(N))
        assert np.max(np.abs(N + N.T)) / 2 <= 1e-9 * scale


def test_mx_dot_matches_finite_differences(puma, states):
    h = 1e-6
    for q, dq, *_ in _regular(puma, states)[:10]:
        numeric = (puma.Mx(q + h * dq) - puma.Mx(q - h * dq)) / (2 * h)
        assert np.max(np.abs(puma.Mx_dot(q, dq) - numeric)) <= 1e-5 * np.max(np.abs(numeric))


def test_operational_dynamics_reproduce_aba(puma, states):
    """Mx ẍ + Bx ẋ + gx + fx = F = J⁻ᵀ τ with ẍ = J q̈ + J̇ q̇ and q̈ from the plant (eq. 1)."""
    for q, dq, _, tau in _regular(puma, states):
        ddq = puma.forward_dynamics(q, dq, tau)
        J = puma.J(q)
        xdot = J @ dq
        xddot = J @ ddq + puma.Jdot(q, dq) @ dq
        F = np.linalg.solve(J.T, tau)
        lhs = puma.Mx(q) @ xddot + puma.Bx(q, dq) @ xdot + puma.gx(q) + puma.fx(q, dq)
        assert np.max(np.abs(lhs - F)) <= 1e-8 * max(1.0, np.max(np.abs(F)))


def test_gravity_and_friction_map_through_j_transpose(puma, states):
    for q, dq, *_ in _regular(puma, states)[:10]:
        J = puma.J(q)
        np.testing.assert_allclose(J.T @ puma.gx(q), puma.g(q), atol=1e-9)
        np.testing.assert_allclose(J.T @ puma.fx(q, dq), puma.tau_f(dq), atol=1e-9)


def test_pose_error_is_rotation_vector(puma):
    """log(R_d Rᵀ) of a known rotation about a known axis gives angle x axis."""
    q = np.array([0.1, 0.7, -2.9, 0.3, 0.8, -0.4])
    pose = puma.fk(q)
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    angle = 0.4
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    Rrel = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    p_des = pose[:3, 3] + [0.01, -0.02, 0.03]
    e = puma.pose_error(q, p_des, Rrel @ pose[:3, :3])
    np.testing.assert_allclose(e[:3], [0.01, -0.02, 0.03], atol=1e-12)
    np.testing.assert_allclose(e[3:], angle * axis, atol=1e-12)
    assert np.max(np.abs(puma.pose_error(q, pose[:3, 3], pose[:3, :3]))) < 1e-12


def test_orientation_error_rate_is_minus_omega(puma):
    """For constant R_d and e_o = 0, d e_o / dt = −ω (the angular rows of J q̇)."""
    q = np.array([0.1, 0.7, -2.9, 0.3, 0.8, -0.4])
    dq = np.array([0.3, -0.2, 0.1, 0.5, -0.4, 0.2])
    pose = puma.fk(q)
    h = 1e-6
    rate = (puma.pose_error(q + h * dq, pose[:3, 3], pose[:3, :3])
            - puma.pose_error(q - h * dq, pose[:3, 3], pose[:3, :3])) / (2 * h)
    np.testing.assert_allclose(rate, -puma.J(q) @ dq, atol=1e-8)
