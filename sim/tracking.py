"""The paper's simulation study (section 4.1): run the controllers, write summary, logs, figures.

:func:`run_tracking` returns a :class:`TrackingSummary` (``summary.json`` is its ``to_dict()``) and the
runs; :func:`run_realtime` a :class:`RealtimeSummary` (``realtime.json``).
"""

from __future__ import annotations

import io
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ospnn.core import progress
from ospnn.core.cache import write_atomic
from ospnn.core.config import Config
from ospnn.core.results import Result, json_field
from ospnn.sim import figures
from ospnn.sim.compiled import RunResult, simulate
from ospnn.sim.learning import transient_time
from ospnn.sim.metrics import PAPER_TABLE1, PAPER_TABLE2, AxisErrors, RunMetrics, run_metrics
from ospnn.sim.gains import GainDesign, apply_design, gain_design
from ospnn.sim.scenario import make_scenario, plant_substeps
from ospnn.symbolic.model import load_model
from ospnn.symbolic.problem import CONTROLLERS
from ospnn.symbolic.stiffness import FastestMode

REALTIME_ESTIMATORS = ("diff-lpf", "kalman", "model-observer")


@dataclass(frozen=True)
class TrackingScenario(Result):
    """The tracked circle and the initial state of a study."""

    centre_m: tuple[float, float, float]
    """Centre of the circle in base coordinates (m), shape (3,)."""
    radius_m: float
    """Radius (m)."""
    period_s: float
    """Period of one revolution (s)."""
    plane: str
    """The plane of the circle ("xy", "yz" or "xz")."""
    q0_rad: tuple[float, ...]
    """Initial joint configuration, inverse kinematics of the start point (rad), shape (n,)."""
    max_jacobian_condition_on_circle: float
    """Largest cond(J) over the circle's inverse-kinematics solutions (dimensionless)."""
    substeps: int
    """RK4 steps of the plant per control period: ``simulation.substeps``, or more for a stiff plant."""
    fastest_mode: FastestMode
    """The plant's fastest mode at the nominal pose and along the circle, which the step resolves."""


@dataclass(frozen=True)
class TrackingSummary(Result):
    """The outcome of one simulation study: what ``summary.json`` holds."""

    estimator: str
    """The velocity estimator the controllers saw ("ideal" in the section 4.1 study)."""
    controllers: Mapping[str, RunMetrics]
    """Error figures per controller id, in :data:`ospnn.symbolic.problem.CONTROLLERS` order."""
    scenario: TrackingScenario
    """The circle and the initial state."""
    paper_table1_mm: Mapping[str, AxisErrors]
    """The paper's Table 1: maximum position error per controller and axis in simulation (mm)."""
    paper_table2_mm: Mapping[str, AxisErrors]
    """The paper's Table 2: the same on the real robot (mm)."""
    config_digest: str
    """``Config.digest()`` of the configuration that ran."""
    config: Mapping
    """``Config.to_dict()`` of the configuration that ran (nested, JSON-ready)."""
    wall_s_total: float
    """Wall-clock time of the whole study, model loading included (s)."""
    gain_design: GainDesign | None = json_field(default=None, omit_none=True)
    """The gains' design from the model when ``controllers.design`` asked for one (the gains
    themselves are in ``config``); None: the configured gains."""

    @property
    def any_diverged(self) -> bool:
        """Whether some controller's run stopped early."""
        return any(m.diverged for m in self.controllers.values())


@dataclass(frozen=True)
class RealtimeSummary(Result):
    """The section 4.2 comparison: one :class:`TrackingSummary` per velocity estimator (or label)."""

    estimators: Mapping[str, TrackingSummary]
    """Study per label: the estimator names, plus any extra configurations' labels."""
    paper_table2_mm: Mapping[str, AxisErrors]
    """The paper's Table 2 (mm)."""
    config_digest: str
    """Digest of the base configuration the variants were derived from."""
    runs: Mapping[str, Mapping[str, RunResult]] = json_field(skip=True, default_factory=dict, compare=False,
                                                             repr=False)
    """The runs behind each label's figures, ``{label: {controller: RunResult}}``, for plots
    (not in the JSON)."""


