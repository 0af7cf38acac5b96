"""The symbolic model against Pinocchio's own numerics: every term at seeded random states.

:func:`crosscheck` evaluates M, C, g, rnea, aba, the frame pose, J, J̇ and the operational Mx, gx
of the :class:`~ospnn.symbolic.model.SymbolicModel` and of Pinocchio's algorithms on the same
numeric model, and returns a :class:`CrossCheck`: per term the largest absolute and relative
error (the report's Table 1.1).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ospnn.core.results import Result


@dataclass(frozen=True)
class QuantityCheck(Result):
    """One symbolic term against Pinocchio."""

    meaning: str
    """What the term is, with Pinocchio's algorithm and the units."""
    states_used: int
    """States compared (the operational terms: those with cond(J) within the model's limit)."""
    max_abs_error: float
    """Largest |ours − Pinocchio's| over the states and entries (the term's units)."""
    max_abs_reference: float
    """Largest |Pinocchio's| (the term's units)."""
    max_rel_error: float
    """max_abs_error / max_abs_reference (dimensionless; 0 when the reference is 0)."""


@dataclass(frozen=True)
class CrossCheck(Result):
    """Every term of :data:`CROSSCHECK_QUANTITIES` against Pinocchio at seeded states."""

    states: int
    """Random states drawn."""
    seed: int
    """Their seed."""
    quantities: Mapping[str, QuantityCheck]
    """Per term (``"M"``, ``"C"``, ..., ``"gx"``)."""

    def worst(self) -> tuple[str, QuantityCheck]:
        """The term with the largest relative error."""
        return max(self.quantities.items(), key=lambda kv: kv[1].max_rel_error)


CROSSCHECK_QUANTITIES = {
    "M": "joint-space inertia (crba, symmetrised), kg m²",
    "C": "Coriolis matrix (computeCoriolisMatrix), kg m²/s",
    "g": "gravity torque (computeGeneralizedGravity), N m",
    "rnea": "inverse dynamics (rnea), N m",
    "aba": "forward dynamics (aba), rad/s²",
    "fk": "end-effector pose (framesForwardKinematics), m",
    "J": "frame Jacobian, LOCAL_WORLD_ALIGNED, m, –",
    "Jdot": "its time variation, 1/s",
    "Mx": "operational inertia J⁻ᵀ M J⁻¹, kg (m²)",
    "gx": "operational gravity J⁻ᵀ g, N (m)",
}
"""The quantities compared with Pinocchio's numerics: name -> what it is (Pinocchio's function), unit."""


def crosscheck(model, count: int = 50, seed: int = 0) -> CrossCheck:
    """Max abs and relative errors of the symbolic Functions against Pinocchio's numerics.

    States are seeded uniform: q within the joint limits, q̇ in ±2 rad/s, q̈ in ±5 rad/s², τ in
    ±30 N m. The operational terms use only the states where cond(J) is within the model's limit.
    """
    import pinocchio as pin

    pm = model.description.pin_model
    data = pm.createData()
    fid = model.description.frame_id
    rng = np.random.default_rng(seed)
    lo, hi = model.description.lower, model.description.upper
    err = {k: 0.0 for k in CROSSCHECK_QUANTITIES}
    ref = {k: 0.0 for k in CROSSCHECK_QUANTITIES}
    used = {k: 0 for k in CROSSCHECK_QUANTITIES}

    def record(name, ours, theirs):
        ours, theirs = np.asarray(ours, float), np.asarray(theirs, float)
        err[name] = max(err[name], float(np.max(np.abs(ours - theirs))))
        ref[name] = max(ref[name], float(np.max(np.abs(theirs))))
        used[name] += 1

    for _ in range(count):
        q = rng.uniform(lo, hi)
        dq = rng.uniform(-2, 2, model.nv)
        ddq = rng.uniform(-5, 5, model.nv)
        tau = rng.uniform(-30, 30, model.nv)
        M = pin.crba(pm, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        record("M", model.M(q), M)
        record("C", model.C(q, dq), pin.computeCoriolisMatrix(pm, data, q, dq))
        g = pin.computeGeneralizedGravity(pm, data, q)
        record("g", model.g(q), g)
        record("rnea", model.rnea(q, dq, ddq), pin.rnea(pm, data, q, dq, ddq))
        record("aba", model.aba(q, dq, tau), pin.aba(pm, data, q, dq, tau))
        pin.framesForwardKinematics(pm, data, q)
        record("fk", model.fk(q), data.oMf[fid].homogeneous)
        pin.computeJointJacobiansTimeVariation(pm, data, q, dq)
        pin.computeJointJacobians(pm, data, q)
        pin.updateFramePlacements(pm, data)
        J = pin.getFrameJacobian(pm, data, fid, pin.LOCAL_WORLD_ALIGNED)
        record("J", model.J(q), J)
        record("Jdot", model.Jdot(q, dq), pin.getFrameJacobianTimeVariation(pm, data, fid, pin.LOCAL_WORLD_ALIGNED))
        Jt = J[: model.description.task_dim]  # the task's rows
        if np.linalg.cond(Jt) <= model.max_jacobian_condition:
            # Khatib's forms, which are J⁻ᵀ M J⁻¹ and J⁻ᵀ g for a square J
            Mx = np.linalg.inv(Jt @ np.linalg.solve(M, Jt.T))
            record("Mx", model.Mx(q), Mx)
            record("gx", model.gx(q), Mx @ Jt @ np.linalg.solve(M, g))
    return CrossCheck(states=count, seed=seed, quantities={
        k: QuantityCheck(meaning=CROSSCHECK_QUANTITIES[k], states_used=used[k], max_abs_error=err[k],
                         max_abs_reference=ref[k], max_rel_error=err[k] / ref[k] if ref[k] > 0 else 0.0)
        for k in CROSSCHECK_QUANTITIES})


