"""One run of a sweep, on a Dask worker: the point's scenario, the controller's loop, the metrics.

A worker process keeps its models and scenarios (the circle's inverse kinematics) in a memo,
and :func:`ospnn.sim.compiled.build_loop` keeps its loaded loops by structure, so a worker never
builds the same loop twice.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import sys
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from ospnn.core.cache import content_key
from ospnn.core.config import Config, config_from_dict
from ospnn.core.errors import OspnnError
from ospnn.sim.compiled import build_counts, build_loop, simulate
from ospnn.sim.learning import LearningDiagnostics, transient_time
from ospnn.sim.metrics import AxisErrors, run_metrics
from ospnn.sim.gains import resolve_gains
from ospnn.sim.scenario import ScenarioError, make_scenario
from ospnn.sim.sweep.plan import RunTask
from ospnn.symbolic.model import load_model

STATUS_UNREACHABLE = "unreachable"
"""The point's circle is unreachable or passes near a singularity (nothing was simulated)."""
STATUS_INVALID = "invalid"
"""A random draw made the configuration invalid (e.g. a negative gain); ``detail`` says why."""
STATUS_ERROR = "error"
"""Another expected error at this point (a model or build error); ``detail`` says which."""
STATUS_WORKER_DIED = "worker died"
"""The run killed every worker process that ran it (e.g. a crash in native code)."""


@dataclass(frozen=True)
class RunOutcome:
    """The result of one run: one row of the ``runs`` table (without the axis columns)."""

    run_key: str
    controller: str
    status: str
    """``completed``, the loop's stop reason (``torque blow-up``, ...), or one of
    :data:`STATUS_UNREACHABLE`, :data:`STATUS_INVALID`, :data:`STATUS_ERROR`, :data:`STATUS_WORKER_DIED`."""
    diverged: bool | None
    """Whether the run stopped early; None when nothing was simulated."""
    detail: str
    """Why the run stopped or could not run; empty when completed."""
    steady_max_abs_error_mm: AxisErrors | None = None
    """Maximum |position error| per axis over the last period (mm)."""
    max_abs_error_mm: AxisErrors | None = None
    """Maximum |position error| per axis over the run (mm)."""
    rms_error_mm: AxisErrors | None = None
    """RMS position error per axis (mm)."""
    max_orientation_error_deg: float | None = None
    """Maximum orientation error (deg)."""
    wall_s: float | None = None
    """Wall-clock time of the simulation itself (s)."""
    config_digest: str | None = None
    """``Config.digest()`` of the run's configuration; None when it was invalid."""
    learning: LearningDiagnostics | None = None
    """The NN's weight norms and excitation (:mod:`ospnn.sim.learning`); None for the other controllers."""


_MODELS: OrderedDict = OrderedDict()
_SCENARIOS: OrderedDict = OrderedDict()
_MEMO_SIZE = 32


def _memo(cache: OrderedDict, key: str, make: Callable):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    value = cache[key] = make()
    if len(cache) > _MEMO_SIZE:
        cache.popitem(last=False)
    return value


def model_and_scenario(config: Config):
    """The model and scenario of ``config``, from this process's memo (a worker's, or the tuner's
    client checking its cases).

    The model depends on ``[model]`` and ``[friction]``; the scenario (inverse kinematics of
    the whole circle, the costly part of a short run) also on the trajectory's geometry, not on
    the durations. An unreachable circle is remembered as its error.
    """
    d = config.to_dict()
    model_key = content_key(d["model"], d["friction"])
    model = _memo(_MODELS, model_key, lambda: load_model(config=config))
    geometry = {k: v for k, v in d["trajectory"].items() if k not in ("duration", "nn_duration")}

    def make():
        try:
            return make_scenario(model, config)
        except ScenarioError as exc:
            return exc

    scenario = _memo(_SCENARIOS, content_key(model_key, geometry), make)
    if isinstance(scenario, ScenarioError):
        raise ScenarioError(str(scenario))
    return model, scenario


def run_task(task: RunTask) -> RunOutcome:
    """Run one sweep run (on a worker): the point's scenario, the controller's loop, the metrics.

    An unreachable circle or another expected error (:class:`OspnnError`) is an outcome with
    its status and detail, not an exception; a bug still raises.
    """
    config = config_from_dict(dict(task.config), f"sweep run {task.run_key}")
    digest = config.digest()
    try:
        model, scenario = model_and_scenario(config)
        config = resolve_gains(model, config)
        run = simulate(model, scenario, config, task.controller)
    except ScenarioError as exc:
        return RunOutcome(task.run_key, task.controller, STATUS_UNREACHABLE, None, str(exc), config_digest=digest)
    except OspnnError as exc:
        return RunOutcome(task.run_key, task.controller, STATUS_ERROR, None, f"{type(exc).__name__}: {exc}",
                          config_digest=digest)
    m = run_metrics(run, config.trajectory.period, transient_time(config))
    return RunOutcome(task.run_key, task.controller, m.status, m.diverged, m.detail, m.steady_max_abs_error_mm,
                      m.max_abs_error_mm, m.rms_error_mm, m.max_orientation_error_deg, m.wall_s, digest, m.learning)


def run_batch(tasks: Sequence[RunTask], topic: str | None = None,
              runner: Callable[[RunTask], RunOutcome] = run_task) -> list[RunOutcome]:
    """Run ``tasks`` one after the other (one Dask task); publish each outcome on ``topic`` as
    soon as it exists (a Dask event carrying the pickled :class:`RunOutcome`), and return them all."""
    worker = None
    if topic is not None:
        from distributed import get_worker

        with contextlib.suppress(ValueError):  # not on a worker (called directly)
            worker = get_worker()
    out = []
    for task in tasks:
        outcome = runner(task)
        out.append(outcome)
        if worker is not None:  # an event carries msgpack data: the outcome travels pickled
            worker.log_event(topic, pickle.dumps(outcome))
    return out


def warm_worker(config: Mapping, controllers: Sequence[str]) -> dict:
    """Load the model, the scenario and each controller's loop of ``config`` in this process
    (for :func:`benchmark_sweep`, so its timings exclude the start-up of a worker); returns
    :func:`ospnn.sim.compiled.build_counts`."""
    cfg = config_from_dict(dict(config), "warm-up")
    model, scenario = model_and_scenario(cfg)
    for c in controllers:
        build_loop(model, scenario, cfg, c)
    return build_counts().to_dict()


def worker_info() -> dict:
    """What a worker runs: ospnn's version (checked against the client's), Python's, its pid."""
    import ospnn

    return {"ospnn": ospnn.__version__, "python": sys.version.split()[0], "pid": os.getpid()}
