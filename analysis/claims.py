"""The paper's claims (and ours) put to the test: one verdict each, computed from the numbers.

Two steps, kept apart so a verdict can be checked against its inputs: :func:`claim_figures`
collects the figures from the studies (:mod:`ospnn.sim.comparison`), the §4.1 study and the
Lyapunov analysis into one flat ``{name: number}``; :func:`evaluate_claims` turns figures into
:class:`Claim` verdicts and uses nothing else. ``.data.json`` holds both, so anyone can redo a
verdict from the file.

The compared figure is the last period's maximum |position error| per axis (mm), as in the
paper's tables; "worst" is its maximum over x, y, z. A run that diverged has no figure: its
``completed`` figure is 0 and the claims that need it say so. A claim whose inputs are missing
has ``holds = None``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ospnn.core.results import Result
from ospnn.sim.metrics import AXES
from ospnn.sim.comparison import median_steady, select

NEAR = 2.0
""""Within 2x": the NN's error at most twice inverse dynamics' (the paper: "about as well")."""
SEVERAL = 3.0
""""Several times worse": at least 3x."""
DEGRADES = 2.0
"""The NN "degrades" in real time: at least 2x its simulated error (the paper's Table 2 vs 1: ~8x)."""


@dataclass(frozen=True)
class Claim(Result):
    """One claim, its criterion and its verdict."""

    id: str
    claim: str
    """The claim in one sentence."""
    source: str
    """Where it comes from: the paper's section, or "ours"."""
    criterion: str
    """What is computed and the threshold."""
    value: str
    """Our figure, formatted (or why there is none)."""
    holds: bool | None
    """The verdict; None when the inputs are missing."""
    figures: Mapping[str, float | None] = field(default_factory=dict)
    """The figures the verdict was computed from (:func:`claim_figures` names)."""


# ----------------------------------------------------------------------------- figures


def _axes(prefix: str, errors: Mapping[str, float] | None, out: dict) -> None:
    """``prefix.x``, ``prefix.y``, ``prefix.z`` (mm), and ``prefix.completed`` (1 or 0)."""
    out[f"{prefix}.completed"] = 0.0 if errors is None else 1.0
    for a in AXES:
        out[f"{prefix}.{a}"] = None if errors is None else float(errors[a])


def _median(frame, where: Mapping) -> Mapping[str, float] | None:
    rows = select(frame, **where)
    return median_steady(rows) if len(rows) else None


def _completed_share(frame, where: Mapping) -> float | None:
    rows = select(frame, **where)
    return float((rows["status"] == "completed").mean()) if len(rows) else None


TUNED_CASES = (("puma560", "ideal"), ("puma560", "realtime"), ("ur5", "ideal"), ("panda", "ideal"))
"""The (robot, setting) pairs whose equal-budget claims the table always lists (undecided when
not tuned); any other tuned pair follows them."""


def claim_figures(study=None, studies: Mapping | None = None, lyapunov=None, theorem=None,
                  tunes: Mapping | None = None) -> dict[str, float | None]:
    """The figures every claim needs, flat: ``sim.nn.x`` (mm), ``payload2.id.y``, ...

    Parameters
    ----------
    study : TrackingSummary, optional
        The §4.1 study (exact model, ideal sensing); without it, the payload study's 0 kg runs
        (the same configuration) stand in.
    studies : mapping of str to StudyResult, optional
        :func:`ospnn.sim.comparison.run_studies`'s results (any subset).
    lyapunov : LyapunovFigures, optional
        The Lyapunov analysis of :func:`ospnn.analysis.verify.run_verify`.
    theorem : TheoremTests, optional
        w_M over the region, the counterexample search and the tightness (:mod:`ospnn.analysis.theorem`).
    tunes : mapping of str to TuneResult, optional
        Equal-budget tunings (:func:`ospnn.sim.tune.tune_many`): ``tuned.<robot>.<setting>.<c>.worst``
        (the best trial's objective, mm), ``.completed`` (0 when no trial completed) and
        ``tuned.<robot>.<setting>.budget``.
    """
    studies = studies or {}
    out: dict[str, float | None] = {}
    payload = studies.get("payload")
    for c in ("id", "pdg", "nn"):
        if study is not None and c in study.controllers:
            m = study.controllers[c]
            _axes(f"sim.{c}", None if m.diverged else m.steady_max_abs_error_mm.to_dict(), out)
        elif payload is not None:
            _axes(f"sim.{c}", _median(payload.frame, {"controller": c, "plant.payload.mass": 0.0}), out)
    if payload is not None:
        for c in ("id", "pdg", "nn"):
            _axes(f"payload2.{c}", _median(payload.frame, {"controller": c, "plant.payload.mass": 2.0}), out)
    me = studies.get("model-error")
    if me is not None:
        for c in ("id", "pdg"):
            where = {"controller": c, "model_error.relative_std": 0.1}
            _axes(f"me10.{c}", _median(me.frame, where), out)
            out[f"me10.{c}.share_completed"] = _completed_share(me.frame, where)
    matched = studies.get("matched-gains")
    if matched is not None:
        for variant in ("matched", "matched-pid"):
            _axes(f"{variant}.pdg", _median(matched.frame, {"controller": "pdg", "variant": variant}), out)
    ablation = studies.get("ablation")
    if ablation is not None:
        for variant in ("learning", "second-layer-only", "fixed-feedback"):
            _axes(f"ablation.{variant}.nn", _median(ablation.frame, {"controller": "nn", "variant": variant}), out)
        _axes("ablation.pdg", _median(ablation.frame, {"controller": "pdg", "variant": "learning"}), out)
    realtime = studies.get("realtime")
    if realtime is not None:
        for variant, short in (("exact", "rt"), ("model-error-10", "rt_me10")):
            for est in ("diff-lpf", "kalman", "model-observer"):
                _axes(f"{short}.{est}.nn", _median(realtime.frame, {"controller": "nn", "variant": variant,
                                                                    "sensing.estimator": est}), out)
    observer = studies.get("observer")
    if observer is not None:
        for variant, short in (("exact", "obs"), ("model-error-10", "obs_me10"), ("payload-2kg", "obs_payload2")):
            _axes(f"{short}.nn", _median(observer.frame, {"controller": "nn", "variant": variant}), out)
    if lyapunov is not None:
        b = lyapunov.bounds
        for name, value in (("br", b.br), ("bZ", b.bZ), ("max_r_norm_post_transient", b.max_r_norm_post_transient),
                            ("br_over_max_r", b.br_over_max_r), ("max_Z_tilde_norm", b.max_Z_tilde_norm)):
            out[f"lyapunov.{name}"] = None if value is None else float(value)
        check = lyapunov.constructed_states
        for name, value in (("constructed_states", check.count_outside),
                            ("constructed_fraction_Vdot_negative", check.fraction_Vdot_negative),
                            ("constructed_worst_Vdot", check.worst_Vdot),
                            ("constructed_fraction_w_within_wM", check.fraction_w_within_wM),
                            ("constructed_fraction_Vdot_negative_where_w_within_wM",
                             check.fraction_Vdot_negative_where_w_within_wM)):
            out[f"lyapunov.{name}"] = None if value is None else float(value)
        out["lyapunov.ZM"] = float(b.ZM)
    out.update(_theorem_figures(theorem))
    out.update(_learning_figures(None if theorem is None else theorem.learning))
    for t in (tunes or {}).values():
        prefix = f"tuned.{t.robot}.{t.setting}"
        out[f"{prefix}.budget"] = float(t.budget)
        for c, tc in t.controllers.items():
            out[f"{prefix}.{c}.completed"] = 0.0 if tc.best_mm is None else 1.0
            out[f"{prefix}.{c}.worst"] = tc.best_mm
    return out


def _theorem_figures(theorem) -> dict[str, float | None]:
    """``theorem.*``: (a) w_M over the region, (b) the search, (c) the bounds over the observed."""
    if theorem is None:
        return {}
    a, b, c = theorem.region, theorem.search, theorem.tightness
    worst = b.worst
    figures = {
        "theorem.wM_run": a.wM_run, "theorem.wM_region": a.wM_region, "theorem.region_starts": a.starts,
        "theorem.br_region": a.br, "theorem.bZ_region": a.bZ, "theorem.search_starts": b.starts,
        "theorem.search_feasible": b.feasible, "theorem.counterexamples": b.counterexamples,
        "theorem.largest_Vdot": b.largest_Vdot, "theorem.largest_Vdot_over_r": b.largest_Vdot_over_r,
        "theorem.largest_Vdot_without_orientation": b.largest_Vdot_without_orientation,
        "theorem.worst_Vdot_orientation": None if worst is None else worst.Vdot_orientation,
        "theorem.worst_rhs_55": None if worst is None else worst.rhs_55,
        "theorem.wM_over_largest_w": c.wM_over_largest_w, "theorem.br_over_largest_r": c.br_over_largest_r,
        "theorem.bZ_over_largest_Z_tilde": c.bZ_over_largest_Z_tilde,
    }
    return {k: None if v is None else float(v) for k, v in figures.items()}


def _learning_figures(ld) -> dict[str, float | None]:
    """``learning.*``: the analysed NN run's largest ‖Ẑ‖, the growth of its envelope at the end and the
    smallest excitation of each network (:class:`~ospnn.sim.learning.LearningDiagnostics`)."""
    if ld is None:
        return {}
    return {"learning.max_weight_norm": float(ld.max_weight_norm),
            "learning.weight_growth_last_tenth": float(ld.weight_growth_last_tenth),
            **{f"learning.pe_min_{net}": None if n.pe_min is None else float(n.pe_min) for net, n in ld.networks.items()}}


# ----------------------------------------------------------------------------- verdicts


def _get(fig: Mapping, prefix: str) -> np.ndarray | None:
    values = [fig.get(f"{prefix}.{a}") for a in AXES]
    if any(v is None or not math.isfinite(v) for v in values):
        return None
    return np.array(values, dtype=float)


def _ran(fig: Mapping, prefix: str) -> bool | None:
    """True: completed; False: diverged; None: not run."""
    done = fig.get(f"{prefix}.completed")
    return None if done is None else bool(done)


def _used(fig: Mapping, *prefixes: str, extra: tuple[str, ...] = ()) -> dict:
    keys = [f"{p}.{s}" for p in prefixes for s in (*AXES, "completed")] + list(extra)
    return {k: fig.get(k) for k in keys if k in fig}


def _ratio_text(ratio: float, axis: str | None = None) -> str:
    return f"{ratio:.3g}x" + (f" ({axis})" if axis else "")


def _missing(what: str) -> str:
    return f"not available: {what}"


def _within(fig, id_, claim, source, num: str, den: str, what: str) -> Claim:
    """``num`` within NEAR x of ``den`` on every axis."""
    criterion = f"max over x, y, z of {what}, last-period max error, <= {NEAR:g}"
    used = _used(fig, num, den)
    a, b = _get(fig, num), _get(fig, den)
    if _ran(fig, num) is False or _ran(fig, den) is False:
        who = num if _ran(fig, num) is False else den
        return Claim(id_, claim, source, criterion, f"{who} diverged", _ran(fig, num) is not False, used)
    if a is None or b is None:
        return Claim(id_, claim, source, criterion, _missing(f"{num} or {den}"), None, used)
    ratios = a / b
    k = int(np.argmax(ratios))
    return Claim(id_, claim, source, criterion, _ratio_text(float(ratios[k]), AXES[k]), bool(ratios[k] <= NEAR), used)


def _worst_ratio(fig, id_, claim, source, num: str, den: str, criterion: str, *, at_least: float | None = None,
                 at_most: float | None = None, diverged: bool | None = None) -> Claim:
    """worst(``num``) / worst(``den``) against ``at_least`` or ``at_most`` (worst: the largest
    axis). ``diverged`` is the verdict when ``num`` diverged (a divergence counts as worse)."""
    used = _used(fig, num, den)
    if _ran(fig, num) is False:
        return Claim(id_, claim, source, criterion, f"{num} diverged",
                     diverged if _ran(fig, den) is True else None, used)
    a, b = _get(fig, num), _get(fig, den)
    if a is None or b is None:
        return Claim(id_, claim, source, criterion, _missing(f"{num} or {den}"), None, used)
    ratio = float(a.max() / b.max())
    holds = ratio >= at_least if at_least is not None else ratio <= at_most
    return Claim(id_, claim, source, criterion, _ratio_text(ratio), bool(holds), used)


def _worse(fig, id_, claim, source, num: str, den: str, what: str) -> Claim:
    """``num``'s worst axis at least SEVERAL x ``den``'s; a diverged ``num`` is worse."""
    criterion = f"{what}: worst axis over worst axis, last-period max error, >= {SEVERAL:g} (a divergence counts as worse)"
    return _worst_ratio(fig, id_, claim, source, num, den, criterion, at_least=SEVERAL, diverged=True)


def _learning(fig) -> Claim:
    id_, source = "learning-not-feedback", "ours (the paper attributes the NN's result to learning)"
    claim = "Learning, not the NN's fixed feedback Kv r, is what brings the NN below PD + gravity."
    criterion = ("NN learning below PD + gravity (worst axis), and the NN with F = G = 0 (Kv r alone) "
                 "not below it (or diverged)")
    used = _used(fig, "ablation.learning.nn", "ablation.fixed-feedback.nn", "ablation.pdg")
    learn, fixed, pdg = (_get(fig, p) for p in ("ablation.learning.nn", "ablation.fixed-feedback.nn", "ablation.pdg"))
    fixed_ran = _ran(fig, "ablation.fixed-feedback.nn")
    if learn is None or pdg is None or fixed_ran is None:
        return Claim(id_, claim, source, criterion, _missing("the ablation study"), None, used)
    fixed_text = "diverged" if fixed_ran is False else f"{fixed.max():.3g} mm"
    value = f"learning {learn.max():.3g} mm, Kv r alone {fixed_text}, PD + gravity {pdg.max():.3g} mm"
    holds = bool(learn.max() < pdg.max() and (fixed_ran is False or fixed.max() >= pdg.max()))
    return Claim(id_, claim, source, criterion, value, holds, used)


def _degrades(fig) -> Claim:
    return _worst_ratio(
        fig, "nn-degrades-realtime", "The NN degrades in real time with backward difference + low-pass velocity.",
        "paper §4.2, Table 2", "rt.diff-lpf.nn", "sim.nn",
        f"NN, real time with diff-lpf over NN in simulation, worst axis, >= {DEGRADES:g} (a divergence counts)",
        at_least=DEGRADES, diverged=True)


def _observer(fig) -> Claim:
    return _worst_ratio(
        fig, "observer-restores-nn", "A model-based velocity observer brings the NN back within 2x of its simulated "
        "error, with the model's 10 % errors (NN gains retuned for the observer).", "paper §5 (future work); ours",
        "obs_me10.nn", "sim.nn", f"NN, real time with the model observer (realtime-observer-retuned) at 10 % model "
        f"error, over NN in simulation, worst axis, <= {NEAR:g}", at_most=NEAR, diverged=False)


def _bounds(fig) -> Claim:
    id_, source = "lyapunov-bounds", "paper §3, (56)-(57)"
    claim = ("‖r‖ and ‖Z̃‖ stay within the ultimate bounds br and bZ̃ computed with w_M the largest ‖w‖ along the "
             "run; how tight the bounds are.")
    criterion = ("largest post-transient ‖r‖ <= br and largest ‖Z̃‖ <= bZ̃ (the tightest fit of the family, w_M "
                 "from the run); tightness: each bound over the largest observed value")
    keys = ("lyapunov.br", "lyapunov.max_r_norm_post_transient", "lyapunov.bZ", "lyapunov.max_Z_tilde_norm")
    used = {k: fig.get(k) for k in keys}
    br, r, bz, z = (used[k] for k in keys)
    if None in (br, r, bz, z) or r <= 0 or z <= 0:
        return Claim(id_, claim, source, criterion, _missing("the Lyapunov analysis"), None, used)
    value = f"br = {br:.3g} is {br / r:.3g}x the largest ‖r‖ ({r:.3g}); bZ̃ = {bz:.3g} is {bz / z:.3g}x the largest ‖Z̃‖"
    return Claim(id_, claim, source, criterion, value, bool(r <= br and z <= bz), used)


def _vdot(fig) -> Claim:
    id_, source = "lyapunov-vdot-outside", "paper §3, (47)-(57)"
    claim = ("Outside the bounds (56)-(57) from the run's w_M, V of (47) decreases (V̇ < 0) at states sampled "
             "over the region, whether or not ‖w‖ <= w_M holds there.")
    criterion = ("V̇ < 0 at every constructed state with ‖r‖ > br or ‖Z̃‖ > bZ̃ (sampled over the region; the "
                 "assumption ‖w‖ <= w_M is not imposed: the share where it held is given)")
    keys = ("lyapunov.constructed_states", "lyapunov.constructed_fraction_Vdot_negative",
            "lyapunov.constructed_worst_Vdot", "lyapunov.constructed_fraction_w_within_wM",
            "lyapunov.constructed_fraction_Vdot_negative_where_w_within_wM")
    used = {k: fig.get(k) for k in keys if k in fig}
    n, frac = used.get("lyapunov.constructed_states"), used.get("lyapunov.constructed_fraction_Vdot_negative")
    if not n or frac is None:
        return Claim(id_, claim, source, criterion, _missing("the constructed-state check"), None, used)
    worst = used.get("lyapunov.constructed_worst_Vdot")
    value = f"V̇ < 0 at {100 * frac:.3g} % of {int(n)} states"
    within, frac_within = (used.get(k) for k in keys[3:])
    if within is not None:  # the theorem assumes ‖w‖ <= wM: say where that held
        value += f"; ‖w‖ <= wM held at {100 * within:.3g} %"
        if frac_within is not None:
            value += f", V̇ < 0 at {100 * frac_within:.3g} % of those"
    if worst is not None:
        value += f"; worst V̇ = {worst:.3g}"
    return Claim(id_, claim, source, criterion, value, bool(frac == 1.0), used)


GROWTH_TOLERANCE = 0.01
"""The weights have settled when the envelope of ‖Ẑ‖ grows by less than this over the last 10 % of the run."""


def _g4(value) -> str:
    """A figure in 4 significant digits, or "n/a"."""
    return "n/a" if value is None else f"{value:.4g}"


def _w_bounded_over_region(fig) -> Claim:
    id_, source = "lyapunov-w-bounded-region", "paper §3.3, (37)"
    claim = "The whole error stays within w_M over the region, ‖w‖ <= w_M (37), for the w_M the bounds use."
    criterion = ("largest ‖w‖ over the region (IPOPT: q, q̇ in the region, ẋr, ẍr in the run's envelope, weights "
                 "within the run's largest ‖Z̃‖ of Z) <= w_M of Table 3.1 (the largest along the run)")
    keys = ("theorem.wM_region", "theorem.wM_run", "theorem.region_starts", "theorem.br_region", "theorem.bZ_region")
    used = {k: fig.get(k) for k in keys if k in fig}
    region, run = used.get("theorem.wM_region"), used.get("theorem.wM_run")
    if region is None or run is None:
        return Claim(id_, claim, source, criterion, _missing("the maximisation over the region"), None, used)
    if not math.isfinite(region):
        return Claim(id_, claim, source, criterion, "‖w‖ is unbounded over the region", False, used)
    value = (f"over the region ‖w‖ reaches {region:.4g} ({region / run:.3g}x the run's w_M = {run:.4g}; "
             f"{int(used.get('theorem.region_starts') or 0)} starts); with it b_r = {_g4(used.get('theorem.br_region'))}, "
             f"b_Z̃ = {_g4(used.get('theorem.bZ_region'))}")
    return Claim(id_, claim, source, criterion, value, bool(region <= run * (1 + 1e-9)), used)


def _no_counterexample(fig) -> Claim:
    id_, source = "lyapunov-vdot-assumptions", "paper §3.4, (55)"
    claim = ("Wherever the theorem's assumptions hold (state in the region, ‖w‖ <= w_M of the region, ‖Z‖ <= Z_M), "
             "V̇ < 0 outside the bounds (56)-(57).")
    criterion = ("no state with V̇ > 0 (beyond rounding) found by IPOPT maximising the exact V̇ of (47) with ‖r‖ >= "
                 "b_r or ‖Z̃‖ >= b_Z̃; none found is 'no counterexample in N starts', not a proof")
    keys = ("theorem.search_starts", "theorem.search_feasible", "theorem.counterexamples", "theorem.largest_Vdot",
            "theorem.largest_Vdot_without_orientation", "theorem.worst_Vdot_orientation", "theorem.worst_rhs_55")
    used = {k: fig.get(k) for k in keys if k in fig}
    starts, found = used.get("theorem.search_starts"), used.get("theorem.counterexamples")
    if not starts or found is None:
        return Claim(id_, claim, source, criterion, _missing("the counterexample search"), None, used)
    largest, without, orientation = (_g4(used.get(k)) for k in (
        "theorem.largest_Vdot", "theorem.largest_Vdot_without_orientation", "theorem.worst_Vdot_orientation"))
    feasible = int(used.get("theorem.search_feasible") or 0)
    if found:
        value = (f"counterexample: V̇ = {largest} > 0 ({int(found)} of {feasible} states meeting the assumptions, "
                 f"{int(starts)} starts); the orientation error's rate gives {orientation} of it, which (55) leaves "
                 f"out (ė = ẋd − J q̇ is the rate of the position error only); without that term the largest V̇ is "
                 f"{without}")
    else:
        value = f"no counterexample in {int(starts)} starts (largest V̇ {largest} over {feasible} states meeting them)"
    return Claim(id_, claim, source, criterion, value, not found, used)


def _tightness(fig) -> Claim:
    id_, source = "lyapunov-tightness", "paper §3.4, (56)-(57)"
    claim = "Each bound, with w_M of the region, holds on the run; how loose each is."
    criterion = "w_M over the largest ‖w‖, b_r over the largest post-transient ‖r‖, b_Z̃ over the largest ‖Z̃‖: each >= 1"
    keys = ("theorem.wM_over_largest_w", "theorem.br_over_largest_r", "theorem.bZ_over_largest_Z_tilde")
    used = {k: fig.get(k) for k in keys if k in fig}
    if any(used.get(k) is None for k in keys):
        return Claim(id_, claim, source, criterion, _missing("the bounds with the region's w_M"), None, used)
    w, r, z = (used[k] for k in keys)
    value = f"w_M {w:.3g}x, b_r {r:.3g}x, b_Z̃ {z:.3g}x the largest observed"
    return Claim(id_, claim, source, criterion, value, bool(min(w, r, z) >= 1.0), used)


def _weights_bounded(fig) -> Claim:
    id_, source = "weights-bounded", "paper §3.4 (UUB of Z̃), Fig. 2"
    claim = "The NN's weight estimates stay bounded and settle (the analysed NN run, that of §4.1)."
    criterion = (f"largest ‖Ẑ‖ <= Z_M + b_Z̃ (‖Ẑ‖ <= ‖Z‖ + ‖Z̃‖ on the UUB set) and the envelope of ‖Ẑ‖ grows by "
                 f"less than {100 * GROWTH_TOLERANCE:g} % over the last 10 % of the run")
    keys = ("learning.max_weight_norm", "learning.weight_growth_last_tenth", "lyapunov.ZM", "lyapunov.bZ")
    used = {k: fig.get(k) for k in keys if k in fig}
    if any(used.get(k) is None for k in keys):
        return Claim(id_, claim, source, criterion, _missing("the NN run's learning diagnostics or Z_M"), None, used)
    top, growth, ZM, bZ = (used[k] for k in keys)
    value = (f"largest ‖Ẑ‖ = {top:.3g} ({top / ZM:.3g}x Z_M = {ZM:.3g}; Z_M + b_Z̃ = {ZM + bZ:.3g}); envelope change "
             f"over the last 10 %: {100 * growth:+.2g} %")
    return Claim(id_, claim, source, criterion, value, bool(top <= ZM + bZ and growth < GROWTH_TOLERANCE), used)


CLAIMS: tuple[Callable[[Mapping], Claim], ...] = (
    lambda f: _within(f, "nn-near-id", "The NN tracks within 2x of inverse dynamics, with the exact model.",
                      "paper §4.1, Table 1", "sim.nn", "sim.id", "NN / inverse dynamics"),
    lambda f: _within(f, "nn-near-id-model-error", "The same with 10 % model error (median over the draws).",
                      "ours (the paper's motivation)", "sim.nn", "me10.id",
                      "NN / inverse dynamics' median at 10 % model error"),
    lambda f: _within(f, "nn-near-id-payload", "The same with an unknown 2 kg payload.", "ours",
                      "payload2.nn", "payload2.id", "NN / inverse dynamics at 2 kg"),
    lambda f: _worse(f, "pdg-worse-shipped", "PD + gravity is several times worse than the NN (shipped gains).",
                     "paper §4.1, Table 1", "sim.pdg", "sim.nn", "PD + gravity / NN"),
    lambda f: _worse(f, "pdg-worse-matched", "PD + gravity is several times worse than the NN at matched gains "
                     "(Kp = Kv Λ, Kd = Kv).", "ours", "matched.pdg", "sim.nn", "matched PD + gravity / NN"),
    lambda f: _worse(f, "pid-worse-matched", "PID + gravity with the NN's whole feedback (Ki = Kv Λi) is several "
                     "times worse than the NN.", "ours", "matched-pid.pdg", "sim.nn", "matched PID + gravity / NN"),
    _learning,
    _degrades,
    _observer,
    lambda f: _worst_ratio(
        f, "observer-restores-nn-payload", "The same with an unknown 2 kg payload (the observer's model does not "
        "know it either).", "ours", "obs_payload2.nn", "sim.nn", f"NN, real time with the model observer "
        f"(realtime-observer-retuned) at 2 kg, over NN in simulation, worst axis, <= {NEAR:g}", at_most=NEAR,
        diverged=False),
    _bounds,
    _vdot,
    _w_bounded_over_region,
    _no_counterexample,
    _tightness,
    _weights_bounded,
)
"""Every claim, in the report's order: each a function of the figures alone."""


def _tuned_pairs(fig: Mapping) -> list[tuple[str, str]]:
    found = list(dict.fromkeys(tuple(k.split(".")[1:3]) for k in fig if k.startswith("tuned.") and k.endswith(".budget")))
    return [*TUNED_CASES, *(p for p in found if p not in TUNED_CASES)]


def _tuned_ratio(fig, robot: str, setting: str, num: str, den: str, *, at_most: float | None = None,
                 at_least: float | None = None) -> tuple[str, bool | None, dict]:
    """(value text, verdict, figures used) of worst(num) / worst(den) at an equal budget; a
    controller with no completed trial counts as worse."""
    prefix = f"tuned.{robot}.{setting}"
    keys = [f"{prefix}.budget"] + [f"{prefix}.{c}.{s}" for c in (num, den) for s in ("worst", "completed")]
    used = {k: fig.get(k) for k in keys if k in fig}
    if f"{prefix}.budget" not in fig:
        return _missing(f"no tuning of {robot} ({setting})"), None, used
    done = {c: fig.get(f"{prefix}.{c}.completed") for c in (num, den)}
    if done[num] is None or done[den] is None:
        return _missing(f"{num} or {den} not tuned"), None, used
    if not done[num] or not done[den]:
        failed = [c for c in (num, den) if not done[c]]
        text = f"no completed trial of {' and '.join(failed)}"
        if len(failed) == 2:
            return text, None, used
        worse_is_num = failed == [num]
        return text, (not worse_is_num) if at_most is not None else worse_is_num, used
    ratio = fig[f"{prefix}.{num}.worst"] / fig[f"{prefix}.{den}.worst"]
    text = f"{ratio:.3g}x ({fig[f'{prefix}.{num}.worst']:.3g} / {fig[f'{prefix}.{den}.worst']:.3g} mm)"
    return text, bool(ratio <= at_most) if at_most is not None else bool(ratio >= at_least), used


def _equal_budget(fig) -> tuple[Claim, ...]:
    """The two comparisons of the paper at an equal tuning budget, per tuned (robot, setting)."""
    out = []
    for robot, setting in _tuned_pairs(fig):
        budget = fig.get(f"tuned.{robot}.{setting}.budget")
        each = f"each controller at its best of {budget:.0f} trials" if budget else "each controller at its best trial"
        basis = (f"{each} (the same sampler, seed, batches, training runs and torque limits), the worst training "
                 f"run's worst-axis last-period max error, setting {setting}")
        value, holds, used = _tuned_ratio(fig, robot, setting, "nn", "id", at_most=NEAR)
        out.append(Claim(f"nn-near-id-tuned-{robot}-{setting}",
                         f"At an equal tuning budget the NN controller tracks within {NEAR:g}x of inverse dynamics "
                         f"({robot}, {setting}).", "paper §4.1, at an equal tuning budget (ours)",
                         f"NN / inverse dynamics, {basis}, <= {NEAR:g}", value, holds, used))
        value, holds, used = _tuned_ratio(fig, robot, setting, "pdg", "nn", at_least=SEVERAL)
        out.append(Claim(f"pdg-worse-tuned-{robot}-{setting}",
                         f"At an equal tuning budget PD + gravity is several times worse than the NN controller "
                         f"({robot}, {setting}).", "paper §4.1, at an equal tuning budget (ours)",
                         f"PD + gravity / NN, {basis}, >= {SEVERAL:g} (no completed trial counts as worse)",
                         value, holds, used))
    return tuple(out)


def evaluate_claims(figures: Mapping[str, float | None]) -> tuple[Claim, ...]:
    """The verdict of every claim of :data:`CLAIMS` from ``figures`` (:func:`claim_figures`),
    then the equal-budget claims (one pair per tuned robot and setting)."""
    return tuple(make(figures) for make in CLAIMS) + _equal_budget(figures)


def compute_claims(study=None, studies: Mapping | None = None, lyapunov=None, theorem=None,
                   tunes: Mapping | None = None) -> tuple[Claim, ...]:
    """:func:`evaluate_claims` of :func:`claim_figures`. The real-time claims come from the
    ``realtime`` and ``observer`` studies (which vary the model error too), not from the report's
    §4.2 comparison; the equal-budget ones from ``tunes``."""
    return evaluate_claims(claim_figures(study, studies, lyapunov, theorem, tunes))


def format_claims(claims) -> str:
    """The claims as plain text, one block per claim (``ospnn study claims``)."""
    lines = []
    for c in claims:
        verdict = "holds" if c.holds else "FAILS" if c.holds is False else "n/a"
        lines += [f"[{verdict}] {c.id}: {c.claim} ({c.source})", f"    criterion: {c.criterion}",
                  f"    ours:      {c.value}"]
    held = sum(c.holds is True for c in claims)
    failed = sum(c.holds is False for c in claims)
    lines.append(f"{held} hold, {failed} fail, {len(claims) - held - failed} undecided, of {len(claims)} claims")
    return "\n".join(lines)
