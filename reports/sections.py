"""The report's sections as platypus flowables, from the collected inputs (:class:`ReportInputs`).

Rendering only: every number comes from the typed results (:class:`~ospnn.sim.tracking.TrackingSummary`,
:class:`~ospnn.analysis.verify.VerifyResult`, ...); a missing optional input is an
:class:`~ospnn.reports.inputs.Unavailable` and its section says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from numbers import Real

import numpy as np
import pinocchio as pin
from reportlab.lib.units import cm
from reportlab.platypus import KeepTogether, PageBreak, Paragraph

from ospnn.core.config import Config, flatten
from ospnn.core.results import Unavailable, to_data
from ospnn.reports import figures as rfig
from ospnn.reports.discussion import discussion
from ospnn.reports.pdf import (
    TEXT_WIDTH, FigureStore, _escape, contents, figure_block, not_available, num, para, plain, spacer, styles, table,
)
from ospnn.analysis.lyapunov import GOOD_FIT_RESIDUAL
from ospnn.sim.metrics import AXES, AxisErrors, RunMetrics
from ospnn.sim.comparison import STUDIES
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS


def fmt(v, digits: int = 4) -> str:
    """A value as table text: numbers to ``digits`` significant digits, arrays summarised."""
    if v is None or isinstance(v, (Real, np.bool_)):
        text = num(v, digits)
        # a table of raw values: no trailing zeros (21.25, not 21.2500)
        return text.rstrip("0").rstrip(".") if "." in text and "e" not in text else text
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        flat = np.asarray(v, dtype=object).ravel().tolist() if v else []
        if all(isinstance(x, Real) and not isinstance(x, bool) for x in flat):
            if len(flat) <= 6:
                return "[" + ", ".join(fmt(x, 3) for x in flat) + "]"
            arr = np.asarray(flat, dtype=float)
            return f"{len(flat)} values, {fmt(float(np.nanmin(arr)), 3)} … {fmt(float(np.nanmax(arr)), 3)}"
        return ", ".join(fmt(x) for x in v)
    return str(v)


def flat_rows(tree) -> list[tuple[str, object]]:
    """A result's JSON structure (:func:`ospnn.core.results.to_data`) as (dotted key, value) rows."""
    return list(flatten(to_data(tree)).items())


def config_diffs(config: Config) -> list[tuple[str, str]]:
    """(dotted key, "value (default)") for every value of ``config`` that differs from the defaults."""
    ours, default = flatten(config.to_dict()), flatten(Config().to_dict())
    return [(k, f"{fmt(v)} ({fmt(default.get(k))})") for k, v in ours.items() if v != default.get(k)]


def kv_table(rows: list[tuple[str, object]], header=("quantity", "value"), widths=(0.45, 0.55)) -> object:
    return table([list(header)], [[k, fmt(v)] for k, v in rows],
                 col_widths=[TEXT_WIDTH * w for w in widths], numeric_from=1, wrap_text=True)


def _records(v) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def records_table(name: str, records: list[dict]) -> list:
    """A list of dicts (e.g. a sweep) as its own table, one row per record."""
    keys: list[str] = []
    for rec in records:
        for k in flatten(rec):
            if k not in keys:
                keys.append(k)
    flat = [flatten(rec) for rec in records]
    if len(keys) > 7 and len(records) <= 6:  # wide and short: one column per record instead
        t = table([["key", *(str(i + 1) for i in range(len(flat)))]],
                  [[k, *(fmt(r.get(k)) for r in flat)] for k in keys], numeric_from=1, font_size=7.5)
    else:
        t = table([keys], [[fmt(r.get(k)) for k in keys] for r in flat], numeric_from=0, font_size=7.5)
    return [plain(f"{name}:", "small"), t, spacer()]


def generic(rows: list[tuple[str, object]], header=("quantity", "value")) -> list:
    """Flattened results as a key/value table; lists of records as their own tables after it."""
    simple = [(k, v) for k, v in rows if not _records(v)]
    out = [kv_table(simple, header), spacer()] if simple else []
    for k, v in rows:
        if _records(v):
            out += records_table(k, list(v))
    return out


def _ctrls(controllers: Mapping) -> list[str]:
    """The controller ids present, in :data:`ospnn.symbolic.problem.CONTROLLERS` order."""
    return [c for c in CONTROLLERS if c in controllers]


# ----------------------------------------------------------------------------- 2. model

NEGLIGIBLE = 1e-12
"""Parameters below this magnitude are rounding residue of frame changes, printed as 0."""


def _alpha(a: float) -> str:
    for k, text in ((0.5, "π/2"), (-0.5, "−π/2"), (1.0, "π"), (-1.0, "−π")):
        if abs(a - k * math.pi) < 1e-12:
            return text
    return _param(a)


def _param(v: float) -> str:
    """A model parameter to 6 significant digits (the published sets have at most 5)."""
    return fmt(0.0 if abs(v) < NEGLIGIBLE else float(v), 6)


def _joint_kind(joint) -> str:
    return joint.shortname().removeprefix("JointModel")


def parameter_tables(description) -> list:
    """The parameters the loaded model uses, from its Pinocchio model and drive data (any robot)."""
    pm = description.pin_model
    joints = range(1, pm.njoints)
    out = [plain("Kinematics as loaded: each joint's placement in its parent joint's frame at q = 0 "
                 "(translation, then the rotation as roll, pitch, yaw about x, y, z) and its type.")]
    rows = []
    for j in joints:
        placement = pm.jointPlacements[j]
        rpy = pin.rpy.matrixToRpy(placement.rotation)
        rows.append([pm.names[j], pm.names[pm.parents[j]], _joint_kind(pm.joints[j]),
                     *(_param(x) for x in placement.translation), *(_alpha(a) for a in rpy)])
    out.append(table([["joint", "parent", "type", "x (m)", "y (m)", "z (m)", "roll (rad)", "pitch (rad)",
                       "yaw (rad)"]], rows, numeric_from=3, font_size=7.5))
    out.append(spacer())
    out.append(plain("Inertial parameters as loaded: the body each joint moves (links rigidly attached "
                     "merged), in the joint's frame: mass m, centre of mass c, inertia about the centre of mass; "
                     f"magnitudes below {NEGLIGIBLE:g} printed as 0."))
    rows = []
    for j in joints:
        body = pm.inertias[j]
        inertia = np.asarray(body.inertia)
        rows.append([pm.names[j], _param(body.mass), *(_param(x) for x in body.lever),
                     *(_param(inertia[a, b]) for a, b in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)))])
    out.append(table([["joint", "m (kg)", "c x (m)", "c y (m)", "c z (m)", "Ixx (kg m²)", "Iyy (kg m²)",
                       "Izz (kg m²)", "Ixy (kg m²)", "Ixz (kg m²)", "Iyz (kg m²)"]], rows, font_size=7))
    out.append(spacer())
    fr = description.friction
    out.append(plain("Limits and drives, joint side, as loaded (armature G² Jm on M's diagonal, friction (6) per "
                     "joint: viscous G² B, Coulomb |G| Tc):"))
    out.append(table([["joint", "min (deg)", "max (deg)", "armature (kg m²)", "G", "viscous (N m s/rad)",
                       "Coulomb+ (N m)", "Coulomb− (N m)"]],
                     [[name, fmt(math.degrees(lo)), fmt(math.degrees(hi)), fmt(float(arm)), fmt(float(gear)),
                       fmt(float(visc)), fmt(float(cp)), fmt(float(cn))]
                      for name, lo, hi, arm, gear, visc, cp, cn in zip(
                          description.joint_names, description.lower, description.upper, description.armature,
                          description.gear_ratio, fr.viscous, fr.coulomb_pos, fr.coulomb_neg)]))
    return out


# ----------------------------------------------------------------------------- 4. simulation


def vs_paper_table(controllers: Mapping[str, RunMetrics], paper: Mapping[str, AxisErrors]) -> object:
    """Per axis: ours whole run, ours last period, paper, for each controller (mm)."""
    ids = _ctrls(controllers)
    head1 = ["axis"]
    head2 = [""]
    spans = [((0, 0), (0, 1))]
    for i, c in enumerate(ids):
        head1 += [CONTROLLER_NAMES[c], "", ""]
        head2 += ["ours, whole run", "ours, last period", "paper"]
        spans.append(((1 + 3 * i, 0), (3 + 3 * i, 0)))
    rows = []
    bold = []
    ok = [c for c in ids if not controllers[c].diverged]
    for r, a in enumerate(AXES):
        row = [a.upper()]
        for c in ids:
            m = controllers[c]
            ours = ["diverged †", "diverged †"] if m.diverged else [
                f"{m.max_abs_error_mm[a]:.2f}", f"{m.steady_max_abs_error_mm[a]:.2f}"]
            row += [*ours, f"{paper[c][a]:.1f}" if c in paper else "–"]
        rows.append(row)
        if ok:
            best = min(ok, key=lambda c: controllers[c].max_abs_error_mm[a])
            bold.append((1 + 3 * ids.index(best), r))
    w0 = 1.2 * cm
    w = (TEXT_WIDTH - w0) / (3 * len(ids))
    return table([head1, head2], rows, spans=spans, col_widths=[w0] + [w] * (3 * len(ids)), font_size=7.5,
                 highlight=bold)


