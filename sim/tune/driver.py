"""The equal-budget search: every controller's trials asked by the same seeded sampler, in the
same batches, evaluated as Dask tasks on the same training runs, until each has the budget of
finished trials; then each one's best trial re-run on the held-out cases.

The sampler is Optuna's multivariate TPE (``constant_liar`` for the trials of a batch asked
together), driven by ask and tell on the client: before each batch a fresh in-memory study is
rebuilt from the database's finished trials in the order of their numbers, and the sampler is
seeded from the spec's seed and the batch's first trial number. So the trials depend on the
spec alone, never on the number of workers, the order in which runs finish, or a resume; the
database (written by the client alone, :mod:`ospnn.sim.tune.database`) is the only state. A
failed trial is told to the sampler as :data:`~ospnn.sim.tune.trials.PENALTY_MM` so that the
search learns to avoid its region; it is recorded as failed and never a best trial.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ospnn.core.config import Config, flatten, merge, nested
from ospnn.core.results import Result, json_field
from ospnn.sim.sweep.plan import RunTask
from ospnn.sim.sweep.runner import dask_client
from ospnn.sim.sweep.worker import STATUS_WORKER_DIED, RunOutcome, run_task
from ospnn.sim.tune.database import TuneDatabase, study_name
from ospnn.sim.tune.spec import Dimension, TuneSpec, check_space
from ospnn.sim.tune.trials import (
    PENALTY_MM, SETTINGS, case_task, check_cases, robot_key, trial_config, trial_outcome, tuning_base, worst_axis,
)
from ospnn.symbolic.model import load_model

SAMPLER = "optuna TPESampler(multivariate=True, constant_liar=True)"
"""The sampler every controller's search uses (named in results and tuned files)."""


@dataclass(frozen=True)
class HeldOutRun(Result):
    """The best trial's run on one held-out case."""

    status: str
    """``completed`` or why it stopped."""
    worst_mm: float | None
    """Worst-axis last-period max |position error| (mm); None when it did not complete."""
    detail: str
    """Why it stopped; empty when it completed."""


@dataclass(frozen=True)
class TunedController(Result):
    """One controller's search: its trials, its best trial, that trial's gains and held-out runs."""

    controller: str
    study: str
    """The search's key in the database (``robot/setting/controller``)."""
    trials: int
    """Finished trials counted (the budget's worth; complete and failed)."""
    failed: int
    """Of those, the trials where a run diverged, left the joint limits or could not run."""
    best_trial: int | None
    """The number of the best completed trial; None when every trial failed."""
    best_mm: float | None
    """Its objective: the worst training run's worst-axis last-period max |error| (mm)."""
    params: Mapping[str, float]
    """The best trial's parameters by dimension name (factors of the reference gains, or values)."""
    gains: Mapping[str, object]
    """The best trial's tuned gains by configuration key (N/m, N s/m, ...; as the configuration holds them)."""
    reference_gains: Mapping[str, object]
    """The model-derived gains the relative ranges scale, by configuration key."""
    training_mm: Mapping[str, float | None]
    """The best trial's figure per training case (mm)."""
    held_out: Mapping[str, HeldOutRun]
    """The best trial re-run on each held-out case."""
    values_mm: tuple[float | None, ...]
    """Each counted trial's objective in trial order (mm; None: failed)."""
    best_so_far_mm: tuple[float | None, ...]
    """The best objective after each counted trial (mm; None before the first completed one)."""
    reasons: tuple[str, ...] = json_field(skip=True, default=())
    """Why each counted trial failed (empty for a completed one)."""


