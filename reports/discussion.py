"""The report's discussion: short paragraphs grouped by claim, every sentence computed from the numbers.

:func:`discussion` returns ``[(topic, [sentence, ...]), ...]``: the §4.1 simulation, §4.2 real
time, the theory (§3: properties, bounds, the sampled loop), the studies and computation; each
paragraph ends with the verdicts of the claims (:mod:`ospnn.analysis.claims`) that belong to it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from ospnn.core.results import Unavailable
from ospnn.reports.pdf import num
from ospnn.sim.metrics import AXES, AxisErrors, RunMetrics
from ospnn.symbolic.problem import CONTROLLER_NAMES

TOPICS = ("Tracking in simulation (§4.1)", "Real time (§4.2)", "Theory (§3)", "Studies", "At equal tuning budget",
          "Computation")
TUNED_CLAIMS = {"nn-near-id-tuned": "“the NN tracks within 2× of inverse dynamics”",
                "pdg-worse-tuned": "“PD + gravity is several times worse than the NN”"}
"""The equal-budget claims (``<prefix>-<robot>-<setting>``, one per tuned pair), said in one sentence each."""


def _name(c: str) -> str:
    return CONTROLLER_NAMES[c]


def _n(v: float, sig: int = 2) -> str:
    return "–" if v is None or not math.isfinite(v) else num(v, sig)


def _worst(m: RunMetrics, whole: bool = False) -> tuple[float, str]:
    errs = m.max_abs_error_mm if whole else m.steady_max_abs_error_mm
    a = max(AXES, key=lambda k: errs[k])
    return errs[a], a


def _topic(claim) -> str:
    """Which paragraph a claim belongs to, by its source."""
    if any(claim.id.startswith(prefix + "-") for prefix in TUNED_CLAIMS):
        return TOPICS[4]
    src = claim.source.lower()
    if "4.2" in src or "table 2" in src:
        return TOPICS[1]
    if "4.1" in src or "table 1" in src:
        return TOPICS[0]
    if "§3" in src or "(5" in src or "lyapunov" in src or "property" in src:
        return TOPICS[2]
    if "bench" in claim.id or "speed" in claim.id:
        return TOPICS[5]
    return TOPICS[3]


def tracking_sentences(controllers: Mapping[str, RunMetrics], paper: Mapping[str, AxisErrors] | None,
                       setting: str) -> list[str]:
    """NN against inverse dynamics and PD + gravity in the last period, and ours against the paper's."""
    out = []
    ok = {c: m for c, m in controllers.items() if not m.diverged}
    for c, m in controllers.items():
        if m.diverged:
            out.append(f"{_name(c)} {setting} stopped at t = {m.t_end_s:.2f} s ({m.detail or m.status}); "
                       "its figures cover the run up to then.")
    if "id" in ok and "nn" in ok:
        nn, a = _worst(ok["nn"])
        ref = ok["id"].steady_max_abs_error_mm[a]
        ratio = nn / ref if ref > 0 else math.inf
        out.append(f"In the last period {setting} the NN controller's worst axis ({a}) reaches {_n(nn)} mm against "
                   f"{_n(ref)} mm for inverse dynamics on that axis ({_n(ratio)}×)"
                   + (f", while PD + gravity reaches {_n(_worst(ok['pdg'])[0])} mm." if "pdg" in ok else "."))
    elif ok:
        best = min(ok, key=lambda c: _worst(ok[c])[0])
        out.append(f"{_name(best)} tracks best {setting} ({_n(_worst(ok[best])[0])} mm worst axis, last period).")
    if paper:
        ratios = {c: ok[c].max_abs_error_mm.largest() / paper[c].largest() for c in ok
                  if c in paper and paper[c].largest() > 0}
        if ratios:
            out.append("Over the whole run our worst-axis errors are " + ", ".join(
                f"{_n(r)}× the paper's for {_name(c)}" for c, r in ratios.items()) + ".")
    return out


