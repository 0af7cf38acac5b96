"""The report's sections as platypus flowables, from the collected inputs."""

from __future__ import annotations

import math
from numbers import Real

import numpy as np
from reportlab.lib.units import cm
from reportlab.platypus import KeepTogether, PageBreak

from ospnn.reports import figures as rfig
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS
from ospnn.reports.discussion import discussion
from ospnn.reports.pdf import (
    TEXT_WIDTH, FigureStore, _escape, bullet, contents, figure_block, not_available, para, plain, spacer, table,
)
from ospnn.sim.metrics import AXES, PAPER_TABLE1, PAPER_TABLE2

ORDER = ("id", "pdg", "nn")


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


def _ctrls(controllers: dict) -> list[str]:
    return [c for c in ORDER if c in controllers] + [c for c in controllers if c not in ORDER]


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
        out.append(plain("The configuration is the default one (the paper's scenario)."))
    return out


# ----------------------------------------------------------------------------- 2. model


def _alpha(a: float) -> str:
    for k, text in ((0.5, "π/2"), (-0.5, "−π/2"), (1.0, "π"), (-1.0, "−π")):
        if abs(a - k * math.pi) < 1e-12:
            return text
    return fmt(a)


def model_section(inp) -> list:
    s = inp.model_summary
    out = [para("2 The model", "H1")]
    out.append(plain(f"Robot {s['robot']} from {s['urdf']}, end-effector frame '{s['frame']}', "
                     f"nq = nv = {s['nv']}. Dynamics are Pinocchio's own algorithms evaluated on CasADi SX symbols."))
    out.append(para("2.1 Parameters", "H2"))
    if s["robot"] == "puma560":
        from ospnn.symbolic.robots.make_puma560_urdf import DH, DRIVES, LINKS

        out.append(plain("Kinematics, standard DH (Corke & Armstrong-Hélouvry 1994), "
                         "T = Rz(q) Tz(d) Tx(a) Rx(α); the 0.67183 m pedestal is in d₁."))
        out.append(table([["joint", "d (m)", "a (m)", "α (rad)", "q min (deg)", "q max (deg)"]],
                         [[str(i), fmt(d), fmt(a), _alpha(al), fmt(lo), fmt(hi)]
                          for i, (d, a, al, lo, hi) in enumerate(DH, 1)]))
        out.append(spacer())
        out.append(plain("Link inertial parameters, each in its own DH frame: centre of mass r, inertia about "
                         "the centre of mass (no products of inertia in this set)."))
        out.append(table([["link", "m (kg)", "r x (m)", "r y (m)", "r z (m)", "Ixx (kg m²)", "Iyy (kg m²)",
                           "Izz (kg m²)"]],
                         [[str(i), fmt(m), *(fmt(x) for x in r), *(fmt(x) for x in I)]
                          for i, (m, r, I) in enumerate(LINKS, 1)]))
        out.append(spacer())
        out.append(plain("Drives, motor side: armature Jm, gear ratio G, viscous B, Coulomb Tc± (joint side: "
                         "G² Jm, G² B, |G| Tc, below)."))
        out.append(table([["joint", "Jm (kg m²)", "G", "B (N m s/rad)", "Tc+ (N m)", "Tc− (N m)"]],
                         [[str(i), *(fmt(x) for x in drv)] for i, drv in enumerate(DRIVES, 1)]))
        out.append(spacer())
    out.append(plain("Joint side, as loaded (armature on M's diagonal, friction (6) per joint):"))
    out.append(table([["joint", "min (deg)", "max (deg)", "armature (kg m²)", "G", "viscous (N m s/rad)",
                       "Coulomb+ (N m)", "Coulomb− (N m)"]],
                     [[j["name"], fmt(j["lower_deg"]), fmt(j["upper_deg"]), fmt(j["armature_kgm2"]),
                       fmt(j["gear_ratio"]), fmt(j["viscous_Nms_per_rad"]), fmt(j["coulomb_pos_Nm"]),
                       fmt(j["coulomb_neg_Nm"])] for j in s["joints"]]))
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
        *((f"native component built against {k}", v) for k, v in (nb.get("versions") or {}).items()),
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


def _num(d: dict, key: str):
    v = d.get(key)
    return float(v) if isinstance(v, Real) and not isinstance(v, bool) else None


