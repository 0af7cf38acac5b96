"""``ospnn verify``: properties P1-P4 over a region, the Lyapunov bounds, the linear analyses.

:func:`run_verify` returns a :class:`VerifyResult` built from what each analysis returns: the
property checks of :mod:`ospnn.analysis.properties`, the Lyapunov figures of
:mod:`ospnn.analysis.lyapunov`, the linear analyses of :mod:`ospnn.analysis.linear`, the region's
summary. Its ``to_dict()`` (the one serialiser, :mod:`ospnn.core.results`) is the JSON of
``ospnn verify --json``::

    {"region": {...}, "properties": {"P1": {...}, "P2": {...}, "P3": {...}, "P4": {...}},
     "lyapunov": {"ZM", "wM", "Kv_m", "kappa", "br", "bZ", "br_over_max_r", "fraction_r_within_br",
                  "fraction_Z_within_bZ", "fraction_Vdot_negative_outside", "fit", "plain_fit",
                  "tightest_bZ_fit", "good_fit", "best_residual_fit", "family": [...],
                  "constructed_states": {...}, ...},
     "theorem": {"region": {...}, "search": {...}, "tightness": {...}, "learning": {...}},
     "linear": {"filtered_error", "id_loop", "kv_limits", ...}, "holds": bool, "failures": [...]}

:func:`format_verify` renders it as a table; :func:`ospnn.analysis.figures.verify_figures` draws
‖r(t)‖ against br, ‖Z̃(t)‖ against bZ̃ and the Kv limit against the filter cutoff; ``ospnn
verify`` (:mod:`ospnn.cli`) runs them (exit 0: every property holds; 1: one fails; 2: bad input).
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass

from ospnn.analysis import linear, lyapunov, properties, theorem
from ospnn.analysis.linear import FilteredErrorLoop, KvLimits, LoopMargins
from ospnn.analysis.lyapunov import LyapunovFigures, LyapunovSignals
from ospnn.analysis.properties import PropertyCheck
from ospnn.analysis.region import RegionError, RegionSummary, make_region
from ospnn.analysis.theorem import TheoremTests
from ospnn.core.blas import single_threaded
from ospnn.core.results import Result, json_field, strict_json_data

DEFAULT_SAMPLES = 2000
DEFAULT_STARTS = 3
LINEAR_DELAY_STEPS = 1


@dataclass(frozen=True)
class ConfiguredGains(Result):
    """The configuration the linear analyses mark on their curves."""

    rate_hz: float
    """Control rate (Hz)."""
    kv: float
    """Inverse-dynamics Kv (1/s, first axis)."""
    kp: float
    """Inverse-dynamics Kp (1/s², first axis)."""
    filter_hz: float | None
    """The simulation's velocity filter (Hz); None: none."""
    realtime_filter_hz: float | None
    """The real-time scenario's diff-lpf cut-off (Hz)."""


@dataclass(frozen=True)
class LinearAnalysis(Result):
    """The linear analyses: filtered-error loops, the sampled ID loop, the Kv limits."""

    filtered_error: tuple[FilteredErrorLoop, ...]
    """One per distinct (Λ, Λi) of the NN controller."""
    id_loop_continuous: LoopMargins
    """The continuous inverse-dynamics loop."""
    id_loop: LoopMargins
    """Sampled at the control rate with the one-step computation delay."""
    id_loop_no_delay: LoopMargins
    """Sampled without delay."""
    kv_limits: KvLimits
    """Kv limit curves."""
    configured: ConfiguredGains
    """The configured values."""
    assumptions: str
    """What the analyses assume, in words."""
    id_loop_realtime_filter: LoopMargins | None = json_field(default=None, omit_none=True)
    """Sampled with the delay and the real-time scenario's velocity filter, when below Nyquist."""
    kv_limit_realtime_filter: float | None = json_field(default=None, omit_none=True)
    """Kv limit with the real-time filter (1/s), when analysed."""

    def loops(self) -> dict[str, LoopMargins]:
        """The ID loops analysed, by their JSON names (continuous, sampled without and with delay,
        with the real-time filter when analysed)."""
        out = {"id_loop_continuous": self.id_loop_continuous, "id_loop_no_delay": self.id_loop_no_delay,
               "id_loop": self.id_loop}
        if self.id_loop_realtime_filter is not None:
            out["id_loop_realtime_filter"] = self.id_loop_realtime_filter
        return out