def diverged_note(controllers: Mapping[str, RunMetrics]) -> str:
    """Caption text for diverged runs (their figures cover the run until it stopped)."""
    notes = [f"{CONTROLLER_NAMES[c]} {m.stop_text}" for c, m in controllers.items() if m.diverged]
    return (" † " + _escape("; ".join(notes)) + " (no error figures: the run did not finish).") if notes else ""


def detail_table(controllers: Mapping[str, RunMetrics], velocity: bool = False) -> object:
    """RMS errors, orientation, simulated time and status per controller (and the velocity
    estimate's RMS error with ``velocity``)."""
    rows = []
    for c in _ctrls(controllers):
        m = controllers[c]
        if m.diverged:
            row = [CONTROLLER_NAMES[c], *(["diverged"] * (5 + velocity))]
        else:
            row = [CONTROLLER_NAMES[c], *(f"{m.rms_error_mm[a]:.2f}" for a in AXES), f"{m.max_orientation_error_deg:.3f}"]
            if velocity:
                row.append(fmt(m.velocity_rms_error))
        row += [f"{m.t_end_s:.2f}", m.status]
        rows.append(row)
    head = ["controller", "RMS X (mm)", "RMS Y (mm)", "RMS Z (mm)", "max orient. (deg)",
            *(("velocity RMS error (rad/s)",) if velocity else ()), "simulated (s)", "status"]
    return table([head], rows, wrap_text=False, font_size=7.5)


# ----------------------------------------------------------------------------- small helpers

ROBOT_NAMES = {"puma560": "PUMA 560", "ur5": "UR5", "panda": "Franka Panda"}
"""The studies in report order (:data:`ospnn.sim.comparison.STUDIES`; kept here so the report needs no sim import
to lay out a section whose input is missing)."""


def robot_name(inp) -> str:
    name = inp.findings.model_summary.robot
    return ROBOT_NAMES.get(str(name), str(name))


def pct(v) -> str:
    return "–" if v is None else f"{100 * float(v):.1f} %"


def answer(text: str):
    """The one- or two-sentence answer a section opens with (literal text)."""
    return plain(text, "answer")


def caption(label: str, text: str):
    """A caption: bold label, then literal text."""
    return para(f"<b>{_escape(label)}</b> {_escape(text)}", "caption")


def _avail(x):
    return None if isinstance(x, Unavailable) else x


def _worst(m: RunMetrics, whole: bool = False) -> tuple[float, str]:
    errs = m.max_abs_error_mm if whole else m.steady_max_abs_error_mm
    a = max(AXES, key=lambda k: errs[k])
    return errs[a], a


def main_estimator(rt) -> str | None:
    """The §4.2 estimator of the summary: the paper's (backward difference and low-pass) when present."""
    if rt is None or not rt.estimators:
        return None
    return "diff-lpf" if "diff-lpf" in rt.estimators else next(iter(rt.estimators))


def retuned_gains_line(config, observer_config) -> str:
    """How the observer scenario's NN gains differ from §4.1's, in one line."""
    a, b = config.controllers.nn, observer_config.controllers.nn
    parts = []
    for name, label in (("F", "F"), ("G", "G"), ("kappa", "κ"), ("kv", "Kv"), ("lam", "Λ"), ("lam_i", "Λi")):
        x, y = np.atleast_1d(np.asarray(getattr(a, name), float)), np.atleast_1d(np.asarray(getattr(b, name), float))
        if x.shape != y.shape or np.allclose(x, y):
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            r = y / x
        changed = np.isfinite(r) & ~np.isclose(r, 1)
        if not changed.any():
            continue
        r = r[changed]
        lo, hi = float(r.min()), float(r.max())
        where = "" if changed.all() else f" on {int(changed.sum())} of {len(changed)} entries"
        if abs(hi / lo - 1) < 0.02:
            parts.append((f"{label} {1 / lo:.2g}× lower" if lo < 1 else f"{label} {lo:.2g}× higher") + where)
        else:
            parts.append(f"{label} ×{lo:.2g}–{hi:.2g}{where}")
    return ", ".join(parts) if parts else "the §4.1 gains"


# ----------------------------------------------------------------------------- summary


VERDICT = {True: ("holds", "#1a7f37"), False: ("fails", "#c62828"), None: ("undecided", "#8a6d00")}


def claims_table(claims) -> object:
    from reportlab.lib.styles import ParagraphStyle

    cell = ParagraphStyle("claimcell", parent=styles()["cell"], fontSize=7.2, leading=8.8)
    rows = []
    for c in claims:
        text, colour = VERDICT[c.holds]
        rows.append([Paragraph(_escape(c.claim), cell), Paragraph(_escape(c.source), cell),
                     Paragraph(_escape(c.criterion), cell), Paragraph(_escape(c.value), cell),
                     Paragraph(f'<font color="{colour}"><b>{text}</b></font>', cell)])
    widths = [0.27, 0.105, 0.29, 0.22, 0.115]
    return table([["claim", "source", "criterion", "our figure", "verdict"]], rows,
                 col_widths=[TEXT_WIDTH * w for w in widths], numeric_from=5)


def summary_section(inp, store: FigureStore) -> list:
    st = inp.findings.tracking
    sc = st.scenario
    cfg = inp.findings.config
    rt = _avail(inp.findings.realtime)
    robot = robot_name(inp)
    out = [
        para(f"Operational-space NN adaptive motion control of the {_escape(robot)}", "title"),
        plain("ospnn reproduction of “Operational space NN adaptive motion control” (17th IFAC World Congress, "
              f"Seoul, 2008) · built {inp.date} · configuration {cfg.digest()}", "subtitle"),
        para("Summary", "H1"),
    ]
    ran = [f"the §4.1 simulation ({len(st.controllers)} controllers)"]
    if rt is not None:
        ran.append(f"the §4.2 real-time emulation ({len(rt.estimators)} velocity estimators)")
    studies = _avail(inp.findings.studies)
    if studies:
        ran.append(f"{len(studies)} studies ({sum(len(s.frame) for s in studies.values())} runs)")
    if _avail(inp.findings.analysis) is not None:
        ran.append("the verification of P1–P4 and the Lyapunov bounds")
    out.append(plain(
        f"Reproduced: the paper's circle tracking task on the {robot} ({inp.findings.model_summary.nv} joints, frame "
        f"'{inp.findings.model_summary.frame}'): a {sc.radius_m * 100:g} cm circle in the {sc.plane} plane every "
        f"{sc.period_s:g} s at constant orientation, tracked by inverse dynamics, PD + gravity and the NN adaptive "
        f"controller in operational space. This report ran {', '.join(ran)}. Our scenario: choices the paper leaves "
        f"open (gains, rates, network sizes, friction details, sensing) are ospnn's, listed in Appendix A.2."))
    out.append(KeepTogether([
        para("Table S1. §4.1 simulation against the paper's Table 1", "H3"),
        vs_paper_table(st.controllers, st.paper_table1_mm),
        caption("Table S1.", "Maximum absolute position error per axis (mm): ours over the whole run, ours over "
                "the last full period, and the paper's Table 1; bold: our smallest per axis (whole run)."
                + _plain_note(st.controllers)),
    ]))
    est = main_estimator(rt)
    if est is not None and rt.estimators[est].controllers:
        out.append(KeepTogether([
            para(f"Table S2. §4.2 real time ({_escape(est)}) against the paper's Table 2", "H3"),
            vs_paper_table(rt.estimators[est].controllers, rt.paper_table2_mm),
            caption("Table S2.", f"Maximum absolute position error per axis (mm) with velocity from {est} "
                    "(backward difference and low-pass filter, as on the paper's robot), ours (whole run, last "
                    "period) beside the paper's Table 2 (measured on the real PUMA 560). Every estimator: §7."
                    + _plain_note(rt.estimators[est].controllers)),
        ]))
    else:
        reason = inp.findings.realtime.reason if isinstance(inp.findings.realtime, Unavailable) else "no estimator results"
        out.append(not_available(f"Table S2 (§4.2): {reason}"))
    rt_table = rt.estimators[est].controllers if est is not None else None
    out.append(figure_block(store, "key", rfig.key_figure(st.controllers, st.paper_table1_mm, rt_table,
                                                          rt.paper_table2_mm if rt is not None else None),
                            "<b>Figure S1.</b> Worst-axis maximum position error (mm, log scale) per controller: "
                            "ours over the whole run and in the last period, beside the paper's, for the §4.1 "
                            "simulation and the §4.2 real-time setting."))
    claims = inp.findings.claims
    if isinstance(claims, Unavailable):
        out.append(not_available(f"claims table: {claims.reason}"))
    elif claims:
        held = sum(c.holds is True for c in claims)
        failed = sum(c.holds is False for c in claims)
        out.append(KeepTogether([
            para("Table S3. The paper's claims, checked", "H3"),
            claims_table(claims),
            caption("Table S3.", f"Each claim with its source, the criterion we test it by and our figure: "
                    f"{held} hold, {failed} fail, {len(claims) - held - failed} undecided."),
        ]))
    else:
        out.append(not_available("claims table: no claims were computed"))
    return out