def analysis_section(inp, store: FigureStore) -> list:
    out = [para("3 Property verification and Lyapunov bounds", "H1")]
    a = inp.analysis
    if not a.available:
        out.append(not_available(a.reason))
        return out
    res = a.value
    props = res.get("properties") or {}
    out.append(para("3.1 Properties P1–P4", "H2"))
    if props:
        region = res.get("region")
        if region is not None:
            if isinstance(region, dict):
                out.append(plain(f"Region '{region.get('name', '')}': {region.get('note', '')}"))
                out += generic(flatten({k: v for k, v in region.items() if k not in ("name", "note")}),
                               ("region", "value"))
            else:
                out.append(plain(f"Region: {fmt(region)}"))
        rows = []
        extra = []
        for p, v in props.items():
            v = v if isinstance(v, dict) else {"value": v}
            items = flatten({k: x for k, x in v.items() if k != "holds"})
            detail = "; ".join(f"{k} = {fmt(x)}" for k, x in items if not _records(x))
            extra += [(f"{p}: {k}", x) for k, x in items if _records(x)]
            rows.append([p, fmt(v.get("holds")), detail])
        out.append(table([["property", "holds", "evidence"]], rows, numeric_from=1, wrap_text=True,
                         col_widths=[2.2 * cm, 1.6 * cm, TEXT_WIDTH - 3.8 * cm]))
        out.append(spacer())
        for name, recs in extra:
            out += records_table(name, list(recs))
    else:
        out.append(not_available("the verification returned no 'properties'"))
    out.append(para("3.2 Lyapunov bounds (55)–(57)", "H2"))
    ly = res.get("lyapunov") or {}
    if ly:
        flat = flatten(ly)
        series = {"t", "Z_tilde_norm"}
        notes = [(k, v) for k, v in flat if isinstance(v, str) and len(v) > 24]
        scalars = [(k, v) for k, v in flat if k not in series and (k, v) not in notes and not _records(v)]
        rows = [[k, LYAPUNOV_MEANING.get(k, ""), fmt(v)] for k, v in scalars]
        out.append(table([["quantity", "meaning", "value"]], rows, numeric_from=2, wrap_text=True,
                         col_widths=[5.6 * cm, TEXT_WIDTH - 8.6 * cm, 3 * cm]))
        for k, v in notes:
            out.append(plain(f"{k}: {v}", "small"))
        for k, v in flat:
            if _records(v):
                out += records_table(k, list(v))
        nn = inp.runs.get("nn")
        sig = res.get("_signals") if isinstance(res.get("_signals"), dict) else {}
        zt = rs = None
        if "t" in sig and "Z_tilde_norm" in sig:
            zt = (np.asarray(sig["t"], float), np.asarray(sig["Z_tilde_norm"], float))
        if "t" in sig and "r_norm" in sig:
            rs = (np.asarray(sig["t"], float), np.asarray(sig["r_norm"], float))
        if nn is not None or rs is not None:
            fig = rfig.bounds_figure(nn, _num(ly, "br"), _num(ly, "ZM"), _num(ly, "bZ"), zt, rs)
            caption = (("‖r‖ of the verification's NN run" if rs is not None else "‖r‖ of this report's NN run")
                       + " against b_r (left, log scale); right: "
                       + ("‖Z̃‖ = ‖Z − Ẑ‖ with the fitted ideal weights, against b_Z̃." if zt is not None else
                          "the estimate ‖Ẑ‖ and the upper bound ‖Z̃‖ ≤ Z_M + ‖Ẑ‖ against b_Z̃ "
                          "(the analysis returned no ‖Z̃‖ series)."))
            out.append(figure_block(store, "bounds", fig, f"<b>Figure 3.1.</b> {caption}"))
    else:
        out.append(not_available("the verification returned no 'lyapunov' figures"))
    lin = res.get("linear")
    if lin:
        out.append(para("3.3 Linear analysis", "H2"))
        out += generic(flatten(lin) if isinstance(lin, dict) else [("linear", lin)])
    rest = {k: v for k, v in res.items()
            if k not in ("properties", "lyapunov", "linear", "region") and not k.startswith("_")}
    if rest:
        out.append(para("3.4 Further results of the verification", "H2"))
        out += generic(flatten(rest))
    return out


# ----------------------------------------------------------------------------- 4. simulation


