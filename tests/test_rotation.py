"""The rotation vector log(R) of the pose error, at every angle including within 1e-9 of π.

References: the rotation vector θ·axis the matrix was built from (Pinocchio's exp3), Pinocchio's
log3, and exp3 of the result reproducing R. At θ = π exactly the vector is defined only up to
sign, and both signs are accepted there.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pinocchio as pin
from hypothesis import example, given, settings
from hypothesis import strategies as st

from ospnn.symbolic.operational import rotation_log

_R = ca.SX.sym("R", 3, 3)
LOG = ca.Function("rotation_log", [_R], [rotation_log(_R)])

QN = np.array([0.1, 0.7, -2.9, 0.3, 0.8, -0.4])

axes = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-3)
angles = st.one_of(
    st.floats(0.0, math.pi),
    st.sampled_from([1e-6, 1e-9, 1e-12, 0.0]).map(lambda d: math.pi - d),   # at and next to π
    st.floats(1e-6, 1e-3).map(lambda d: math.pi - d),
    st.floats(0.0, 1e-6),                                                   # next to 0
)


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def check_rotation_vector(v: np.ndarray, R: np.ndarray, theta: float, axis: np.ndarray) -> None:
    truth = theta * axis
    # exactly at π (or so close that R cannot tell) the sign is arbitrary
    ambiguous = math.pi - theta < 1e-12
    def dist(a, b):
        return min(np.linalg.norm(a - b), np.linalg.norm(a + b)) if ambiguous else np.linalg.norm(a - b)

    assert dist(v, truth) < 1e-12, (theta, v, truth)
    # pin.log3 itself errs by up to ~1e-10 a few mrad from π
    assert dist(v, pin.log3(R)) < 1e-9, (theta, v, pin.log3(R))
    np.testing.assert_allclose(pin.exp3(v), R, rtol=0, atol=1e-12)
    assert np.linalg.norm(v) <= math.pi + 1e-15


@settings(max_examples=300, deadline=None)
@given(axis=axes, theta=angles)
@example(axis=[1.0, 0.0, 0.0], theta=math.pi)          # R = diag(1, -1, -1): w = 0 exactly
@example(axis=[0.0, 0.0, 1.0], theta=math.pi - 1e-9)
@example(axis=[1.0, 1.0, 1.0], theta=math.pi - 1e-6)
@example(axis=[0.3, -0.2, 0.9], theta=math.pi / 2)      # the switch between the two formulas
@example(axis=[0.3, -0.2, 0.9], theta=0.0)
def test_rotation_log_matches_pinocchio_at_every_angle(axis, theta):
    a = unit(axis)
    R = pin.exp3(theta * a)
    check_rotation_vector(np.array(LOG(R)).ravel(), R, theta, a)


@settings(max_examples=20, deadline=None)
@given(axis=axes, theta=angles)
def test_pose_error_orientation_near_pi_through_the_model(puma, axis, theta):
    """The model's pose_error Function: e_o = log(R_d Rᵀ) for R_d = exp3(θ a) R."""
    a = unit(axis)
    pose = puma.fk(QN)
    R_rel = pin.exp3(theta * a)
    R_des = R_rel @ pose[:3, :3]
    e = puma.pose_error(QN, pose[:3, 3], R_des)
    assert np.max(np.abs(e[:3])) < 1e-15
    # R_des Rᵀ is R_rel up to the rounding of the two products
    R_back = R_des @ pose[:3, :3].T
    ambiguous = math.pi - theta < 1e-12
    truth = theta * a
    err = min(np.linalg.norm(e[3:] - truth), np.linalg.norm(e[3:] + truth)) if ambiguous else np.linalg.norm(e[3:] - truth)
    assert err < 1e-12
    np.testing.assert_allclose(pin.exp3(e[3:]), R_back, rtol=0, atol=1e-12)


def test_small_angle_branch_is_the_unchanged_formula():
    """Below π/2 the result is exactly (θ / sinθ) w, the formula the simulations always used."""
    rng = np.random.default_rng(4)
    for _ in range(200):
        a = unit(rng.normal(size=3))
        theta = rng.uniform(0, math.pi / 2) * rng.choice([1.0, 1e-4, 1e-10])
        R = pin.exp3(theta * a)
        w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
        s = np.linalg.norm(w)
        th = math.atan2(s, (np.trace(R) - 1) / 2)
        ratio = 1 + th**2 / 6 if s < 1e-9 else th / s
        np.testing.assert_allclose(np.array(LOG(R)).ravel(), ratio * w, rtol=1e-15, atol=1e-300)