@dataclass(frozen=True)
class VerifyResult(Result):
    """Everything ``ospnn verify`` computes; :meth:`~ospnn.core.results.Result.to_dict` is its JSON structure."""

    region: RegionSummary
    """The region the properties are claimed on."""
    samples: int
    """Seeded samples of the region."""
    seed: int
    """Sampling seed."""
    optimiser_starts: int
    """IPOPT starts per extreme."""
    properties: Mapping[str, PropertyCheck]
    """``"P1"`` (:class:`~ospnn.analysis.properties.InertiaCheck`), ``"P2"`` (``SkewCheck``), ``"P3"``
    (``FrictionCheck``), ``"P4"`` (``GravityCheck``), in that order."""
    lyapunov: LyapunovFigures
    """The Lyapunov bounds and fractions."""
    theorem: TheoremTests | None
    """w_M over the region, the counterexample search and the tightness of the bounds, for the
    chosen fit (:mod:`ospnn.analysis.theorem`); None when no starts were asked for."""
    linear: LinearAnalysis
    """The linear analyses."""
    holds: bool
    """Every property holds."""
    failures: tuple[str, ...]
    """``"<property>: <where it fails>"`` for each failing property."""
    signals: LyapunovSignals | None = json_field(default=None, skip=True)
    """The time series along the NN run, when asked for (``keep_signals=True``; not in the JSON)."""


def verdict(properties: Mapping[str, PropertyCheck]) -> tuple[bool, tuple[str, ...]]:
    """(every property holds, the failures as ``"<name>: <where>"``)."""
    failures = tuple(f"{name}: {p.where()}" for name, p in properties.items() if not p.holds)
    return not failures, failures


# ----------------------------------------------------------------------------- computation


def run_verify(config=None, region: str = "default", samples: int = DEFAULT_SAMPLES, seed: int = 0,
               starts: int = DEFAULT_STARTS, fit_samples: int | None = None, ridge: float = 0.0,
               model=None, scenario=None, run=None, linear_grid: dict | None = None,
               keep_signals: bool = False, constructed: int = lyapunov.DEFAULT_CONSTRUCTED,
               region_starts: int = theorem.REGION_STARTS, search_starts: int = theorem.SEARCH_STARTS) -> VerifyResult:
    """Verify P1-P4 on ``region``, estimate and check the Lyapunov bounds, run the linear analyses.

    Parameters
    ----------
    config : ospnn.core.config.Config, optional
        Default: ``Config()``.
    region : {"default", "box"}
        The trajectory tube or the joint box (see :mod:`ospnn.analysis.region`).
    samples : int
        Seeded samples of the region for the properties (and, unless ``fit_samples``, the fit).
    starts : int
        IPOPT starts per extreme (0: sampling only).
    ridge : float
        Relative ridge weight of the plain fit (the seeded V0; 0: plain least squares). The
        reported bounds are the tightest of the fit family
        (:func:`ospnn.analysis.lyapunov.analyse`), which includes the plain fit.
    model, scenario, run : optional
        Reuse a loaded model, scenario and an NN run simulated with ``log_state=True``.
    linear_grid : dict, optional
        ``{"rates": [...], "cutoffs_hz": [...]}`` for the Kv-limit curves.
    keep_signals : bool
        Also keep the time series (:class:`LyapunovSignals`, not in the JSON), for plots.
    constructed : int
        States constructed outside the Lyapunov bound where V̇ is evaluated exactly (0: none).
    region_starts, search_starts : int
        IPOPT starts of the maximisation of ‖w‖ over the region and of the counterexample search
        (:mod:`ospnn.analysis.theorem`), each at least 1; both 0: neither is run.

    Returns
    -------
    VerifyResult
    """
    with single_threaded():  # BLAS threads only stall on the analyses' small matrices (ospnn.core.blas)
        return _run_verify(config, region, samples, seed, starts, fit_samples, ridge, model, scenario, run,
                           linear_grid, keep_signals, constructed, region_starts, search_starts)