@dataclass(frozen=True)
class TuneResult(Result):
    """A tuning of every controller of a spec on one robot and setting, at one budget."""

    spec: str
    robot: str
    setting: str
    budget: int
    """Finished trials per controller (the same for each)."""
    seed: int
    """The sampler's seed (the same for each controller)."""
    sampler: str
    batch: int
    """Trials asked per controller before any is told."""
    duration_s: float
    """Every run's length (s)."""
    training: tuple[str, ...]
    """The training cases' labels."""
    held_out_cases: tuple[str, ...]
    """The held-out cases' labels."""
    torque_limit_Nm: tuple[float, ...]
    """The joint torque limits the runs saturated at (N m)."""
    controllers: Mapping[str, TunedController]
    db: str
    trials_run: int
    """Trials this call ran (0 when the database already held the budget)."""
    wall_s: float
    """Wall-clock time of this call (s)."""
    config: Config = json_field(skip=True, default=None, compare=False, repr=False)
    """The tuning's base configuration (the setting, run length, torque limits, reference gains)."""

    def tuned_config(self, controller: str) -> Config:
        """The base configuration with ``controller``'s tuned gains (what its tuned file holds)."""
        tuned = self.controllers[controller]
        changes: dict = {}
        for key, value in tuned.gains.items():
            changes = merge(changes, nested(key, value))
        return self.config.updated(changes, f"tuned {controller}")


def _distributions(dims: Sequence[Dimension]):
    from optuna.distributions import FloatDistribution

    return {d.name: FloatDistribution(d.low, d.high, log=d.log) for d in dims}


def _sampler_seed(seed: int, first: int) -> int:
    return (seed * 1_000_003 + first) % (2**32)


def _ask(spec: TuneSpec, dims: Sequence[Dimension], finished, first: int, count: int) -> tuple[list[dict], int]:
    """``count`` new trials' parameters after the ``finished`` ones (rows in number order)."""
    import optuna
    from optuna.trial import TrialState, create_trial

    seed = _sampler_seed(spec.seed, first)
    dists = _distributions(dims)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                             n_startup_trials=spec.startup_trials)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(storage=optuna.storages.InMemoryStorage(), sampler=sampler, direction="minimize")
    study.add_trials([create_trial(params=dict(r.params), distributions=dists, state=TrialState.COMPLETE,
                                   value=PENALTY_MM if r.value_mm is None else r.value_mm) for r in finished])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        asked = [study.ask(dists).params for _ in range(count)]
    return [dict(p) for p in asked], seed


def check_tune_arguments(setting: str, workers: int | None) -> None:
    """Check the command's setting and worker count before anything starts.

    Raises
    ------
    TuneSpecError
        An unknown setting.
    SweepError
        Fewer than one worker.
    """
    from ospnn.sim.tune.spec import TuneSpecError

    if setting not in SETTINGS:
        raise TuneSpecError(f"--setting {setting!r} is not one of {', '.join(SETTINGS)}")
    if workers is not None and workers < 1:
        from ospnn.sim.sweep.errors import SweepError

        raise SweepError(f"--workers {workers}: needs at least one worker")


def run_tune(spec: TuneSpec, config: Config, setting: str = "ideal", *, db: str | Path, resume: bool = False,
             workers: int | None = None, scheduler: str | None = None, client=None, show_progress: bool = True,
             runner: Callable[[RunTask], RunOutcome] = run_task) -> TuneResult:
    """Tune every controller of ``spec`` on ``config``'s robot in ``setting`` at the spec's budget.

    Parameters
    ----------
    spec
        From :func:`~ospnn.sim.tune.spec.load_tune_spec` (``with_budget`` for ``--budget``).
    config
        The robot and scenario (its gains are not used: the reference gains are the model's).
    setting
        ``ideal`` (§4.1) or ``realtime`` (§4.2's sensing).
    db
        The SQLite file of the trials (created; with ``resume`` an existing one goes on).
    workers, scheduler, client
        As for :func:`ospnn.sim.sweep.run_sweep`.
    runner
        The function a worker calls per run (tests plant objectives and faults).

    Raises
    ------
    TuneSpecError
        A training or held-out case that cannot run on this robot, torque limits that are
        missing, a space whose entries the gains do not have, another spec in ``db``.
    SweepError
        The database is not ospnn's or has trials without ``resume``; the cluster cannot be used.
    """
    t0 = time.perf_counter()
    check_tune_arguments(setting, workers)
    model = load_model(config=config)
    base = tuning_base(spec, config, setting, model)
    check_space(spec, base)
    robot = robot_key(config, model.description)
    if not (resume and _finished(spec, db, robot, setting)):  # a finished tuning runs nothing: nothing to check
        check_cases(spec, base, model)
    database = TuneDatabase(db, spec, resume=resume)
    try:
        with contextlib.ExitStack() as stack:
            def cluster():
                nonlocal client
                if client is None:
                    client = stack.enter_context(dask_client(workers, scheduler))
                return client

            ran = _search(spec, base, robot, setting, database, cluster, show_progress, runner)
            held = _held_out(spec, base, robot, setting, database, cluster, runner)
    finally:
        database.close()
    return _result(spec, base, robot, setting, held, Path(db), ran, time.perf_counter() - t0)


