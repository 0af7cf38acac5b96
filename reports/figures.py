"""The report's figures, sized for the page (6.5 in wide: printed at 1:1), units on every axis."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ospnn.reports.pdf import FIGURE_WIDTH_IN  # noqa: E402
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS

AXIS_LABELS = ("X error", "Y error", "Z error")
NETS = ("M", "B", "g", "f")

plt.rcParams.update({"font.size": 8, "axes.titlesize": 9, "axes.labelsize": 8, "legend.fontsize": 7,
                     "xtick.labelsize": 7, "ytick.labelsize": 7, "lines.linewidth": 0.8})


def _limit(values: np.ndarray) -> float:
    # the paper's axes are ±0.02 m; widen in 0.01 m steps when the errors are larger
    peak = float(np.nanmax(np.abs(values))) if values.size else 0.0
    return max(0.02, math.ceil(peak / 0.01) * 0.01) if math.isfinite(peak) else 0.02


def error_figure(runs: dict) -> plt.Figure:
    """Fig. 1 (a, b, c): x, y, z position error (m) vs time (s), one panel per controller."""
    ids = [c for c in ("id", "pdg", "nn") if c in runs]
    fig, axes = plt.subplots(len(ids), 1, figsize=(FIGURE_WIDTH_IN, 1.85 * len(ids) + 0.4), squeeze=False)
    for ax, c, letter in zip(axes[:, 0], ids, "abc"):
        r = runs[c]
        for i, name in enumerate(AXIS_LABELS):
            ax.plot(r.t, r.e[:, i], label=name)
        ax.set_title(f"({letter}) {CONTROLLER_NAMES[c]}", loc="left")
        ax.set_ylabel("position error (m)")
        lim = _limit(r.e[:, :3])
        ax.set_ylim(-lim, lim)
        ax.set_xlim(r.t[0], r.t[-1])
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", ncol=3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def weights_figure(run) -> plt.Figure:
    """Fig. 2: Frobenius norms of the NN weights (dimensionless) vs time (s)."""
    fig, (aw, av) = plt.subplots(1, 2, figsize=(FIGURE_WIDTH_IN, 2.6), sharex=True)
    for i, net in enumerate(NETS):
        aw.plot(run.t, run.diag[:, i], label=rf"$\|\hat W_{net}\|$")
        av.plot(run.t, run.diag[:, 4 + i], label=rf"$\|\hat V_{net}\|$")
    for ax, title in ((aw, r"second layer $\hat W$"), (av, r"first layer $\hat V$")):
        ax.set_xlabel("time (s)")
        ax.set_ylabel("weight norm (dimensionless)")
        ax.set_title(title, loc="left")
        ax.grid(alpha=0.3)
        ax.legend(ncol=2)
    fig.tight_layout()
    return fig


def bounds_figure(run, br: float | None, ZM: float | None, bZ: float | None, z_tilde: tuple | None,
                  r_series: tuple | None = None) -> plt.Figure:
    """‖r‖ (mixed units, m/s and rad/s) against br; ‖Z̃‖ (or its upper bound) against bZ̃."""
    fig, (ar, az) = plt.subplots(1, 2, figsize=(FIGURE_WIDTH_IN, 2.6))
    t_r, r = r_series if r_series is not None else (run.t, run.diag[:, 8])
    ar.semilogy(t_r, np.maximum(r, 1e-12), label=r"$\|r\|$ (NN run)")
    if br is not None and math.isfinite(br):
        ar.axhline(br, color="C3", ls="--", label=rf"$b_r$ = {br:.3g}")
    ar.set_xlabel("time (s)")
    ar.set_ylabel(r"$\|r\|$ (m/s, rad/s)")
    ar.set_title(r"filtered error $r$ against $b_r$", loc="left")
    ar.grid(alpha=0.3, which="both")
    ar.legend()
    if z_tilde is not None:
        t, zt = z_tilde
        az.plot(t, zt, label=r"$\|\tilde Z\|$ (from the analysis)")
    else:
        z_hat = np.sqrt(np.sum(run.diag[:, :8] ** 2, axis=1))
        az.plot(run.t, z_hat, label=r"$\|\hat Z\|$")
        if ZM is not None and math.isfinite(ZM):
            az.plot(run.t, z_hat + ZM, color="C1", label=r"$Z_M + \|\hat Z\| \geq \|\tilde Z\|$")
            az.axhline(ZM, color="C2", ls=":", label=rf"$Z_M$ = {ZM:.3g}")
    if bZ is not None and math.isfinite(bZ):
        az.axhline(bZ, color="C3", ls="--", label=rf"$b_{{\tilde Z}}$ = {bZ:.3g}")
    az.set_xlabel("time (s)")
    az.set_ylabel("weight norm (dimensionless)")
    az.set_title(r"weight error $\tilde Z$ against $b_{\tilde Z}$", loc="left")
    az.grid(alpha=0.3)
    az.legend()
    fig.tight_layout()
    return fig


def realtime_error_figure(runs_by_estimator: dict[str, dict]) -> plt.Figure:
    """Figs. 3-4 analogue: position error norm (m) vs time (s), per estimator and controller."""
    names = list(runs_by_estimator)
    fig, axes = plt.subplots(len(names), 1, figsize=(FIGURE_WIDTH_IN, 1.8 * len(names) + 0.4), squeeze=False)
    for ax, est in zip(axes[:, 0], names):
        for c, r in runs_by_estimator[est].items():
            ax.plot(r.t, np.linalg.norm(r.e[:, :3], axis=1), label=CONTROLLER_NAMES.get(c, c))
        ax.set_title(f"velocity estimate: {est}", loc="left")
        ax.set_ylabel(r"$\|$position error$\|$ (m)")
        ax.grid(alpha=0.3)
        ax.legend(ncol=3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def bench_figure(bench: dict) -> plt.Figure:
    """Compute time per control step (µs, log axis): compiled loop vs Python reference."""
    ids = list(bench["controllers"])
    c_us = [bench["controllers"][c]["compiled_us_per_step"] for c in ids]
    p_us = [bench["controllers"][c]["python_us_per_step"] for c in ids]
    budget = 1e6 / bench["control_rate_hz"]
    fig, ax = plt.subplots(figsize=(FIGURE_WIDTH_IN, 2.4))
    y = np.arange(len(ids))
    ax.barh(y - 0.18, c_us, height=0.34, label="compiled C loop")
    ax.barh(y + 0.18, p_us, height=0.34, label="Python reference (Pinocchio numerics)")
    ax.axvline(budget, color="C3", ls="--", label=f"real-time budget {budget:g} µs")
    ax.set_xscale("log")
    ax.set_yticks(y, [CONTROLLER_NAMES.get(c, c) for c in ids])
    ax.invert_yaxis()
    ax.set_xlabel("wall time per control step (µs)")
    ax.grid(alpha=0.3, axis="x", which="both")
    ax.legend(loc="lower right")
    fig.tight_layout()
    return fig