def _stopped_note(rt) -> str:
    notes = [f"{CONTROLLER_NAMES.get(c, c)} with {est} {m.stop_text}"
             for est, entry in rt.estimators.items() for c, m in entry.controllers.items() if m.diverged]
    return (" † " + "; ".join(notes) + " (no error figures).") if notes else ""


def _plain_note(controllers) -> str:
    return diverged_note(controllers).replace("&amp;", "&").replace("&lt;", "<").replace("&gt;", ">")


# ----------------------------------------------------------------------------- 1. model


def model_section(inp, store: FigureStore) -> list:
    cc = inp.findings.crosscheck
    worst_name, worst = cc.worst()
    out = [para("1 The model", "H1")]
    out.append(answer(
        f"The symbolic model of the {robot_name(inp)} (Pinocchio's algorithms on CasADi symbols) equals Pinocchio's "
        f"numerics on {cc.states} random states to a relative error of {worst.max_rel_error:.1e} at worst "
        f"({worst_name}): the controllers and the plant use the exact rigid-body model."))
    q = inp.findings.config.trajectory.centre_configuration
    out.append(figure_block(store, "robot", rfig.robot_figure(inp.findings.description, q, inp.findings.tracking.scenario),
                            f"<b>Figure 1.1.</b> The {_escape(robot_name(inp))} at its nominal pose q = "
                            f"({', '.join(f'{math.degrees(x):.0f}' for x in q)})° as a stick figure through the joint "
                            f"origins (from the model's placements, m), with the reference circle "
                            f"(radius {inp.findings.tracking.scenario.radius_m:g} m, {inp.findings.tracking.scenario.plane} plane)."))
    names = list(cc.quantities)
    out.append(KeepTogether([
        table([["term", *names]],
              [["max rel. error", *(f"{cc.quantities[k].max_rel_error:.0e}" for k in names)]],
              numeric_from=1, font_size=7.5),
        caption("Table 1.1.", f"Largest relative error of each symbolic term against Pinocchio's numeric algorithm "
                f"(dimensionless, {cc.states} seeded states; references and units: Appendix A.5)."),
    ]))
    fr = inp.findings.config.friction
    out.append(plain(
        f"Friction (6) per joint: viscous and asymmetric Coulomb from the published drive data; our assumptions: "
        f"stiction {fr.stiction_ratio:g} × Coulomb, Stribeck velocity {fr.stribeck_velocity:g} rad/s, sgn smoothed "
        f"as tanh(q̇ / {fr.sign_smoothing_velocity:g} rad/s); in the plant: {'yes' if fr.enabled else 'no'}. "
        "Parameter tables, expression sizes and timings: Appendix A.3–A.4."))
    return out


# ----------------------------------------------------------------------------- 2. properties

PROPERTY_STATEMENTS = {
    "P1": "Mx(q) symmetric positive definite, Mm ≤ λ(Mx) ≤ MM (7)",
    "P2": "Ṁx − 2Bx skew-symmetric (9)",
    "P3": "friction bounded by τvis,M, τcou,M, τsti,M (10)–(12)",
    "P4": "‖gx(q)‖ ≤ gM where J is regular (13)",
}
PROPERTY_FIGURES = {
    "P1": (("Mm", "", lambda c: c.Mm), ("MM", "", lambda c: c.MM)),
    "P2": (("largest skew residual", "", lambda c: c.max_skew_residual),),
    "P3": (("viscous / bound", "", lambda c: c.max_ratio_viscous), ("Coulomb / bound", "", lambda c: c.max_ratio_coulomb)),
    "P4": (("gM", " N", lambda c: c.gM), ("max cond(J)", "", lambda c: c.max_condition_J)),
}
"""Per property, the figures of Table 2.1: (label, unit, the figure of the check)."""


def properties_section(inp) -> list:
    out = [para("2 Properties P1–P4", "H1")]
    res = _avail(inp.findings.analysis)
    if res is None:
        out.append(not_available(inp.findings.analysis.reason))
        return out
    held = [p for p, v in res.properties.items() if v.holds]
    failed = [p for p, v in res.properties.items() if not v.holds]
    text = (f"{', '.join(held) or 'None'} hold over the region '{res.region.name}'" +
            (f"; {', '.join(failed)} fail ({'; '.join(res.failures)})." if failed else
             ": the structural properties the proof rests on are true of this model where it operates."))
    out.append(answer(text))
    rows = []
    for name, check in res.properties.items():
        figs = "; ".join(f"{label} = {num(figure(check))}{unit}" for label, unit, figure in PROPERTY_FIGURES[name])
        text, colour = VERDICT[bool(check.holds)]
        rows.append([name, Paragraph(_escape(PROPERTY_STATEMENTS.get(name, "")), styles()["cell"]),
                     Paragraph(f'<font color="{colour}"><b>{text}</b></font>', styles()["cell"]),
                     Paragraph(_escape(figs or (check.failure or "")), styles()["cell"])])
    out.append(KeepTogether([
        table([["property", "statement", "verdict", "key figures (Mx in kg, kg m²; gx in N, N m)"]], rows,
              col_widths=[2.0 * cm, 6.2 * cm, 1.8 * cm, TEXT_WIDTH - 10.0 * cm], numeric_from=4),
        caption("Table 2.1.", f"P1–P4 over the region '{res.region.name}' ({res.samples} samples, "
                f"{res.optimiser_starts} optimiser starts): {res.region.note}. Every figure and where it "
                "was found: Appendix A.6."),
    ]))
    return out


# ----------------------------------------------------------------------------- 3. Lyapunov

LYAPUNOV_ROWS = (
    ("bound on the ideal weights ‖Z‖ ≤ Z_M (from the fit)", "–", lambda b: b.ZM),
    ("bound on the whole error ‖w‖ ≤ w_M (37): the largest along the run (over the region: Table 3.5)", "N, N m",
     lambda b: b.wM),
    ("smallest eigenvalue of Kv", "1/s", lambda b: b.Kv_m),
    ("e-modification gain κ", "–", lambda b: b.kappa),
    ("b_r = (w_M + κ Z_M²/4) / Kv,m (56)", "m/s, rad/s", lambda b: b.br),
    ("b_Z̃ = sqrt(w_M/κ + Z_M²/4) + Z_M/2 (57)", "–", lambda b: b.bZ),
    ("largest ‖r‖ after the transient", "m/s, rad/s", lambda b: b.max_r_norm_post_transient),
    ("largest ‖Z̃‖ along the run", "–", lambda b: b.max_Z_tilde_norm),
    ("b_r / largest ‖r‖ (how loose b_r is)", "–", lambda b: b.br_over_max_r),
    ("largest ‖w‖ after the transient", "N, N m", lambda b: b.wM_post_transient),
    ("largest ‖η‖ along the run", "N, N m", lambda b: b.max_eta_norm),
)
"""Table 3.1's figures of :class:`~ospnn.analysis.lyapunov.RunBounds`: (label, unit, the figure)."""
LYAPUNOV_FRACTIONS = (
    ("samples with ‖r‖ ≤ b_r (after the transient)", lambda ly: ly.bounds.fraction_r_within_br),
    ("samples with ‖Z̃‖ ≤ b_Z̃ (after the transient)", lambda ly: ly.bounds.fraction_Z_within_bZ),
    ("samples outside the bound set with V̇ < 0", lambda ly: ly.bounds.fraction_Vdot_negative_outside),
    ("all samples with V̇ < 0", lambda ly: ly.bounds.fraction_Vdot_negative_all),
    ("run samples inside the verification region", lambda ly: ly.fraction_run_in_region),
)
"""Table 3.1's fractions of :class:`~ospnn.analysis.lyapunov.LyapunovFigures`: (label, the fraction)."""


