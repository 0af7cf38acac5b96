"""``ospnn verify``: properties P1-P4 over a region, the Lyapunov bounds, the linear analyses.

:func:`run_verify` returns one JSON-ready dict::

    {"region": {...}, "properties": {"P1": {...}, "P2": {...}, "P3": {...}, "P4": {...}},
     "lyapunov": {"ZM", "wM", "Kv_m", "kappa", "br", "bZ", "fraction_r_within_br",
                  "fraction_Z_within_bZ", "fraction_Vdot_negative_outside", ...},
     "linear": {"filtered_error", "id_loop", "kv_limits", ...}, "holds": bool, "failures": [...]}

:func:`format_verify` renders it as a table, :func:`write_plots` draws ‖r(t)‖ against br,
‖Z̃(t)‖ against bZ̃ and the Kv limit against the filter cutoff, :func:`main_verify` is the CLI
entry point (exit 0: every property holds; 1: one fails; 2: bad input).
"""

from __future__ import annotations

import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from ospnn.analysis import linear, lyapunov, properties
from ospnn.analysis.region import RegionError, make_region

DEFAULT_SAMPLES = 2000
DEFAULT_STARTS = 3
LINEAR_DELAY_STEPS = 1


def run_verify(config=None, region: str = "default", samples: int = DEFAULT_SAMPLES, seed: int = 0,
               starts: int = DEFAULT_STARTS, fit_samples: int | None = None, ridge: float = 0.0,
               model=None, scenario=None, run=None, linear_grid: dict | None = None,
               keep_signals: bool = False) -> dict:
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
        Relative ridge weight of the ideal-weight fit (0: plain least squares).
    model, scenario, run : optional
        Reuse a loaded model, scenario and an NN run simulated with ``log_state=True``.
    linear_grid : dict, optional
        ``{"rates": [...], "cutoffs_hz": [...]}`` for the Kv-limit curves.
    keep_signals : bool
        Also return the time series (numpy arrays) under ``"_signals"`` (not JSON-ready), for plots.
    """
    from ospnn.core.config import Config, with_scenario
    from ospnn.sim.compiled import simulate
    from ospnn.sim.scenario import make_scenario
    from ospnn.symbolic import load_model

    config = config or Config()
    if samples < 10:
        raise RegionError(f"samples must be at least 10, got {samples}")
    model = model or load_model(config=config)
    scenario = scenario or make_scenario(model, config)
    reg = make_region(region, model, scenario, config)
    q, dq, idx = reg.sample(samples, seed)

    props = {
        "P1": properties.check_p1(model, reg, q, idx, starts),
        "P2": properties.check_p2(model, reg, q, dq, idx, min(starts, 1)),
        "P3": properties.check_p3(model, reg, dq),
        "P4": properties.check_p4(model, reg, q, idx, starts),
    }
    props["P4"]["singularity_growth"] = properties.gravity_growth(model, scenario.q0)

    # --- Lyapunov bounds (estimates: see ospnn.analysis.lyapunov)
    if fit_samples and fit_samples != samples:
        qf, dqf, _ = reg.sample(fit_samples, seed + 1)
    else:
        qf, dqf = q, dq
    ideal = lyapunov.fit_ideal_weights(model, config, qf, dqf, ridge=ridge)
    if run is None:
        run = simulate(model, scenario, config, "nn", log_state=True)
    signals = lyapunov.run_signals(model, config, scenario, run, ideal)
    lyap = lyapunov.check_bounds(config, signals, ideal.ZM)
    lyap.update({
        "first_layer": "fixed at the controller's seeded V0 (not trained)",
        "second_layer": "linear least squares" + (f" with relative ridge {ridge:g}" if ridge else ""),
        "fit_residuals": ideal.residuals, "fit_samples": int(len(qf)), "ridge": ridge,
        "run_status": run.status, "run_duration_s": float(run.t[-1]),
        "fraction_run_in_region": float(np.mean(reg.contains(run.q, run.dq))),
        "assumption": ("ZM and wM are estimates from one fit and one simulated run, not certified bounds; "
                       "wM = max ||eta - xi|| along the whole run with the fitted ideal weights"),
    })

    # --- linear analyses
    cfg_nn = config.controllers.nn
    cfg_id = config.controllers.id
    rate = float(config.simulation.control_rate)
    grid = linear_grid or {}
    realtime = with_scenario(config, "realtime").sensing  # the filter of the real-time setting
    realtime_cutoff, order = float(realtime.lpf_cutoff_hz), int(realtime.lpf_order)
    lin = {
        "filtered_error": [linear.filtered_error_loop(l, li) for l, li in sorted(set(zip(cfg_nn.lam, cfg_nn.lam_i)))],
        "id_loop_continuous": linear.id_loop(cfg_id.kp[0], cfg_id.kv[0], None),
        "id_loop": linear.id_loop(cfg_id.kp[0], cfg_id.kv[0], rate, LINEAR_DELAY_STEPS),
        "id_loop_no_delay": linear.id_loop(cfg_id.kp[0], cfg_id.kv[0], rate, 0),
        "kv_limits": linear.kv_limits(rate=rate, delay_steps=LINEAR_DELAY_STEPS, filter_order=order,
                                      **({"rates": grid["rates"]} if "rates" in grid else {}),
                                      **({"cutoffs_hz": grid["cutoffs_hz"]} if "cutoffs_hz" in grid else {})),
        "configured": {"rate_hz": rate, "kv": float(cfg_id.kv[0]), "kp": float(cfg_id.kp[0]),
                       "filter_hz": None, "realtime_filter_hz": realtime_cutoff},
        "assumptions": ("per-axis unit double integrator (exact-model ID), ZOH, one-step computation delay, "
                        f"velocity by backward difference through the order-{order} Tustin Butterworth of the diff-lpf estimator; Kv limit for the critically damped family "
                        "Kp = (Kv/2)^2; the simulation default has no filter"),
    }
    if realtime_cutoff is not None and realtime_cutoff < rate / 2:
        lin["id_loop_realtime_filter"] = linear.id_loop(cfg_id.kp[0], cfg_id.kv[0], rate, LINEAR_DELAY_STEPS,
                                                        realtime_cutoff, order)
        lin["kv_limit_realtime_filter"] = linear.kv_limit(rate, LINEAR_DELAY_STEPS, realtime_cutoff,
                                                          filter_order=order)
    failures = [f"{name}: {_where(name, p)}" for name, p in props.items() if not p["holds"]]
    result = {
        "region": reg.describe(model, min(samples, 2000), seed),
        "samples": int(samples), "seed": int(seed), "optimiser_starts": int(starts),
        "properties": props, "lyapunov": lyap, "linear": lin,
        "holds": not failures, "failures": failures,
    }
    if keep_signals:
        result["_signals"] = {k: signals[k] for k in ("t", "r_norm", "Z_tilde_norm", "w_norm", "V")}
    return result


def _where(name: str, p: dict) -> str:
    if "failure" in p:
        return p["failure"]
    if name == "P1":
        return f"Mm = {p['Mm']:.4g} (asymmetry {p['max_asymmetry']:.2g}) at q = {p['Mm_at']['q']}"
    if name == "P2":
        return (f"skew residual {p['max_skew_residual']:.3g} > {p['tolerance']:.0e} at "
                f"q = {p['max_skew_residual_at']['q']}, dq = {p['max_skew_residual_at']['dq']}")
    if name == "P3":
        return (f"friction exceeds its bound: ratios viscous {p['max_ratio_viscous']:.4g}, coulomb "
                f"{p['max_ratio_coulomb']:.4g}, stiction {p['max_ratio_stiction']:.4g}")
    return f"gM = {p['gM']} at q = {p['gM_at']['q']}"


def _num(x, fmt=".4g") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return format(x, fmt)


def format_verify(result: dict) -> str:
    """A readable table of :func:`run_verify`'s result."""
    p, ly, li = result["properties"], result["lyapunov"], result["linear"]
    reg = result["region"]
    out = io.StringIO()
    w = out.write
    w(f"region '{reg['name']}': {reg['note']}\n")
    w(f"  min |q5| = {reg['min_abs_q5']:.4g} rad, min singular value of J = {reg['min_singular_value_J']:.4g}, "
      f"max cond(J) = {reg['max_condition_J']:.4g}; {result['samples']} samples, seed {result['seed']}, "
      f"{result['optimiser_starts']} optimiser starts\n\n")
    w(f"{'property':<10}{'holds':<7}figures\n")
    w(f"{'P1':<10}{str(p['P1']['holds']):<7}Mm = {p['P1']['Mm']:.5g}, MM = {p['P1']['MM']:.5g} "
      f"(max asymmetry {p['P1']['max_asymmetry']:.2g})\n")
    w(f"{'P2':<10}{str(p['P2']['holds']):<7}max skew residual = {p['P2']['max_skew_residual']:.3g}, "
      f"max ||sym(Mx_dot - 2Bx)|| = {p['P2']['max_symmetric_norm']:.3g}\n")
    w(f"{'P3':<10}{str(p['P3']['holds']):<7}tau_vis,M = {p['P3']['tau_vis_M']:.4g} N m s/rad, "
      f"tau_cou,M = {p['P3']['tau_cou_M']:.4g} N m, tau_sti,M = {p['P3']['tau_sti_M']:.4g} N m\n")
    w(f"{'P4':<10}{str(p['P4']['holds']):<7}gM = {p['P4']['gM']:.5g} (max cond(J) {p['P4']['max_condition_J']:.4g})\n")
    for key, label in (("wrist_q5_to_0", "q5 -> 0"), ("elbow_q3_to_singular", "elbow")):
        s = p["P4"]["singularity_growth"][key]["sweep"]
        w(f"{'':<17}{label}: ||gx|| {s[0]['gx_norm']:.4g} -> {s[-1]['gx_norm']:.4g}, MM {s[0]['MM']:.4g} -> "
          f"{s[-1]['MM']:.4g} for distance {s[0]['distance']:g} -> {s[-1]['distance']:g} rad\n")
    w("\nLyapunov bounds (estimates, not certified)\n")
    res = ", ".join(f"{k} {v['relative_rms']:.3g}" for k, v in ly["fit_residuals"].items())
    w(f"  ZM = {ly['ZM']:.5g} (fit relative residuals: {res}), wM = {ly['wM']:.5g}, "
      f"Kv,m = {ly['Kv_m']:g}, kappa = {ly['kappa']:g}\n")
    w(f"  br = {ly['br']:.5g} (max ||r|| after {ly['transient_s']:g} s: {_num(ly['max_r_norm_post_transient'])}), "
      f"bZ = {ly['bZ']:.5g} (max ||Z~||: {ly['max_Z_tilde_norm']:.5g})\n")
    w(f"  fraction of time ||r|| <= br: {_num(ly['fraction_r_within_br'])}, ||Z~|| <= bZ: "
      f"{_num(ly['fraction_Z_within_bZ'])}, dV/dt < 0 outside the set: {_num(ly['fraction_Vdot_negative_outside'])} "
      f"({ly['samples_outside']} samples outside; dV/dt < 0 overall {_num(ly['fraction_Vdot_negative_all'])})\n")
    w(f"  run in region: {_num(ly['fraction_run_in_region'])} of the time\n")
    w("\nLinear analyses\n")
    for fe in li["filtered_error"]:
        w(f"  e/r = s/(s^2 + {fe['lam']:g} s + {fe['lam_i']:g}): poles {_poles(fe['poles'])}, centre "
          f"{fe['centre_rad_s']:.4g} rad/s, -3 dB band {fe['band_rad_s'][0]:.4g}-{fe['band_rad_s'][1]:.4g} rad/s, "
          f"step peak {fe['step_peak']:.4g} at {fe['step_peak_time_s']:.4g} s\n")
    for key in ("id_loop_continuous", "id_loop_no_delay", "id_loop", "id_loop_realtime_filter"):
        if key in li:
            d = li[key]
            w(f"  {key}: Kp {d['kp']:g}, Kv {d['kv']:g}, rate {d['rate_hz']}, delay {d['delay_steps']}, "
              f"filter {d['filter_hz']}: stable {d['stable']}, GM {_num(d['gain_margin_db'])} dB, "
              f"PM {_num(d['phase_margin_deg'])} deg\n")
    kl = li["kv_limits"]
    w(f"  Kv limit ({kl['family']}, delay {kl['delay_steps']}):\n")
    w("    rate (Hz): " + ", ".join(f"{r['rate_hz']:g}: {_num(r['kv_max'])}" +
                                   (" *" if r["rate_hz"] == li["configured"]["rate_hz"] else "")
                                   for r in kl["vs_rate"]) + "\n")
    w(f"    filter cutoff (Hz) at {kl['rate_hz']:g} Hz: " + ", ".join(
        f"{r['cutoff_hz']:g}: {_num(r['kv_max'])}" + (" (realtime)" if r["cutoff_hz"] == li["configured"]["realtime_filter_hz"] else "")
        for r in kl["vs_cutoff"]) + f", none: {_num(kl['no_filter_at_rate'])} *\n")
    w(f"    (* configured: rate {li['configured']['rate_hz']:g} Hz, no filter; ID Kv = {li['configured']['kv']:g})\n")
    w("\nverdict: " + ("every property holds on the region" if result["holds"] else
                       "FAILED: " + "; ".join(result["failures"])) + "\n")
    return out.getvalue()