def _finished(spec: TuneSpec, db: str | Path, robot: str, setting: str) -> bool:
    """Whether ``db`` already holds every controller's budget of finished trials and its best
    trial's held-out runs (a resume would run nothing)."""
    if not Path(db).is_file():
        return False
    database = TuneDatabase(db, spec, resume=True)
    try:
        for c in spec.controllers:
            study = study_name(robot, setting, c)
            finished = _counted(database.trials(study), spec.budget)[0]
            if len(finished) < spec.budget:
                return False
            best = _best(finished)
            if best is not None and not {h.label for h in spec.held_out} <= set(database.held_out(study, best.number)):
                return False
        return True
    finally:
        database.close()


def _counted(rows, budget: int):
    finished = [r for r in rows if r.state != "pending"]
    return finished[:budget], [r for r in rows if r.state == "pending"]


def _search(spec, base, robot, setting, database, cluster, show_progress, runner) -> int:
    """Ask, run and record each controller's batches until it has the budget of finished trials.

    The controllers go independently: when the last trial of one's batch is in, its next batch
    is asked and submitted while the others' runs go on, so the workers stay busy; each
    controller's trials depend only on its own history (and the spec), never on the timing."""
    from distributed import as_completed
    from tqdm import tqdm

    studies = {c: study_name(robot, setting, c) for c in spec.controllers}
    done = sum(len(_counted(database.trials(s), spec.budget)[0]) for s in studies.values())
    total = spec.budget * len(spec.controllers)
    if done >= total:
        return 0
    client = cluster()
    quiet = not show_progress or os.environ.get("OSPNN_QUIET") == "1"
    futures: dict = {}  # future -> (controller, trial number, case index, task)
    inflight: dict[str, set[int]] = {c: set() for c in spec.controllers}
    runs: dict[tuple[str, int], dict[int, RunOutcome]] = {}

    def launch(c: str) -> list:
        rows = database.trials(studies[c])
        finished, pending = _counted(rows, spec.budget)
        if len(finished) >= spec.budget:
            return []
        if not pending:  # the next batch, asked from this controller's finished trials
            asked = [r for r in rows if r.state != "pending"]
            count = min(spec.batch, spec.budget - len(finished))
            params, seed = _ask(spec, spec.space[c], asked, len(asked), count)
            database.add_pending(studies[c], robot, setting, c,
                                 list(zip(range(len(asked), len(asked) + count), params)), seed)
            pending = [r for r in database.trials(studies[c]) if r.state == "pending"]
        new = []
        for r in pending:
            config = trial_config(base, spec.space[c], r.params)
            inflight[c].add(r.number)
            for k, case in enumerate(spec.training):
                task = case_task(config, c, case)
                future = client.submit(runner, task, pure=False, key=f"tune-{c}-{r.number}-{k}-{task.run_key[:12]}")
                futures[future] = (c, r.number, k, task)
                new.append(future)
        return new

    ran = 0
    with tqdm(total=total, initial=done, desc=f"tune {spec.name} {robot} {setting}", unit="trial", file=sys.stderr,
              disable=quiet, dynamic_ncols=True) as bar:
        queue = as_completed([f for c in spec.controllers for f in launch(c)])
        for future in queue:
            c, number, k, task = futures.pop(future)
            try:
                outcome = future.result()
            except Exception as exc:  # the worker died (KilledWorker) or the run raised: a failed run
                outcome = RunOutcome(task.run_key, c, STATUS_WORKER_DIED, None, f"{type(exc).__name__}: {exc}")
            trial = runs.setdefault((c, number), {})
            trial[k] = outcome
            if len(trial) < len(spec.training):
                continue
            result = trial_outcome(spec.training, [trial[i] for i in range(len(spec.training))])
            database.finish(studies[c], number, result.value_mm, result.reason, result.cases_mm, result.wall_s)
            del runs[c, number]
            inflight[c].discard(number)
            ran += 1
            bar.update(1)
            if not inflight[c]:
                for f in launch(c):
                    queue.add(f)
    return ran


def _best(finished) -> object | None:
    done = [r for r in finished if r.state == "complete"]
    return min(done, key=lambda r: (r.value_mm, r.number)) if done else None


def _held_out(spec, base, robot, setting, database, cluster, runner) -> dict[str, dict]:
    """Each controller's best trial on the held-out cases (recorded; run only what is missing)."""
    out: dict[str, dict] = {}
    todo = []
    for c in spec.controllers:
        study = study_name(robot, setting, c)
        best = _best(_counted(database.trials(study), spec.budget)[0])
        out[c] = {}
        if best is None or not spec.held_out:
            continue
        have = database.held_out(study, best.number)
        config = trial_config(base, spec.space[c], best.params)
        for case in spec.held_out:
            if case.label not in have:
                todo.append((c, study, best.number, case, case_task(config, c, case)))
    if todo:
        client = cluster()
        futures = {client.submit(runner, t[4], pure=False, key=f"held-out-{t[0]}-{t[2]}-{t[4].run_key[:12]}"): t
                   for t in todo}
        from distributed import as_completed

        for future in as_completed(list(futures)):
            c, study, number, case, task = futures[future]
            try:
                o = future.result()
            except Exception as exc:
                o = RunOutcome(task.run_key, c, STATUS_WORKER_DIED, None, f"{type(exc).__name__}: {exc}")
            database.add_held_out(study, number, case.label, o.status, worst_axis(o), o.detail)
    for c in spec.controllers:
        study = study_name(robot, setting, c)
        best = _best(_counted(database.trials(study), spec.budget)[0])
        if best is not None:
            out[c] = {label: HeldOutRun(*row) for label, row in database.held_out(study, best.number).items()}
    return out


def _result(spec, base, robot, setting, held, db: Path, ran: int, wall: float) -> TuneResult:
    database = TuneDatabase(db, spec, resume=True)
    try:
        controllers = {}
        values = flatten(base.to_dict())
        for c in spec.controllers:
            study = study_name(robot, setting, c)
            finished, _ = _counted(database.trials(study), spec.budget)
            best = _best(finished)
            keys = list(dict.fromkeys(d.key for d in spec.space[c]))
            tuned = flatten(trial_config(base, spec.space[c], best.params).to_dict()) if best else {}
            so_far, best_value = [], math.inf
            for r in finished:
                if r.value_mm is not None:
                    best_value = min(best_value, r.value_mm)
                so_far.append(None if math.isinf(best_value) else best_value)
            controllers[c] = TunedController(
                controller=c, study=study, trials=len(finished), failed=sum(r.state == "fail" for r in finished),
                best_trial=best.number if best else None, best_mm=best.value_mm if best else None,
                params=dict(best.params) if best else {}, gains={k: tuned[k] for k in keys} if best else {},
                reference_gains={k: values[k] for k in keys}, training_mm=dict(best.cases) if best else {},
                held_out={label: held.get(c, {}).get(label) for label in (case.label for case in spec.held_out)
                          if label in held.get(c, {})},
                values_mm=tuple(r.value_mm for r in finished), best_so_far_mm=tuple(so_far),
                reasons=tuple(r.reason for r in finished))
    finally:
        database.close()
    return TuneResult(spec=spec.name, robot=robot, setting=setting, budget=spec.budget, seed=spec.seed,
                      sampler=SAMPLER, batch=spec.batch, duration_s=spec.duration,
                      training=tuple(c.label for c in spec.training), held_out_cases=tuple(c.label for c in spec.held_out),
                      torque_limit_Nm=tuple(base.simulation.torque_limit), controllers=controllers, db=str(db),
                      trials_run=ran, wall_s=wall, config=base)


def tune_many(spec: TuneSpec, runs: Sequence[tuple[Config, str]], out_dir: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, client=None, show_progress: bool = True) -> dict[tuple[str, str], TuneResult]:
    """Tune on several (configuration, setting) pairs on one cluster; each pair's trials in
    ``out_dir/<robot>-<setting>.sqlite`` (resumed when present). Returns (robot, setting) -> result."""
    from ospnn.core.files import make_folder

    folder = make_folder(out_dir, f"the tuning folder {out_dir}")
    out = {}
    with contextlib.ExitStack() as stack:
        for config, setting in runs:
            model = load_model(config=config)
            robot = robot_key(config, model.description)
            if client is None and spec.budget > 0:
                client = stack.enter_context(dask_client(workers, scheduler))
            out[robot, setting] = run_tune(spec, config, setting, db=folder / f"{robot}-{setting}.sqlite",
                                           resume=True, client=client, show_progress=show_progress)
    return out


def load_tune_result(db: str | Path, config: Config | None = None) -> TuneResult:
    """A tuning as its database holds it, without running anything: the spec it recorded, the
    budget every controller has reached (the smallest count of finished trials), the held-out
    runs recorded. ``config`` is the robot's configuration (default: the shipped scenario of the
    robot the database names).

    Raises
    ------
    SweepError
        Not an ospnn tuning database, or one without trials.
    """
    import json

    from ospnn.core.config import load_config
    from ospnn.sim.sweep.database import open_readonly
    from ospnn.sim.sweep.errors import SweepError
    from ospnn.sim.tune.spec import tune_spec_from_dict

    db = Path(db)
    conn = open_readonly(db, f"tuning database {db}")
    try:
        try:
            meta = dict(conn.execute("SELECT key, value FROM tune_meta"))
            rows = conn.execute("SELECT robot, setting, controller, COUNT(*) FROM trials WHERE state != 'pending' "
                                "GROUP BY robot, setting, controller").fetchall()
        except Exception as exc:
            raise SweepError(f"tuning database {db}: not an ospnn tuning database ({exc})") from None
    finally:
        conn.close()
    if not rows:
        raise SweepError(f"tuning database {db}: no finished trials")
    robot, setting = rows[0][0], rows[0][1]
    data = json.loads(meta["spec"])
    spec = tune_spec_from_dict(data, f"the spec recorded in {db}")
    spec = spec.with_budget(min(n for *_, n in rows))
    if config is None:
        config = load_config(None if robot == "puma560" else robot)
    model = load_model(config=config)
    base = tuning_base(spec, config, setting, model)
    database = TuneDatabase(db, spec, resume=True)
    try:
        held = {}
        for c in spec.controllers:
            study = study_name(robot, setting, c)
            best = _best(_counted(database.trials(study), spec.budget)[0])
            held[c] = {} if best is None else {label: HeldOutRun(*v) for label, v in database.held_out(study, best.number).items()}
    finally:
        database.close()
    return _result(spec, base, robot, setting, held, db, 0, 0.0)
