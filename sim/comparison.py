"""The studies of the comparison: shipped sweep specs that put the paper's claims to a fair test.

Each study is a sweep spec in ``sim/specs/`` with a ``[study]`` table (title, question), run
on Dask by :func:`run_studies` (``ospnn study NAME``, and by the report), its rows in an SQLite
file per study. A rerun resumes: runs already recorded (the same resolved configuration and
controller) are not simulated again, so a warm report simulates nothing.

========================  =====================================================================
``payload``               (a) a point mass of 0-5 kg at the end effector, unknown to every model
``model-error``           (b) every model parameter off by 5, 10, 20, 30 % (1 std), 50 draws each
``matched-gains``         (c) PD + gravity with the NN's own feedback, and as PID + gravity
``ablation``              (d) the NN with learning off (F = G = 0), first layers frozen (G = 0)
``seeds``                 (e) 50 first-layer initialisations of the NN
``friction-input``        (f) z_f = [1, q, q̇] (the paper's fx(q, q̇)) against [1, q̇]
``realtime``              (g) §4.2 with every estimator, exact model, 10 % model error, 2 kg
``observer``              (g) the model observer with NN gains retuned for it, the same three
========================  =====================================================================

The sizes shipped are those of the report; ``size`` changes the draws of ``model-error`` and the
seeds of ``seeds`` and ``friction-input`` (:meth:`ospnn.sim.sweep.SweepSpec.resized`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ospnn.core import progress
from ospnn.core.config import Config, with_scenario
from ospnn.core.files import make_folder
from ospnn.core.results import Result, json_field, json_property
from ospnn.sim.metrics import AXES, STEADY_COLUMNS, WHOLE_COLUMNS
from ospnn.sim.sweep import (
    SPECS_DIR, SweepError, SweepSpec, SweepSpecError, dask_client, inspect_database, load_spec, open_readonly,
    plan_sweep, read_sweep, run_sweep,
)

STUDIES: tuple[str, ...] = ("payload", "model-error", "matched-gains", "ablation", "seeds", "friction-input",
                            "realtime", "observer")
"""The shipped studies, in the report's order."""



STUDY_RESUME_HINT = "run the same command again: a study resumes from its database"
"""How a study goes on after a row could not be written."""


class StudyError(SweepSpecError):
    """An unknown study name or a size that does not apply."""


@dataclass(frozen=True)
class GroupSummary(Result):
    """One group of a study (its swept values but the seeds, and a controller): how many runs
    completed, and the errors over the completed ones (mm; None without a completed run)."""

    group: Mapping[str, object] = json_field(flatten=True)
    """The group's value of each :attr:`StudyResult.group_keys`, then ``"controller"``."""
    runs: int
    completed: int
    diverged: int
    median_steady_mm_x: float | None
    """Median over the completed runs of the last period's maximum |error| along x (mm)."""
    max_steady_mm_x: float | None
    """Its maximum (mm)."""
    median_steady_mm_y: float | None
    max_steady_mm_y: float | None
    median_steady_mm_z: float | None
    max_steady_mm_z: float | None
    median_steady_mm: float | None
    """Median of the worst axis's last-period maximum |error| (mm): the study's figure of merit."""
    min_steady_mm: float | None
    max_steady_mm: float | None
    median_whole_mm: float | None
    """Median of the worst axis's maximum |error| over the whole run (mm)."""

    @property
    def controller(self) -> str:
        """The group's controller id."""
        return str(self.group["controller"])


