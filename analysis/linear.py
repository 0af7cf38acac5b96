"""Linear analyses with python-control: the filtered-error loop and the sampled ID loop.

Filtered error (15), per axis: r = ė + Λe + Λi∫e, so e(s)/r(s) = s / (s² + Λs + Λi): a
band-pass with centre √Λi, peak gain 1/Λ and −3 dB bandwidth exactly Λ (rad/s).

Inverse-dynamics loop, per axis: with the exact model the operational axis is a unit double
integrator ẍ = u, u = ẍd + Kv ė + Kp e, so the continuous loop is ë + Kv ė + Kp e = 0. The
discrete controller samples position and velocity every T = 1/rate, holds u (ZOH) and applies
it ``delay_steps`` samples later (default 1: the one-step computation delay of the real-time
scenario; the simulation of section 4.1 applies the torque without delay). The velocity is
either the true one or, as on the real robot, the backward difference of the sampled position
through the prewarped Tustin Butterworth of the ``diff-lpf`` estimator. The loop is broken at the
plant input: L = z^-d [Kp Pₓ(z) + Kv V(z)] with Pₓ, Pᵥ the ZOH discretisations of 1/s² and
1/s and V = Pᵥ, or F(z)(1 − z⁻¹)/T · Pₓ with the filter. The Kv limit is the largest Kv with every closed-loop pole inside the unit circle,
for the critically damped family Kp = (Kv/2)² (bisection).
"""

from __future__ import annotations

import math
import warnings

from dataclasses import dataclass

import control
import numpy as np

from ospnn.codegen.estimators import analog_butterworth, butterworth_lowpass
from ospnn.core.results import Result, json_field

Poles = tuple[tuple[float, float], ...]
"""Poles as (re, im) pairs (rad/s, or z-plane for a sampled loop)."""


@dataclass(frozen=True)
class FilteredErrorLoop(Result):
    """The filtered-error loop e/r = s / (s² + Λs + Λi) of one axis."""

    lam: float
    """Λ (1/s)."""
    lam_i: float
    """Λi (1/s²)."""
    poles: Poles
    """Poles as (re, im) (rad/s)."""
    centre_rad_s: float
    """Centre frequency of the band pass (rad/s)."""
    peak_gain: float
    """|e/r| at the centre (s): 1/Λ."""
    band_rad_s: tuple[float, float]
    """Lower and upper −3 dB frequencies (rad/s)."""
    bandwidth_rad_s: float
    """Their difference (rad/s): Λ."""
    step_peak: float
    """Peak of e for a unit step of r."""
    step_peak_time_s: float
    """When it peaks (s)."""
    step_settling_time_s: float
    """Last time |e| exceeds 2 % of the peak (s)."""
    step_final: float
    """e at the end of the simulated step response."""


@dataclass(frozen=True)
class StabilityMargins(Result):
    """Gain and phase margins of a loop (:func:`margins`); None where undefined or unbounded."""

    gain_margin: float | None
    """Upper gain margin as a factor (dimensionless)."""
    gain_margin_db: float | None
    """The same in dB."""
    phase_margin_deg: float | None
    """Phase margin (deg)."""
    gain_crossover_rad_s: float | None
    """Gain-crossover frequency (rad/s)."""


@dataclass(frozen=True)
class LoopMargins(Result):
    """The per-axis inverse-dynamics loop with gains Kp, Kv: poles, stability and margins."""

    kp: float
    """Kp (1/s²)."""
    kv: float
    """Kv (1/s)."""
    rate_hz: float | None
    """Sampling rate (Hz); None for the continuous loop."""
    delay_steps: int
    """Computation delay (samples)."""
    filter_hz: float | None
    """Cut-off of the velocity filter (Hz); None without one."""
    poles: Poles
    """Closed-loop poles as (re, im) (rad/s, or z-plane when sampled)."""
    stable: bool
    """Closed-loop stability."""
    margins: StabilityMargins = json_field(flatten=True)
    spectral_radius: float | None = json_field(default=None, omit_none=True)
    """Largest |pole| of the sampled loop (None for the continuous one)."""


@dataclass(frozen=True)
class RateLimit(Result):
    """The Kv limit at one control rate, without a filter."""

    rate_hz: float
    """Control rate (Hz)."""
    kv_max: float
    """Largest stable Kv (1/s)."""


@dataclass(frozen=True)
class CutoffLimit(Result):
    """The Kv limit at one cut-off of the velocity filter."""

    cutoff_hz: float
    """Cut-off (Hz)."""
    kv_max: float
    """Largest stable Kv (1/s)."""