def _run_verify(config, region, samples, seed, starts, fit_samples, ridge, model, scenario, run, linear_grid,
                keep_signals, constructed, region_starts, search_starts) -> VerifyResult:
    from ospnn.core.config import Config
    from ospnn.sim.compiled import simulate
    from ospnn.sim.gains import resolve_gains
    from ospnn.sim.scenario import make_scenario
    from ospnn.symbolic import load_model

    config = config or Config()
    if samples < 10:
        raise RegionError(f"samples must be at least 10, got {samples}")
    if region_starts or search_starts:
        theorem.check_starts(region_starts, "region_starts")
        theorem.check_starts(search_starts, "search_starts")
    model = model or load_model(config=config)
    config = resolve_gains(model, config)
    scenario = scenario or make_scenario(model, config)
    reg = make_region(region, model, scenario, config)
    q, dq, idx = reg.sample(samples, seed)

    props = {
        "P1": properties.check_p1(model, reg, q, idx, starts),
        "P2": properties.check_p2(model, reg, q, dq, idx, min(starts, 1)),
        "P3": properties.check_p3(model, reg, dq),
        "P4": properties.check_p4(model, reg, q, idx, starts, growth_pose=scenario.q0),
    }

    # --- Lyapunov bounds over a family of fits, and V̇ at constructed states (see ospnn.analysis.lyapunov)
    if fit_samples and fit_samples != samples:
        qf, dqf, _ = reg.sample(fit_samples, seed + 1)
    else:
        qf, dqf = q, dq
    if run is None:
        run = simulate(model, scenario, config, "nn", log_state=True)
    context = lyapunov.run_context(model, config, scenario, run)
    lyap, signals, chosen = lyapunov.analyse(model, scenario, config, reg, run, qf, dqf, ridge=ridge,
                                             constructed=constructed, seed=seed + 2, context=context)
    tests = None
    if region_starts > 0 or search_starts > 0:
        tests = theorem.theorem_tests(model, scenario, config, reg, chosen, context, lyap.bounds,
                                      region_starts, search_starts, seed + 3, run=run)

    holds, failures = verdict(props)
    return VerifyResult(
        region=reg.describe(model, min(samples, 2000), seed), samples=int(samples), seed=int(seed),
        optimiser_starts=int(starts), properties=props, lyapunov=lyap, theorem=tests,
        linear=linear_analyses(config, linear_grid), holds=holds, failures=failures,
        signals=signals if keep_signals else None,
    )


def linear_analyses(config, grid: dict | None = None) -> LinearAnalysis:
    """The linear analyses of ``config``: the filtered-error loop of each distinct (Λ, Λi) of the NN,
    the inverse-dynamics loop (continuous, sampled with and without the one-step delay, and with
    the real-time scenario's velocity filter), and the Kv limits against the rate and the cut-off.

    ``grid``: ``{"rates": [...], "cutoffs_hz": [...]}`` for the Kv-limit curves (default
    :func:`ospnn.analysis.linear.kv_limits`').
    """
    from ospnn.core.config import with_scenario

    cfg_nn = config.controllers.nn
    cfg_id = config.controllers.id
    rate = float(config.simulation.control_rate)
    grid = grid or {}
    realtime = with_scenario(config, "realtime").sensing  # the filter of the real-time setting
    cutoff, order = float(realtime.lpf_cutoff_hz), int(realtime.lpf_order)
    kp, kv = cfg_id.kp[0], cfg_id.kv[0]
    filtered = cutoff < rate / 2
    return LinearAnalysis(
        filtered_error=tuple(linear.filtered_error_loop(lam, lam_i)
                             for lam, lam_i in sorted(set(zip(cfg_nn.lam, cfg_nn.lam_i)))),
        id_loop_continuous=linear.id_loop(kp, kv, None),
        id_loop=linear.id_loop(kp, kv, rate, LINEAR_DELAY_STEPS),
        id_loop_no_delay=linear.id_loop(kp, kv, rate, 0),
        kv_limits=linear.kv_limits(rate=rate, delay_steps=LINEAR_DELAY_STEPS, filter_order=order,
                                   **({"rates": grid["rates"]} if "rates" in grid else {}),
                                   **({"cutoffs_hz": grid["cutoffs_hz"]} if "cutoffs_hz" in grid else {})),
        configured=ConfiguredGains(rate_hz=rate, kv=float(kv), kp=float(kp), filter_hz=None,
                                   realtime_filter_hz=cutoff),
        assumptions=("per-axis unit double integrator (exact-model ID), ZOH, one-step computation delay, "
                     f"velocity by backward difference through the order-{order} Tustin Butterworth of the "
                     "diff-lpf estimator; Kv limit for the critically damped family Kp = (Kv/2)^2; the simulation "
                     "default has no filter"),
        id_loop_realtime_filter=linear.id_loop(kp, kv, rate, LINEAR_DELAY_STEPS, cutoff, order) if filtered else None,
        kv_limit_realtime_filter=linear.kv_limit(rate, LINEAR_DELAY_STEPS, cutoff, filter_order=order)
        if filtered else None,
    )


# ----------------------------------------------------------------------------- output


def _num(x, fmt=".4g") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return format(x, fmt)