def lyapunov_section(inp, store: FigureStore) -> list:
    out = [para("3 Lyapunov bounds (55)–(57) and how tight they are", "H1")]
    res = _avail(inp.findings.analysis)
    if res is None:
        out.append(not_available(inp.findings.analysis.reason))
        return out
    ly = res.lyapunov
    b = ly.bounds
    ratio = b.br_over_max_r
    text = (f"The ultimate bound b_r = {num(b.br)} holds for {pct(b.fraction_r_within_br)} of the samples "
            f"after the transient")
    if ratio is not None:
        text += f", but the largest ‖r‖ is {num(b.max_r_norm_post_transient)}: the bound is {num(ratio, 2)}× too " \
                "large to say anything about tracking accuracy"
    text += f"; b_Z̃ = {num(b.bZ)} holds for {pct(b.fraction_Z_within_bZ)}."
    fit, family = ly.fit, ly.family
    text += (f" This b_r is the tightest over a family of {len(family)} ideal-weight fits (first layer "
             f"'{fit.first_layer}', ridge {num(fit.ridge)}); the plain fit gives b_r = {num(ly.plain_fit.br)}.")
    cs = ly.constructed_states
    if cs.count_outside:
        text += (f" At {cs.count_outside} constructed states outside the bound set V̇ < 0 at "
                 f"{pct(cs.fraction_Vdot_negative)} (worst V̇ {num(cs.worst_Vdot)}).")
    out.append(answer(text))
    rows = [[label, unit, num(figure(b))] for label, unit, figure in LYAPUNOV_ROWS]
    rows += [[label, "%", pct(fraction(ly))[:-2] if fraction(ly) is not None else "–"]
             for label, fraction in LYAPUNOV_FRACTIONS]
    rows.append(["ideal-weight fits in the family", "", str(len(family))])
    out.append(KeepTogether([
        table([["quantity", "unit", "value"]], rows, col_widths=[TEXT_WIDTH - 5.6 * cm, 2.6 * cm, 3 * cm],
              numeric_from=2, wrap_text=True),
        caption("Table 3.1.", f"The bounds (55)–(57) for the tightest of the {len(family)} ideal-weight fits and one "
                f"NN run (transient: the first {b.transient_s:g} s), and how often the run respects them. "
                + ly.evidence.assumption),
    ]))
    if family:  # the analysis always fits a family; kept for a hand-made LyapunovFigures without one
        shown = sorted(family, key=lambda f: f.br)[:8]
        extra = [(label, f) for label, f in ((f"tightest b_r with every residual ≤ {GOOD_FIT_RESIDUAL:g}", ly.good_fit),
                                              ("smallest residual", ly.best_residual_fit)) if f is not None]
        out.append(KeepTogether([
            table([["first layer", "ridge (–)", "Z_M (–)", "w_M (N, N m)", "b_r (m/s, rad/s)", "b_Z̃ (–)",
                    "relative RMS residual M, B, g, f (–)"]],
                  [[f.first_layer, num(f.ridge), num(f.ZM), num(f.wM), num(f.br), num(f.bZ), f.residuals_text()]
                   for f in shown] + [[f"{label}: {f.first_layer}", num(f.ridge), num(f.ZM), num(f.wM), num(f.br),
                                       num(f.bZ), f.residuals_text()] for label, f in extra],
                  numeric_from=1, font_size=7, wrap_text=True,
                  col_widths=[4.3 * cm, 1.7 * cm, 1.5 * cm, 1.7 * cm, 1.9 * cm, 1.5 * cm, TEXT_WIDTH - 12.6 * cm]),
            caption("Table 3.2.", f"The family of ideal-weight fits, tightest b_r first ({len(shown)} of {len(family)}"
                    "), each bound beside its fit's residuals; the first row is the fit of Table 3.1. The last rows: "
                    "the tightest b_r among the fits that approximate every term (first layers trained by "
                    "variable-projection Levenberg-Marquardt), and the best approximation the architecture "
                    "reached. A tight bound comes only with a poor fit: the better the ideal weights approximate "
                    "Mx, Bx, gx, fx, the larger Z_M and w_M."),
        ]))
    if cs.count:
        rows = [["states constructed (outside the bound set)", f"{cs.count} ({cs.count_outside})"],
                ["with ‖r‖ > b_r / with ‖Z̃‖ > b_Z̃", f"{cs.count_r_outside} / {cs.count_Z_outside}"],
                ["fraction with V̇ < 0 (the theorem claims 100 %)", pct(cs.fraction_Vdot_negative)],
                ["… of the ‖r‖ > b_r states / of the ‖Z̃‖ > b_Z̃ states",
                 f"{pct(cs.fraction_Vdot_negative_r_outside)} / {pct(cs.fraction_Vdot_negative_Z_outside)}"],
                ["fraction where ‖w‖ ≤ w_M held (the assumption)", pct(cs.fraction_w_within_wM)],
                ["fraction with V̇ ≤ the right side of (55)", pct(cs.fraction_within_55)],
                ["worst V̇", num(cs.worst_Vdot)]]
        out.append(KeepTogether([
            table([["constructed-state check", "value"]], rows, col_widths=[TEXT_WIDTH - 5 * cm, 5 * cm],
                  numeric_from=1),
            caption("Table 3.3.", "V̇ of (47) evaluated exactly at states constructed outside the bound set."),
        ]))
    fits = ly.fit_residuals
    if fits:
        out.append(KeepTogether([
            table([["network", "relative RMS residual (–)", "max |residual| (units of the term)", "rank"]],
                  [[n, num(f.relative_rms), num(f.max_abs), str(f.rank)] for n, f in fits.items()],
                  col_widths=[2.5 * cm, 4.5 * cm, 5.5 * cm, 2 * cm]),
            caption("Table 3.4.", "How well each network's ideal weights fit the true term over the region, for "
                    "the fit of Table 3.1 (its first layer held, the second by ridge least squares)."),
        ]))
    nn = inp.findings.runs.get("nn")
    if nn is not None or res.signals is not None:
        cap = (("‖r‖ of the verification's NN run" if res.signals is not None else "‖r‖ of this report's NN run")
               + " against b_r (left, log scale); right: "
               + ("‖Z̃‖ = ‖Z − Ẑ‖ with the fitted ideal weights, against b_Z̃." if res.signals is not None else
                  "the estimate ‖Ẑ‖ and the upper bound ‖Z̃‖ ≤ Z_M + ‖Ẑ‖ against b_Z̃."))
        out.append(figure_block(store, "bounds", rfig.bounds_figure(nn, ly, res.signals),
                                f"<b>Figure 3.1.</b> {cap}"))
    if res.theorem is not None:
        out += theorem_section(res.theorem, ly)
    return out