def vs_paper_table(controllers: dict, paper: dict) -> object:
    """Per axis: ours whole run, ours last period, paper, for each controller (mm)."""
    ids = _ctrls(controllers)
    head1 = ["axis"]
    head2 = [""]
    spans = [((0, 0), (0, 1))]
    for i, c in enumerate(ids):
        head1 += [CONTROLLER_NAMES.get(c, c), "", ""]
        head2 += ["ours, whole run", "ours, last period", "paper"]
        spans.append(((1 + 3 * i, 0), (3 + 3 * i, 0)))
    rows = []
    bold = []
    ok = [c for c in ids if not controllers[c].get("diverged")]
    for r, a in enumerate(AXES):
        row = [a.upper()]
        for c in ids:
            m = controllers[c]
            p = (paper or {}).get(c, {}).get(a)
            mark = " †" if m.get("diverged") else ""
            row += [f"{m['max_abs_error_mm'][a]:.2f}{mark}", f"{m['steady_max_abs_error_mm'][a]:.2f}{mark}",
                    "–" if p is None else f"{p:.1f}"]
        rows.append(row)
        if ok:
            best = min(ok, key=lambda c: controllers[c]["max_abs_error_mm"][a])
            bold.append((1 + 3 * ids.index(best), r))
    w0 = 1.2 * cm
    w = (TEXT_WIDTH - w0) / (3 * len(ids))
    return table([head1, head2], rows, spans=spans, col_widths=[w0] + [w] * (3 * len(ids)), font_size=7.5,
                 highlight=bold)


def diverged_note(controllers: dict) -> str:
    """Caption text for diverged runs (their figures cover the run until it stopped)."""
    notes = [f"{CONTROLLER_NAMES.get(c, c)} stopped at t = {m.get('t_end_s', float('nan')):.3f} s: "
             f"{m.get('detail') or m.get('status')}" for c, m in controllers.items() if m.get("diverged")]
    return (" † Diverged, values up to the stop: " + _escape("; ".join(notes)) + ".") if notes else ""


def detail_table(controllers: dict, extra: tuple[tuple[str, str], ...] = ()) -> object:
    ids = _ctrls(controllers)
    rows = []
    for c in ids:
        m = controllers[c]
        row = [CONTROLLER_NAMES.get(c, c), *(f"{m['rms_error_mm'][a]:.2f}" for a in AXES),
               f"{m['max_orientation_error_deg']:.3f}"]
        row += [fmt(m.get(k)) for k, _ in extra]
        row += [f"{m['t_end_s']:.2f}", m["status"]]
        rows.append(row)
    head = ["controller", "RMS X (mm)", "RMS Y (mm)", "RMS Z (mm)", "max orient. (deg)",
            *(label for _, label in extra), "simulated (s)", "status"]
    return table([head], rows, wrap_text=False, font_size=7.5)