@dataclass(frozen=True)
class KvLimits(Result):
    """The largest stable Kv of the sampled ID loop against the control rate and the filter cut-off."""

    family: str
    """The gain family (critically damped, Kp = (Kv/2)²)."""
    delay_steps: int
    """Computation delay (samples)."""
    vs_rate: tuple[RateLimit, ...]
    """Without a filter, per control rate."""
    vs_cutoff: tuple[CutoffLimit, ...]
    """At :attr:`rate_hz`, per filter cut-off."""
    no_filter_at_rate: float
    """Kv limit at ``rate_hz`` without a filter (1/s)."""
    rate_hz: float
    """The control rate of the cut-off curve (Hz)."""


def filtered_error_loop(lam: float, lam_i: float) -> FilteredErrorLoop:
    """Poles, band-pass figures and the step response of e/r = s / (s² + Λs + Λi) (Λ in 1/s,
    Λi in 1/s²)."""
    G = control.tf([1.0, 0.0], [1.0, lam, lam_i])
    poles = G.poles()
    w = np.logspace(np.log10(math.sqrt(lam_i)) - 4, np.log10(math.sqrt(lam_i)) + 4, 20001)
    mag = np.abs(G(1j * w))
    k = int(np.argmax(mag))
    half = mag >= mag[k] / math.sqrt(2)
    lo, hi = w[np.argmax(half)], w[len(w) - 1 - np.argmax(half[::-1])]
    t_end = 10 * 2 / lam
    resp = control.step_response(G, T=np.linspace(0, t_end, 4001))
    y = np.squeeze(resp.outputs)
    tt = resp.time
    kp = int(np.argmax(np.abs(y)))
    outside = np.nonzero(np.abs(y) > 0.02 * abs(y[kp]))[0]
    return FilteredErrorLoop(
        lam=float(lam), lam_i=float(lam_i), poles=_pairs(poles), centre_rad_s=float(w[k]), peak_gain=float(mag[k]),
        band_rad_s=(float(lo), float(hi)), bandwidth_rad_s=float(hi - lo), step_peak=float(y[kp]),
        step_peak_time_s=float(tt[kp]), step_settling_time_s=float(tt[outside[-1]]) if len(outside) else 0.0,
        step_final=float(y[-1]),
    )


def _pairs(poles) -> Poles:
    return tuple((float(p.real), float(p.imag)) for p in poles)


def open_loop(kp: float, kv: float, rate: float | None = None, delay_steps: int = 1,
              filter_hz: float | None = None, filter_order: int = 2) -> control.StateSpace:
    """Loop transfer function at the plant input, as a state-space system (see the module docstring).

    ``rate`` None gives the continuous loop (Kv s + Kp)/s² (no delay), the velocity optionally
    through the continuous Butterworth low-pass of :func:`ospnn.codegen.estimators.analog_butterworth`.
    With a rate and a filter, the velocity is what the real-time estimator computes: the backward
    difference of the sampled position through the prewarped Tustin Butterworth filter of
    :func:`ospnn.codegen.estimators.butterworth_lowpass` (-3 dB exactly at ``filter_hz``). Built as a
    series connection of state-space blocks, so the plant's double pole is never cancelled
    numerically.
    """
    T = None if rate is None else 1.0 / rate
    P = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), [[0.0], [0.0]])
    if T is not None:
        P = control.c2d(P, T, "zoh")
    if filter_hz is not None and T is not None:
        difference = control.ss(control.tf([1.0, -1.0], [T, 0.0], T))  # (z - 1) / (T z)
        velocity = control.series(difference, butterworth_lowpass(filter_order, filter_hz, T))
        Kpos = control.parallel(control.ss([], [], [], [[kp]], T), kv * velocity)
        pick_position = np.array([[1.0, 0.0]])
        K = control.ss(Kpos.A, Kpos.B @ pick_position, Kpos.C, Kpos.D @ pick_position, T)
    elif filter_hz is not None:
        F = analog_butterworth(filter_order, 2 * math.pi * filter_hz)
        K = control.append(control.ss([], [], [], [[kp]], 0), kv * F)
        K = control.ss(K.A, K.B, np.ones((1, 2)) @ K.C, np.ones((1, 2)) @ K.D, K.dt)
    else:
        K = control.ss([], [], [], [[kp, kv]], T if T else 0)
    L = control.series(P, K)
    if T is not None and delay_steps > 0:
        D = control.ss(control.tf([1.0], [1.0] + [0.0] * delay_steps, T))
        L = control.series(D, L)
    return L