def theorem_section(th, ly) -> list:
    """Section 3.5: the theorem where it can fail: (a) w_M over the region, (b) the counterexample search
    under the assumptions, (c) tightness, and whether the weights stay bounded and are excited
    (:class:`~ospnn.analysis.theorem.TheoremTests`)."""
    a, b, c, ld = th.region, th.search, th.tightness, th.learning
    out = [para("3.5 The theorem where it can fail", "H2")]
    text = (f"(a) Over the region ‖w‖ reaches {num(a.wM_region)}, {num(a.ratio, 2)}× the largest along the run "
            f"({num(a.wM_run)}): the bounds of Table 3.1 assume more than the region gives. With the region's w_M, "
            f"b_r = {num(a.br)} and b_Z̃ = {num(a.bZ)}. ")
    if b.counterexample and b.worst is not None:
        x = b.worst
        text += (f"(b) Under the theorem's own assumptions (the state in the region, ‖w‖ ≤ {num(b.wM)}, and ‖r‖ ≥ b_r "
                 f"or ‖Z̃‖ ≥ b_Z̃) the search found V̇ = {num(x.Vdot)} > 0, a counterexample to (55) for this "
                 f"scenario, in {b.counterexamples} of {b.feasible} states meeting the assumptions ({b.starts} starts). "
                 f"The term of V̇ from the orientation error's rate, rᵀ Mx Λ (de/dt − ė) = {num(x.Vdot_orientation)}, "
                 "accounts for it: (55) takes ė = ẋd − J q̇ as the derivative of e, exact for the position rows, "
                 "but the rotation vector's rate is −ω only at zero orientation error. Without that term the "
                 f"largest V̇ is {num(b.largest_Vdot_without_orientation)}, within (55). ")
    else:
        text += (f"(b) No counterexample in {b.starts} starts: the largest V̇ over the {b.feasible} states meeting the "
                 f"assumptions is {num(b.largest_Vdot)} (V̇/‖r‖ at most {num(b.largest_Vdot_over_r)}). ")
    text += (f"(c) With the region's w_M the bounds are {num(c.wM_over_largest_w, 2)}× (w_M), "
             f"{num(c.br_over_largest_r, 2)}× (b_r) and {num(c.bZ_over_largest_Z_tilde, 2)}× (b_Z̃) the largest "
             "values observed.")
    if ld is not None:
        pe = ", ".join(f"{net} {num(n.pe_min)}" for net, n in ld.networks.items())
        text += (f" The weights stay bounded: the largest ‖Ẑ‖ is {num(ld.max_weight_norm)} "
                 f"({num(ld.max_weight_norm / ly.bounds.ZM, 2)}× Z_M) and its envelope changes by "
                 f"{100 * ld.weight_growth_last_tenth:+.2g} % over the last 10 % of the run; but no network's hidden "
                 f"layer is persistently exciting over {ld.pe_window_s:g} s windows (smallest level after "
                 f"{ld.transient_s:g} s: {pe}; rounding alone gives ~1e-15), so the weights need not converge to "
                 "any ideal weights.")
    out.append(answer(text))
    out.append(KeepTogether([
        table([["(a) the whole error w of (36)", "value"]], [
            ["largest ‖w‖ along the run (N, N m)", num(a.wM_run)],
            ["largest ‖w‖ found over the region (N, N m)", num(a.wM_region)],
            ["ratio (–)", num(a.ratio)],
            ["IPOPT starts (solved to tolerance)", f"{a.starts} ({a.converged})"],
            ["weights within ‖Z − Ẑ‖ ≤ (the run's largest ‖Z̃‖)", num(a.weight_radius)],
            ["b_r / b_Z̃ with the region's w_M", f"{num(a.br)} / {num(a.bZ)}"],
        ], col_widths=[TEXT_WIDTH - 5 * cm, 5 * cm], numeric_from=1),
        caption("Table 3.5.", "w_M over the region for the fit of Table 3.1, the " + a.what + "; the maximiser is in "
                "the report's data (analysis.theorem.region.maximiser), so ‖w‖ can be re-evaluated there."),
    ]))
    rows = [["IPOPT starts ('r': ‖r‖ ≥ b_r / 'Z': ‖Z̃‖ ≥ b_Z̃)", f"{b.starts} ({b.starts_r} / {b.starts_Z})"],
            ["states meeting every assumption", str(b.feasible)],
            ["of them with V̇ > 0 (beyond rounding)", str(b.counterexamples)],
            ["largest V̇", num(b.largest_Vdot)],
            ["largest V̇ of the 'r' starts / largest V̇/‖r‖ of the 'Z' starts",
             f"{num(b.largest_Vdot_r_starts)} / {num(b.largest_Vdot_over_r_Z_starts)}"],
            ["largest V̇ without the orientation-rate term", num(b.largest_Vdot_without_orientation)],
            ["verdict", b.verdict]]
    if b.worst is not None:
        x = b.worst
        rows += [["the state: start, found at", f"'{x.start}', {x.source}"],
                 ["t (s), ‖r‖, ‖Z̃‖, ‖w‖", f"{num(x.t)}, {num(x.r_norm)}, {num(x.Z_tilde_norm)}, {num(x.w_norm)}"],
                 ["V̇ = d/dt ½rᵀMx r + d/dt (weight terms)", f"{num(x.Vdot)} = {num(x.Vdot_r)} + {num(x.Vdot_Z)}"],
                 ["of which rᵀ Mx Λ (de/dt − ė)", num(x.Vdot_orientation)],
                 ["right side of (55) there", num(x.rhs_55)]]
    out.append(KeepTogether([
        table([["(b) the counterexample search", "value"]], rows, col_widths=[TEXT_WIDTH - 5 * cm, 5 * cm],
              numeric_from=1, wrap_text=True),
        caption("Table 3.6.", "The search: " + b.what + ". The state (q, q̇, t, the controller state) and the ideal weights are in the "
                "report's data (analysis.theorem.search), so V̇ can be re-evaluated there."),
    ]))
    rows = [["w_M over the largest ‖w‖ along the run", num(c.wM_over_largest_w)],
            ["b_r over the largest post-transient ‖r‖", num(c.br_over_largest_r)],
            ["b_Z̃ over the largest ‖Z̃‖", num(c.bZ_over_largest_Z_tilde)]]
    out.append(KeepTogether([
        table([["(c) tightness, with the region's w_M", "ratio (–)"]], rows,
              col_widths=[TEXT_WIDTH - 5 * cm, 5 * cm], numeric_from=1),
        caption("Table 3.7.", "Each bound against the largest value observed along the run (≥ 1: it holds there)."),
    ]))
    if ld is not None:
        rows = [[net, num(n.max_W_norm), num(n.max_V_norm), num(n.final_W_norm), num(n.final_V_norm), num(n.pe_min),
                 num(n.pe_median), num(n.pe_final)] for net, n in ld.networks.items()]
        out.append(KeepTogether([
            table([["network", "max ‖Ŵ‖", "max ‖V̂‖", "final ‖Ŵ‖", "final ‖V̂‖", "PE min", "PE median", "PE final"]],
                  rows, numeric_from=1, font_size=7.5),
            caption("Table 3.8.", f"Learning diagnostics of the analysed NN run (dimensionless): weight norms, and "
                    f"the persistence of excitation of each network's hidden layer σ̂ (the smallest eigenvalue of the "
                    f"mean of σ̂σ̂ᵀ over {ld.pe_window_s:g} s windows, {ld.windows} windows after {ld.transient_s:g} s). "
                    f"All weights: largest ‖Ẑ‖ {num(ld.max_weight_norm)} against Z_M = {num(ly.bounds.ZM)}; envelope "
                    f"change over the last 10 % {100 * ld.weight_growth_last_tenth:+.2g} %."),
        ]))
    return out


# ----------------------------------------------------------------------------- 4. linear


def linear_section(inp, store: FigureStore) -> list:
    out = [para("4 The sampled inverse-dynamics loop", "H1")]
    res = _avail(inp.findings.analysis)
    if res is None:
        out.append(not_available(inp.findings.analysis.reason))
        return out
    lin = res.linear
    c = lin.configured
    loops = lin.loops()
    sampled = lin.id_loop
    filt = lin.id_loop_realtime_filter
    text = f"With Kv = {num(c.kv)} 1/s, Kp = {num(c.kp)} 1/s² at {num(c.rate_hz)} Hz"
    text += (f" and {sampled.delay_steps} sample of delay the loop is "
             f"{'stable' if sampled.stable else 'unstable'} (GM {num(sampled.margins.gain_margin_db, 2)} dB, "
             f"PM {num(sampled.margins.phase_margin_deg, 2)}°)")
    if filt is not None:
        text += (f"; through the {num(filt.filter_hz)} Hz velocity filter of the real-time setting "
                 f"{'it keeps' if filt.stable else 'it loses stability:'} GM {num(filt.margins.gain_margin_db, 2)} dB, "
                 f"PM {num(filt.margins.phase_margin_deg, 2)}°")
    text += "."
    if lin.kv_limit_realtime_filter is not None:
        text += (f" The filter lowers the largest stable Kv from {num(lin.kv_limits.no_filter_at_rate)} to "
                 f"{num(lin.kv_limit_realtime_filter)} 1/s: why the real-time gains must be lower.")
    out.append(answer(text))
    shown = {f"sampled, {sampled.delay_steps}-step delay, no filter": sampled}
    if filt is not None:
        shown[f"sampled, with the {num(filt.filter_hz)} Hz filter"] = filt
    out.append(figure_block(store, "bode", rfig.bode_figure(shown),
                            "<b>Figure 4.1.</b> Bode plot of the per-axis open loop L (broken at the plant "
                            "input) of the sampled inverse-dynamics loop up to the Nyquist frequency; dots: gain "
                            "crossover; vertical bars: phase margin (at crossover) and gain margin (at the −180° "
                            "crossing)."))
    out.append(figure_block(store, "kv_cutoff", rfig.kv_cutoff_figure(lin.kv_limits, c, lin.kv_limit_realtime_filter),
                            f"<b>Figure 4.2.</b> Largest Kv (1/s) keeping the sampled loop stable ({lin.kv_limits.family}"
                            f", {lin.kv_limits.delay_steps}-step delay): against the velocity filter's cut-off at "
                            f"{num(lin.kv_limits.rate_hz)} Hz (left) and against the control rate without a filter "
                            "(right)."))
    rows = []
    for k, lm in loops.items():
        rows.append([k.replace("id_loop", "ID loop").replace("_", " "), num(lm.rate_hz) if lm.rate_hz else "continuous",
                     str(lm.delay_steps), num(lm.filter_hz) if lm.filter_hz else "none", num(lm.stable),
                     num(lm.margins.gain_margin_db, 3), num(lm.margins.phase_margin_deg, 3),
                     num(lm.margins.gain_crossover_rad_s, 3)])
    out.append(KeepTogether([
        table([["loop", "rate (Hz)", "delay (samples)", "filter (Hz)", "stable", "gain margin (dB)",
                "phase margin (deg)", "crossover (rad/s)"]], rows, numeric_from=1, font_size=7.5),
        caption("Table 4.1.", f"Every analysed ID loop: {lin.assumptions}. '–' gain margin: unbounded."),
    ]))
    if lin.filtered_error:
        out.append(KeepTogether([
            table([["Λ (1/s)", "Λi (1/s²)", "centre (rad/s)", "−3 dB band (rad/s)", "step peak of e (–)",
                    "peak time (s)"]],
                  [[num(fe.lam), num(fe.lam_i), num(fe.centre_rad_s), f"{num(fe.band_rad_s[0])}–{num(fe.band_rad_s[1])}",
                    num(fe.step_peak), num(fe.step_peak_time_s)] for fe in lin.filtered_error], numeric_from=0),
            caption("Table 4.2.", "The NN controller's filtered error r = ė + Λe + Λi∫e seen from e: the band "
                    "pass e/r = s / (s² + Λs + Λi) per distinct (Λ, Λi)."),
        ]))
    return out


