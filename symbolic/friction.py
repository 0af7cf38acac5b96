"""Joint friction, eq. (6) of the paper, as a CasADi expression.

    tau_f(dq) = tau_vis dq + [tau_cou + tau_sti exp(-tau_dec dq^2)] sgn(dq)     (per joint)

The Coulomb and stiction levels may differ for positive and negative motion (the PUMA 560's
published Tc+ / Tc-): with s = sgn(dq), level(s) = (c+ + c-)/2 s + (c+ - c-)/2 s^2, which is c+
for s = 1 and -c- for s = -1. sgn is tanh(dq / v_s) for a smoothing velocity v_s > 0 (so that a
fixed-step integrator does not chatter at velocity reversals) and the exact sign for v_s = 0.

:func:`signed_level` is the one definition of level(s): it serves the CasADi expression here
and the numpy evaluations of the reference loop and the property checks (it takes the math
library, like :func:`ospnn.symbolic.trajectory.circle`).

The generated loop takes the friction values at run time: :func:`friction_values` gives them
for a configuration and :func:`friction_expression` takes them as CasADi symbols
(:class:`FrictionSymbols`); only whether friction is on and whether sgn is exact is structure.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dataclasses import dataclass, replace

from ospnn.core.config import FrictionConfig
from ospnn.symbolic.description import FrictionParameters


def smooth_sign(v: ca.SX, smoothing_velocity: float) -> ca.SX:
    """sgn(v) (elementwise): tanh(v / smoothing_velocity), or the exact sign when it is 0."""
    if smoothing_velocity > 0:
        return ca.tanh(v / smoothing_velocity)
    return ca.sign(v)


def signed_level(pos, neg, s, lib=np):
    """Direction-dependent level (N m): (pos + neg)/2 s + (pos − neg)/2 s², per joint.

    The quadratic in s through 0 at s = 0, ``pos`` at s = 1 and −``neg`` at s = −1, so a
    smoothed sign gives a smooth level and the exact sign gives the measured levels.

    Parameters
    ----------
    pos, neg : array_like, shape (nv,), or casadi.SX, shape (nv, 1)
        Level for positive motion and magnitude of the level for negative motion (N m);
        symbols for the run-time form of generated code.
    s : numpy.ndarray, shape (..., nv), or casadi.SX, shape (nv, 1)
        sgn(dq), exact or smoothed, in [−1, 1].
    lib : module
        ``numpy`` (default) for float arrays, ``casadi`` for symbolic ``s``.

    Returns
    -------
    numpy.ndarray or casadi.SX
        The level, shaped like ``s``.
    """
    if not isinstance(pos, ca.SX):
        pos, neg = np.asarray(pos, dtype=float), np.asarray(neg, dtype=float)
        if lib is not np:  # numpy arrays times SX would broadcast into object arrays
            pos, neg = ca.DM(pos), ca.DM(neg)
    return (pos + neg) / 2 * s + (pos - neg) / 2 * s**2


@dataclass(frozen=True)
class FrictionSymbols:
    """The values of eq. (6) as CasADi expressions (run-time parameters of generated code).

    ``viscous``, ``coulomb_pos``, ``coulomb_neg``, ``stiction_pos``, ``stiction_neg``: (nv, 1)
    (N m s/rad, N m); ``decay`` (s²/rad²) scalar; ``sign_smoothing_velocity`` (rad/s) scalar,
    or ``None`` for the exact sign (a structural choice: no tanh in the expression).
    """

    viscous: ca.SX
    coulomb_pos: ca.SX
    coulomb_neg: ca.SX
    stiction_pos: ca.SX
    stiction_neg: ca.SX
    decay: ca.SX
    sign_smoothing_velocity: ca.SX | None


def friction_values(description_friction: FrictionParameters, cfg: FrictionConfig) -> FrictionParameters:
    """The friction of eq. (6) for ``cfg``: the drive data's viscous and Coulomb levels (from the
    URDF, in ``description_friction``) with ``cfg``'s stiction ratio, Stribeck velocity,
    smoothing and switch, as :func:`ospnn.symbolic.description.load_description` derives them."""
    return replace(
        description_friction,
        stiction_pos=cfg.stiction_ratio * description_friction.coulomb_pos,
        stiction_neg=cfg.stiction_ratio * description_friction.coulomb_neg,
        decay=1.0 / cfg.stribeck_velocity**2,
        sign_smoothing_velocity=cfg.sign_smoothing_velocity,
        enabled=cfg.enabled,
    )


def friction_expression(dq: ca.SX, p: FrictionParameters | FrictionSymbols) -> ca.SX:
    """tau_f(dq) (N m), shape (nv, 1), for joint velocities ``dq`` (rad/s).

    ``p`` holds numbers (:class:`FrictionParameters`, folded in as constants) or symbols
    (:class:`FrictionSymbols`, the run-time form: the same formula on parameter inputs).
    """
    if isinstance(p, FrictionSymbols):
        s = ca.sign(dq) if p.sign_smoothing_velocity is None else ca.tanh(dq / p.sign_smoothing_velocity)
        return (p.viscous * dq + signed_level(p.coulomb_pos, p.coulomb_neg, s, ca)
                + signed_level(p.stiction_pos, p.stiction_neg, s, ca) * ca.exp(-p.decay * dq**2))
    if not p.enabled:
        return ca.SX.zeros(dq.shape)
    s = smooth_sign(dq, p.sign_smoothing_velocity)
    stribeck = ca.exp(-p.decay * dq**2)
    return (
        ca.DM(p.viscous) * dq
        + signed_level(p.coulomb_pos, p.coulomb_neg, s, ca)
        + signed_level(p.stiction_pos, p.stiction_neg, s, ca) * stribeck
    )