def format_verify(result: VerifyResult) -> str:
    """A readable table of :func:`run_verify`'s result."""
    p, ly, li = result.properties, result.lyapunov, result.linear
    reg = result.region
    out = io.StringIO()
    w = out.write
    w(f"region '{reg.name}': {reg.note}\n")
    w(f"  min |q5| = {reg.min_abs_q5:.4g} rad, min singular value of J = {reg.min_singular_value_J:.4g}, "
      f"max cond(J) = {reg.max_condition_J:.4g}; {result.samples} samples, seed {result.seed}, "
      f"{result.optimiser_starts} optimiser starts\n\n")
    w(f"{'property':<10}{'holds':<7}figures\n")
    for name, check in p.items():
        w(f"{name:<10}{str(check.holds):<7}{check.figures_text()}\n")
    gravity = p["P4"]  # its sweeps towards the singularities, under its line (the last)
    for key, label in (("wrist_q5_to_0", "q5 -> 0"), ("elbow_q3_to_singular", "elbow")):
        s = gravity.singularity_growth[key].sweep
        w(f"{'':<17}{label}: ||gx|| {s[0].gx_norm:.4g} -> {s[-1].gx_norm:.4g}, MM {s[0].MM:.4g} -> "
          f"{s[-1].MM:.4g} for distance {s[0].distance:g} -> {s[-1].distance:g} rad\n")
    w("\nLyapunov bounds (estimates, not certified)\n")
    w(_lyapunov_text(ly))
    if result.theorem is not None:
        w("\nThe theorem where it can fail (for the fit above)\n")
        w(_theorem_text(result.theorem))
    w("\nLinear analyses\n")
    for fe in li.filtered_error:
        w(f"  e/r = s/(s^2 + {fe.lam:g} s + {fe.lam_i:g}): poles {_poles(fe.poles)}, centre "
          f"{fe.centre_rad_s:.4g} rad/s, -3 dB band {fe.band_rad_s[0]:.4g}-{fe.band_rad_s[1]:.4g} rad/s, "
          f"step peak {fe.step_peak:.4g} at {fe.step_peak_time_s:.4g} s\n")
    for key, d in li.loops().items():
        w(f"  {key}: Kp {d.kp:g}, Kv {d.kv:g}, rate {d.rate_hz}, delay {d.delay_steps}, "
          f"filter {d.filter_hz}: stable {d.stable}, GM {_num(d.margins.gain_margin_db)} dB, "
          f"PM {_num(d.margins.phase_margin_deg)} deg\n")
    kl, conf = li.kv_limits, li.configured
    w(f"  Kv limit ({kl.family}, delay {kl.delay_steps}):\n")
    w("    rate (Hz): " + ", ".join(f"{p.rate_hz:g}: {_num(p.kv_max)}" + (" *" if p.rate_hz == conf.rate_hz else "")
                                   for p in kl.vs_rate) + "\n")
    w(f"    filter cutoff (Hz) at {kl.rate_hz:g} Hz: " + ", ".join(
        f"{p.cutoff_hz:g}: {_num(p.kv_max)}" + (" (realtime)" if p.cutoff_hz == conf.realtime_filter_hz else "")
        for p in kl.vs_cutoff) + f", none: {_num(kl.no_filter_at_rate)} *\n")
    w(f"    (* configured: rate {conf.rate_hz:g} Hz, no filter; ID Kv = {conf.kv:g})\n")
    w("\nverdict: " + ("every property holds on the region" if result.holds else
                       "FAILED: " + "; ".join(result.failures)) + "\n")
    return out.getvalue()