# ----------------------------------------------------------------------------- 5. simulation


def learning_note(nn) -> str:
    """One sentence of the NN run's learning figures (:class:`~ospnn.sim.learning.LearningDiagnostics`)."""
    ld = nn.learning
    if ld is None:
        return ""
    pe = ", ".join(f"{net} {num(n.pe_min)}" for net, n in ld.networks.items())
    return (f" Largest ‖Ẑ‖ {num(ld.max_weight_norm)}, growth over the last 10 % of the run "
            f"{pct(ld.weight_growth_last_tenth)}; smallest PE level after {ld.transient_s:g} s: {pe}.")


def simulation_section(inp, store: FigureStore) -> list:
    st = inp.findings.tracking
    sc = st.scenario
    tr = inp.findings.config.trajectory
    out = [para("5 Simulation (§4.1)", "H1")]
    ok = {c: m for c, m in st.controllers.items() if not m.diverged}
    parts = [f"{CONTROLLER_NAMES[c]} {num(_worst(m)[0])} mm ({_worst(m)[1]})" for c, m in ok.items()]
    paper = st.paper_table1_mm
    text = "Worst-axis maximum error in the last period: " + ", ".join(parts) + "."
    if paper:
        text += " Paper (Table 1, whole run): " + ", ".join(
            f"{CONTROLLER_NAMES[c]} {num(paper[c].largest())} mm" for c in _ctrls(paper)) + "."
    div = [c for c, m in st.controllers.items() if m.diverged]
    if div:
        text += " " + "; ".join(f"{CONTROLLER_NAMES[c]} {st.controllers[c].stop_text}" for c in div) + "."
    out.append(answer(text))
    out.append(plain(
        f"Circle of radius {sc.radius_m:g} m, period {sc.period_s:g} s, {sc.plane} plane, centred at "
        f"({', '.join(f'{x:.3f}' for x in sc.centre_m)}) m; speed ramp {tr.ramp_time:g} s; inverse dynamics and "
        f"PD + gravity run {tr.duration:g} s, the NN controller {tr.nn_duration:g} s; controller at "
        f"{inp.findings.config.simulation.control_rate:g} Hz, RK4 plant with {sc.substeps} steps per "
        f"period (the plant's fastest mode: {_escape(sc.fastest_mode.describe())}); largest cond(J) on the circle "
        f"{sc.max_jacobian_condition_on_circle:.1f}. Table 1 against the paper: Table S1."))
    out.append(KeepTogether([
        detail_table(st.controllers),
        caption("Table 5.1.", "RMS position error per axis over the whole run (mm), maximum orientation error "
                "(rotation-vector norm, deg), simulated time reached (s) and status."),
    ]))
    out.append(figure_block(store, "fig1", rfig.error_figure(inp.findings.runs),
                            "<b>Figure 5.1 (the paper's Fig. 1).</b> Position error x, y, z (m) against time (s): "
                            "(a) inverse dynamics, (b) PD + gravity, (c) the NN controller (the paper's axes "
                            "±0.02 m, widened when an error is larger)."))
    if "nn" in inp.findings.runs:
        analysis = _avail(inp.findings.analysis)
        ZM = analysis.lyapunov.bounds.ZM if analysis is not None else None
        out.append(figure_block(store, "fig2", rfig.weights_figure(inp.findings.runs["nn"], ZM),
                                "<b>Figure 5.2 (the paper's Fig. 2).</b> Frobenius norms of the NN weight estimates "
                                "(dimensionless) against time (s): second layer Ŵ (top left), first layer V̂ (top "
                                "right), networks M, B, g, f; the whole ‖Ẑ‖ against Z_M of the ideal weights of "
                                "Section 3 (bottom left); the persistence of excitation of each network's hidden "
                                "layer σ̂, the smallest eigenvalue of the mean of σ̂σ̂ᵀ over 1 s windows (bottom "
                                "right, log scale; 0: a direction the weights cannot learn in that window)."
                                + learning_note(inp.findings.tracking.controllers["nn"])))
    return out


# ----------------------------------------------------------------------------- 6. studies


def studies_section(inp, store: FigureStore) -> list:
    from ospnn.reports import comparison as rstudies

    out = [para("6 Studies", "H1")]
    studies = inp.findings.studies
    if isinstance(studies, Unavailable):
        out.append(not_available(studies.reason))
        return out
    names = list(STUDIES) + [n for n in studies if n not in STUDIES]
    done = [n for n in names if n in studies]
    runs = sum(len(studies[n].frame) for n in done)
    out.append(answer(f"{len(done)} of {len(names)} studies in this report, {runs} runs; the figure of merit is "
                      "the worst axis's maximum |position error| over the last period (mm); per group, the runs, completed, "
                      "diverged and the error statistics are in Appendix A.9."))
    for k, name in enumerate(names, start=1):
        head = f"6.{k} {studies[name].title}" if name in studies else f"6.{k} {name}"
        if name not in studies:
            out.append(para(_escape(head), "H2"))
            out.append(not_available(f"study '{name}' is not in this report"))
            continue
        s = studies[name]
        out.append(para(_escape(head), "H2"))
        out.append(para(f"<i>{_escape(s.question)}</i>"))
        simulated = rstudies.simulated_worst(inp.findings.tracking)
        out.append(answer(rstudies.answer(s, simulated)))
        drawn = rstudies.figure(s, simulated)
        if drawn is not None:
            fig, text = drawn
            out.append(figure_block(store, f"study-{name}", fig, f"<b>Figure 6.{k}.</b> {_escape(text)}"))
    out += tuning_section(inp, store, f"6.{len(names) + 1}")
    return out


def _gain_text(value) -> str:
    """A gain as the table shows it: one number, or position / orientation entries when they differ."""
    if isinstance(value, (list, tuple)):
        v = [float(x) for x in value]
        if len(v) == 6 and len(set(v[:3])) == 1 and len(set(v[3:])) == 1:
            return f"{v[0]:.3g} / {v[3]:.3g}" if v[0] != v[3] else f"{v[0]:.3g}"
        return ", ".join(f"{x:.3g}" for x in v) if len(set(v)) > 1 else f"{v[0]:.3g}"
    return f"{float(value):.3g}"


def tuning_section(inp, store: FigureStore, number: str) -> list:
    """The studies' last part: every controller tuned at an equal budget, its convergence, its
    gains beside the shipped and the model-derived ones, training against held-out."""
    tuning = inp.findings.tuning
    out = [para(f"{number} At equal tuning budget", "H2")]
    if isinstance(tuning, Unavailable):
        out.append(not_available(f"equal-budget tuning: {tuning.reason}"))
        return out
    results = list(tuning.values())
    first = results[0]
    out.append(para("<i>Which controller is better when each gets the same tuning effort?</i>"))
    parts = []
    for r in results:
        best = {c: t.best_mm for c, t in r.controllers.items()}
        parts.append(f"{r.robot} ({r.setting}): " + ", ".join(
            f"{CONTROLLER_NAMES[c]} {num(v)} mm" if v is not None else f"{CONTROLLER_NAMES[c]} no completed trial"
            for c, v in best.items()))
    out.append(answer(f"Best of {first.budget} trials per controller (the same sampler, seed, batches, training runs "
                      "of the same length and torque limits for each), the worst training run's worst-axis "
                      "last-period error: " + "; ".join(parts) + ". The verdicts are rows of Table S3."))
    out.append(plain(
        f"Spec '{_escape(first.spec)}': {first.sampler}, seed {first.seed}, batches of {first.batch}; each trial runs "
        f"the training cases ({_escape(', '.join(first.training))}) for {first.duration_s:g} s each, every controller "
        "alike (the §4.1 runs give the NN 60 s; here no controller gets a longer run). The search spaces are factors "
        "of the gains designed from the model (ospnn.sim.gains), the same rule for every robot; a trial that "
        "diverges or leaves the joint limits fails and is never a best. The best trial is re-run on held-out cases "
        f"({_escape(', '.join(first.held_out_cases))})."))
    out.append(figure_block(store, "tune-convergence", rfig.tuning_convergence_figure(results),
                            "<b>Figure 6.T1.</b> Best objective so far (mm, log) against the finished trial, per "
                            "controller, for each robot and setting (× at the bottom: failed trials)."))
    rows = []
    for r in results:
        for label in (*r.training, *r.held_out_cases):
            kind = "training" if label in r.training else "held out"
            cells = []
            for c, t in r.controllers.items():
                if kind == "training":
                    v = t.training_mm.get(label)
                    cells.append("—" if t.best_trial is None else ("diverged" if v is None else num(v)))
                else:
                    h = t.held_out.get(label)
                    cells.append("—" if h is None else ("diverged" if h.worst_mm is None else num(h.worst_mm)))
            rows.append([f"{r.robot}, {r.setting}", _escape(label), kind, *cells])
        rows.append([f"{r.robot}, {r.setting}", "trials (failed)", "", *(f"{t.trials} ({t.failed})"
                                                                          for t in r.controllers.values())])
    ids = list(first.controllers)
    out.append(KeepTogether([
        table([["robot, setting", "case", "", *(CONTROLLER_NAMES[c] for c in ids)]], rows, numeric_from=3, font_size=7),
        caption("Table 6.T1.", "Each controller's best trial: its worst-axis last-period max |position error| (mm) on "
                "each training case and on the held-out cases it was not tuned on."),
    ]))
    main = results[0]
    shipped = flatten(inp.findings.config.to_dict())
    gain_rows = []
    for c, t in main.controllers.items():
        for key, tuned in t.gains.items():
            gain_rows.append([CONTROLLER_NAMES[c], key.removeprefix("controllers."), _gain_text(shipped[key]),
                              _gain_text(t.reference_gains[key]), _gain_text(tuned)])
    out.append(KeepTogether([
        table([["controller", "gain", "shipped", "model-derived", "tuned"]], gain_rows, numeric_from=2, font_size=6.5,
              wrap_text=True, col_widths=[2.4 * cm, 1.6 * cm] + [(TEXT_WIDTH - 4.0 * cm) / 3] * 3),
        caption("Table 6.T2.", f"{main.robot}, {main.setting}: the tuned gains beside the shipped (the report's "
                "configuration) and the model-derived ones the search is relative to (position / orientation "
                "axes where they differ; SI units: N/m, N s/m, 1/s², ...). Tuned scenario files: the report's "
                "-tune folder."),
    ]))
    return out