def discussion(inp) -> list[tuple[str, list[str]]]:
    """The discussion's paragraphs (topic, sentences) from the report's inputs (:class:`ReportInputs`)."""
    para: dict[str, list[str]] = {t: [] for t in TOPICS}
    study = inp.findings.tracking
    para[TOPICS[0]] += tracking_sentences(study.controllers, study.paper_table1_mm, "in simulation")
    rt = None if isinstance(inp.findings.realtime, Unavailable) else inp.findings.realtime
    if rt is None:
        para[TOPICS[1]].append(f"No real-time emulation results in this report ({inp.findings.realtime.reason}).")
    elif rt.estimators:
        main = "diff-lpf" if "diff-lpf" in rt.estimators else next(iter(rt.estimators))
        para[TOPICS[1]] += tracking_sentences(rt.estimators[main].controllers, rt.paper_table2_mm,
                                              f"with velocity from {main}")
        per: dict[str, dict[str, float]] = {}
        for est, entry in rt.estimators.items():
            for c, m in entry.controllers.items():
                if not m.diverged:
                    per.setdefault(c, {})[est] = _worst(m)[0]
        vals = per.get("nn", {})
        if len(vals) >= 2:
            best = min(vals, key=vals.get)
            worst = max(vals, key=vals.get)
            para[TOPICS[1]].append(f"The NN controller does best with the {best} estimate ({_n(vals[best])} mm) and "
                                   f"worst with {worst} ({_n(vals[worst])} mm).")
    analysis = None if isinstance(inp.findings.analysis, Unavailable) else inp.findings.analysis
    if analysis is None:
        para[TOPICS[2]].append(f"No property verification results in this report ({inp.findings.analysis.reason}).")
    else:
        held = [p for p, v in analysis.properties.items() if v.holds]
        failed = [p for p, v in analysis.properties.items() if not v.holds]
        para[TOPICS[2]].append(f"Properties verified to hold: {', '.join(held) or 'none'}"
                               + (f"; not holding: {', '.join(failed)}." if failed else "."))
        b = analysis.lyapunov.bounds
        if b.max_r_norm_post_transient and math.isfinite(b.br):
            para[TOPICS[2]].append(
                f"The ultimate bound b_r = {_n(b.br, 3)} contains the run "
                + (f"({100 * b.fraction_r_within_br:.1f} % of the samples) " if b.fraction_r_within_br is not None
                   else "")
                + f"but is {_n(b.br / b.max_r_norm_post_transient)}× the largest ‖r‖ after the transient: it proves "
                "boundedness, not accuracy.")
        th = analysis.theorem
        if th is not None:
            search = th.search
            found = (f"a state with V̇ = {_n(search.largest_Vdot, 3)} > 0, whose positive part is the orientation "
                     "error's rate that (55) leaves out" if search.counterexample
                     else f"no counterexample in {search.starts} starts")
            para[TOPICS[2]].append(
                f"Over the region ‖w‖ reaches {_n(th.region.ratio)}× the run's w_M; with that w_M, the search for a "
                f"counterexample under the theorem's assumptions found {found}.")
        lin = analysis.linear
        if lin.kv_limit_realtime_filter is not None:
            para[TOPICS[2]].append(
                f"Sampled at {_n(lin.configured.rate_hz, 3)} Hz with one step of delay, the inverse-dynamics loop "
                f"tolerates Kv up to {_n(lin.kv_limits.no_filter_at_rate, 3)} 1/s, but only "
                f"{_n(lin.kv_limit_realtime_filter, 3)} 1/s behind the {_n(lin.configured.realtime_filter_hz, 3)} Hz "
                "velocity filter, which is why the real-time gains are lower.")
    studies = inp.findings.studies
    if isinstance(studies, Unavailable):
        para[TOPICS[3]].append(f"No study results in this report ({studies.reason}).")
    else:
        from ospnn.reports import comparison as rstudies

        simulated = rstudies.simulated_worst(inp.findings.tracking)
        for name, s in studies.items():
            if name == "seeds":  # a spread, not a finding: its section says it
                continue
            topic = TOPICS[1] if name in ("realtime", "observer") else TOPICS[3]
            para[topic].append(rstudies.answer(s, simulated))
    b = inp.findings.bench
    if b is not None and b.controllers:
        rtf = {c: m.compiled_real_time_factor for c, m in b.controllers.items()}
        slow = min(rtf, key=rtf.get)
        sp = [m.speedup for m in b.controllers.values()]
        para[TOPICS[5]].append(f"The compiled loops are {_n(min(sp))}–{_n(max(sp))}× faster than the Python "
                               f"reference; the slowest, {_name(slow)}, still runs {_n(rtf[slow])}× faster than "
                               "real time.")
    claims = inp.findings.claims
    if isinstance(claims, Unavailable):
        para[TOPICS[0]].append(f"The claims table is not available ({claims.reason}).")
    else:
        by_topic: dict[str, list] = {}
        for c in claims or ():
            by_topic.setdefault(_topic(c), []).append(c)
        for topic, group in by_topic.items():
            para[topic] += tuned_sentences(group) if topic == TOPICS[4] else [verdict_sentence(group)]
    return [(t, s) for t, s in para.items() if s]


def tuned_sentences(claims) -> list[str]:
    """One sentence per kind of equal-budget claim: where it holds and where not, with its ratio
    (NN / inverse dynamics, PD + gravity / NN) per tuned robot and setting."""
    out = []
    for prefix, text in TUNED_CLAIMS.items():
        mine = [c for c in claims if c.id.startswith(prefix + "-")]
        parts = []
        for verdict, word in ((True, "holds on"), (False, "does not hold on"), (None, "cannot be decided on")):
            cases = [c.id[len(prefix) + 1:].replace("-", " ", 1) + ("" if verdict is None else f" ({c.value.split(' (')[0]})")
                     for c in mine if c.holds is verdict]
            if cases:
                parts.append(f"{word} {', '.join(cases)}")
        if parts:
            out.append(f"With every controller tuned at the same budget, {text} " + "; ".join(parts) + ".")
    return out


def verdict_sentence(claims) -> str:
    """One sentence for a paragraph's claims: which hold, which do not, which cannot be decided
    (their figures are in the text before it and in the claims table)."""
    parts = []
    for verdict, word in ((True, "holds"), (False, "does not hold"), (None, "cannot be decided")):
        texts = [f"“{c.claim.rstrip('.')}”" for c in claims if c.holds is verdict]
        if texts:
            many = len(texts) > 1
            word = {"holds": "hold", "does not hold": "do not hold", "cannot be decided": "cannot be decided"}[word] \
                if many else word
            parts.append(f"{'; '.join(texts)} {word}")
    return "Claims: " + "; ".join(parts) + "."
