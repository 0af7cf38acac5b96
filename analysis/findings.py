"""The main job: everything the report shows, computed (or taken as given) in one call.

:func:`collect_findings` runs, in order, the model summary, the cross-check against Pinocchio
(:mod:`ospnn.analysis.crosscheck`), the property verification and the Lyapunov analysis
(:func:`ospnn.analysis.verify.run_verify`), the §4.1 simulation (:func:`ospnn.sim.tracking.run_tracking`),
the §4.2 real-time emulation (:func:`ospnn.sim.tracking.run_realtime`), the studies of the comparison
(:func:`ospnn.sim.comparison.run_studies`), the claims (:mod:`ospnn.analysis.claims`) and the
benchmark (:func:`ospnn.sim.bench.run_bench`), and returns them as one typed :class:`Findings`.
The report (:mod:`ospnn.reports`) only renders a :class:`Findings`; ``ospnn report`` is this
function followed by :func:`ospnn.reports.build.write_report`.

An optional part (the verification, the real-time emulation, the studies, the claims) that
fails, or is not requested, becomes :class:`~ospnn.core.results.Unavailable` with the reason, and
its section says so; everything else failing is an error.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from ospnn.analysis.claims import Claim, compute_claims
from ospnn.analysis.crosscheck import CrossCheck, crosscheck
from ospnn.analysis.verify import VerifyResult, run_verify
from ospnn.core import progress
from ospnn.core.config import SHIPPED_ROBOT_NAMES, Config, load_config, with_scenario
from ospnn.core.results import Unavailable
from ospnn.sim.bench import (COMPILED_SECONDS, REFERENCE_SECONDS, SWEEP_NN_SECONDS, BenchFigures,
                             run_bench)
from ospnn.sim.comparison import StudyResult, run_studies
from ospnn.sim.compiled import RunResult
from ospnn.sim.tracking import RealtimeSummary, TrackingSummary, run_realtime, run_tracking
from ospnn.sim.tune import TuneResult, load_tune_spec, tune_many
from ospnn.symbolic.description import RobotDescription
from ospnn.symbolic.model import load_model
from ospnn.symbolic.problem import CONTROLLERS
from ospnn.symbolic.summary import ModelSummary, model_summary

OBSERVER_LABEL = "model-observer, retuned NN gains"
"""The §4.2 label of the ``realtime-observer-retuned`` scenario: the model-based observer with NN gains of
its own (slower adaptation F, G and a stronger κ than §4.1's; the report prints the ratios)."""

REPORT_EXPORT_STEPS = 200_000
"""Replay steps of each exported controller in the report's benchmark (``ospnn bench``: 10⁶)."""
REPORT_TUNE_BENCH = (3, 20.0)
"""(trials per controller, seconds per run) of the report's tuning benchmark (``ospnn bench``: 6, 20 s)."""
REPORT_SWEEP_BENCH = (20, SWEEP_NN_SECONDS)
"""(runs, simulated seconds per run) of the report's sweep benchmark (``ospnn bench``: 40 runs of 20 s)."""
T = TypeVar("T")


@dataclass(frozen=True)
class Findings:
    """Everything the report renders, typed (the sections read attributes, never keys)."""

    config: Config
    """The configuration everything ran with."""
    model_summary: ModelSummary
    """The loaded model (:func:`ospnn.symbolic.summary.model_summary`)."""
    description: RobotDescription
    """The robot (its Pinocchio model is what the parameter tables print)."""
    crosscheck: CrossCheck
    """The symbolic terms against Pinocchio's numerics."""
    tracking: TrackingSummary
    """The §4.1 simulation."""
    runs: Mapping[str, RunResult]
    """Its runs by controller id (for the figures)."""
    bench: BenchFigures
    """The benchmark."""
    bench_repeats: int
    """Repeats of each compiled measurement."""
    analysis: VerifyResult | Unavailable
    """The property verification and the Lyapunov analysis, or why they are missing."""
    realtime: RealtimeSummary | Unavailable
    """The §4.2 emulation, or why it is missing."""
    studies: Mapping[str, StudyResult] | Unavailable = field(
        default_factory=lambda: Unavailable("studies were not collected"))
    """Study name -> its result (some may be missing), or why there are none."""
    tuning: Mapping[str, TuneResult] | Unavailable = field(
        default_factory=lambda: Unavailable("no equal-budget tuning was run"))
    """``robot/setting`` -> the equal-budget tuning there (:func:`ospnn.sim.tune.tune_many`), or why there is none."""
    claims: tuple[Claim, ...] | Unavailable = field(default_factory=lambda: Unavailable("claims were not computed"))
    """The claims' verdicts, or why they are missing."""
    timings: Mapping[str, float] = field(default_factory=dict)
    """Stage -> wall time (s)."""


def _optional(label: str, function: str, compute: Callable[[], T], timings: dict) -> T | Unavailable:
    """Run an optional part; its own failure is reported in its section, not fatal."""
    start = time.perf_counter()
    try:
        with progress.step(label):
            value = compute()
    except Exception as exc:  # noqa: BLE001 - any failure of the part is stated in the report
        value = Unavailable.failed(function, exc)
        progress.report(f"{label}: not available: {value.reason}")
    timings[label] = time.perf_counter() - start
    return value


def collect_findings(config: Config | None = None, *, simulate_dir: Path | None = None,
                     realtime_dir: Path | None = None, studies_dir: Path | None = None,
                     bench_seconds: tuple[float, float] | None = None, bench_repeats: int = 3,
                     bench_sweep: tuple[int, float] | None = None, bench_export_steps: int = REPORT_EXPORT_STEPS,
                     bench_tune: tuple[int, float] = REPORT_TUNE_BENCH,
                     bench: BenchFigures | None = None,
                     tracking: tuple[TrackingSummary, Mapping[str, RunResult]] | None = None,
                     analysis: VerifyResult | Unavailable | None = None,
                     realtime: RealtimeSummary | Unavailable | None = None, crosscheck_states: int = 50,
                     controllers=CONTROLLERS, studies: Mapping | Unavailable | None = None,
                     claims: tuple[Claim, ...] | Unavailable | None = None,
                     study_size: int | None = None, tuning: Mapping | Unavailable | None = None,
                     tune_dir: Path | None = None, tune_budget: int | None = None) -> Findings:
    """Run (or take) everything the report shows.

    Parameters
    ----------
    config : Config, optional
        The configuration (default: the defaults).
    simulate_dir, realtime_dir, studies_dir : path, optional
        Where the §4.1 run's summary, logs and quick-look figures, the §4.2 runs' and the studies'
        databases go (the report's ``<name>-simulate/``, ``-realtime/``, ``-studies/``); the
        studies need a folder (a temporary one when None), the others write nothing when None.
        An existing ``realtime_dir`` is emptied first, so no earlier build's logs sit beside
        this one's.
    bench_seconds : (float, float), optional
        (compiled, Python reference) simulated seconds of the benchmark (default
        :mod:`ospnn.sim.bench`'s); ``bench_repeats`` its repeats; ``bench_sweep`` the runs and
        simulated seconds per run of its sweep (default :data:`REPORT_SWEEP_BENCH`); ``bench_export_steps``
        the steps of each exported controller's replay, ``bench_tune`` the trials per controller
        and seconds per run of its tuning (the report's are smaller than ``ospnn bench``'s, so that
        a report whose studies and tuning resume stays under two minutes: see
        :data:`REPORT_SWEEP_BENCH`, :data:`REPORT_EXPORT_STEPS`, :data:`REPORT_TUNE_BENCH`).
    bench, tracking : optional
        Results to reuse instead of running: :func:`~ospnn.sim.bench.run_bench`'s figures,
        :func:`~ospnn.sim.tracking.run_tracking`'s (summary, runs).
    analysis, realtime, studies, claims : optional
        ``None``: run them here (the verification on the default region with its time series;
        the ``realtime`` scenario over ``config`` and the observer scenario; every study at
        ``study_size`` (None: the shipped sizes); the claims from those); a result: use it; an
        :class:`~ospnn.core.results.Unavailable`: its section says so. A part that fails becomes
        ``Unavailable`` with the exception.
    tuning, tune_dir, tune_budget : optional
        The equal-budget tuning (:func:`ospnn.sim.tune.tune_many`) of the shipped ``paper`` spec at
        ``tune_budget`` trials per controller (None: :data:`REPORT_TUNE_BUDGET`; 0 skips it and
        the section says so) on ``config``'s robot in both settings and the other shipped robots
        in ``ideal``, its databases in ``tune_dir`` (resumed; a temporary folder when None); or
        its result, or :class:`~ospnn.core.results.Unavailable`.
    crosscheck_states : int
        Random states of the Pinocchio cross-check.
    controllers : sequence of str
        Which controllers the §4.1 simulation runs (default all).
    """
    import tempfile

    config = config if config is not None else Config()
    timings: dict[str, float] = {}

    def timed(label, fn):
        start = time.perf_counter()
        with progress.step(label):
            value = fn()
        timings[label] = time.perf_counter() - start
        return value

    summary = timed("model summary", lambda: model_summary(None, config))
    model = load_model(config=config)
    checks = timed(f"cross-checks against Pinocchio ({crosscheck_states} states)",
                   lambda: crosscheck(model, crosscheck_states))
    if analysis is None:
        analysis = _optional("property verification", "ospnn.analysis.verify.run_verify",
                             lambda: run_verify(config, keep_signals=True), timings)
    if tracking is None:
        tracking = timed("simulation study (§4.1)", lambda: run_tracking(config, controllers, simulate_dir))
    tracking_summary, runs = tracking
    if realtime is None:
        if realtime_dir is not None and Path(realtime_dir).is_dir():
            shutil.rmtree(realtime_dir)
        # §4.2 runs the realtime scenario (sensing and the gains it forces) over this configuration,
        # then the observer scenario with the NN gains it allows
        realtime_config = with_scenario(config, "realtime")
        observer = {OBSERVER_LABEL: with_scenario(config, "realtime-observer-retuned")}
        realtime = _optional("real-time emulation", "ospnn.sim.tracking.run_realtime",
                             lambda: run_realtime(realtime_config, out_dir=realtime_dir, extra=observer), timings)
    with tempfile.TemporaryDirectory(prefix="ospnn-studies-") as scratch:
        if studies is None:
            folder = Path(studies_dir) if studies_dir is not None else Path(scratch)
            studies = _optional("studies", "ospnn.sim.comparison.run_studies",
                                lambda: run_studies(config, folder, size=study_size), timings)
        if tuning is None:
            budget = REPORT_TUNE_BUDGET if tune_budget is None else tune_budget
            if budget == 0:
                tuning = Unavailable("--tune-budget 0: the equal-budget tuning was skipped")
            else:
                folder = Path(tune_dir) if tune_dir is not None else Path(scratch) / "tune"
                tuning = _optional(f"equal-budget tuning ({budget} trials per controller)",
                                   "ospnn.sim.tune.tune_many", lambda: _tune(config, budget, folder), timings)
        if claims is None:
            claims = _optional("claims", "ospnn.analysis.claims.compute_claims",
                               lambda: compute_claims(tracking_summary,
                                                      {} if isinstance(studies, Unavailable) else studies,
                                                      None if isinstance(analysis, Unavailable) else analysis.lyapunov,
                                                      None if isinstance(analysis, Unavailable) else analysis.theorem,
                                                      tunes={} if isinstance(tuning, Unavailable) else tuning),
                               timings)
    if bench is None:
        seconds = bench_seconds or (COMPILED_SECONDS, REFERENCE_SECONDS)
        sweep = bench_sweep or REPORT_SWEEP_BENCH
        bench = timed("benchmark", lambda: run_bench(config, seconds[0], seconds[1], bench_repeats,
                                                     sweep_runs=sweep[0], sweep_nn_seconds=sweep[1],
                                                     export_steps=bench_export_steps, tune_trials=bench_tune[0],
                                                     tune_seconds=bench_tune[1]))
    return Findings(config=config, model_summary=summary, description=model.description, crosscheck=checks,
                    tracking=tracking_summary, runs=runs, bench=bench, bench_repeats=bench_repeats, analysis=analysis,
                    realtime=realtime, studies=studies, tuning=tuning, claims=claims, timings=timings)


REPORT_TUNE_BUDGET = 24
"""Finished trials per controller of the report's equal-budget tuning (``ospnn report --tune-budget``)."""


def tuned_robots(config: Config) -> list[tuple[Config, str]]:
    """What the report tunes: ``config``'s robot in both settings, the other shipped robots in ``ideal``."""
    out = [(config, "ideal"), (config, "realtime")]
    for name in SHIPPED_ROBOT_NAMES:
        if name != config.model.robot:
            out.append((load_config(None if name == "puma560" else name), "ideal"))
    return out


def _tune(config: Config, budget: int, folder: Path) -> dict[str, TuneResult]:
    spec = load_tune_spec().with_budget(budget)
    return {f"{r.robot}/{r.setting}": r for r in tune_many(spec, tuned_robots(config), folder).values()}