def study_table(s, rows, label: str):
    from ospnn.reports import comparison as rstudies

    keys = rstudies.group_keys(s)
    head = [rstudies.AXIS_LABELS.get(k, k) for k in keys] + ["runs", "completed", "diverged",
                                                             "median, last period (mm)", "min (mm)", "max (mm)",
                                                             "median, whole run (mm)"]
    body = [[rstudies._value(r.group[k]) if k != "controller" else CONTROLLER_NAMES.get(r.group[k], str(r.group[k])) for k in keys]
            + [str(r.runs), str(r.completed), str(r.diverged), num(r.median_steady_mm),
               num(r.min_steady_mm), num(r.max_steady_mm), num(r.median_whole_mm)] for r in rows]
    return KeepTogether([
        table([head], body, numeric_from=len(keys), font_size=7),
        caption(label, f"{s.title}: per group, the runs, how many completed and diverged, and the worst-axis maximum "
                "|position error| statistics over the completed runs (mm)."),
    ])


# ----------------------------------------------------------------------------- 7. real time


def realtime_section(inp, store: FigureStore) -> list:
    out = [para("7 Real time (§4.2), every velocity estimator", "H1")]
    rt = inp.findings.realtime
    if isinstance(rt, Unavailable):
        out.append(not_available(rt.reason))
        return out
    if not rt.estimators:
        out.append(not_available("the real-time emulation returned no estimators"))
        return out
    best = {}
    for est, entry in rt.estimators.items():
        for c, m in entry.controllers.items():
            if not m.diverged and (c not in best or _worst(m)[0] < best[c][1]):
                best[c] = (est, _worst(m)[0])
    text = ("Only sampled, quantised joint positions reach the controllers, one sample late. Best estimator per "
            "controller (worst-axis last-period error): "
            + "; ".join(f"{CONTROLLER_NAMES[c]}: {e}, {num(v)} mm" for c, (e, v) in
                        sorted(best.items(), key=lambda kv: CONTROLLERS.index(kv[0]))) + ".")
    diverged = [(est, c) for est, entry in rt.estimators.items() for c, m in entry.controllers.items() if m.diverged]
    if diverged:
        text += " Diverged: " + ", ".join(f"{CONTROLLER_NAMES[c]} with {e}" for e, c in diverged) + "."
    out.append(answer(text))
    from ospnn.core.config import with_scenario
    line = retuned_gains_line(inp.findings.config, with_scenario(inp.findings.config, "realtime-observer-retuned"))
    note = ("Our scenario 'realtime': encoder quantisation, one sample of delay and NN gains lowered so that "
            "every estimator stays stable (the paper also lowered Kv).")
    if line and any(e.startswith("model-observer,") for e in rt.estimators):
        note += f" 'model-observer, retuned NN gains' is the model-based observer with NN gains of its own: {line} than §4.1."
    out.append(plain(note))
    rows = []
    for est, entry in rt.estimators.items():
        for c in _ctrls(entry.controllers):
            m = entry.controllers[c]
            if m.diverged:
                rows.append([est, CONTROLLER_NAMES[c], *(["diverged †"] * 7), f"t = {m.t_end_s:.3f} s"])
            else:
                rows.append([est, CONTROLLER_NAMES[c], *(f"{m.max_abs_error_mm[a]:.2f}" for a in AXES),
                             *(f"{m.steady_max_abs_error_mm[a]:.2f}" for a in AXES),
                             num(m.velocity_rms_error), m.status])
    paper = rt.paper_table2_mm
    for c in _ctrls(paper):
        rows.append(["paper, Table 2", CONTROLLER_NAMES[c], *(f"{paper[c][a]:.1f}" for a in AXES), "", "", "", "", ""])
    spans = [((0, 0), (0, 1)), ((1, 0), (1, 1)), ((2, 0), (4, 0)), ((5, 0), (7, 0)), ((8, 0), (8, 1)),
             ((9, 0), (9, 1))]
    out.append(KeepTogether([
        table([["velocity estimator", "controller", "max |error|, whole run (mm)", "", "", "max |error|, last period (mm)",
                "", "", "vel. RMS (rad/s)", "status"], ["", "", "X", "Y", "Z", "X", "Y", "Z", "", ""]],
              rows, spans=spans, numeric_from=2, font_size=7),
        caption("Table 7.1.", "Table 2 analogue for every velocity estimator: maximum absolute position error per "
                "axis (mm) over the whole run and the last period, RMS error of the velocity estimate (rad/s, all "
                "joints), and the paper's Table 2 (real PUMA 560)." + _stopped_note(rt)),
    ]))
    out.append(figure_block(store, "rt_bars", rfig.realtime_bars_figure(rt),
                            "<b>Figure 7.1.</b> Worst-axis maximum position error in the last period (mm, log scale) "
                            "per velocity estimator and controller; a run that diverged has no bar, only the word."))
    runs = rt.runs
    if runs:
        main = main_estimator(rt) if main_estimator(rt) in runs else next(iter(runs))
        out.append(figure_block(store, "fig3", rfig.error_figure(runs[main]),
                                f"<b>Figure 7.2 (the paper's Fig. 3).</b> Position error x, y, z (m) against time (s) "
                                f"with the velocity from {_escape(main)}: (a) inverse dynamics, (b) PD + gravity, (c) "
                                "the NN controller."))
        if "nn" in runs[main]:
            out.append(figure_block(store, "fig4", rfig.weights_figure(runs[main]["nn"]),
                                    f"<b>Figure 7.3 (the paper's Fig. 4).</b> NN weight norms (dimensionless) against "
                                    f"time (s), velocity from {_escape(main)}."))
    return out


# ----------------------------------------------------------------------------- 8. performance


def performance_section(inp, store: FigureStore) -> list:
    b = inp.findings.bench
    out = [para("8 Performance", "H1")]
    budget = 1e6 / b.control_rate_hz
    if b.controllers:
        slow = max(b.controllers, key=lambda c: b.controllers[c].compiled_us_per_step)
        m = b.controllers[slow]
        sp = [x.speedup for x in b.controllers.values()]
        text = (f"The slowest compiled loop, {CONTROLLER_NAMES[slow]}, takes {num(m.compiled_us_per_step)} µs per "
                f"{num(budget)} µs control period ({num(m.compiled_real_time_factor, 2)}× faster than real time), "
                f"{num(min(sp), 2)}–{num(max(sp), 2)}× faster than the Python reference.")
    else:
        text = "No controller was benchmarked."
    for name, p in b.peers.items():
        if p.us_per_period is not None and p.speedup is not None:
            text += (f" The {name} peer runs the same inverse-dynamics loop in {num(p.us_per_period)} µs per period: "
                     f"ospnn is {num(p.speedup, 2)}× faster.")
        else:
            text += f" The {name} peer was not measured ({p.status}{': ' + p.detail if p.detail else ''})."
    out.append(answer(text))
    out.append(figure_block(store, "bench", rfig.peers_figure(b),
                            "<b>Figure 8.1.</b> Wall time per control period (µs, log scale): ospnn's compiled loop, "
                            "the pure-Python reference with Pinocchio numerics and the MuJoCo peer (same "
                            "inverse-dynamics controller, Python on MuJoCo's quantities), against the real-time "
                            "budget of one period."))
    rows = [[CONTROLLER_NAMES[c], num(m.compiled_us_per_step), num(m.compiled_real_time_factor),
             num(m.python_us_per_step), num(m.python_real_time_factor), num(m.speedup)]
            for c, m in b.controllers.items()]
    sw = b.sweep
    out.append(KeepTogether([
        table([["controller", "compiled (µs/period)", "compiled (× real time)", "Python (µs/period)",
                "Python (× real time)", "speed-up (×)"]], rows, font_size=7.5),
        caption("Table 8.1.", f"Measured in this run at {num(b.control_rate_hz)} Hz, {b.substeps} RK4 steps per "
                f"period (compiled: best of {b.compiled_rounds} over {num(b.compiled_seconds_simulated)} s simulated; "
                f"Python: {num(b.reference_seconds_simulated)} s). Plant alone: {num(b.plant_rk4_step_us)} µs per RK4 "
                f"step. A {sw.runs}-run sweep takes {num(sw.serial_s)} s on 1 worker and {num(sw.parallel_s)} s on "
                f"{sw.workers} ({num(sw.speedup, 2)}×)."),
    ]))
    return out