@dataclass(frozen=True)
class StudyResult(Result):
    """One study's runs, as recorded."""

    name: str
    """The study (one of :data:`STUDIES`)."""
    title: str
    question: str
    db: Path
    """The SQLite file of its rows."""
    frame: object = json_field(skip=True)
    """:func:`ospnn.sim.sweep.read_sweep` of ``db``, restricted to this study's runs, in the spec's
    order (a pandas DataFrame; one row per run; errors in mm, the orientation in degrees)."""
    axes: tuple[str, ...] = json_field()
    """The swept keys in spec order (``variant`` first when the study has variants)."""
    runs: int = json_field()
    """Runs of the study."""
    completed: int = json_field()
    """Of those, the runs that completed (the others diverged or could not run)."""
    wall_s: float = json_field()
    """Wall-clock time of this study in this call (s): reading only when every run was recorded."""
    size: int | None = json_field()
    """The study's size (draws or seeds), None when it has none."""

    @property
    def group_keys(self) -> list[str]:
        """The swept keys that make a group (every axis but the seeds, which are replicates)."""
        return [a for a in self.axes if not a.endswith(".seed") and a in self.frame.columns]

    @json_property
    def summary(self) -> tuple[GroupSummary, ...]:
        """Per group (:attr:`group_keys`) and controller, in the spec's order (:class:`GroupSummary`)."""
        frame = self.frame
        groups = [*self.group_keys, "controller"]
        out = []
        for keys, rows in frame.groupby(groups, sort=False, dropna=False) if len(frame) else ():
            keys = keys if isinstance(keys, tuple) else (keys,)
            ok = rows[rows["status"] == "completed"]
            diverged = rows["diverged"].fillna(0).astype(bool).sum() if "diverged" in rows else 0
            per_axis = {}
            for a, column in zip(AXES, STEADY_COLUMNS):
                values = ok[column].to_numpy(dtype=float)
                per_axis[f"median_steady_mm_{a}"] = float(np.median(values)) if len(values) else None
                per_axis[f"max_steady_mm_{a}"] = float(values.max()) if len(values) else None
            worst = ok[list(STEADY_COLUMNS)].to_numpy(dtype=float).max(axis=1) if len(ok) else np.array([])
            whole = ok[list(WHOLE_COLUMNS)].to_numpy(dtype=float).max(axis=1) if len(ok) else np.array([])
            out.append(GroupSummary(
                group={k: _plain(v) for k, v in zip(groups, keys)}, runs=int(len(rows)), completed=int(len(ok)),
                diverged=int(diverged), **per_axis,
                median_steady_mm=float(np.median(worst)) if len(worst) else None,
                min_steady_mm=float(worst.min()) if len(worst) else None,
                max_steady_mm=float(worst.max()) if len(worst) else None,
                median_whole_mm=float(np.median(whole)) if len(whole) else None))
        return tuple(out)


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def study_spec(name: str, config: Config | None = None, size: int | None = None) -> SweepSpec:
    """The spec of study ``name`` over ``config`` (default: the defaults), resized to ``size``.

    The spec's own base (a scenario name or a ``[base]`` table) is laid over ``config``, so a
    study of the report runs on the report's robot and settings.

    Raises
    ------
    StudyError
        ``name`` is not a shipped study, or ``size`` is given for a study without a size.
    """
    if name not in STUDIES:
        raise StudyError(f"unknown study {name!r} (known: {', '.join(STUDIES)}, or claims)")
    spec = load_spec(name)
    config = config if config is not None else Config()
    raw = tomllib.loads((SPECS_DIR / f"{name}.toml").read_text(encoding="utf-8")).get("base")
    if isinstance(raw, str):
        base = with_scenario(config, raw)
    elif isinstance(raw, Mapping):
        base = config.updated(dict(raw), f"{spec.source} [base] over the configuration")
    else:
        base = config
    spec = dataclasses.replace(spec, base=base)
    if size is not None:
        if spec.size is None:
            raise StudyError(f"study {name} has no size to change (--size applies to model-error, seeds, "
                             "friction-input)")
        spec = spec.resized(size)
    return spec


def study_specs(config: Config, names: Sequence[str] = STUDIES, size: int | None = None) -> dict[str, SweepSpec]:
    """The specs of the named studies over ``config``, those that have a size resized to
    ``size`` (None: the shipped sizes): validated and bounded before anything is built.

    Raises
    ------
    StudyError
        An unknown study.
    SweepSizeError
        ``size`` (or a study's runs at it) above the limit of a sweep.
    """
    specs = {}
    for n in names:
        spec = study_spec(n, config)
        specs[n] = spec.resized(size) if size is not None and spec.size is not None else spec
    return specs


