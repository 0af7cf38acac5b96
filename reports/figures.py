"""The report's figures, sized for the page (6.5 in wide: printed at 1:1), units on every axis.

Figs. 1-2 are :mod:`ospnn.sim.figures`' drawings at the page width; the rest exist only in the
report. matplotlib's object API only; draw inside :func:`style` (a ``matplotlib.rc_context``)
so the report's font sizes apply without touching the caller's matplotlib settings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import matplotlib
import matplotlib.ticker
import numpy as np
from matplotlib.figure import Figure

from ospnn.analysis.lyapunov import LyapunovFigures, LyapunovSignals
from ospnn.reports.pdf import FIGURE_WIDTH_IN
from ospnn.sim import figures as sim_figures
from ospnn.sim.bench import BenchFigures
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS, DIAGNOSTICS, diag_index

REPORT_STYLE = {"font.size": 8, "axes.titlesize": 9, "axes.labelsize": 8, "legend.fontsize": 7,
                "xtick.labelsize": 7, "ytick.labelsize": 7, "lines.linewidth": 0.8}
"""matplotlib settings of the report's figures (text printed at 1:1 beside 9.5 pt body text)."""


def style():
    """Context manager: the report's matplotlib settings, restored on exit."""
    return matplotlib.rc_context(REPORT_STYLE)


def error_figure(runs: Mapping) -> Figure:
    """Fig. 1 (a, b, c): x, y, z position error (m) vs time (s), one panel per controller, stacked."""
    return sim_figures.error_figure(runs, stacked=True, width_in=FIGURE_WIDTH_IN)


def weights_figure(run, ZM: float | None = None) -> Figure:
    """Fig. 2: Frobenius norms of the NN weights (dimensionless) vs time (s), the whole ‖Ẑ‖ against
    ``ZM`` and the excitation of each network's hidden layer (:func:`ospnn.sim.figures.weights_figure`)."""
    return sim_figures.weights_figure(run, ZM=ZM, width_in=FIGURE_WIDTH_IN, height_in=2.6)


def bounds_figure(run, figures: LyapunovFigures, signals: LyapunovSignals | None) -> Figure:
    """‖r‖ (mixed units, m/s and rad/s) against br; ‖Z̃‖ (or its upper bound) against bZ̃.

    With the verification's ``signals`` both panels show its own run; without, ‖r‖ is the
    controller's logged one of ``run`` (this report's NN run) and the right panel the estimate
    ‖Ẑ‖ with the upper bound ‖Z̃‖ ≤ Z_M + ‖Ẑ‖.
    """
    bounds = figures.bounds
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 2.6))
    ar, az = fig.subplots(1, 2)
    if signals is not None:
        t_r, r = signals.t, signals.r_norm
    else:
        t_r, r = run.t, run.diag[:, diag_index("r")]
    ar.semilogy(t_r, np.maximum(r, 1e-12), label=r"$\|r\|$ (NN run)")
    if math.isfinite(bounds.br):
        ar.axhline(bounds.br, color="C3", ls="--", label=rf"$b_r$ = {bounds.br:.3g}")
    ar.set_xlabel("time (s)")
    ar.set_ylabel(r"$\|r\|$ (m/s, rad/s)")
    ar.set_title(r"filtered error $r$ against $b_r$", loc="left")
    ar.grid(alpha=0.3, which="both")
    ar.legend()
    if signals is not None:
        az.plot(signals.t, signals.Z_tilde_norm, label=r"$\|\tilde Z\|$ (from the analysis)")
    else:
        weights = [diag_index(name) for name in DIAGNOSTICS if name != "r"]
        z_hat = np.sqrt(np.sum(run.diag[:, weights] ** 2, axis=1))
        az.plot(run.t, z_hat, label=r"$\|\hat Z\|$")
        if math.isfinite(bounds.ZM):
            az.plot(run.t, z_hat + bounds.ZM, color="C1", label=r"$Z_M + \|\hat Z\| \geq \|\tilde Z\|$")
            az.axhline(bounds.ZM, color="C2", ls=":", label=rf"$Z_M$ = {bounds.ZM:.3g}")
    if math.isfinite(bounds.bZ):
        az.axhline(bounds.bZ, color="C3", ls="--", label=rf"$b_{{\tilde Z}}$ = {bounds.bZ:.3g}")
    az.set_xlabel("time (s)")
    az.set_ylabel("weight norm (dimensionless)")
    az.set_title(r"weight error $\tilde Z$ against $b_{\tilde Z}$", loc="left")
    az.grid(alpha=0.3)
    az.legend()
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- pictures of the report