def _poles(poles) -> str:
    return ", ".join(f"{re:.4g}{im:+.4g}j" for re, im in poles)


def write_plots(result: dict, out_dir) -> list[Path]:
    """PNG figures: ‖r(t)‖ vs br, ‖Z̃(t)‖ vs bZ̃ (needs ``keep_signals=True``), Kv limit vs cutoff.

    Files are written atomically; returns their paths.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ospnn.core.cache import write_atomic

    out_dir = Path(out_dir)
    written = []

    def save(fig, name):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=120)
        plt.close(fig)
        path = out_dir / name
        write_atomic(path, buf.getvalue())
        written.append(path)

    ly = result["lyapunov"]
    sig = result.get("_signals")
    if sig is not None:
        for key, bound, label, name in (("r_norm", ly["br"], "||r(t)||", "r_vs_br.png"),
                                        ("Z_tilde_norm", ly["bZ"], "||Z~(t)||", "Ztilde_vs_bZ.png")):
            fig, ax = plt.subplots(figsize=(6, 3.2))
            ax.semilogy(sig["t"], np.maximum(sig[key], 1e-12), lw=0.8, label=label)
            ax.axhline(bound, color="r", ls="--", label=f"bound {bound:.3g}")
            ax.axvline(ly["transient_s"], color="0.6", ls=":", label="end of transient")
            ax.set_xlabel("time (s)")
            ax.set_ylabel(label + " (mixed units)")
            ax.legend(fontsize=8)
            fig.tight_layout()
            save(fig, name)
    kl = result["linear"]["kv_limits"]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    c = [r["cutoff_hz"] for r in kl["vs_cutoff"]]
    k = [r["kv_max"] for r in kl["vs_cutoff"]]
    ax.semilogx(c, k, "o-", label=f"Kv limit at {kl['rate_hz']:g} Hz, delay {kl['delay_steps']}")
    ax.axhline(kl["no_filter_at_rate"], color="g", ls="--", label=f"no filter: {kl['no_filter_at_rate']:.4g}")
    conf = result["linear"]["configured"]
    ax.axhline(conf["kv"], color="r", ls=":", label=f"configured ID Kv = {conf['kv']:g}")
    if conf.get("realtime_filter_hz"):
        ax.axvline(conf["realtime_filter_hz"], color="0.5", ls=":", label=f"realtime filter {conf['realtime_filter_hz']:g} Hz")
    ax.set_xlabel("velocity filter cutoff (Hz)")
    ax.set_ylabel("largest stable Kv (1/s)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save(fig, "kv_limit_vs_cutoff.png")
    return written


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items() if not k.startswith("_")}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj


def to_json(result: dict) -> str:
    """JSON text of a :func:`run_verify` result (infinities as "inf", signals dropped)."""
    return json.dumps(_plain(result), indent=2)


def main_verify(args) -> int:
    """CLI entry point. ``args`` has ``config`` (path or None), ``region`` ('default' | 'box'),
    ``json`` (path or None) and optionally ``out`` (plot folder, None: no plots), ``samples``,
    ``seed``.

    Prints the table; writes the JSON and the plots. Returns 0 when every property holds,
    1 when one fails (printing which and where), 2 on bad input.
    """
    from ospnn.core.cache import write_atomic
    from ospnn.core.config import ConfigError, load_config
    from ospnn.sim.scenario import ScenarioError
    from ospnn.symbolic import ModelError, ModelInputError, SingularPoseError

    try:
        config = load_config(getattr(args, "config", None))
        region = getattr(args, "region", "default") or "default"
        if region not in ("default", "box"):
            raise RegionError(f"unknown region {region!r} (known: default, box)")
        result = run_verify(config, region=region,
                            samples=getattr(args, "samples", None) or DEFAULT_SAMPLES,
                            seed=getattr(args, "seed", None) or 0, keep_signals=True)
    except (ConfigError, RegionError, ModelError, ModelInputError, SingularPoseError, ScenarioError) as exc:
        print(f"ospnn verify: error: {exc}", file=sys.stderr)
        return 2
    print(format_verify(result), end="")
    json_path = getattr(args, "json", None)
    if json_path:
        write_atomic(Path(json_path), to_json(result) + "\n")
        print(f"JSON in {json_path}")
    out_dir = getattr(args, "out", None)
    if out_dir:
        paths = write_plots(result, out_dir)
        print(f"plots in {out_dir}: {', '.join(p.name for p in paths)}")
    if not result["holds"]:
        for f in result["failures"]:
            print(f"ospnn verify: property fails: {f}", file=sys.stderr)
        return 1
    return 0
