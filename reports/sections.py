"""The report's sections as platypus flowables, from the collected inputs (:class:`ReportInputs`).

Rendering only: every number comes from the typed results (:class:`~ospnn.sim.study.StudySummary`,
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
from reportlab.platypus import KeepTogether, PageBreak

from ospnn.reports import figures as rfig
from ospnn.reports.discussion import discussion
from ospnn.reports.inputs import Unavailable
from ospnn.reports.pdf import (
    TEXT_WIDTH, FigureStore, _escape, bullet, contents, figure_block, not_available, para, plain, spacer, table,
)
from ospnn.sim.metrics import AXES, PAPER_TABLE2, AxisErrors, RunMetrics
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS


def fmt(v, digits: int = 4) -> str:
    """A value as table text: numbers to ``digits`` significant digits, arrays summarised."""
    if v is None:
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, Real):
        v = float(v)
        if not math.isfinite(v):
            return str(v)
        if v == 0:
            return "0"
        if 1e-3 <= abs(v) < 1e5:
            return f"{v:.{digits}g}"
        return f"{v:.{max(digits - 1, 1)}e}"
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


def flatten(d: dict, prefix: str = "") -> list[tuple[str, object]]:
    rows = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            rows += flatten(v, key + ".")
        else:
            rows.append((key, v))
    return rows


def kv_table(rows: list[tuple[str, object]], header=("quantity", "value"), widths=(0.45, 0.55)) -> object:
    return table([list(header)], [[k, fmt(v)] for k, v in rows],
                 col_widths=[TEXT_WIDTH * w for w in widths], numeric_from=1, wrap_text=True)


def _records(v) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def records_table(name: str, records: list[dict]) -> list:
    """A list of dicts (e.g. a sweep) as its own table, one row per record."""
    keys: list[str] = []
    for rec in records:
        for k, _ in flatten(rec):
            if k not in keys:
                keys.append(k)
    flat = [dict(flatten(rec)) for rec in records]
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


# ----------------------------------------------------------------------------- 1. title


def title_section(inp) -> list:
    cfg = inp.config
    out = [
        spacer(30),
        para("Operational-space NN adaptive motion control of the PUMA 560", "title"),
        plain("ospnn reproduction of “Operational space NN adaptive motion control”, "
              "17th IFAC World Congress, Seoul, 2008", "subtitle"),
        plain(f"Built {inp.date}", "subtitle"),
        para("Contents", "contents"),
        contents(),
        PageBreak(),
        para("1 Build: versions and configuration", "H1"),
        para("1.1 Versions", "H2"),
        kv_table(list(inp.versions.items()), ("component", "version")),
        para("1.2 Configuration", "H2"),
        plain(f"Configuration hash (Config.digest): {cfg.digest()}. The full resolved configuration is stored "
              f"beside this PDF as {inp.paths['config'].name} (TOML, loadable with --config; absolute path "
              f"{inp.paths['config']}); every number in this report is also in {inp.paths['data'].name}, and the "
              f"simulation logs are in {inp.paths['simulate'].name}/."),
    ]
    diffs = inp.config_diffs
    if diffs:
        out.append(plain("Values that differ from the defaults:"))
        out.append(kv_table(diffs, ("key", "value (default)"), (0.5, 0.5)))
    else:
        out.append(plain("The configuration is the default one (ospnn's scenario: the paper gives no gains, "
                         "rates or network sizes)."))
    return out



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


def model_section(inp) -> list:
    s = inp.model_summary
    out = [para("2 The model", "H1")]
    out.append(plain(f"Robot {s['robot']} from {s['urdf']}, end-effector frame '{s['frame']}', "
                     f"nq = nv = {s['nv']}. Dynamics are Pinocchio's own algorithms evaluated on CasADi SX symbols."))
    out.append(para("2.1 Parameters", "H2"))
    out += parameter_tables(inp.description)
    fr = inp.config.friction
    out.append(plain(f"Project assumptions (not in the published set): stiction τ_sti = {fr.stiction_ratio:g} × "
                     f"Coulomb, Stribeck velocity {fr.stribeck_velocity:g} rad/s, sgn smoothed as "
                     f"tanh(q̇ / {fr.sign_smoothing_velocity:g} rad/s); friction in the plant: "
                     f"{'yes' if fr.enabled else 'no'}."))
    out.append(para("2.2 Derivation", "H2"))
    t = s["timings_s"]
    nb = s["native_build"]
    out.append(KeepTogether([
        table([["Function", "SX instructions"]], [[k, str(v)] for k, v in s["instructions"].items()],
              col_widths=[5 * cm, 4 * cm]),
    ]))
    out.append(spacer())
    out.append(kv_table([
        ("load_model in this run (s)", t["load_model"]),
        ("model cache", s["cache"]["status"]),
        ("joint-space Functions (s, when derived)", t["joint_space_functions"]),
        ("operational-space build (s)", t["operational_build"]),
        ("native component build (s, when built)", t["native_build"]),
        ("native build peak compiler memory (MiB)", nb["peak_compiler_rss_mib"]),
        ("native build parallel jobs", nb["jobs"]),
        *((f"native component built against {k}", v) for k, v in nb["versions"].items()),
    ], ("derivation fact", "value")))
    cc = inp.crosscheck
    out.append(para("2.3 Cross-checks against Pinocchio numerics", "H2"))
    out.append(plain(f"{cc['states']} seeded random states (seed {cc['seed']}: q uniform within the joint limits, "
                     "q̇ in ±2 rad/s, q̈ in ±5 rad/s², τ in ±30 N m), each symbolic Function evaluated numerically "
                     "against Pinocchio's numeric algorithm on the same model (armature set). Operational terms use "
                     "the states with cond(J) within the model's limit."))
    rows = [[k, q["meaning"], str(q["states_used"]), f"{q['max_abs_error']:.2e}", fmt(q["max_abs_reference"], 3),
             f"{q['max_rel_error']:.2e}"] for k, q in cc["quantities"].items()]
    out.append(table([["term", "Pinocchio reference, unit", "states", "max abs error", "max |reference|",
                       "max rel error"]], rows, numeric_from=2, wrap_text=True,
                     col_widths=[1.2 * cm, 6.4 * cm, 1.3 * cm, 2.3 * cm, 2.2 * cm, 2.3 * cm]))
    worst = max(cc["quantities"].items(), key=lambda kv: kv[1]["max_rel_error"])
    out.append(plain(f"Largest relative error: {worst[0]}, {worst[1]['max_rel_error']:.2e}."))
    return out


# ----------------------------------------------------------------------------- 3. analysis

LYAPUNOV_MEANING = {
    "ZM": "bound on the ideal weights ‖Z‖ ≤ Z_M",
    "wM": "bound on the whole error ‖w‖ ≤ w_M (37)",
    "Kv_m": "smallest eigenvalue of Kv",
    "kappa": "e-modification gain κ",
    "br": "b_r = (w_M + κ Z_M²/4) / Kv,m (56)",
    "bZ": "b_Z̃ = sqrt(w_M/κ + Z_M²/4) + Z_M/2 (57)",
    "fraction_r_within_br": "fraction of samples with ‖r‖ ≤ b_r",
    "fraction_Z_within_bZ": "fraction of samples with ‖Z̃‖ ≤ b_Z̃",
    "fraction_Vdot_negative_outside": "fraction of samples outside the bound with V̇ < 0",
}


def analysis_section(inp, store: FigureStore) -> list:
    out = [para("3 Property verification and Lyapunov bounds", "H1")]
    res = inp.analysis
    if isinstance(res, Unavailable):
        out.append(not_available(res.reason))
        return out
    out.append(para("3.1 Properties P1–P4", "H2"))
    region = res.region
    out.append(plain(f"Region '{region.name}': {region.note}"))
    out += generic(flatten({k: v for k, v in region.to_dict().items() if k not in ("name", "note")}),
                   ("region", "value"))
    rows = []
    extra = []
    for name, check in res.properties.items():
        items = flatten({k: x for k, x in check.to_dict().items() if k != "holds"})
        detail = "; ".join(f"{k} = {fmt(x)}" for k, x in items if not _records(x))
        extra += [(f"{name}: {k}", x) for k, x in items if _records(x)]
        rows.append([name, fmt(check.holds), detail])
    out.append(table([["property", "holds", "evidence"]], rows, numeric_from=1, wrap_text=True,
                     col_widths=[2.2 * cm, 1.6 * cm, TEXT_WIDTH - 3.8 * cm]))
    out.append(spacer())
    for name, recs in extra:
        out += records_table(name, list(recs))
    out.append(para("3.2 Lyapunov bounds (55)–(57)", "H2"))
    ly = res.lyapunov
    flat = flatten(ly.to_dict())
    notes = [(k, v) for k, v in flat if isinstance(v, str) and len(v) > 24]
    scalars = [(k, v) for k, v in flat if (k, v) not in notes and not _records(v)]
    rows = [[k, LYAPUNOV_MEANING.get(k, ""), fmt(v)] for k, v in scalars]
    out.append(table([["quantity", "meaning", "value"]], rows, numeric_from=2, wrap_text=True,
                     col_widths=[5.6 * cm, TEXT_WIDTH - 8.6 * cm, 3 * cm]))
    for k, v in notes:
        out.append(plain(f"{k}: {v}", "small"))
    for k, v in flat:
        if _records(v):
            out += records_table(k, list(v))
    nn = inp.runs.get("nn")
    if nn is not None or res.signals is not None:
        caption = (("‖r‖ of the verification's NN run" if res.signals is not None else "‖r‖ of this report's NN run")
                   + " against b_r (left, log scale); right: "
                   + ("‖Z̃‖ = ‖Z − Ẑ‖ with the fitted ideal weights, against b_Z̃." if res.signals is not None else
                      "the estimate ‖Ẑ‖ and the upper bound ‖Z̃‖ ≤ Z_M + ‖Ẑ‖ against b_Z̃ "
                      "(the analysis returned no ‖Z̃‖ series)."))
        out.append(figure_block(store, "bounds", rfig.bounds_figure(nn, ly, res.signals),
                                f"<b>Figure 3.1.</b> {caption}"))
    out.append(para("3.3 Linear analysis", "H2"))
    out += generic(flatten(res.linear.to_dict()))
    out.append(para("3.4 Further results of the verification", "H2"))
    out += generic(flatten({"samples": res.samples, "seed": res.seed, "optimiser_starts": res.optimiser_starts,
                            "holds": res.holds, "failures": list(res.failures)}))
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
            mark = " †" if m.diverged else ""
            row += [f"{m.max_abs_error_mm[a]:.2f}{mark}", f"{m.steady_max_abs_error_mm[a]:.2f}{mark}",
                    f"{paper[c][a]:.1f}" if c in paper else "–"]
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
    notes = [f"{CONTROLLER_NAMES[c]} stopped at t = {m.t_end_s:.3f} s: {m.detail or m.status}"
             for c, m in controllers.items() if m.diverged]
    return (" † Diverged, values up to the stop: " + _escape("; ".join(notes)) + ".") if notes else ""


def detail_table(controllers: Mapping[str, RunMetrics], velocity: bool = False) -> object:
    """RMS errors, orientation, simulated time and status per controller (and the velocity
    estimate's RMS error with ``velocity``)."""
    rows = []
    for c in _ctrls(controllers):
        m = controllers[c]
        row = [CONTROLLER_NAMES[c], *(f"{m.rms_error_mm[a]:.2f}" for a in AXES), f"{m.max_orientation_error_deg:.3f}"]
        if velocity:
            row.append(fmt(m.velocity_rms_error))
        row += [f"{m.t_end_s:.2f}", m.status]
        rows.append(row)
    head = ["controller", "RMS X (mm)", "RMS Y (mm)", "RMS Z (mm)", "max orient. (deg)",
            *(("velocity RMS error (rad/s)",) if velocity else ()), "simulated (s)", "status"]
    return table([head], rows, wrap_text=False, font_size=7.5)


def simulation_section(inp, store: FigureStore) -> list:
    st = inp.study
    sc = st.scenario
    tr = inp.config.trajectory
    out = [para("4 Simulation (§4.1)", "H1")]
    out.append(plain(
        f"Circle of radius {sc.radius_m:g} m, period {sc.period_s:g} s, in the {sc.plane} plane, centred "
        f"at ({', '.join(f'{x:.4f}' for x in sc.centre_m)}) m (the end-effector position at the centre "
        f"configuration), constant orientation; speed ramp {tr.ramp_time:g} s. Inverse dynamics and PD + gravity "
        f"run {tr.duration:g} s, the NN controller {tr.nn_duration:g} s; controller at "
        f"{inp.config.simulation.control_rate:g} Hz, RK4 plant with {inp.config.simulation.substeps} steps per period, "
        f"friction {'on' if inp.config.friction.enabled else 'off'}. Largest cond(J) on the circle: "
        f"{sc.max_jacobian_condition_on_circle:.1f}."))
    out.append(para("4.1 Table 1: maximum position error", "H2"))
    out.append(KeepTogether([
        vs_paper_table(st.controllers, st.paper_table1_mm),
        para("<b>Table 1 analogue.</b> Maximum absolute position error per axis (mm): ours over the whole run, "
             "ours over the last full period (steady state), and the paper's Table 1; bold: the smallest of ours "
             "per axis." + diverged_note(st.controllers), "caption"),
    ]))
    out.append(KeepTogether([
        detail_table(st.controllers),
        para("RMS position error per axis over the whole run, maximum orientation error (rotation-vector norm), "
             "simulated time reached and run status.", "caption"),
    ]))
    out.append(figure_block(store, "fig1", rfig.error_figure(inp.runs),
                            "<b>Figure 1.</b> Position error x, y, z (m) against time (s): (a) inverse dynamics, "
                            "(b) PD + gravity, (c) the NN controller (paper's axes ±0.02 m, widened in 0.01 m "
                            "steps when an error is larger).", heading=para("4.2 Figures", "H2")))
    if "nn" in inp.runs:
        out.append(figure_block(store, "fig2", rfig.weights_figure(inp.runs["nn"]),
                                "<b>Figure 2.</b> Frobenius norms of the NN weight estimates against time (s): "
                                "second layer Ŵ (left), first layer V̂ (right), networks M, B, g, f."))
    return out


# ----------------------------------------------------------------------------- 5. real time


def realtime_section(inp, store: FigureStore) -> list:
    out = [para("5 Real-time emulation (§4.2)", "H1")]
    rt = inp.realtime
    if isinstance(rt, Unavailable):
        out.append(not_available(rt.reason))
        return out
    estimators = rt.estimators
    if not estimators:
        out.append(not_available("the real-time emulation returned no estimators"))
        return out
    paper = rt.paper_table2_mm
    out.append(plain("The controllers see only sampled joint positions; joint velocity comes from the estimator "
                     "named in each table (the paper's real-time experiment used backward differences with a "
                     "low-pass filter and had to lower Kv). Paper's Table 2 values are from the real PUMA 560."))
    out.append(para("5.1 Sensing settings", "H2"))
    sensing = {est: entry.config["sensing"] for est, entry in estimators.items()}
    keys = list(next(iter(sensing.values())))
    rows = [[k, *(fmt(sensing[e][k]) for e in estimators)] for k in keys]
    out.append(table([["sensing setting", *estimators]], rows, numeric_from=1, font_size=7.5))
    n = 2
    for est, entry in estimators.items():
        ctrls = entry.controllers
        out.append(para(f"5.{n} Table 2 analogue: velocity from {est}", "H2"))
        n += 1
        if not ctrls:
            out.append(not_available(f"no controller results for {est}"))
            continue
        out.append(KeepTogether([
            vs_paper_table(ctrls, paper),
            para(f"<b>Table 2 analogue, velocity from {_escape(str(est))}.</b> Maximum absolute position error per "
                 "axis (mm), ours (whole run, last period) beside the paper's Table 2." + diverged_note(ctrls),
                 "caption"),
        ]))
        out.append(KeepTogether([
            detail_table(ctrls, velocity=True),
            para("RMS position error, maximum orientation error, RMS error of the velocity estimate over all "
                 "joints, simulated time reached and status.", "caption"),
        ]))
    rows = []
    for est, entry in estimators.items():
        for c in _ctrls(entry.controllers):
            m = entry.controllers[c]
            rows.append([est, CONTROLLER_NAMES[c], f"{m.max_abs_error_mm.largest():.2f}",
                         f"{m.steady_max_abs_error_mm.largest():.2f}", fmt(m.velocity_rms_error), m.status])
    if rows:
        out.append(para(f"5.{n} Estimator comparison", "H2"))
        n += 1
        out.append(table([["estimator", "controller", "largest axis max (mm)", "largest axis, last period (mm)",
                           "velocity RMS error (rad/s)", "status"]], rows, numeric_from=2, font_size=7.5))
    runs = rt.runs
    if runs:
        head = para(f"5.{n} Figures", "H2")
        main = "diff-lpf" if "diff-lpf" in runs else next(iter(runs))
        out.append(figure_block(store, "fig3", rfig.error_figure(runs[main]),
                                f"<b>Figure 3 analogue.</b> Position error x, y, z (m) against time (s) with the "
                                f"velocity from {_escape(main)}: (a) inverse dynamics, (b) PD + gravity, (c) the NN "
                                "controller.", heading=head))
        if "nn" in runs[main]:
            out.append(figure_block(store, "fig4", rfig.weights_figure(runs[main]["nn"]),
                                    f"<b>Figure 4 analogue.</b> NN weight norms against time (s), velocity from "
                                    f"{_escape(main)}."))
        out.append(figure_block(store, "rt_errors", rfig.realtime_error_figure(runs),
                                "<b>Figure 5.1.</b> Position error norm (m) against time (s) per velocity "
                                "estimator and controller."))
    return out


# ----------------------------------------------------------------------------- 6. performance


def performance_section(inp, store: FigureStore) -> list:
    b = inp.bench
    out = [para("6 Performance", "H1")]
    out.append(plain(
        f"Measured in this run: the compiled closed loop over {b.compiled_seconds_simulated:g} s simulated (best "
        f"of {b.compiled_rounds}), the pure-Python reference loop with Pinocchio numerics over "
        f"{b.reference_seconds_simulated:g} s, at {b.control_rate_hz:g} Hz with {b.substeps} RK4 steps per "
        f"period. The plant alone takes {b.plant_rk4_step_us:.2f} µs per RK4 step."))
    rows = [[CONTROLLER_NAMES[c], f"{m.compiled_us_per_step:.2f}", f"{m.compiled_real_time_factor:.1f}",
             f"{m.python_us_per_step:.1f}", f"{m.python_real_time_factor:.2f}", f"{m.speedup:.1f}"]
            for c, m in b.controllers.items()]
    out.append(table([["controller", "compiled (µs/step)", "compiled (× real time)", "Python (µs/step)",
                       "Python (× real time)", "speed-up (×)"]], rows, font_size=7.5))
    out.append(spacer())
    out.append(figure_block(store, "bench", rfig.bench_figure(b),
                            "<b>Figure 6.1.</b> Wall time per control step (µs, log scale) of the compiled loop and "
                            "the Python reference, against the real-time budget of one control period."))
    out.append(para("6.1 This report's build", "H2"))
    out.append(table([["stage", "wall time (s)"]], [[k, f"{v:.2f}"] for k, v in inp.timings.items()],
                     col_widths=[8 * cm, 3 * cm]))
    return out


# ----------------------------------------------------------------------------- 7. discussion


def discussion_section(inp) -> list:
    out = [para("7 Discussion", "H1"),
           plain("Generated from the numbers above; nothing here is written by hand.", "small")]
    realtime = None if isinstance(inp.realtime, Unavailable) else inp.realtime
    analysis = None if isinstance(inp.analysis, Unavailable) else inp.analysis
    sentences = discussion(inp.study, realtime, analysis, inp.bench, inp.study.paper_table1_mm,
                           realtime.paper_table2_mm if realtime is not None else PAPER_TABLE2)
    for name, part in (("property verification", inp.analysis), ("real-time emulation", inp.realtime)):
        if isinstance(part, Unavailable):
            sentences.append(f"No {name} results in this report ({part.reason}).")
    for s in sentences:
        out.append(bullet(s))
    return out


def story(inp) -> tuple[list, FigureStore]:
    """The whole report as flowables, and its figures (drawn in the report's matplotlib style)."""
    store = FigureStore()
    flow = []
    with rfig.style():
        flow += title_section(inp)
        flow += model_section(inp)
        flow += analysis_section(inp, store)
        flow += simulation_section(inp, store)
        flow += realtime_section(inp, store)
        flow += performance_section(inp, store)
        flow += discussion_section(inp)
    return flow, store