def robot_figure(description, q, scenario) -> Figure:
    """The robot at ``q`` as a 3-D stick figure (joint origins from the model's placements, m),
    with the reference circle of ``scenario`` (a :class:`~ospnn.sim.tracking.TrackingScenario`)."""
    import pinocchio as pin

    pm = description.pin_model
    data = pm.createData()
    q = np.asarray(q, dtype=float)
    pin.forwardKinematics(pm, data, q)
    pin.updateFramePlacements(pm, data)
    points = {0: np.zeros(3)}
    for j in range(1, pm.njoints):
        points[j] = np.asarray(data.oMi[j].translation)
    ee = np.asarray(data.oMf[description.frame_id].translation)
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 3.2))
    views = ((22, -60),)
    for k, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        for j in range(1, pm.njoints):
            a, b = points[pm.parents[j]], points[j]
            ax.plot(*zip(a, b), color="0.25", lw=2.2, solid_capstyle="round")
        last = points[pm.njoints - 1]
        ax.plot(*zip(last, ee), color="0.25", lw=2.2)
        pts = np.asarray(list(points.values()))
        ax.scatter(pts[1:, 0], pts[1:, 1], pts[1:, 2], s=14, color="C0", depthshade=False, label="joint origins")
        ax.scatter(*ee, s=22, color="C3", marker="D", depthshade=False, label=f"frame '{description.frame}'")
        c = np.asarray(scenario.centre_m, dtype=float)
        s = np.linspace(0, 2 * np.pi, 200)
        plane = scenario.plane
        i, j2 = ("xyz".index(plane[0]), "xyz".index(plane[1]))
        circle = np.repeat(c[None, :], len(s), axis=0)
        circle[:, i] += scenario.radius_m * np.cos(s)
        circle[:, j2] += scenario.radius_m * np.sin(s)
        ax.plot(circle[:, 0], circle[:, 1], circle[:, 2], color="C2", lw=1.2, label="reference circle")
        allp = np.vstack([pts, ee[None, :], circle])
        mid = (allp.max(0) + allp.min(0)) / 2
        half = (allp.max(0) - allp.min(0)).max() / 2 * 1.05
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x (m)", labelpad=-6)
        ax.set_ylabel("y (m)", labelpad=-6)
        ax.set_zlabel("z (m)", labelpad=-6)
        ax.tick_params(pad=-2, labelsize=6)
        ax.set_title("perspective", loc="left")
        ax.legend(loc="upper left", fontsize=6.5, bbox_to_anchor=(-0.15, 1.02))
    # side views as plain projections: x–z and x–y
    for k, (a, b) in enumerate(((0, 2), (0, 1))):
        ax = fig.add_subplot(2, 2, 2 * (k + 1))
        for j in range(1, pm.njoints):
            p0, p1 = points[pm.parents[j]], points[j]
            ax.plot([p0[a], p1[a]], [p0[b], p1[b]], color="0.25", lw=2)
        ax.plot([last[a], ee[a]], [last[b], ee[b]], color="0.25", lw=2)
        ax.plot(pts[1:, a], pts[1:, b], "o", color="C0", ms=3)
        ax.plot(ee[a], ee[b], "D", color="C3", ms=3.5)
        ax.plot(circle[:, a], circle[:, b], color="C2", lw=1.2)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{'xyz'[a]} (m)", labelpad=1)
        ax.set_ylabel(f"{'xyz'[b]} (m)", labelpad=1)
        ax.set_title("side view (x–z)" if k == 0 else "top view (x–y)", loc="left")
        ax.grid(alpha=0.3)
    fig.subplots_adjust(left=0.02, right=0.97, bottom=0.1, top=0.93, wspace=0.25, hspace=0.55)
    return fig