def run_studies(config: Config, out_dir: str | Path, names: Sequence[str] = STUDIES, *, size: int | None = None,
                workers: int | None = None, scheduler: str | None = None, client=None,
                show_progress: bool = True) -> dict[str, StudyResult]:
    """Run (or resume) the named studies over ``config``; one Dask cluster serves them all.

    Parameters
    ----------
    config
        The configuration the studies start from (each laid under the study's own base).
    out_dir
        Where ``<study>.sqlite`` files go (created).
    names
        Which studies, in order (default all of :data:`STUDIES`).
    size
        Draws or seeds of the studies that have a size (None: the shipped sizes); the others
        keep theirs.
    workers, scheduler, client
        As for :func:`ospnn.sim.sweep.run_sweep`: a new local cluster of ``workers`` processes
        (default one per core), an existing one by address, or a ``distributed.Client``.

    Returns
    -------
    dict
        Study name -> :class:`StudyResult`, in the order of ``names``.
    """
    specs = study_specs(config, names, size)
    plans = {n: plan_sweep(s) for n, s in specs.items()}
    out = make_folder(out_dir, f"the studies' folder {out_dir}")
    total = sum(len(p.runs) for p in plans.values())
    progress.report(f"studies {', '.join(names)}: {total} runs in all")
    results = {}
    with contextlib.ExitStack() as stack:
        shared = client

        def cluster():
            nonlocal shared
            if shared is None:
                shared = stack.enter_context(dask_client(workers, scheduler))
            return shared

        for name, plan in plans.items():
            db = out / f"{name}.sqlite"
            _set_aside_if_other(db, plan)
            start = time.perf_counter()
            keys = {r.run_key for r in plan.runs}
            # resume: only runs not yet recorded need the cluster
            done = _recorded(db, plan.spec) & keys
            if len(done) < len(keys):
                run_sweep(plan, db, client=cluster(), resume=True, show_progress=show_progress, same_spec=False,
                          resume_hint=STUDY_RESUME_HINT)
            recorded = read_sweep(db)
            # this study's runs only (not an older version's), in the spec's order (not completion order)
            position = {r.run_key: i for i, r in enumerate(plan.runs)}
            frame = recorded[recorded["run_key"].isin(keys)]
            frame = frame.iloc[np.argsort([position[k] for k in frame["run_key"]], kind="stable")].reset_index(drop=True)
            frame.attrs.update(recorded.attrs)
            spec = plan.spec
            results[name] = StudyResult(
                name=name, title=spec.study.get("title", name), question=spec.study.get("question", ""), db=db,
                frame=frame, axes=tuple(spec.axis_order), runs=len(plan.runs),
                completed=int((frame["status"] == "completed").sum()), wall_s=time.perf_counter() - start,
                size=spec.size)
            progress.report(f"study {name}: {results[name].completed} of {len(plan.runs)} runs completed "
                            f"({len(done)} already recorded) in {results[name].wall_s:.1f} s")
    return results


def _recorded(db: Path, spec: SweepSpec) -> set[str]:
    """Run keys already in ``db`` (none when it does not exist yet), read without writing."""
    if not db.is_file():
        return set()
    return inspect_database(db, spec, resume=True, same_spec=False)


def _set_aside_if_other(db: Path, plan) -> None:
    """A study database over other axes (the study's spec changed since) is renamed aside
    (``<name>.sqlite.<n>.old``), never overwritten: its rows stay readable."""
    import json
    import sqlite3

    if not db.is_file():
        return
    axes = [[k, kind] for k, kind in plan.spec.kinds.items()]
    try:
        with contextlib.closing(open_readonly(db, str(db))) as conn:
            stored = json.loads(dict(conn.execute("SELECT key, value FROM sweep_meta"))["axes"])
    except (sqlite3.DatabaseError, SweepError, KeyError, ValueError):
        stored = None
    if stored == axes:
        return
    for n in range(1, 1000):
        aside = db.with_name(f"{db.name}.{n}.old")
        if not aside.exists():
            for suffix in ("-wal", "-shm"):
                side = db.with_name(db.name + suffix)
                if side.exists():
                    side.rename(aside.with_name(aside.name + suffix))
            db.rename(aside)
            progress.report(f"{db}: a database of another version of the study, renamed to {aside.name}")
            return


# ----------------------------------------------------------------------------- a study's figures of merit


def steady(rows, axis: str | None = None) -> np.ndarray:
    """Last-period maximum error (mm) of completed rows: per axis (N, 3), or one axis (N,)."""
    ok = rows[rows["status"] == "completed"]
    if axis is not None:
        return ok[STEADY_COLUMNS[AXES.index(axis)]].to_numpy(dtype=float)
    return ok[list(STEADY_COLUMNS)].to_numpy(dtype=float)


def select(frame, **where):
    """Rows of ``frame`` where every column equals its value (keys with dots given with
    underscores are not supported: pass a dict through ``**{"plant.payload.mass": 2.0}``)."""
    mask = np.ones(len(frame), dtype=bool)
    for key, value in where.items():
        column = frame[key]
        if isinstance(value, float):
            mask &= np.isclose(column.to_numpy(dtype=float), value)
        else:
            mask &= (column == value).to_numpy()
    return frame[mask]


def median_steady(rows) -> dict[str, float] | None:
    """Median over completed rows of each axis's last-period maximum error (mm); None without any."""
    values = steady(rows)
    if not len(values):
        return None
    return {a: float(v) for a, v in zip(AXES, np.median(values, axis=0))}
