"""The report's figures, sized for the page (6.5 in wide: printed at 1:1), units on every axis.

Figs. 1-2 are :mod:`ospnn.sim.figures`' drawings at the page width; the rest exist only in the
report. matplotlib's object API only; draw inside :func:`style` (a ``matplotlib.rc_context``)
so the report's font sizes apply without touching the caller's matplotlib settings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from ospnn.analysis.verify import LyapunovFigures, LyapunovSignals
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


def weights_figure(run) -> Figure:
    """Fig. 2: Frobenius norms of the NN weights (dimensionless) vs time (s)."""
    return sim_figures.weights_figure(run, width_in=FIGURE_WIDTH_IN, height_in=2.6)


def bounds_figure(run, bounds: LyapunovFigures, signals: LyapunovSignals | None) -> Figure:
    """‖r‖ (mixed units, m/s and rad/s) against br; ‖Z̃‖ (or its upper bound) against bZ̃.

    With the verification's ``signals`` both panels show its own run; without, ‖r‖ is the
    controller's logged one of ``run`` (this report's NN run) and the right panel the estimate
    ‖Ẑ‖ with the upper bound ‖Z̃‖ ≤ Z_M + ‖Ẑ‖.
    """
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


def realtime_error_figure(runs_by_estimator: Mapping[str, Mapping]) -> Figure:
    """Figs. 3-4 analogue: position error norm (m) vs time (s), per estimator and controller."""
    names = list(runs_by_estimator)
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 1.8 * len(names) + 0.4))
    axes = fig.subplots(len(names), 1, squeeze=False)[:, 0]
    for ax, est in zip(axes, names):
        runs = runs_by_estimator[est]
        for c in (c for c in CONTROLLERS if c in runs):
            ax.plot(runs[c].t, np.linalg.norm(runs[c].e[:, :3], axis=1), label=CONTROLLER_NAMES[c])
        ax.set_title(f"velocity estimate: {est}", loc="left")
        ax.set_ylabel(r"$\|$position error$\|$ (m)")
        ax.grid(alpha=0.3)
        ax.legend(ncol=3)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def bench_figure(bench: BenchFigures) -> Figure:
    """Compute time per control step (µs, log axis): compiled loop vs Python reference."""
    ids = list(bench.controllers)
    c_us = [bench.controllers[c].compiled_us_per_step for c in ids]
    p_us = [bench.controllers[c].python_us_per_step for c in ids]
    budget = 1e6 / bench.control_rate_hz
    fig = Figure(figsize=(FIGURE_WIDTH_IN, 2.4))
    ax = fig.subplots()
    y = np.arange(len(ids))
    ax.barh(y - 0.18, c_us, height=0.34, label="compiled C loop")
    ax.barh(y + 0.18, p_us, height=0.34, label="Python reference (Pinocchio numerics)")
    ax.axvline(budget, color="C3", ls="--", label=f"real-time budget {budget:g} µs")
    ax.set_xscale("log")
    ax.set_yticks(y, [CONTROLLER_NAMES[c] for c in ids])
    ax.invert_yaxis()
    ax.set_xlabel("wall time per control step (µs)")
    ax.grid(alpha=0.3, axis="x", which="both")
    ax.legend(loc="lower right")
    fig.tight_layout()
    return fig