def _response(L, omega):
    import control

    resp = control.frequency_response(L, omega)
    mag = np.squeeze(np.asarray(resp.magnitude))
    phase = np.degrees(np.unwrap(np.squeeze(np.asarray(resp.phase))))
    return mag, phase


def bode_figure(loops: Mapping) -> Figure:
    """Bode plot of the sampled ID loop's open loop L(e^{jωT}) (per axis; label -> LoopMargins),
    up to the Nyquist frequency, with the gain and phase margins marked."""
    from ospnn.analysis.linear import open_loop

    fig = Figure(figsize=(FIGURE_WIDTH_IN, 3.4))
    am, ap = fig.subplots(2, 1, sharex=True)
    for k, (label, lm) in enumerate(loops.items()):
        rate = lm.rate_hz
        top = math.pi * rate if rate else 1e4
        omega = np.logspace(0, math.log10(top * 0.999), 600)
        L = open_loop(lm.kp, lm.kv, rate, lm.delay_steps, lm.filter_hz)
        mag, phase = _response(L, omega)
        # the loop has a double integrator: phase starts at -180; shift so that it reads in (-360, 0]
        phase = phase - 360 * np.round((phase[0] + 180) / 360)
        db = 20 * np.log10(np.maximum(mag, 1e-12))
        colour = f"C{k}"
        am.semilogx(omega, db, color=colour, label=label)
        ap.semilogx(omega, phase, color=colour)
        cross = np.nonzero(np.diff(np.sign(db)))[0]
        if len(cross):
            w = omega[cross[0]]
            am.plot(w, 0, "o", color=colour, ms=3)
            if lm.margins.phase_margin_deg is not None:
                ap.annotate(f"PM {lm.margins.phase_margin_deg:.0f}°", (w, phase[cross[0]]), xytext=(4, 6),
                            textcoords="offset points", color=colour, fontsize=6.5)
                ap.plot([w, w], [-180, phase[cross[0]]], color=colour, lw=1.5)
        pc = np.nonzero(np.diff(np.sign(phase + 180)))[0]
        pc = [i for i in pc if omega[i] > (omega[cross[0]] if len(cross) else 0)]
        if pc and lm.margins.gain_margin_db is not None:
            w = omega[pc[0]]
            am.plot([w, w], [db[pc[0]], 0], color=colour, lw=1.5)
            am.annotate(f"GM {lm.margins.gain_margin_db:.1f} dB", (w, db[pc[0]]), xytext=(4, -10),
                        textcoords="offset points", color=colour, fontsize=6.5)
    am.axhline(0, color="0.4", lw=0.6)
    ap.axhline(-180, color="0.4", lw=0.6)
    am.set_ylabel("|L| (dB)")
    ap.set_ylabel("phase of L (deg)")
    ap.set_xlabel("frequency ω (rad/s), up to the Nyquist frequency")
    am.set_ylim(bottom=max(am.get_ylim()[0], -60))
    am.grid(alpha=0.3, which="both")
    ap.grid(alpha=0.3, which="both")
    am.legend(loc="upper right")
    fig.tight_layout()
    return fig


