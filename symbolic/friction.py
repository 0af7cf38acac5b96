"""Joint friction, eq. (6) of the paper, as a CasADi expression.

    tau_f(dq) = tau_vis dq + [tau_cou + tau_sti exp(-tau_dec dq^2)] sgn(dq)     (per joint)

The Coulomb and stiction levels may differ for positive and negative motion (the PUMA 560's
published Tc+ / Tc-): with s = sgn(dq), level(s) = (c+ + c-)/2 s + (c+ - c-)/2 s^2, which is c+
for s = 1 and -c- for s = -1. sgn is tanh(dq / v_s) for a smoothing velocity v_s > 0 (so that a
fixed-step integrator does not chatter at velocity reversals) and the exact sign for v_s = 0.

:func:`signed_level` is the one definition of level(s): it serves the CasADi expression here
and the numpy evaluations of the reference loop and the property checks (it takes the math
library, like :func:`ospnn.symbolic.trajectory.circle`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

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
    pos, neg : array_like, shape (nv,)
        Level for positive motion and magnitude of the level for negative motion (N m).
    s : numpy.ndarray, shape (..., nv), or casadi.SX, shape (nv, 1)
        sgn(dq), exact or smoothed, in [−1, 1].
    lib : module
        ``numpy`` (default) for float arrays, ``casadi`` for symbolic ``s``.

    Returns
    -------
    numpy.ndarray or casadi.SX
        The level, shaped like ``s``.
    """
    half_sum = (np.asarray(pos, dtype=float) + np.asarray(neg, dtype=float)) / 2
    half_diff = (np.asarray(pos, dtype=float) - np.asarray(neg, dtype=float)) / 2
    if lib is not np:  # numpy arrays times SX would broadcast into object arrays
        half_sum, half_diff = ca.DM(half_sum), ca.DM(half_diff)
    return half_sum * s + half_diff * s**2


def friction_expression(dq: ca.SX, p: FrictionParameters) -> ca.SX:
    """tau_f(dq) (N m), shape (nv, 1), for joint velocities ``dq`` (rad/s)."""
    if not p.enabled:
        return ca.SX.zeros(dq.shape)
    s = smooth_sign(dq, p.sign_smoothing_velocity)
    stribeck = ca.exp(-p.decay * dq**2)
    return (
        ca.DM(p.viscous) * dq
        + signed_level(p.coulomb_pos, p.coulomb_neg, s, ca)
        + signed_level(p.stiction_pos, p.stiction_neg, s, ca) * stribeck
    )