# ----------------------------------------------------------------------------- 9. discussion


def discussion_section(inp) -> list:
    out = [para("9 Discussion", "H1")]
    for topic, sentences in discussion(inp):
        out.append(para(f"<b>{_escape(topic)}.</b> " + _escape(" ".join(sentences))))
    return [KeepTogether(out)]  # read in one piece: on the next page when the rest of this one is too short


# ----------------------------------------------------------------------------- appendix


def appendix(inp) -> list:
    from ospnn.reports import comparison as rstudies

    cfg = inp.findings.config
    out = [PageBreak(), para("Appendix: raw results", "H1"),
           plain("Everything the report computed, as it came, for reference: versions, the full configuration, the "
                 "model's parameters, the verification's evidence and every key/value result.", "small")]
    out.append(para("A.1 Versions", "H2A"))
    out.append(kv_table(list(inp.versions.items()), ("component", "version")))
    out.append(para("A.2 Configuration (our scenario: choices the paper leaves open)", "H2A"))
    out.append(plain(f"Configuration hash (Config.digest): {cfg.digest()}. The full resolved configuration is stored "
                     f"beside this PDF as {inp.paths['config'].name} (TOML, loadable with --config; absolute path "
                     f"{inp.paths['config']}); every number in this report is also in {inp.paths['data'].name}, and "
                     f"the simulation logs are in {inp.paths['simulate'].name}/."))
    diffs = config_diffs(cfg)
    if diffs:
        out.append(plain("Values that differ from the defaults:"))
        out.append(kv_table(diffs, ("key", "value (default)"), (0.5, 0.5)))
    else:
        out.append(plain("The configuration is the default one."))
    out.append(plain("The full configuration:", "small"))
    out.append(kv_table(list(flatten(cfg.to_dict()).items()), ("key", "value"), (0.45, 0.55)))
    out.append(para("A.3 Model parameters", "H2A"))
    out += parameter_tables(inp.findings.description)
    out.append(para("A.4 Derivation: expression sizes and timings", "H2A"))
    s = inp.findings.model_summary
    t = s.timings_s
    nb = s.native_build
    out.append(table([["Function", "SX instructions"]], [[k, str(v)] for k, v in s.instructions.items()],
                     col_widths=[5 * cm, 4 * cm]))
    out.append(spacer())
    out.append(kv_table([
        ("load_model in this run (s)", t.load_model),
        ("model cache", s.cache.status),
        ("joint-space Functions (s, when derived)", t.joint_space_functions),
        ("operational-space build (s)", t.operational_build),
        ("native component build (s, when built)", t.native_build),
        ("native build peak compiler memory (MiB)", nb.peak_compiler_rss_mib),
        ("native build parallel jobs", nb.jobs),
        *((f"native component built against {k}", v) for k, v in nb.versions.items()),
    ], ("derivation fact", "value")))
    cc = inp.findings.crosscheck
    out.append(para("A.5 Cross-checks against Pinocchio numerics", "H2A"))
    out.append(plain(f"{cc.states} seeded random states (seed {cc.seed}: q uniform within the joint limits, "
                     "q̇ in ±2 rad/s, q̈ in ±5 rad/s², τ in ±30 N m); operational terms on the states with cond(J) "
                     "within the model's limit."))
    rows = [[k, q.meaning, str(q.states_used), f"{q.max_abs_error:.2e}", fmt(q.max_abs_reference, 3),
             f"{q.max_rel_error:.2e}"] for k, q in cc.quantities.items()]
    out.append(table([["term", "Pinocchio reference, unit", "states", "max abs error", "max |reference|",
                       "max rel error"]], rows, numeric_from=2, wrap_text=True,
                     col_widths=[1.2 * cm, 6.4 * cm, 1.3 * cm, 2.3 * cm, 2.2 * cm, 2.3 * cm]))
    out.append(para("A.6 Verification evidence", "H2A"))
    res = inp.findings.analysis
    if isinstance(res, Unavailable):
        out.append(not_available(res.reason))
    else:
        region = res.region
        out.append(plain(f"Region '{region.name}': {region.note}"))
        out += generic(flat_rows(region.bounds) + [("min_abs_q5", region.min_abs_q5),
                                                   ("min_singular_value_J", region.min_singular_value_J),
                                                   ("max_condition_J", region.max_condition_J)], ("region", "value"))
        rows, extra = [], []
        for name, check in res.properties.items():
            items = [(k, x) for k, x in flat_rows(check) if k != "holds"]
            detail = "; ".join(f"{k} = {fmt(x)}" for k, x in items if not _records(x))
            extra += [(f"{name}: {k}", x) for k, x in items if _records(x)]
            rows.append([name, fmt(check.holds), detail])
        out.append(table([["property", "holds", "evidence"]], rows, numeric_from=1, wrap_text=True,
                         col_widths=[2.2 * cm, 1.6 * cm, TEXT_WIDTH - 3.8 * cm]))
        out.append(spacer())
        for name, recs in extra:
            out += records_table(name, list(recs))
        out += generic([("samples", res.samples), ("seed", res.seed), ("optimiser_starts", res.optimiser_starts),
                        ("holds", res.holds), ("failures", list(res.failures))])
        out.append(para("A.7 Lyapunov and linear analyses, key/value", "H2A"))
        flat = flat_rows(res.lyapunov)
        notes = [(k, v) for k, v in flat if isinstance(v, str) and len(v) > 24]
        out += generic([(k, v) for k, v in flat if (k, v) not in notes])
        for k, v in notes:
            out.append(plain(f"{k}: {v}", "small"))
        out += generic(flat_rows(res.linear))
    out.append(para("A.8 §4.2 sensing settings", "H2A"))
    rt = inp.findings.realtime
    if isinstance(rt, Unavailable) or not rt.estimators:
        out.append(not_available(rt.reason if isinstance(rt, Unavailable) else "no estimators"))
    else:
        sensing = {est: entry.config["sensing"] for est, entry in rt.estimators.items()}
        keys = list(next(iter(sensing.values())))
        out.append(table([["sensing setting", *sensing]], [[k, *(fmt(sensing[e].get(k)) for e in sensing)]
                                                          for k in keys], numeric_from=1, font_size=7))
    out.append(para("A.9 Studies", "H2A"))
    if isinstance(inp.findings.studies, Unavailable):
        out.append(not_available(inp.findings.studies.reason))
    else:
        for name, s in inp.findings.studies.items():
            out.append(plain(f"{s.title} ('{name}'): {len(s.frame)} runs in {num(s.wall_s)} s, database {s.db}; "
                             f"swept: {', '.join(s.axes)}.", "small"))
            rows = rstudies.summary_rows(s)
            if rows:
                out.append(study_table(s, rows, f"Table A.9 ({name})."))
    out.append(para("A.10 Benchmark, key/value", "H2A"))
    out += generic(flat_rows(inp.findings.bench))
    out.append(para("A.11 This report's build", "H2A"))
    out.append(table([["stage", "wall time (s)"]], [[k, f"{v:.2f}"] for k, v in inp.findings.timings.items()],
                     col_widths=[8 * cm, 3 * cm]))
    return out


def story(inp) -> tuple[list, FigureStore]:
    """The whole report as flowables, and its figures (drawn in the report's matplotlib style)."""
    store = FigureStore()
    flow = []
    with rfig.style():
        flow += summary_section(inp, store)
        flow += [para("Contents", "contents"), contents(), PageBreak()]
        flow += model_section(inp, store)
        flow += properties_section(inp)
        flow += lyapunov_section(inp, store)
        flow += linear_section(inp, store)
        flow += simulation_section(inp, store)
        flow += studies_section(inp, store)
        flow += realtime_section(inp, store)
        flow += performance_section(inp, store)
        flow += discussion_section(inp)
        flow += appendix(inp)
    return flow, store