def closed_loop_poles(L) -> np.ndarray:
    """Poles of the unity negative feedback loop around L (eigenvalues of A − B C / (1 + D))."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (L.A, L.B, L.C, L.D))
    return np.linalg.eigvals(A - B @ C / (1.0 + D[0, 0]))


def is_stable(L) -> bool:
    """Whether the unity negative feedback loop around ``L`` is stable: every closed-loop pole
    inside the unit circle (sampled ``L``) or in the open left half-plane (continuous).
    """
    p = closed_loop_poles(L)
    return bool(np.all(np.abs(p) < 1.0) if L.isdtime() else np.all(p.real < 0))


def upper_gain_margin(L, k_max: float = 1e6) -> float:
    """Largest factor k > 1 by which L can be scaled before the closed loop is unstable (bisection)."""
    def scaled(k):
        return control.ss(L.A, L.B, k * np.asarray(L.C), k * np.asarray(L.D), L.dt)

    if not is_stable(L):
        return 0.0
    lo, hi = 1.0, 2.0
    while is_stable(scaled(hi)):
        lo, hi = hi, 2 * hi
        if hi > k_max:
            return math.inf
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if is_stable(scaled(mid)) else (lo, mid)
    return float(lo)


def margins(L) -> StabilityMargins:
    """Gain margin (upper, by bisection on the loop gain; ratio and dB), phase margin (deg) and
    gain-crossover frequency (rad/s, python-control's ``stability_margins``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, pm, _, _, wgc, _ = control.stability_margins(L)
    gm = upper_gain_margin(L)
    return StabilityMargins(
        gain_margin=gm if np.isfinite(gm) else None,
        gain_margin_db=20 * math.log10(gm) if np.isfinite(gm) and gm > 0 else None,
        phase_margin_deg=float(pm) if np.isfinite(pm) else None,
        gain_crossover_rad_s=float(wgc) if np.isfinite(wgc) else None,
    )


def id_loop(kp: float, kv: float, rate: float | None, delay_steps: int = 1, filter_hz: float | None = None,
            filter_order: int = 2) -> LoopMargins:
    """Closed-loop poles, stability and margins of the ID loop with gains Kp (1/s²), Kv (1/s)."""
    L = open_loop(kp, kv, rate, delay_steps, filter_hz, filter_order)
    p = closed_loop_poles(L)
    return LoopMargins(kp=float(kp), kv=float(kv), rate_hz=rate, delay_steps=int(delay_steps) if rate else 0,
                       filter_hz=filter_hz, poles=_pairs(p), stable=is_stable(L), margins=margins(L),
                       spectral_radius=float(np.max(np.abs(p))) if L.isdtime() else None)


def kv_limit(rate: float, delay_steps: int = 1, filter_hz: float | None = None, kp: float | None = None,
             kv_max: float = 1e7, filter_order: int = 2) -> float:
    """Largest Kv (1/s) keeping the sampled ID loop stable.

    ``kp`` None: the critically damped family Kp = (Kv/2)²; otherwise Kp fixed at that value.
    Returns ``inf`` if stable up to ``kv_max``, 0 if unstable already at tiny Kv.
    """
    def stable(kv):
        return is_stable(open_loop((kv / 2) ** 2 if kp is None else kp, kv, rate, delay_steps, filter_hz,
                                   filter_order))

    lo, hi = 1e-3, 1.0
    if not stable(lo):
        return 0.0
    while stable(hi):
        lo, hi = hi, hi * 2
        if hi > kv_max:
            return math.inf
    for _ in range(50):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        if hi / lo < 1 + 1e-9:
            break
    return float(lo)


def kv_limits(rates=(100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0),
              cutoffs_hz=(2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 400.0), rate: float = 1000.0,
              delay_steps: int = 1, filter_order: int = 2) -> KvLimits:
    """Kv limit (critically damped family) vs control rate (no filter) and vs filter cutoff at ``rate``."""
    return KvLimits(
        family="critically damped, Kp = (Kv/2)^2",
        delay_steps=int(delay_steps),
        vs_rate=tuple(RateLimit(float(f), kv_limit(f, delay_steps)) for f in rates),
        vs_cutoff=tuple(CutoffLimit(float(c), kv_limit(rate, delay_steps, c, filter_order=filter_order))
                        for c in cutoffs_hz if c < rate / 2),
        no_filter_at_rate=kv_limit(rate, delay_steps),
        rate_hz=float(rate),
    )
