"""The paper's simulation study (section 4.1): run the controllers, write summary, logs, figures."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from ospnn.core import progress
from ospnn.core.cache import write_atomic
from ospnn.core.config import Config
from ospnn.sim import figures
from ospnn.sim.compiled import RunResult, simulate
from ospnn.sim.metrics import PAPER_TABLE1, PAPER_TABLE2, run_metrics
from ospnn.sim.scenario import make_scenario
from ospnn.symbolic.model import load_model
from ospnn.symbolic.problem import CONTROLLERS

REALTIME_ESTIMATORS = ("diff-lpf", "kalman", "model-observer")


def run_study(config: Config, controllers=CONTROLLERS, out_dir: Path | None = None) -> tuple[dict, dict[str, RunResult]]:
    """Simulate ``controllers`` on the configured circle; write outputs to ``out_dir`` if given.

    Returns (summary, runs). ``summary`` is what ``summary.json`` holds: per controller under
    ``controllers.<id>`` the error figures of :func:`ospnn.sim.metrics.run_metrics`, plus the
    scenario, the paper's Table 1 and the resolved configuration.
    """
    t_start = time.perf_counter()
    model = load_model(config=config)
    scenario = make_scenario(model, config)
    runs = {c: simulate(model, scenario, config, c) for c in controllers}
    summary = {
        "estimator": config.sensing.estimator,
        "controllers": {c: run_metrics(r, config.trajectory.period) for c, r in runs.items()},
        "scenario": {
            "centre_m": scenario.circle.centre.tolist(),
            "radius_m": scenario.circle.radius,
            "period_s": scenario.circle.period,
            "plane": config.trajectory.plane,
            "q0_rad": scenario.q0.tolist(),
            "max_jacobian_condition_on_circle": scenario.max_condition,
        },
        "paper_table1_mm": PAPER_TABLE1,
        "paper_table2_mm": PAPER_TABLE2,
        "config_digest": config.digest(),
        "config": config.to_dict(),
        "wall_s_total": time.perf_counter() - t_start,
    }
    if out_dir is not None:
        write_outputs(Path(out_dir), summary, runs)
    return summary, runs


def run_realtime(config: Config, estimators=REALTIME_ESTIMATORS, controllers=CONTROLLERS,
                 out_dir: Path | None = None, extra: dict[str, Config] | None = None) -> dict:
    """The section 4.2 comparison: every controller under every velocity estimator.

    The controller gains are ``config``'s for every estimator; ``extra`` adds whole
    configurations under their own labels (e.g. the observer with the gains it allows).
    Returns ``{"estimators": {label: summary of run_study}, "paper_table2_mm": ...}``; with
    ``out_dir``, each one's outputs go to ``out_dir/<label>/`` and the whole comparison to
    ``out_dir/realtime.json``.
    """
    result = {"estimators": {}, "paper_table2_mm": PAPER_TABLE2, "config_digest": config.digest()}
    variants = {est: dataclasses.replace(config, sensing=dataclasses.replace(config.sensing, estimator=est))
                for est in estimators}
    variants.update(extra or {})
    for label, cfg in variants.items():
        progress.report(f"real-time emulation: {label} (velocity estimator {cfg.sensing.estimator})")
        summary, _ = run_study(cfg, controllers, None if out_dir is None else Path(out_dir) / label)
        result["estimators"][label] = summary
    if out_dir is not None:
        write_atomic(Path(out_dir) / "realtime.json", json.dumps(result, indent=2))
    return result


def write_outputs(out_dir: Path, summary: dict, runs: dict[str, RunResult]) -> None:
    """summary.json, <controller>.npz logs, fig1_errors.png and fig2_nn_weights.png."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for c, r in runs.items():
        tmp = out_dir / f"{c}.tmp.npz"
        np.savez_compressed(tmp, **r.arrays())
        tmp.replace(out_dir / f"{c}.npz")
    figures.save(figures.error_figure(runs), out_dir / "fig1_errors.png")
    if "nn" in runs:
        figures.save(figures.weights_figure(runs["nn"]), out_dir / "fig2_nn_weights.png")
    write_atomic(out_dir / "summary.json", json.dumps(summary, indent=2))
    progress.report(f"wrote {out_dir}/summary.json, logs and figures")
