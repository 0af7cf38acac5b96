"""What a tuning leaves: one tuned scenario per (robot, setting, controller), loadable with
``--config``; the figures (best so far against the trial number: the equal-budget picture; the
objective of every trial against each tuned parameter: how sharp the optimum is); the text table."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.ticker
import numpy as np
from matplotlib.figure import Figure

from ospnn.core.files import make_folder, write_atomic
from ospnn.sim.figures import save
from ospnn.sim.tune.driver import TuneResult
from ospnn.symbolic.problem import CONTROLLER_NAMES, CONTROLLERS


def tuned_file_name(robot: str, setting: str, controller: str) -> str:
    """``<robot>-<setting>-<controller>.toml`` (``puma560-ideal-nn.toml``)."""
    return f"{robot}-{setting}-{controller}.toml"


def tuned_toml(result: TuneResult, controller: str, command: str) -> str:
    """The tuned scenario of ``controller``: every value of the tuning's base configuration with
    the best trial's gains, headed by what produced it."""
    t = result.controllers[controller]
    header = [
        f"# ospnn tuned scenario: {CONTROLLER_NAMES.get(controller, controller)} on {result.robot}, setting "
        f"{result.setting}",
        f"# from: {command}",
        f"# spec {result.spec}, budget {result.budget} finished trials per controller (the same for each), sampler "
        f"{result.sampler}, seed {result.seed}, batch {result.batch}",
        f"# best trial {t.best_trial} of {t.trials} ({t.failed} failed): {t.best_mm:.4g} mm, the worst over the "
        f"training runs ({', '.join(result.training)}; {result.duration_s:g} s each) of the worst-axis last-period "
        "max |position error|",
        f"# torque limits while tuning (N m): {list(result.torque_limit_Nm)}; load with --config this file",
        "",
    ]
    return "\n".join(header) + "\n" + result.tuned_config(controller).to_toml()


def write_tuned(result: TuneResult, out_dir: str | Path, command: str) -> list[Path]:
    """The tuned scenarios of ``result``'s controllers with a best trial, written atomically."""
    folder = make_folder(out_dir, f"the tuning output folder {out_dir}")
    written = []
    for c, t in result.controllers.items():
        if t.best_trial is None:
            continue
        path = folder / tuned_file_name(result.robot, result.setting, c)
        write_atomic(path, tuned_toml(result, c, command))
        written.append(path)
    return written


def draw_convergence(ax, result: TuneResult, fontsize: float = 7.0) -> None:
    """Best objective so far (mm, log) against the finished trial on ``ax``, one line per
    controller (colours by controller), failed trials marked × at the bottom."""
    for c, t in result.controllers.items():
        colour = f"C{CONTROLLERS.index(c)}" if c in CONTROLLERS else None
        y = np.array([np.nan if v is None else v for v in t.best_so_far_mm], dtype=float)
        ax.step(np.arange(1, t.trials + 1), y, where="post", color=colour,
                label=f"{CONTROLLER_NAMES.get(c, c)} ({t.failed} failed)")
        failed = [i + 1 for i, v in enumerate(t.values_mm) if v is None]
        if failed:
            ax.plot(failed, np.full(len(failed), 0.04), "x", color=colour, ms=3, transform=ax.get_xaxis_transform())
    if not any(v is not None for t in result.controllers.values() for v in t.best_so_far_mm):
        ax.text(0.5, 0.5, "no completed trial", ha="center", va="center", transform=ax.transAxes)
        return
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # no "6 × 10⁻¹" labels
    ax.set_xlabel("finished trial", fontsize=fontsize)
    ax.set_ylabel("best so far (mm)", fontsize=fontsize)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=fontsize - 1)