def simulation_section(inp, store: FigureStore) -> list:
    st = inp.study
    sc = st["scenario"]
    tr = inp.config.trajectory
    out = [para("4 Simulation (§4.1)", "H1")]
    out.append(plain(
        f"Circle of radius {sc['radius_m']:g} m, period {sc['period_s']:g} s, in the {sc['plane']} plane, centred "
        f"at ({', '.join(f'{x:.4f}' for x in sc['centre_m'])}) m (the end-effector position at the centre "
        f"configuration), constant orientation; speed ramp {tr.ramp_time:g} s. Inverse dynamics and PD + gravity "
        f"run {tr.duration:g} s, the NN controller {tr.nn_duration:g} s; controller at "
        f"{inp.config.simulation.control_rate:g} Hz, RK4 plant with {inp.config.simulation.substeps} steps per period, "
        f"friction {'on' if inp.config.friction.enabled else 'off'}. Largest cond(J) on the circle: "
        f"{sc['max_jacobian_condition_on_circle']:.1f}."))
    out.append(para("4.1 Table 1: maximum position error", "H2"))
    out.append(KeepTogether([
        vs_paper_table(st["controllers"], st.get("paper_table1_mm") or PAPER_TABLE1),
        para("<b>Table 1 analogue.</b> Maximum absolute position error per axis (mm): ours over the whole run, "
             "ours over the last full period (steady state), and the paper's Table 1; bold: the smallest of ours "
             "per axis." + diverged_note(st["controllers"]), "caption"),
    ]))
    out.append(KeepTogether([
        detail_table(st["controllers"]),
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
    if not rt.available:
        out.append(not_available(rt.reason))
        return out
    res = rt.value
    paper = res.get("paper_table2_mm") or PAPER_TABLE2
    estimators = {k: v for k, v in (res.get("estimators") or {}).items() if isinstance(v, dict)}
    if not estimators:
        out.append(not_available("the real-time emulation returned no estimators"))
        return out
    out.append(plain("The controllers see only sampled joint positions; joint velocity comes from the estimator "
                     "named in each table (the paper's real-time experiment used backward differences with a "
                     "low-pass filter and had to lower Kv). Paper's Table 2 values are from the real PUMA 560."))
    sensing = {est: (entry.get("config") or {}).get("sensing") for est, entry in estimators.items()}
    if all(isinstance(v, dict) for v in sensing.values()):
        out.append(para("5.1 Sensing settings", "H2"))
        keys = list(next(iter(sensing.values())))
        rows = [[k, *(fmt(sensing[e].get(k)) for e in estimators)] for k in keys]
        out.append(table([["sensing setting", *estimators]], rows, numeric_from=1, font_size=7.5))
    n = 2
    for est, entry in estimators.items():
        ctrls = entry.get("controllers") or {}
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
            detail_table(ctrls, (("velocity_rms_error", "velocity RMS error (rad/s)"),)),
            para("RMS position error, maximum orientation error, RMS error of the velocity estimate over all "
                 "joints, simulated time reached and status.", "caption"),
        ]))
    rows = []
    for est, entry in estimators.items():
        for c in _ctrls(entry.get("controllers") or {}):
            m = entry["controllers"][c]
            rows.append([est, CONTROLLER_NAMES.get(c, c), f"{max(m['max_abs_error_mm'].values()):.2f}",
                         f"{max(m['steady_max_abs_error_mm'].values()):.2f}", fmt(m.get("velocity_rms_error")),
                         m.get("status", "")])
    if rows:
        out.append(para(f"5.{n} Estimator comparison", "H2"))
        n += 1
        out.append(table([["estimator", "controller", "largest axis max (mm)", "largest axis, last period (mm)",
                           "velocity RMS error (rad/s)", "status"]], rows, numeric_from=2, font_size=7.5))
    runs = inp.realtime_runs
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
    figs = res.get("figures") or {}
    items = figs.items() if isinstance(figs, dict) else enumerate(figs)
    for i, (name, fig) in enumerate(items):
        if hasattr(fig, "savefig"):
            out.append(figure_block(store, f"rt_{i}", fig, f"<b>Real-time figure {i + 1}.</b> {_escape(str(name))}"))
    return out


# ----------------------------------------------------------------------------- 6. performance


def performance_section(inp, store: FigureStore) -> list:
    b = inp.bench
    out = [para("6 Performance", "H1")]
    out.append(plain(
        f"Measured in this run: the compiled closed loop over {b['compiled_seconds_simulated']:g} s simulated (best "
        f"of {inp.bench_repeats}), the pure-Python reference loop with Pinocchio numerics over "
        f"{b['reference_seconds_simulated']:g} s, at {b['control_rate_hz']:g} Hz with {b['substeps']} RK4 steps per "
        f"period. The plant alone takes {b['plant_rk4_step_us']:.2f} µs per RK4 step."))
    rows = [[CONTROLLER_NAMES.get(c, c), f"{m['compiled_us_per_step']:.2f}", f"{m['compiled_real_time_factor']:.1f}",
             f"{m['python_us_per_step']:.1f}", f"{m['python_real_time_factor']:.2f}", f"{m['speedup']:.1f}"]
            for c, m in b["controllers"].items()]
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
    sentences = discussion(inp.study, inp.realtime.value if inp.realtime.available else None,
                           inp.analysis.value if inp.analysis.available else None, inp.bench,
                           inp.study.get("paper_table1_mm") or PAPER_TABLE1, PAPER_TABLE2)
    for name, opt in (("property verification", inp.analysis), ("real-time emulation", inp.realtime)):
        if not opt.available:
            sentences.append(f"No {name} results in this report ({opt.reason}).")
    for s in sentences:
        out.append(bullet(s))
    return out


def story(inp) -> tuple[list, FigureStore]:
    store = FigureStore()
    flow = []
    flow += title_section(inp)
    flow += model_section(inp)
    flow += analysis_section(inp, store)
    flow += simulation_section(inp, store)
    flow += realtime_section(inp, store)
    flow += performance_section(inp, store)
    flow += discussion_section(inp)
    return flow, store