def run_tracking(config: Config, controllers=CONTROLLERS,
              out_dir: Path | None = None) -> tuple[TrackingSummary, dict[str, RunResult]]:
    """Simulate ``controllers`` on the configured circle; write outputs to ``out_dir`` if given.

    Returns
    -------
    (TrackingSummary, dict)
        The summary (``summary.json`` is its ``to_dict()``) and the runs by controller id.
    """
    t_start = time.perf_counter()
    model = load_model(config=config)
    design = gain_design(model, config)
    config = apply_design(config, design)
    scenario = make_scenario(model, config)
    runs = {c: simulate(model, scenario, config, c) for c in controllers}
    summary = TrackingSummary(
        estimator=config.sensing.estimator,
        controllers={c: run_metrics(r, config.trajectory.period, transient_time(config)) for c, r in runs.items()},
        scenario=TrackingScenario(
            centre_m=tuple(float(v) for v in scenario.circle.centre),
            radius_m=scenario.circle.radius,
            period_s=scenario.circle.period,
            plane=config.trajectory.plane,
            q0_rad=tuple(float(v) for v in scenario.q0),
            max_jacobian_condition_on_circle=scenario.max_condition,
            substeps=plant_substeps(scenario, config),
            fastest_mode=scenario.fastest_mode,
        ),
        paper_table1_mm=PAPER_TABLE1,
        paper_table2_mm=PAPER_TABLE2,
        config_digest=config.digest(),
        config=config.to_dict(),
        wall_s_total=time.perf_counter() - t_start,
        gain_design=design,
    )
    if out_dir is not None:
        write_outputs(Path(out_dir), summary, runs)
    return summary, runs


def run_realtime(config: Config, estimators=REALTIME_ESTIMATORS, controllers=CONTROLLERS,
                 out_dir: Path | None = None, extra: dict[str, Config] | None = None) -> RealtimeSummary:
    """The section 4.2 comparison: every controller under every velocity estimator.

    The controller gains are ``config``'s for every estimator; ``extra`` adds whole
    configurations under their own labels (e.g. the observer with the gains it allows). With
    ``out_dir``, each one's outputs go to ``out_dir/<label>/`` and the whole comparison to
    ``out_dir/realtime.json``.
    """
    variants = {est: config.updated({"sensing": {"estimator": est}})
                for est in estimators}
    variants.update(extra or {})
    summaries, runs = {}, {}
    for label, cfg in variants.items():
        progress.report(f"real-time emulation: {label} (velocity estimator {cfg.sensing.estimator})")
        summaries[label], runs[label] = run_tracking(cfg, controllers, None if out_dir is None else Path(out_dir) / label)
    result = RealtimeSummary(estimators=summaries, paper_table2_mm=PAPER_TABLE2, config_digest=config.digest(),
                                runs=runs)
    if out_dir is not None:
        write_atomic(Path(out_dir) / "realtime.json", json.dumps(result.to_dict(), indent=2))
    return result


def write_outputs(out_dir: Path, summary: TrackingSummary, runs: dict[str, RunResult]) -> None:
    """summary.json, <controller>.npz logs, fig1_errors.png and fig2_nn_weights.png, each atomically."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for c, r in runs.items():
        buf = io.BytesIO()
        np.savez_compressed(buf, **r.arrays())
        write_atomic(out_dir / f"{c}.npz", buf.getvalue())
    figures.save(figures.error_figure(runs), out_dir / "fig1_errors.png")
    if "nn" in runs:
        figures.save(figures.weights_figure(runs["nn"]), out_dir / "fig2_nn_weights.png")
    write_atomic(out_dir / "summary.json", json.dumps(summary.to_dict(), indent=2))
    progress.report(f"wrote {out_dir}/summary.json, logs and figures")
