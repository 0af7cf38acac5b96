"""The simulation layer's figures: the paper's Fig. 1 (errors vs time) and Fig. 2 (NN weight
norms), and a sweep's metrics against its axes.

The one drawing of each: ``ospnn simulate`` saves Figs. 1-2 as PNG quick looks and the report
draws them at its page width (``stacked=True``, ``width_in``); ``ospnn sweep --plot`` and
``ospnn study`` save :func:`sweep_figures`. matplotlib's object API only
(:class:`matplotlib.figure.Figure`): no pyplot state, no backend switch, nothing at import.
"""

from __future__ import annotations

import io
import math
import string
import textwrap
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ospnn.core.cache import write_atomic
from ospnn.sim.metrics import AXES, axis_columns
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS, NETWORKS, diag_index

AXIS_LABELS = ("X error", "Y error", "Z error")


def error_limit(values: np.ndarray) -> float:
    """Symmetric y limit (m) for position errors: the paper's ±0.02 m, widened in 0.01 m steps
    when the errors are larger (non-finite values ignored)."""
    finite = np.abs(values[np.isfinite(values)])
    peak = float(finite.max()) if finite.size else 0.0
    return max(0.02, math.ceil(peak / 0.01) * 0.01)


def error_figure(runs: Mapping, *, stacked: bool = False, width_in: float | None = None,
                 panel_height_in: float | None = None) -> Figure:
    """Fig. 1: x, y, z position error (m) vs time (s), one panel per controller.

    Parameters
    ----------
    runs : mapping
        Controller id -> run with ``t`` (N,) s and ``e`` (N, 6) (first three columns: position
        error, m), e.g. :class:`ospnn.sim.compiled.RunResult`; drawn in
        :data:`ospnn.symbolic.problem.CONTROLLERS` order.
    stacked : bool
        Panels in one column (a report page) instead of one row (a quick look).
    width_in, panel_height_in : float, optional
        Figure width and height of each panel (in); defaults 4.2 in per panel by 3.2 in in a
        row, 6.5 in by 1.85 in per panel stacked.
    """
    ids = [c for c in CONTROLLERS if c in runs]
    n = len(ids)
    if stacked:
        size = (width_in or 6.5, (panel_height_in or 1.85) * n + 0.4)
        shape = (n, 1)
    else:
        size = (width_in or 4.2 * n, panel_height_in or 3.2)
        shape = (1, n)
    fig = Figure(figsize=size)
    axes = fig.subplots(*shape, squeeze=False).ravel()
    for k, (ax, c) in enumerate(zip(axes, ids)):
        r = runs[c]
        for i, name in enumerate(AXIS_LABELS):
            ax.plot(r.t, r.e[:, i], lw=0.8, label=name)
        ax.set_title(f"({string.ascii_lowercase[k]}) {CONTROLLER_NAMES[c]}", loc="left")
        ax.set_ylabel("position error (m)")
        lim = error_limit(r.e[:, :3])
        ax.set_ylim(-lim, lim)
        if r.t[-1] > r.t[0]:  # a run stopped at its first sample has no time axis to span
            ax.set_xlim(r.t[0], r.t[-1])
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", ncol=3)
        if not stacked or k == n - 1:
            ax.set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def weights_figure(run, *, ZM: float | None = None, width_in: float = 8.0, height_in: float = 3.2) -> Figure:
    """Fig. 2: Frobenius norms of the NN weights (dimensionless) vs time (s): second layer Ŵ
    (left) and first layer V̂ (right) of networks M, B, g, f; for a run that logs its hidden
    layers (``run.hidden_layers``), below them the whole ‖Ẑ‖ against ``ZM`` (the ideal weights'
    norm, when given) and the persistence-of-excitation level of each network's hidden layer over
    1 s windows (:mod:`ospnn.sim.learning`, log scale, at each window's end).

    ``run`` has ``t`` (N,) s and ``diag`` (N, nd) laid out as :data:`ospnn.symbolic.problem.DIAGNOSTICS`
    then the hidden layers (:func:`ospnn.symbolic.problem.hidden_layer_columns`).
    """
    from ospnn.sim.learning import PE_WINDOW_S, excitation_levels, weight_norm
    from ospnn.symbolic.problem import hidden_layer_columns

    learning = bool(getattr(run, "hidden_layers", ()))
    fig = Figure(figsize=(width_in, height_in * (1.8 if learning else 1.0)))
    axes = fig.subplots(2 if learning else 1, 2, sharex=True, squeeze=False)
    aw, av = axes[0]
    for net in NETWORKS:
        aw.plot(run.t, run.diag[:, diag_index(f"W_{net}")], lw=0.8, label=rf"$\|\hat W_{net}\|$")
        av.plot(run.t, run.diag[:, diag_index(f"V_{net}")], lw=0.8, label=rf"$\|\hat V_{net}\|$")
    panels = [(aw, r"second layer $\hat W$", "weight norm (dimensionless)"),
              (av, r"first layer $\hat V$", "weight norm (dimensionless)")]
    if learning:
        az, ap = axes[1]
        az.plot(run.t, weight_norm(run.diag), lw=0.8, color="k", label=r"$\|\hat Z\|$ (all weights)")
        if ZM is not None and np.isfinite(ZM):
            az.axhline(ZM, color="C3", ls="--", lw=0.8, label=rf"$Z_M$ = {ZM:.3g}")
        columns = hidden_layer_columns(run.hidden_layers)
        for net in NETWORKS:
            starts, level = excitation_levels(run.t, run.diag[:, columns[net]])
            if len(level):
                ap.semilogy(starts + PE_WINDOW_S, np.maximum(level, 1e-16), lw=0.8, label=net)
        panels += [(az, r"all weights $\|\hat Z\|$ against $Z_M$", "weight norm (dimensionless)"),
                   (ap, rf"excitation of $\hat\sigma$ ({PE_WINDOW_S:g} s windows)", "PE level (dimensionless)")]
    for k, (ax, title, ylabel) in enumerate(panels):
        if k >= len(panels) - 2:
            ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title, loc="left")
        ax.grid(alpha=0.3)
        ax.legend(ncol=2, fontsize="small")
    fig.tight_layout()
    return fig


def save(fig: Figure, path: Path, dpi: int = 150) -> None:
    """Save atomically (rendered in memory, in the format of the suffix, then written whole)."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    write_atomic(path, buf.getvalue())


# ----------------------------------------------------------------------------- a sweep's figures

_FAMILIES = (
    ("max_abs_error_mm", "max |position error| (mm)"),
    ("steady_max_abs_error_mm", "last-period max |position error| (mm)"),
    ("rms_error_mm", "RMS position error (mm)"),
    ("max_orientation_error_deg", "max orientation error (deg)"),
)
_AXIS_COLOURS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green"}


def _family_columns(family: str) -> list[tuple[str, str]]:
    """(column, label) of a metric family: x, y, z, or the one orientation column."""
    if family == "max_orientation_error_deg":
        return [(family, "")]
    return list(zip(axis_columns(family), AXES))


def _file_name(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in text)


def _left_out_note(diverged: int, other: int) -> str:
    """" (2 diverged, 1 not run; not shown)" for a figure's title; empty when every run completed."""
    parts = [f"{diverged} diverged" if diverged else "", f"{other} not completed" if other else ""]
    text = ", ".join(p for p in parts if p)
    return f" ({text}; no error figures)" if text else ""


def sweep_figure_set(frame) -> Iterator[tuple[str, Figure]]:
    """Figures of a sweep (``frame`` from :func:`ospnn.sim.sweep.read_sweep`), one by one.

    * ``<axis>-<controller>.png`` for each numeric axis and controller: every error metric
      (max, last-period max and RMS position error per axis x, y, z in mm; max orientation
      error in deg) against the axis, one point per completed run; for a named grid axis
      (text values: variants, estimators) the same metrics as bars per value (median over the
      other axes, whiskers min-max);
    * ``box-<controller>.png`` when the sweep has random axes: box plots of each metric over
      the random draws, one box per grid point (all draws in one box without grid axes).

    Runs that did not complete are left out of the error figures: the title counts them ("2
    diverged"), a diverged run's axis value is marked "x" (numeric axes) and a value whose runs
    all diverged says "diverged" (named axes).

    Yields
    ------
    (str, Figure)
        The file name and the figure, in order.
    """
    kinds: Mapping[str, str] = frame.attrs["kinds"]
    random_axes = list(frame.attrs["random_axes"])
    grid_axes = [k for k in frame.attrs["axes"] if k not in random_axes]
    numeric = [k for k in frame.attrs["axes"] if kinds[k] in ("real", "integer")]
    named = [k for k in grid_axes if kinds[k] in ("text", "flag")]  # variants, estimators, ...
    for controller in [c for c in CONTROLLERS if c in set(frame["controller"])]:
        rows = frame[frame["controller"] == controller]
        ok = rows[rows["status"] == "completed"]
        diverged = rows[rows["diverged"].fillna(0).astype(bool)] if "diverged" in rows else rows.iloc[:0]
        note = _left_out_note(len(diverged), len(rows) - len(ok) - len(diverged))
        name = CONTROLLER_NAMES.get(controller, controller)
        for key in numeric:
            fig = Figure(figsize=(9, 6.5), layout="constrained")
            panels = fig.subplots(2, 2, sharex=True).ravel()
            for ax, (family, label) in zip(panels, _FAMILIES):
                for column, axis in _family_columns(family):
                    ax.plot(ok[key], ok[column], "o", ms=4, alpha=0.8, label=axis or None,
                            color=_AXIS_COLOURS.get(axis, "tab:red"))
                ax.set_ylabel(label)
                ax.grid(True, alpha=0.3)
                if family != "max_orientation_error_deg" and len(ok):
                    ax.legend(fontsize=8)
                if len(diverged):  # a diverged run has no error figure: its place on the axis is marked
                    ax.plot(diverged[key], np.full(len(diverged), 0.03), "x", color="k", ms=6,
                            transform=ax.get_xaxis_transform(), label="diverged")
                    ax.legend(fontsize=8)
            for ax in panels[2:]:
                ax.set_xlabel(key)
            values = rows[key].to_numpy(dtype=float)
            if len(values) and values.min() > 0 and values.max() / values.min() > 100:
                for ax in panels:
                    ax.set_xscale("log")
            fig.suptitle(f"sweep {frame.attrs['name']}: {name} against {key}{note}")
            yield _file_name(f"{key}-{controller}.png"), fig
        for key in named:
            values = list(dict.fromkeys(rows[key]))  # in the spec's order
            fig = Figure(figsize=(9, 6.5), layout="constrained")
            panels = fig.subplots(2, 2, sharex=True).ravel()
            for ax, (family, label) in zip(panels, _FAMILIES):
                columns = _family_columns(family)
                width = 0.8 / len(columns)
                for j, (column, axis) in enumerate(columns):
                    at = [ok[ok[key] == v][column].dropna().to_numpy() for v in values]
                    x = np.arange(len(values)) + (j - (len(columns) - 1) / 2) * width
                    med = [float(np.median(a)) if len(a) else 0.0 for a in at]
                    err = [[m - (a.min() if len(a) else m) for m, a in zip(med, at)],
                           [(a.max() if len(a) else m) - m for m, a in zip(med, at)]]
                    ax.bar(x, med, width * 0.9, yerr=err, color=_AXIS_COLOURS.get(axis, "tab:red"), alpha=0.8,
                           label=axis or None, error_kw={"lw": 0.8, "capsize": 2})
                    for i, a in enumerate(at):
                        if not len(a) and j == 0:  # every run of this value stopped early: said once
                            stopped = "diverged" if (diverged[key] == values[i]).any() else "none completed"
                            ax.text(i, 0, stopped, ha="center", va="bottom", fontsize=8)
                ax.set_ylabel(label)
                ax.grid(True, axis="y", alpha=0.3)
                if family != "max_orientation_error_deg":
                    ax.legend(fontsize=8)
            for ax in panels[2:]:
                ax.set_xticks(range(len(values)), [str(v) for v in values], rotation=20, fontsize=8)
                ax.set_xlabel(key)
            fig.suptitle(textwrap.fill(f"sweep {frame.attrs['name']}: {name} per {key} (median over the other "
                                       f"axes, whiskers min-max){note}", 110), fontsize=10)
            yield _file_name(f"{key}-{controller}.png"), fig
        if random_axes:
            groups = list(ok.groupby(grid_axes, sort=True)) if grid_axes else [((), ok)]
            labels = [", ".join(f"{k.split('.')[-1]}={v:g}" if isinstance(v, float) else f"{k.split('.')[-1]}={v}"
                                for k, v in zip(grid_axes, g if isinstance(g, tuple) else (g,))) or "all draws"
                      for g, _ in groups]
            fig = Figure(figsize=(max(9, 1.2 * len(groups) + 4), 6.5), layout="constrained")
            panels = fig.subplots(2, 2).ravel()
            for ax, (family, label) in zip(panels, _FAMILIES):
                columns = _family_columns(family)
                width = 0.8 / len(columns)
                for j, (column, axis) in enumerate(columns):
                    data = [g[column].dropna().to_numpy() for _, g in groups]
                    positions = [i + (j - (len(columns) - 1) / 2) * width for i in range(len(groups))]
                    parts = ax.boxplot(data, positions=positions, widths=width * 0.9, patch_artist=True,
                                       manage_ticks=False)
                    for box in parts["boxes"]:
                        box.set_facecolor(_AXIS_COLOURS.get(axis, "tab:red"))
                        box.set_alpha(0.6)
                ax.set_xticks(range(len(groups)), labels, rotation=30 if len(groups) > 3 else 0, fontsize=8)
                ax.set_ylabel(label)
                ax.grid(True, axis="y", alpha=0.3)
            fig.suptitle(textwrap.fill(f"sweep {frame.attrs['name']}: {name}, {len(ok)} runs over the draws of "
                                       f"{', '.join(random_axes)}; x, y, z in blue, orange, green{note}", 110),
                         fontsize=10)
            yield _file_name(f"box-{controller}.png"), fig


def sweep_figures(frame, out_dir: str | Path) -> list[Path]:
    """The figures of :func:`sweep_figure_set` written atomically as PNG into ``out_dir``; the files, in order."""
    written = []
    for name, fig in sweep_figure_set(frame):
        path = Path(out_dir) / name
        save(fig, path)
        written.append(path)
    return written
