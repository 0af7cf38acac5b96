"""Shared fixtures: the PUMA 560 symbolic model, its Pinocchio numeric twin, seeded states."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ospnn.symbolic import load_model

QZ = np.zeros(6)
QN = np.array([0.0, np.pi / 4, -np.pi, 0.0, np.pi / 4, 0.0])


@pytest.fixture(scope="session")
def puma():
    return load_model("puma560")


@pytest.fixture(scope="session")
def pin_numeric(puma):
    """Pinocchio's own numeric model and data (armature set identically)."""
    model = puma.description.pin_model
    return model, model.createData()


def random_states(puma, count: int, seed: int = 0, min_abs_q5: float = 0.0):
    """Seeded (q, dq, ddq, tau) samples with q uniform within the joint limits."""
    rng = np.random.default_rng(seed)
    lo, hi = puma.description.lower, puma.description.upper
    states = []
    while len(states) < count:
        q = rng.uniform(lo, hi)
        if abs(np.sin(q[4])) < min_abs_q5:
            continue
        states.append((q, rng.uniform(-2, 2, 6), rng.uniform(-5, 5, 6), rng.uniform(-30, 30, 6)))
    return states


def pin_frame_jacobians(model, data, q, dq, frame_id):
    """J and J̇ of a frame from Pinocchio's numeric algorithms (LOCAL_WORLD_ALIGNED)."""
    pin.computeJointJacobiansTimeVariation(model, data, q, dq)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    dJ = pin.getFrameJacobianTimeVariation(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    return J, dJ
