"""The report's discussion, generated from the numbers: every sentence is computed, none hand-written."""

from __future__ import annotations

from collections.abc import Mapping

from ospnn.analysis.verify import VerifyResult
from ospnn.sim.bench import BenchFigures
from ospnn.sim.metrics import AXES, AxisErrors, RunMetrics
from ospnn.sim.study import RealtimeComparison, StudySummary
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS


def _name(c: str) -> str:
    return CONTROLLER_NAMES[c]


def _ratio(a: float, b: float) -> str:
    if b == 0 or a == 0:
        return "–"
    r = a / b
    if 0.95 <= r <= 1.05:
        return f"within {abs(r - 1) * 100:.1f} %"
    return f"{r:.1f}× larger" if r >= 1 else f"{1 / r:.1f}× smaller"


def _winner(values: dict[str, float]) -> tuple[str, str | None]:
    """(best, runner-up) controller ids by smallest value."""
    order = sorted(values, key=lambda c: values[c])
    return order[0], (order[1] if len(order) > 1 else None)


def _errors(m: RunMetrics, whole_run: bool) -> AxisErrors:
    return m.max_abs_error_mm if whole_run else m.steady_max_abs_error_mm


def table_sentences(controllers: Mapping[str, RunMetrics], paper: Mapping[str, AxisErrors] | None,
                    what: str) -> list[str]:
    """Which controller has the smallest maximum error per axis, whole run and steady state."""
    out = []
    ok = {c: m for c, m in controllers.items() if not m.diverged}
    for c, m in controllers.items():
        if m.diverged:
            out.append(f"{what}: {_name(c)} diverged at t = {m.t_end_s:.2f} s "
                       f"({m.detail or m.status}); its figures cover the run up to then and it is "
                       "left out of the comparisons below.")
    if len(ok) < 1:
        return out
    for whole, label in ((True, "over the whole run"), (False, "in the last period")):
        parts = []
        for a in AXES:
            vals = {c: _errors(m, whole)[a] for c, m in ok.items()}
            best, second = _winner(vals)
            text = f"{a.upper()}: {_name(best)} {vals[best]:.2f} mm"
            if second is not None:
                text += f" (next {_name(second)} {vals[second]:.2f} mm, {_ratio(vals[second], vals[best])})"
            parts.append(text)
        out.append(f"{what}, smallest maximum position error {label}: " + "; ".join(parts) + ".")
    if paper:
        common = [c for c in ok if c in paper]
        if len(common) >= 2:
            for whole, label in ((True, "whole run"), (False, "last period")):
                agree, detail = 0, []
                for a in AXES:
                    ours, _ = _winner({c: _errors(ok[c], whole)[a] for c in common})
                    theirs, _ = _winner({c: paper[c][a] for c in common})
                    agree += ours == theirs
                    detail.append(f"{a.upper()} ours {_name(ours)}, paper {_name(theirs)}")
                out.append(f"{what}: the best controller per axis ({label}) matches the paper's on {agree} of "
                           f"{len(AXES)} axes ({'; '.join(detail)}).")
        for c in common:
            ratios = [ok[c].max_abs_error_mm[a] / paper[c][a] for a in AXES if paper[c][a] > 0]
            if ratios:
                out.append(f"{what}: {_name(c)}'s maximum errors are {min(ratios):.2f}–{max(ratios):.2f} times "
                           "the paper's (whole run, per axis).")
    return out


def paper_claim_sentences(controllers: Mapping[str, RunMetrics]) -> list[str]:
    """The paper's qualitative Table 1 claim, checked: NN comparable to inverse dynamics
    (last-period per-axis maximum within 2x of ID's) and PD + gravity several times worse."""
    ids = CONTROLLERS
    if not all(c in controllers and not controllers[c].diverged for c in ids):
        return []
    steady = {c: controllers[c].steady_max_abs_error_mm for c in ids}
    axes = [a for a in AXES if steady["id"][a] > 0]
    within = [a.upper() for a in axes if steady["nn"][a] <= 2 * steady["id"][a]]
    pdg_ratio = [steady["pdg"][a] / steady["id"][a] for a in axes]
    return [
        f"The paper's claim that the NN controller is comparable to inverse dynamics holds here on "
        f"{len(within)} of {len(axes)} axes (last-period maximum within 2× of inverse dynamics' on "
        f"{', '.join(within) or 'none'}).",
        f"PD + gravity is {min(pdg_ratio):.1f}–{max(pdg_ratio):.1f}× worse than inverse dynamics per axis "
        "(last period).",
    ]