def kv_cutoff_figure(kv_limits, configured, kv_limit_realtime_filter=None) -> Figure:
    """The largest stable Kv (1/s) of the sampled ID loop against the velocity filter's cut-off (Hz)
    (left) and against the control rate without a filter (right), with the configured values."""
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 2.5))
    ac, ar = fig.subplots(1, 2)
    if kv_limits.vs_cutoff:
        c, k = [p.cutoff_hz for p in kv_limits.vs_cutoff], [p.kv_max for p in kv_limits.vs_cutoff]
        ac.loglog(c, k, "o-", ms=3, label=f"Kv limit at {kv_limits.rate_hz:g} Hz")
    ac.axhline(kv_limits.no_filter_at_rate, color="0.5", ls=":", label="no filter")
    ac.axhline(configured.kv, color="C3", ls="--", label=f"configured Kv = {configured.kv:g}")
    if configured.realtime_filter_hz:
        ac.axvline(configured.realtime_filter_hz, color="C2", ls="--",
                   label=f"real-time cut-off {configured.realtime_filter_hz:g} Hz")
        if kv_limit_realtime_filter:
            ac.plot(configured.realtime_filter_hz, kv_limit_realtime_filter, "s", color="C2", ms=4)
    ac.set_xlabel("velocity filter cut-off (Hz)")
    ac.set_ylabel("largest stable Kv (1/s)")
    ac.grid(alpha=0.3, which="both")
    ac.legend(fontsize=6)
    if kv_limits.vs_rate:
        r, k = [p.rate_hz for p in kv_limits.vs_rate], [p.kv_max for p in kv_limits.vs_rate]
        ar.loglog(r, k, "o-", ms=3, color="C1", label="Kv limit, no filter")
    ar.axhline(configured.kv, color="C3", ls="--", label=f"configured Kv = {configured.kv:g}")
    ar.axvline(configured.rate_hz, color="0.4", ls=":", label=f"control rate {configured.rate_hz:g} Hz")
    ar.set_xlabel("control rate (Hz)")
    ar.set_ylabel("largest stable Kv (1/s)")
    ar.grid(alpha=0.3, which="both")
    ar.legend(fontsize=6)
    fig.tight_layout()
    return fig


def key_figure(table1: Mapping, paper1: Mapping, table2: Mapping | None, paper2: Mapping | None) -> Figure:
    """The summary's figure: worst-axis maximum error (mm, log) per controller, ours (whole run and
    last period) beside the paper's, for §4.1 and (when given) §4.2."""
    panels = [("§4.1 simulation (Table 1)", table1, paper1)]
    if table2:
        panels.append(("§4.2 real time (Table 2)", table2, paper2 or {}))
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 2.0))
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (title, ours, paper) in zip(axes, panels):
        ids = [c for c in CONTROLLERS if c in ours]
        x = np.arange(len(ids))
        finished = [not ours[c].diverged for c in ids]
        series = [("ours, whole run", [o.max_abs_error_mm.largest() if ok else np.nan
                                       for o, ok in zip((ours[c] for c in ids), finished)], "C0"),
                  ("ours, last period", [o.steady_max_abs_error_mm.largest() if ok else np.nan
                                         for o, ok in zip((ours[c] for c in ids), finished)], "C9"),
                  ("paper", [paper[c].largest() if c in paper else np.nan for c in ids], "0.55")]
        w = 0.27
        finite = [v for _, vals, _ in series for v in vals if np.isfinite(v) and v > 0]
        bottom = 10 ** math.floor(math.log10(min(finite)) - 0.3) if finite else 0.1
        for k, (label, vals, colour) in enumerate(series):
            ax.bar(x + (k - 1) * w, np.asarray(vals) - bottom, bottom=bottom, width=w, color=colour, label=label)
            for xi, v in zip(x + (k - 1) * w, vals):
                if np.isfinite(v):
                    ax.text(xi, v, f"{v:.2g}", ha="center", va="bottom", fontsize=5.5)
        for xi, ok in zip(x, finished):
            if not ok:
                ax.text(xi - w / 2, bottom * 1.15, "diverged", ha="center", va="bottom", fontsize=6, rotation=90)
        ax.set_yscale("log")
        ax.set_ylim(bottom, max(finite) * 2.5 if finite else 1)
        ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.set_xticks(x, [CONTROLLER_NAMES[c] for c in ids])
        ax.set_ylabel("worst-axis max |error| (mm)")
        ax.set_title(title, loc="left")
        ax.grid(alpha=0.3, axis="y", which="both")
    axes[0].legend(fontsize=6.5, loc="upper left")
    fig.tight_layout()
    return fig