def convergence_figure(result: TuneResult, width_in: float = 6.5, height_in: float = 2.6) -> Figure:
    """:func:`draw_convergence` of one tuning, titled."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    ax = fig.subplots()
    draw_convergence(ax, result, fontsize=9)
    ax.set_title(f"{result.robot}, {result.setting}: {result.budget} trials each, same sampler and seed", loc="left",
                 fontsize=9)
    return fig


def sharpness_figure(result: TuneResult, controller: str, params: list[tuple[str, list[float]]],
                     values: list[float | None], width_in: float = 6.5) -> Figure:
    """Every trial's objective (mm, log) against each tuned parameter, the best one ringed."""
    n = len(params)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(width_in, 1.7 * rows + 0.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    ok = [i for i, v in enumerate(values) if v is not None]
    best = min(ok, key=lambda i: values[i]) if ok else None
    for ax, (name, xs) in zip(axes, params):
        ax.set_xscale("log")
        if best is None:  # every trial failed: nothing to place on a log scale
            ax.text(0.5, 0.5, "no completed trial", ha="center", va="center", transform=ax.transAxes, fontsize=7)
        else:
            ax.plot([xs[i] for i in ok], [values[i] for i in ok], ".", ms=3, color="C0")
            ax.plot([xs[best]], [values[best]], "o", mfc="none", color="C3", ms=7)
            ax.set_yscale("log")
        ax.set_title(name.replace("controllers.", ""), fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(f"{CONTROLLER_NAMES.get(controller, controller)}: objective (mm) of every trial against each "
                 "parameter", fontsize=8)
    return fig


def write_figures(result: TuneResult, frame, out_dir: str | Path) -> list[Path]:
    """``<robot>-<setting>-convergence.png`` and ``<robot>-<setting>-<controller>-trials.png``
    (``frame``: :func:`~ospnn.sim.tune.database.read_trials` of the result's database)."""
    folder = make_folder(out_dir, f"the tuning output folder {out_dir}")
    out = [folder / f"{result.robot}-{result.setting}-convergence.png"]
    save(convergence_figure(result), out[0])
    for c, t in result.controllers.items():
        rows = frame[(frame["study"] == t.study) & (frame["state"] != "pending")].sort_values("number")[: t.trials]
        names = list(rows["params"].iloc[0]) if len(rows) else []
        if not names:
            continue
        params = [(name, [p[name] for p in rows["params"]]) for name in names]
        values = [None if s == "fail" else v for s, v in zip(rows["state"], rows["value_mm"])]
        path = folder / f"{result.robot}-{result.setting}-{c}-trials.png"
        save(sharpness_figure(result, c, params, values), path)
        out.append(path)
    return out


def tune_text(result: TuneResult) -> str:
    """The training and held-out table of a tuning, for the CLI."""
    lines = [f"tuning {result.spec} on {result.robot}, setting {result.setting}: {result.budget} finished trials per "
             f"controller, {result.sampler}, seed {result.seed}; runs of {result.duration_s:g} s, torque limits "
             f"{list(result.torque_limit_Nm)} N m",
             "worst-axis last-period max |position error| (mm) of each controller's best trial"]
    labels = [*result.training, *result.held_out_cases]
    width = max([len(x) for x in labels] + [12])
    head = f"{'case':<{width}}  " + "".join(f"{CONTROLLER_NAMES.get(c, c):>20}" for c in result.controllers)
    lines += [head]

    def cell(v):
        return f"{'failed':>20}" if v is None else f"{v:20.4g}"

    for label in result.training:
        lines.append(f"{label:<{width}}  " + "".join(cell(t.training_mm.get(label)) for t in result.controllers.values())
                     + "  (training)")
    for label in result.held_out_cases:
        row = []
        for t in result.controllers.values():
            h = t.held_out.get(label)
            row.append(f"{'—':>20}" if h is None else (f"{'diverged':>20}" if h.worst_mm is None else f"{h.worst_mm:20.4g}"))
        lines.append(f"{label:<{width}}  " + "".join(row) + "  (held out)")
    lines.append(f"{'trials (failed)':<{width}}  " + "".join(f"{f'{t.trials} ({t.failed})':>20}"
                                                              for t in result.controllers.values()))
    return "\n".join(lines)