def discussion(study: StudySummary, realtime: RealtimeComparison | None, analysis: VerifyResult | None,
               bench: BenchFigures | None, paper_table1: Mapping[str, AxisErrors],
               paper_table2: Mapping[str, AxisErrors]) -> list[str]:
    """Bullet sentences computed from the report's inputs (``None``: the input is not available)."""
    out = paper_claim_sentences(study.controllers)
    out += table_sentences(study.controllers, paper_table1, "Simulation (§4.1)")
    nn = study.controllers.get("nn")
    if nn and not nn.diverged:
        whole = nn.max_abs_error_mm.largest()
        steady = nn.steady_max_abs_error_mm.largest()
        if steady > 0:
            out.append(f"The NN controller's largest axis error is {whole:.2f} mm over the whole run and "
                       f"{steady:.2f} mm in the last period ({_ratio(steady, whole)}).")
    orient = {c: m.max_orientation_error_deg for c, m in study.controllers.items() if not m.diverged}
    if orient:
        best, _ = _winner(orient)
        worst = max(orient, key=orient.get)
        out.append(f"Orientation is held best by {_name(best)} (max {orient[best]:.3f}°) and worst by "
                   f"{_name(worst)} (max {orient[worst]:.3f}°).")
    if realtime is not None:
        for est, entry in realtime.estimators.items():
            out += table_sentences(entry.controllers, paper_table2, f"Real time, velocity from {est}")
        rows: dict[str, dict[str, float]] = {}
        for est, entry in realtime.estimators.items():
            for c, m in entry.controllers.items():
                if not m.diverged:
                    rows.setdefault(c, {})[est] = m.max_abs_error_mm.largest()
        for c, per_est in rows.items():
            if len(per_est) >= 2:
                best, second = _winner(per_est)
                out.append(f"For {_name(c)} the best velocity estimate is {best} (largest axis error "
                           f"{per_est[best]:.2f} mm, against {per_est[second]:.2f} mm with {second}).")
            sim_m = study.controllers.get(c)
            if sim_m and not sim_m.diverged and per_est:
                best = min(per_est, key=per_est.get)
                sim_peak = sim_m.max_abs_error_mm.largest()
                out.append(f"{_name(c)}: real-time emulation ({best}) vs simulation, largest axis error "
                           f"{per_est[best]:.2f} mm vs {sim_peak:.2f} mm ({_ratio(per_est[best], sim_peak)}).")
    if analysis is not None:
        held = [p for p, v in analysis.properties.items() if v.holds]
        failed = [p for p, v in analysis.properties.items() if not v.holds]
        out.append(f"Properties verified to hold: {', '.join(held) or 'none'}"
                   + (f"; not holding: {', '.join(failed)}." if failed else "."))
        ly = analysis.lyapunov
        pieces = []
        for value, label in ((ly.fraction_r_within_br, "of the samples have ‖r‖ ≤ b_r"),
                             (ly.fraction_Z_within_bZ, "have ‖Z̃‖ ≤ b_Z̃"),
                             (ly.fraction_Vdot_negative_outside, "of the samples outside the bound have V̇ < 0")):
            if value is not None:
                pieces.append(f"{100 * value:.1f} % {label}")
        if pieces:
            out.append("Lyapunov bound (56)–(57): " + ", ".join(pieces) + ".")
    if bench is not None and bench.controllers:
        sp = {c: m.speedup for c, m in bench.controllers.items()}
        rtf = {c: m.compiled_real_time_factor for c, m in bench.controllers.items()}
        slow = min(rtf, key=rtf.get)
        out.append(f"The compiled loop is {min(sp.values()):.0f}–{max(sp.values()):.0f}× faster than the Python "
                   f"reference per control step; the slowest controller, {_name(slow)}, still runs "
                   f"{rtf[slow]:.0f}× faster than real time.")
    return out