def _lyapunov_text(ly: LyapunovFigures) -> str:
    """The Lyapunov lines of :func:`format_verify`."""
    res = ", ".join(f"{k} {v.relative_rms:.3g}" for k, v in ly.fit_residuals.items())
    pf, zf, c, b = ly.plain_fit, ly.tightest_bZ_fit, ly.constructed_states, ly.bounds
    lines = [
        f"  tightest br of {len(ly.family)} fits: {ly.fit.describe()} (relative residuals: {res})",
        f"  ZM = {b.ZM:.5g}, wM = {b.wM:.5g}, Kv,m = {b.Kv_m:g}, kappa = {b.kappa:g}: br = {b.br:.5g}, "
        f"bZ = {b.bZ:.5g}",
        f"  plain fit ({pf.describe()}): ZM = {pf.ZM:.5g}, wM = {pf.wM:.5g}, br = {pf.br:.5g}, bZ = {pf.bZ:.5g} "
        f"(residuals {pf.residuals_text()}); smallest bZ {zf.bZ:.5g} ({zf.describe()})",
        *(f"  {label} ({f.describe()}): ZM = {f.ZM:.5g}, wM = {f.wM:.5g}, br = {f.br:.5g}, bZ = {f.bZ:.5g} "
          f"(residuals {f.residuals_text()})"
          for label, f in ((f"tightest br with every residual <= {lyapunov.GOOD_FIT_RESIDUAL:g}", ly.good_fit),
                           ("smallest residual", ly.best_residual_fit)) if f is not None),
        f"  br / max ||r|| after {b.transient_s:g} s = {_num(b.br_over_max_r)} (max ||r|| "
        f"{_num(b.max_r_norm_post_transient)}); max ||Z~|| = {b.max_Z_tilde_norm:.5g}",
        f"  run: fraction of time ||r|| <= br: {_num(b.fraction_r_within_br)}, ||Z~|| <= bZ: "
        f"{_num(b.fraction_Z_within_bZ)}, dV/dt < 0 outside the set: {_num(b.fraction_Vdot_negative_outside)} "
        f"({b.samples_outside} samples outside; dV/dt < 0 overall {_num(b.fraction_Vdot_negative_all)}); "
        f"in region {_num(ly.fraction_run_in_region)} of the time",
        f"  constructed states outside the bound, exact V_dot: {c.count_outside} ({c.count_r_outside} with "
        f"||r|| > br, {c.count_Z_outside} with ||Z~|| > bZ): V_dot < 0 in {_num(c.fraction_Vdot_negative)} "
        f"(r: {_num(c.fraction_Vdot_negative_r_outside)}, Z~: {_num(c.fraction_Vdot_negative_Z_outside)}); "
        f"(55) holds in {_num(c.fraction_within_55)}; ||w|| <= wM in {_num(c.fraction_w_within_wM)} "
        f"(V_dot < 0 in {_num(c.fraction_Vdot_negative_where_w_within_wM)} of those)",
    ]
    if c.worst is not None:
        x = c.worst
        lines.append(f"  worst V_dot = {x.Vdot:.5g} (V = {x.V:.5g}; {x.kind} outside x {x.scale:.3g}, t = {x.t:.4g} s, "
                     f"||r|| = {x.r_norm:.4g}, ||Z~|| = {x.Z_tilde_norm:.4g}, ||w|| = {x.w_norm:.4g})")
    return "".join(line + "\n" for line in lines)


def _theorem_text(th: TheoremTests) -> str:
    """The lines of (a) w_M over the region, (b) the counterexample search, (c) tightness."""
    a, b, c = th.region, th.search, th.tightness
    lines = [
        f"  (a) max ||w|| over the region = {a.wM_region:.5g} ({a.ratio:.3g} x the run's wM = {a.wM_run:.5g}; "
        f"{a.starts} IPOPT starts, {a.source}): br = {a.br:.5g}, bZ = {a.bZ:.5g} with it",
        f"  (b) {b.verdict}: largest V_dot = {_num(b.largest_Vdot)} over {b.feasible} of {b.starts} starts meeting "
        f"||w|| <= {b.wM:.4g} and ||r|| >= {b.br:.4g} ({b.starts_r} starts) or ||Z~|| >= {b.bZ:.4g} ({b.starts_Z}); "
        f"{b.counterexamples} with V_dot > 0; largest V_dot / ||r|| = {_num(b.largest_Vdot_over_r)}; without the "
        f"orientation-rate term, largest V_dot = {_num(b.largest_Vdot_without_orientation)}",
    ]
    if b.worst is not None:
        x = b.worst
        lines.append(f"      at ({x.start} start, {x.source}) t = {x.t:.4g} s, ||r|| = {x.r_norm:.4g}, ||Z~|| = "
                     f"{x.Z_tilde_norm:.4g}, ||w|| = {x.w_norm:.4g}: V_dot = {x.Vdot:.5g} = {x.Vdot_r:.5g} + "
                     f"{x.Vdot_Z:.5g}, of which the orientation error's rate {x.Vdot_orientation:.5g}; "
                     f"(55) gives {x.rhs_55:.5g}")
    lines.append(f"  (c) bounds over the largest observed: wM {c.wM_over_largest_w:.3g} x, br {_num(c.br_over_largest_r, '.3g')} "
                 f"x, bZ {c.bZ_over_largest_Z_tilde:.3g} x ({'each holds' if c.holds else 'one is exceeded'})")
    return "".join(line + "\n" for line in lines)


def _poles(poles) -> str:
    return ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in poles)


def to_json(result: VerifyResult) -> str:
    """JSON text of a :func:`run_verify` result (infinities as "inf", signals dropped)."""
    return json.dumps(strict_json_data(result), indent=2)
