"""Figures in the layout of the paper's Fig. 1 (errors vs time) and Fig. 2 (NN weight norms)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ospnn.sim.compiled import RunResult  # noqa: E402
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS


def error_figure(runs: dict[str, RunResult]):
    """Fig. 1: x, y, z position error (m) vs time (s), one panel per controller."""
    ids = [c for c in ("id", "pdg", "nn") if c in runs]
    fig, axes = plt.subplots(1, len(ids), figsize=(4.2 * len(ids), 3.2), squeeze=False)
    for ax, c, label in zip(axes[0], ids, "abc"):
        r = runs[c]
        for i, name in enumerate(("X error", "Y error", "Z error")):
            ax.plot(r.t, r.e[:, i], lw=0.8, label=name)
        ax.set_title(f"({label}) {CONTROLLER_NAMES[c]}", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("position error (m)")
        # the paper's axes are ±0.02 m; widen in 0.01 m steps when our errors are larger
        limit = max(0.02, math.ceil(abs(r.e[:, :3]).max() / 0.01) * 0.01)
        ax.set_ylim(-limit, limit)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig


def weights_figure(run: RunResult):
    """Fig. 2: Frobenius norms of the NN weights vs time (s)."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for j, kind in enumerate(("W", "V")):
        for i, net in enumerate(("M", "B", "g", "f")):
            ax.plot(run.t, run.diag[:, i + 4 * j], lw=0.9, ls="-" if kind == "W" else "--",
                    label=f"‖{kind}̂_{net}‖")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("weight norm (–)")
    ax.set_title("NN weight norms", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    return fig


def save(fig, path: Path) -> None:
    """Save atomically (write beside, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    fig.savefig(tmp, dpi=150)
    tmp.replace(path)
    plt.close(fig)