def peers_figure(bench: BenchFigures) -> Figure:
    """Wall time per control period (µs, log): ospnn's compiled loop, the Python reference and, when
    measured, the MuJoCo peer (same ID controller), against the real-time budget."""
    labels, values, colours = [], [], []
    for c, m in bench.controllers.items():
        labels.append(f"{CONTROLLER_NAMES[c]}: ospnn compiled")
        values.append(m.compiled_us_per_step)
        colours.append("C0")
        labels.append(f"{CONTROLLER_NAMES[c]}: Python + Pinocchio")
        values.append(m.python_us_per_step)
        colours.append("C1")
    for name, p in bench.peers.items():
        if p.us_per_period is not None:
            labels.append(f"inverse dynamics: {name} peer")
            values.append(p.us_per_period)
            colours.append("C4")
    budget = 1e6 / bench.control_rate_hz
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 0.8 + 0.24 * len(labels)))
    ax = fig.subplots()
    y = np.arange(len(labels))
    ax.barh(y, values, color=colours)
    for yi, v in zip(y, values):
        ax.text(v, yi, f" {v:.3g}", va="center", fontsize=6.5)
    ax.axvline(budget, color="C3", ls="--", label=f"real-time budget {budget:g} µs")
    ax.set_xscale("log")
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    ax.set_xlabel("wall time per control period (µs)")
    ax.grid(alpha=0.3, axis="x", which="both")
    ax.legend(loc="lower right")
    fig.tight_layout()
    return fig


def realtime_bars_figure(rt) -> Figure:
    """Worst-axis last-period maximum error (mm, log) per velocity estimator (groups) and controller
    (bars); a run that diverged has the word "diverged" in place of its bar."""
    names = list(rt.estimators)
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 2.4))
    ax = fig.subplots()
    ids = [c for c in CONTROLLERS if any(c in rt.estimators[e].controllers for e in names)]
    w = 0.8 / max(len(ids), 1)
    stopped: list[float] = []
    for k, c in enumerate(ids):
        for i, est in enumerate(names):
            m = rt.estimators[est].controllers.get(c)
            if m is None:
                continue
            xc = i + (k - (len(ids) - 1) / 2) * w
            if m.diverged:
                stopped.append(xc)
                continue
            ax.bar(xc, m.steady_max_abs_error_mm.largest(), width=w * 0.95, color=f"C{CONTROLLERS.index(c)}",
                   edgecolor="white", lw=0.3, label=CONTROLLER_NAMES[c] if i == 0 else None)
    ax.set_yscale("log")
    for xc in stopped:
        ax.text(xc, 0.02, "diverged", transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=6,
                rotation=90)
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # no "6 × 10⁰" labels
    bottom, top = ax.get_ylim()
    ax.set_ylim(bottom, top * 2.5)  # room for the legend above the tallest bar
    ax.set_xticks(range(len(names)), [n.replace(", ", ",\n") for n in names])
    ax.set_ylabel("worst-axis max |error|, last period (mm)")
    ax.grid(alpha=0.3, axis="y", which="both")
    ax.legend(ncol=3, fontsize=6.5)
    fig.tight_layout()
    return fig


def tuning_convergence_figure(results) -> Figure:
    """One panel per (robot, setting) of :func:`ospnn.sim.tune.outputs.draw_convergence`."""
    from ospnn.sim.tune.outputs import draw_convergence

    n = len(results)
    cols = min(2, n)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 1.9 * rows + 0.3))
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, r in zip(axes, results):
        draw_convergence(ax, r)
        ax.set_title(f"{r.robot}, {r.setting}", loc="left", fontsize=7.5)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig
