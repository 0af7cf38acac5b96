"""Figures in the layout of the paper's Fig. 1 (errors vs time) and Fig. 2 (NN weight norms).

The one drawing of each: ``ospnn simulate`` saves them as PNG quick looks and the report
draws them at its page width (``stacked=True``, ``width_in``). matplotlib's object API only
(:class:`matplotlib.figure.Figure`): no pyplot state, no backend switch, nothing at import.
"""

from __future__ import annotations

import io
import math
import string
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ospnn.core.cache import write_atomic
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
        ax.set_xlim(r.t[0], r.t[-1])
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", ncol=3)
        if not stacked or k == n - 1:
            ax.set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def weights_figure(run, *, width_in: float = 8.0, height_in: float = 3.2) -> Figure:
    """Fig. 2: Frobenius norms of the NN weights (dimensionless) vs time (s): second layer Ŵ
    (left) and first layer V̂ (right) of networks M, B, g, f.

    ``run`` has ``t`` (N,) s and ``diag`` (N, 9) laid out as
    :data:`ospnn.symbolic.problem.DIAGNOSTICS`.
    """
    fig = Figure(figsize=(width_in, height_in))
    aw, av = fig.subplots(1, 2, sharex=True)
    for net in NETWORKS:
        aw.plot(run.t, run.diag[:, diag_index(f"W_{net}")], lw=0.8, label=rf"$\|\hat W_{net}\|$")
        av.plot(run.t, run.diag[:, diag_index(f"V_{net}")], lw=0.8, label=rf"$\|\hat V_{net}\|$")
    for ax, title in ((aw, r"second layer $\hat W$"), (av, r"first layer $\hat V$")):
        ax.set_xlabel("time (s)")
        ax.set_ylabel("weight norm (dimensionless)")
        ax.set_title(title, loc="left")
        ax.grid(alpha=0.3)
        ax.legend(ncol=2)
    fig.tight_layout()
    return fig


def save(fig: Figure, path: Path, dpi: int = 150) -> None:
    """Save atomically (rendered in memory, in the format of the suffix, then written whole)."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    write_atomic(path, buf.getvalue())
