"""Joint friction, eq. (6) of the paper, as a CasADi expression.

    tau_f(dq) = tau_vis dq + [tau_cou + tau_sti exp(-tau_dec dq^2)] sgn(dq)     (per joint)

The Coulomb and stiction levels may differ for positive and negative motion (the PUMA 560's
published Tc+ / Tc-): with s = sgn(dq), level(s) = (c+ + c-)/2 s + (c+ - c-)/2 s^2, which is c+
for s = 1 and -c- for s = -1. sgn is tanh(dq / v_s) for a smoothing velocity v_s > 0 (so that a
fixed-step integrator does not chatter at velocity reversals) and the exact sign for v_s = 0.
"""

from __future__ import annotations

import casadi as ca

from ospnn.symbolic.description import FrictionParameters


def smooth_sign(v: ca.SX, smoothing_velocity: float) -> ca.SX:
    """sgn(v) (elementwise): tanh(v / smoothing_velocity), or the exact sign when it is 0."""
    if smoothing_velocity > 0:
        return ca.tanh(v / smoothing_velocity)
    return ca.sign(v)


def friction_expression(dq: ca.SX, p: FrictionParameters) -> ca.SX:
    """tau_f(dq) (N m), shape (nv, 1), for joint velocities ``dq`` (rad/s)."""
    if not p.enabled:
        return ca.SX.zeros(dq.shape)
    s = smooth_sign(dq, p.sign_smoothing_velocity)
    stribeck = ca.exp(-p.decay * dq**2)

    def signed_level(pos, neg):
        return ca.DM((pos + neg) / 2) * s + ca.DM((pos - neg) / 2) * s**2

    return (
        ca.DM(p.viscous) * dq
        + signed_level(p.coulomb_pos, p.coulomb_neg)
        + signed_level(p.stiction_pos, p.stiction_neg) * stribeck
    )
