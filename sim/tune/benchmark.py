"""The tuner's benchmark: one tuning timed on one worker and on one worker per core (``ospnn bench``'s ``tune``)."""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ospnn.core.config import Config
from ospnn.core.results import Result
from ospnn.sim.sweep.runner import dask_client, local_workers
from ospnn.sim.sweep.worker import warm_worker
from ospnn.sim.tune.driver import run_tune
from ospnn.sim.tune.spec import load_tune_spec
from ospnn.sim.tune.trials import tuning_base
from ospnn.symbolic.model import load_model

SPEEDUP_TARGET = 1.6
"""The speed-up the tuner should reach on 2 workers against 1."""


@dataclass(frozen=True)
class TuneBenchmark(Result):
    """The shipped spec's search, ``trials`` per controller of ``duration_s`` runs, no held-out
    runs, timed on warmed clusters of 1 worker and of ``workers`` (best of the repeats)."""

    trials: int
    """Trials of the tuning (all controllers)."""
    workers: int
    """Worker processes of the parallel tuning (one per core)."""
    duration_s: float
    """Simulated length of each run (s)."""
    serial_s: float
    """Wall-clock time on 1 worker (s)."""
    parallel_s: float
    """Wall-clock time on ``workers`` (s)."""
    trials_per_s: float
    """trials / parallel_s."""
    overhead_ms_per_trial: float
    """(serial_s − the runs' own simulation time) / trials (ms): sampling, configuration,
    scheduling and the database beside a trial's runs."""
    speedup: float
    """serial_s / parallel_s (target ≥ :data:`SPEEDUP_TARGET` on 2 workers)."""


def benchmark_tune(config: Config | None = None, trials_per_controller: int = 6, duration: float = 20.0,
                   workers: int | None = None, repeats: int = 2) -> TuneBenchmark:
    """Time the shipped ``paper`` spec at ``trials_per_controller`` trials of ``duration`` s runs,
    held-out runs left out, on a warmed cluster of 1 worker, then on one of ``workers`` (default one
    per core), ``repeats`` times each, each into a new database; the best of each."""
    import dataclasses

    config = config or Config()
    spec = dataclasses.replace(load_tune_spec(), budget=trials_per_controller, duration=duration, held_out=())
    model = load_model(config=config)
    base = tuning_base(spec, config, "ideal", model)
    parallel = workers or local_workers()
    from ospnn.sim.tune.database import read_trials

    best: dict[int, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory(prefix="ospnn-tune-bench-") as tmp:
        # one cluster at a time: an idle second cluster beside the timed one slowed the 2-worker
        # tuning by half (measured: 3.4 s alone, 5.3 s beside a 1-worker cluster)
        for n in sorted({1, parallel}):
            with dask_client(n) as client:
                client.run(warm_worker, base.to_dict(), spec.controllers)
                for rep in range(repeats):
                    db = Path(tmp) / f"tune-{n}-{rep}.sqlite"
                    t0 = time.perf_counter()
                    run_tune(spec, config, "ideal", db=db, client=client, show_progress=False)
                    wall = time.perf_counter() - t0
                    run_wall = float(read_trials(db)["wall_s"].sum())
                    if n not in best or wall < best[n][0]:
                        best[n] = (wall, run_wall)
    total = trials_per_controller * len(spec.controllers)
    (serial, serial_runs), (par, _) = best[1], best[parallel]
    return TuneBenchmark(trials=total, workers=parallel, duration_s=duration, serial_s=serial, parallel_s=par,
                         trials_per_s=total / par, overhead_ms_per_trial=1e3 * (serial - serial_runs) / total,
                         speedup=serial / par)


def format_tune_benchmark(b: TuneBenchmark) -> str:
    """The benchmark in one line, with the verdict against the speed-up target."""
    verdict = "meets" if b.speedup >= SPEEDUP_TARGET else "misses"
    return (f"tuning of {b.trials} trials ({b.duration_s:g} s runs): {b.serial_s:.2f} s on 1 worker, {b.parallel_s:.2f} s "
            f"on {b.workers} ({b.trials_per_s:.1f} trials/s, speed-up {b.speedup:.2f}, {verdict} the target "
            f"{SPEEDUP_TARGET:g} on 2 workers); overhead {b.overhead_ms_per_trial:.0f} ms per trial beside its runs")
