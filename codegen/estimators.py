"""Velocity estimators for the encoder-only robot of section 4.2, as CasADi Functions.

Every estimator has the signature the compiled loop drives::

    est(q_meas, dq_true, tau, s) -> (q_hat, dq_hat, s_next)

q_meas: quantised (and possibly noisy) joint positions sampled now (rad); dq_true: the true
joint velocity, used only by ``ideal``; tau: the torque applied over the period that just
ended (N m); s: the estimator's state. Designs use python-control: the Butterworth filter is
discretised with ``c2d`` (Tustin, prewarped at the cut-off), the Kalman gain comes from
``dlqe``, the model-based observer's gain from ``acker``. Each design also returns its error-dynamics poles so that the
configuration can be refused when they are not inside the unit circle.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ospnn.core.config import ConfigError, SensingConfig
from ospnn.symbolic.model import SymbolicModel


@dataclass(frozen=True)
class EstimatorFunction:
    name: str
    function: ca.Function
    s0: np.ndarray
    poles: np.ndarray
    """Discrete poles of the estimator (filter or error dynamics), per joint design."""


def _signature(n, ns):
    return ca.SX.sym("q_meas", n), ca.SX.sym("dq_true", n), ca.SX.sym("tau", n), ca.SX.sym("s", ns)


def _function(q_meas, dq_true, tau, s, q_hat, dq_hat, s_next) -> ca.Function:
    return ca.Function("est", [q_meas, dq_true, tau, s], [q_hat, dq_hat, s_next],
                       ["q_meas", "dq_true", "tau", "s"], ["q_hat", "dq_hat", "s_next"])


def analog_butterworth(order: int, wc: float):
    """Continuous Butterworth low-pass of the given order, -3 dB at ``wc`` (rad/s), unit DC gain.

    The poles are wc exp(jπ(2k + order − 1) / (2 order)), k = 1..order, the left half of the
    circle of radius wc. Realised as the normalised prototype (wc = 1) in controllable
    canonical form with time scaled by wc (A, B multiplied by wc), which keeps the matrix
    entries of order wc instead of wc**order.

    Parameters
    ----------
    order : int
        Filter order, at least 1.
    wc : float
        Cut-off angular frequency (rad/s), positive and finite.

    Returns
    -------
    control.StateSpace
        Continuous-time, one input, one output, ``order`` states.
    """
    import control  # imported where needed: python-control takes a second to import

    if isinstance(order, bool) or int(order) != order or order < 1:
        raise ValueError(f"Butterworth order must be a positive integer, got {order!r}")
    if not (np.isfinite(wc) and wc > 0):
        raise ValueError(f"Butterworth cut-off must be a positive finite angular frequency, got {wc!r} rad/s")
    order = int(order)
    k = np.arange(1, order + 1)
    den = np.real(np.poly(np.exp(1j * np.pi * (2 * k + order - 1) / (2 * order))))  # monic, wc = 1
    A = np.zeros((order, order))
    A[:-1, 1:] = np.eye(order - 1)
    A[-1, :] = -den[:0:-1]
    B = np.zeros((order, 1))
    B[-1, 0] = 1.0
    C = np.zeros((1, order))
    C[0, 0] = den[-1]  # numerator = the constant term: unit DC gain
    return control.ss(wc * A, wc * B, C, np.zeros((1, 1)))


def butterworth_lowpass(order: int, cutoff_hz: float, period: float):
    """Discrete Butterworth low-pass, -3 dB exactly at ``cutoff_hz``, unit DC gain.

    :func:`analog_butterworth` discretised by Tustin's method prewarped at the cut-off
    (python-control ``c2d(..., "tustin", prewarp_frequency=wc)``): the bilinear map then sends
    z = exp(j wc T) to s = j wc, so the discrete filter's gain at the cut-off is the analog
    one, 1/√2; without prewarping the realised cut-off would be (2/T) atan(wc T / 2), 11 % low
    at 200 Hz and 28 % low at 400 Hz for T = 1 ms.

    Parameters
    ----------
    order : int
        Filter order, at least 1.
    cutoff_hz : float
        -3 dB frequency (Hz), below the Nyquist frequency 1 / (2 period).
    period : float
        Sampling period T (s).

    Returns
    -------
    control.StateSpace
        Discrete-time (dt = period), one input, one output, ``order`` states.
    """
    import control

    if not (np.isfinite(period) and period > 0):
        raise ValueError(f"Butterworth sampling period must be positive and finite, got {period!r} s")
    if not (np.isfinite(cutoff_hz) and 0 < cutoff_hz < 0.5 / period):
        raise ValueError(f"Butterworth cut-off {cutoff_hz!r} Hz must be positive and below the Nyquist "
                         f"frequency {0.5 / period:g} Hz of the period {period!r} s")
    wc = 2 * np.pi * cutoff_hz
    return control.c2d(analog_butterworth(order, wc), period, method="tustin", prewarp_frequency=wc)


def quantisation_resolution(model: SymbolicModel, cfg: SensingConfig) -> np.ndarray:
    """Joint position resolution (rad), shape (n,); zeros when quantisation is off."""
    if not cfg.quantise:
        return np.zeros(model.nv)
    if cfg.resolution:
        return np.asarray(cfg.resolution, dtype=float)
    return 2 * np.pi / (cfg.encoder_counts * np.abs(model.description.gear_ratio))


def ideal(model: SymbolicModel) -> EstimatorFunction:
    n = model.nv
    q_meas, dq_true, tau, s = _signature(n, 1)
    return EstimatorFunction("ideal", _function(q_meas, dq_true, tau, s, q_meas, dq_true, s), np.zeros(1), np.zeros(0))


def diff_lpf(model: SymbolicModel, cfg: SensingConfig, period: float, q0) -> EstimatorFunction:
    """Backward difference (q_k − q_{k−1}) / T through the Butterworth filter, per joint.

    State: [q_{k−1} (n), filter states (n x order)]; starts at rest at q0.
    """
    n = model.nv
    sys = butterworth_lowpass(cfg.lpf_order, cfg.lpf_cutoff_hz, period)
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    m = A.shape[0]
    q_meas, dq_true, tau, s = _signature(n, n + n * m)
    q_prev = s[:n]
    x = ca.reshape(s[n:], m, n)  # column j: filter state of joint j
    u = (q_meas - q_prev) / period
    x_next = ca.DM(A) @ x + ca.DM(B) @ u.T
    y = (ca.DM(C) @ x + ca.DM(D) @ u.T).T
    s0 = np.concatenate([np.asarray(q0, dtype=float), np.zeros(n * m)])
    f = _function(q_meas, dq_true, tau, s, q_meas, y, ca.vertcat(q_meas, ca.vec(x_next)))
    return EstimatorFunction("diff-lpf", f, s0, np.linalg.eigvals(A))


def kalman_gain(period: float, jerk_std: float, meas_var: float):
    """Current-estimate gain M (3,) and predictor error poles of the constant-acceleration model."""
    import control

    T = period
    A = np.array([[1, T, T**2 / 2], [0, 1, T], [0, 0, 1]])
    G = np.array([[T**3 / 6], [T**2 / 2], [T]])
    C = np.array([[1.0, 0.0, 0.0]])
    _, P, poles = control.dlqe(A, G, C, np.array([[jerk_std**2]]), np.array([[meas_var]]))
    P = np.asarray(P)
    M = (P @ C.T / (C @ P @ C.T + meas_var)).ravel()
    return A, M, np.asarray(poles)


def kalman(model: SymbolicModel, cfg: SensingConfig, period: float, q0, resolution) -> EstimatorFunction:
    """Steady-state Kalman filter per joint on x = (q, q̇, q̈) with white jerk, model-free.

    Measurement variance: quantisation res²/12 plus noise_std²; the gain is recomputed per
    joint because the resolutions differ. State: x̂_{k−1|k−1} for every joint (3n).
    """
    n = model.nv
    q_meas, dq_true, tau, s = _signature(n, 3 * n)
    est_q, est_v, s_next, poles = [], [], [], []
    for j in range(n):
        var = max(resolution[j] ** 2 / 12 + cfg.noise_std**2, 1e-14)
        A, M, pj = kalman_gain(period, cfg.kalman_jerk_std, var)
        poles.append(pj)
        x_prior = ca.DM(A) @ s[3 * j:3 * j + 3]
        x_post = x_prior + ca.DM(M) * (q_meas[j] - x_prior[0])
        est_q.append(x_post[0])
        est_v.append(x_post[1])
        s_next.append(x_post)
    s0 = np.zeros(3 * n)
    s0[0::3] = q0
    f = _function(q_meas, dq_true, tau, s, ca.vertcat(*est_q), ca.vertcat(*est_v), ca.vertcat(*s_next))
    return EstimatorFunction("kalman", f, s0, np.concatenate(poles))


def observer_gain(period: float, poles) -> np.ndarray:
    """Gain L (3,) placing the error poles of the current-estimate observer of
    x = (q, q̇, d) with q̈ = a_model + d and d a constant acceleration disturbance.

    The error dynamics are e⁺ = (A − L C A) e, i.e. the dual of state feedback on
    (Aᵀ, (C A)ᵀ). With one measurement the gain is unique, so Ackermann's formula
    (python-control ``acker``) gives it and, unlike ``place``, accepts repeated poles.

    Parameters
    ----------
    period : float
        Sampling period T (s).
    poles : array_like, shape (3,)
        Requested discrete error poles (real, or complex-conjugate pairs).

    Returns
    -------
    numpy.ndarray, shape (3,)
        L = (L_q, L_v, L_d): corrections of q̂ (1), q̇̂ (1/s), d̂ (1/s²) per unit innovation (rad).
    """
    import control

    poles = np.asarray(poles)
    if poles.shape != (3,):
        raise ValueError(f"observer poles must be 3 values, got shape {poles.shape}: {poles!r}")
    A, C = _disturbance_model(period)
    return np.real(np.asarray(control.acker(A.T, (C @ A).T, poles))).ravel()


def _disturbance_model(period: float):
    T = period
    return np.array([[1.0, T, T**2 / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]])


def model_observer(model: SymbolicModel, cfg: SensingConfig, period: float, q0) -> EstimatorFunction:
    """Observer using the applied torque through the nominal rigid-body model (aba, no friction),
    with a disturbance state per joint for what the model lacks (friction, model error).

    Prediction: a = aba(q̂, q̇̂, τ) + d̂, q⁻ = q̂ + T q̇̂ + T²/2 a, q̇⁻ = q̇̂ + T a, d⁻ = d̂;
    correction with the innovation q_meas − q⁻ and a gain (python-control ``acker``) putting
    the three error poles of each joint at the configured places (the bandwidth form: a triple
    pole at z = exp(−2π f T)). The nominal model is used
    rather than the NN's learned one: it lives in joint space where the encoders are and keeps
    the observer independent of the controller under test; the disturbance state removes the
    bias the unmodelled friction would otherwise cause.
    """
    n = model.nv
    if cfg.observer_poles:
        poles = np.asarray(cfg.observer_poles, dtype=float)
    else:
        poles = np.full(3, np.exp(-2 * np.pi * cfg.observer_bandwidth_hz * period))  # triple pole
    L = observer_gain(period, poles)
    A, C = _disturbance_model(period)
    err_poles = np.linalg.eigvals(A - np.outer(L, C @ A))
    if np.any(np.abs(err_poles) >= 1):
        raise ConfigError(f"sensing.observer_poles give unstable error dynamics: poles {err_poles}")
    q_meas, dq_true, tau, s = _signature(n, 3 * n)
    q_hat, dq_hat, d_hat = s[:n], s[n:2 * n], s[2 * n:]
    acc = model.functions["aba"](q_hat, dq_hat, tau) + d_hat
    q_pred = q_hat + period * dq_hat + period**2 / 2 * acc
    dq_pred = dq_hat + period * acc
    innovation = q_meas - q_pred
    q_new = q_pred + L[0] * innovation
    dq_new = dq_pred + L[1] * innovation
    d_new = d_hat + L[2] * innovation
    s0 = np.concatenate([np.asarray(q0, dtype=float), np.zeros(2 * n)])
    f = _function(q_meas, dq_true, tau, s, q_new, dq_new, ca.vertcat(q_new, dq_new, d_new))
    return EstimatorFunction("model-observer", f, s0, np.tile(err_poles, n))


def estimator_function(model: SymbolicModel, cfg: SensingConfig, period: float, q0) -> EstimatorFunction:
    """The configured estimator, designed for the control period (s), starting at rest at q0."""
    if cfg.estimator == "ideal":
        return ideal(model)
    if cfg.estimator == "diff-lpf":
        return diff_lpf(model, cfg, period, q0)
    if cfg.estimator == "kalman":
        return kalman(model, cfg, period, q0, quantisation_resolution(model, cfg))
    if cfg.estimator == "model-observer":
        return model_observer(model, cfg, period, q0)
    raise ConfigError(f"unknown estimator {cfg.estimator!r}")
