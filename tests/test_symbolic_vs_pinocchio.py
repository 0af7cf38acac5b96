"""Every symbolic Function, evaluated numerically, equals Pinocchio's own numeric result."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import pin_frame_jacobians, random_states

TOL = 1e-10


def _close(a, b, scale=1.0):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    err = np.max(np.abs(a - b)) / max(1.0, scale)
    assert err <= TOL, f"max error {err:.3g}"


@pytest.fixture(scope="module")
def states(puma):
    return random_states(puma, 100, seed=1)


def test_inertia_gravity_coriolis(puma, pin_numeric, states):
    model, data = pin_numeric
    for q, dq, _, _ in states:
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        _close(puma.M(q), M)
        _close(puma.g(q), pin.computeGeneralizedGravity(model, data, q), 40)
        _close(puma.C(q, dq), pin.computeCoriolisMatrix(model, data, q, dq))


def test_rnea_and_aba(puma, pin_numeric, states):
    model, data = pin_numeric
    for q, dq, ddq, tau in states:
        _close(puma.rnea(q, dq, ddq), pin.rnea(model, data, q, dq, ddq), 100)
        _close(puma.aba(q, dq, tau), pin.aba(model, data, q, dq, tau), 100)


def test_forward_dynamics_adds_friction(puma, pin_numeric, states):
    model, data = pin_numeric
    for q, dq, _, tau in states[:20]:
        expected = pin.aba(model, data, q, dq, tau - puma.tau_f(dq))
        _close(puma.forward_dynamics(q, dq, tau), expected, 100)


def test_kinematics(puma, pin_numeric, states):
    model, data = pin_numeric
    fid = puma.description.frame_id
    for q, dq, _, _ in states:
        pin.framesForwardKinematics(model, data, q)
        _close(puma.fk(q), data.oMf[fid].homogeneous)
        J, dJ = pin_frame_jacobians(model, data, q, dq, fid)
        _close(puma.J(q), J)
        _close(puma.Jdot(q, dq), dJ)


def test_jdot_is_the_time_derivative_of_j(puma, states):
    """Pinocchio's J̇ (LOCAL_WORLD_ALIGNED) equals dJ/dt along dq (central differences)."""
    h = 1e-6
    for q, dq, _, _ in states[:20]:
        numeric = (puma.J(q + h * dq) - puma.J(q - h * dq)) / (2 * h)
        assert np.max(np.abs(puma.Jdot(q, dq) - numeric)) < 1e-7
