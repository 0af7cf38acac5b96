"""A tuning's SQLite file: one row per trial and per held-out run, written by the client alone,
one transaction each, readable with pandas (:func:`read_trials`).

A trial's row is written ``pending`` with its parameters before it runs and becomes
``complete`` (its objective) or ``fail`` (its reason) when its runs are in, so a killed client
loses only the runs in flight: ``--resume`` runs the pending trials with the parameters they
were asked with, and the sampler's next batch sees the same history it would have seen. An
existing file is checked read-only first (another program's database is refused unchanged);
the spec it was made with (all but the budget) must be the one resumed.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

from ospnn.core.files import make_folder
from ospnn.sim.sweep.database import LOCK_TIMEOUT_S, open_readonly
from ospnn.sim.sweep.errors import SweepError
from ospnn.sim.tune.spec import TuneSpec, TuneSpecError

DB_FORMAT = "ospnn-tune-1"
"""``tune_meta.format`` of an ospnn tuning database."""
STATES = ("pending", "complete", "fail")
"""A trial's state: asked and not yet finished; finished with its objective; failed (a run diverged,
left the joint limits or could not run: ``reason`` says which)."""

_SCHEMA = (
    "CREATE TABLE IF NOT EXISTS tune_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
    "CREATE TABLE IF NOT EXISTS trials (study TEXT NOT NULL, number INTEGER NOT NULL, robot TEXT NOT NULL, "
    "setting TEXT NOT NULL, controller TEXT NOT NULL, state TEXT NOT NULL, params TEXT NOT NULL, "
    "value_mm REAL, reason TEXT NOT NULL DEFAULT '', cases TEXT, wall_s REAL, sampler_seed INTEGER NOT NULL, "
    "PRIMARY KEY (study, number))",
    "CREATE TABLE IF NOT EXISTS held_out (study TEXT NOT NULL, label TEXT NOT NULL, trial INTEGER NOT NULL, "
    "status TEXT NOT NULL, value_mm REAL, detail TEXT NOT NULL, PRIMARY KEY (study, label, trial))",
)


@dataclass(frozen=True)
class TrialRow:
    """One trial as recorded."""

    number: int
    state: str
    params: Mapping[str, float]
    value_mm: float | None
    reason: str
    cases: Mapping[str, float | None]
    wall_s: float | None
    sampler_seed: int


def study_name(robot: str, setting: str, controller: str) -> str:
    """The key of one controller's search on one robot and setting: ``puma560/ideal/nn``."""
    return f"{robot}/{setting}/{controller}"


class TuneDatabase:
    """The client's connection to a tuning database (see the module docstring)."""

    def __init__(self, path: str | Path, spec: TuneSpec, *, resume: bool):
        self.path = Path(path)
        self._check(spec, resume)
        make_folder(self.path.parent, f"the tuning database's folder {self.path.parent}")
        try:
            self.conn = sqlite3.connect(self.path, timeout=LOCK_TIMEOUT_S)
            with self.conn:
                for statement in _SCHEMA:
                    self.conn.execute(statement)
                self.conn.execute("INSERT OR IGNORE INTO tune_meta VALUES ('format', ?)", (DB_FORMAT,))
                self.conn.execute("INSERT OR IGNORE INTO tune_meta VALUES ('spec_digest', ?)", (spec.digest(),))
                self.conn.execute("INSERT OR IGNORE INTO tune_meta VALUES ('spec', ?)", (json.dumps(spec.data),))
        except sqlite3.Error as exc:
            raise SweepError(f"--db {self.path}: cannot write the tuning database: {exc}") from None

    def _check(self, spec: TuneSpec, resume: bool) -> None:
        if not self.path.exists() or (self.path.is_file() and self.path.stat().st_size == 0):
            return
        if not self.path.is_file():
            raise SweepError(f"--db {self.path}: not a file")
        conn = open_readonly(self.path, f"--db {self.path}")
        try:
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not tables:
                return
            if "tune_meta" not in tables:
                raise SweepError(f"--db {self.path}: not an ospnn tuning database (tables: {', '.join(sorted(tables))})")
            meta = dict(conn.execute("SELECT key, value FROM tune_meta"))
            if meta.get("format") != DB_FORMAT:
                raise SweepError(f"--db {self.path}: a tuning database of format {meta.get('format')!r}, "
                                 f"not {DB_FORMAT!r}: give another --db")
            if meta.get("spec_digest") != spec.digest():
                there = json.loads(meta.get("spec", "{}"))
                differ = sorted(k for k in {*there, *spec.data} if k != "budget" and there.get(k) != spec.data.get(k))
                raise TuneSpecError(f"--db {self.path} holds the trials of another tuning spec (differs in "
                                    f"{', '.join(differ) or 'its tables'}): give another --db")
            trials = conn.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
            if trials and not resume:
                raise SweepError(f"--db {self.path} already holds {trials} trials: rerun with --resume to go on "
                                 "(the budget counts them), or give another --db")
        except sqlite3.Error as exc:
            raise SweepError(f"--db {self.path}: not a usable SQLite database: {exc}") from None
        finally:
            conn.close()

    def trials(self, study: str) -> list[TrialRow]:
        """The study's trials in order of their numbers."""
        rows = self.conn.execute("SELECT number, state, params, value_mm, reason, cases, wall_s, sampler_seed "
                                 "FROM trials WHERE study = ? ORDER BY number", (study,)).fetchall()
        return [TrialRow(n, s, json.loads(p), v, r, json.loads(c) if c else {}, w, seed)
                for n, s, p, v, r, c, w, seed in rows]

    def add_pending(self, study: str, robot: str, setting: str, controller: str,
                    trials: list[tuple[int, Mapping[str, float]]], sampler_seed: int) -> None:
        """Record a batch of asked trials, all or none."""
        with self._writing():
            self.conn.executemany(
                "INSERT INTO trials (study, number, robot, setting, controller, state, params, sampler_seed) "
                "VALUES (?, ?, ?, ?, ?, 'pending', ?, ?)",
                [(study, n, robot, setting, controller, json.dumps(dict(p)), sampler_seed) for n, p in trials])

    def finish(self, study: str, number: int, value_mm: float | None, reason: str,
               cases: Mapping[str, float | None], wall_s: float) -> None:
        """A pending trial's result: ``complete`` with its value, or ``fail`` with its reason."""
        state = "fail" if value_mm is None else "complete"
        with self._writing():
            updated = self.conn.execute(
                "UPDATE trials SET state = ?, value_mm = ?, reason = ?, cases = ?, wall_s = ? "
                "WHERE study = ? AND number = ? AND state = 'pending'",
                (state, value_mm, reason, json.dumps(dict(cases)), wall_s, study, number)).rowcount
        if updated != 1:
            raise SweepError(f"--db {self.path}: trial {number} of {study} is not pending (recorded twice?)")

    def held_out(self, study: str, trial: int) -> dict[str, tuple[str, float | None, str]]:
        """The held-out runs recorded for ``trial``: label -> (status, mm, detail)."""
        rows = self.conn.execute("SELECT label, status, value_mm, detail FROM held_out WHERE study = ? AND trial = ?",
                                 (study, trial)).fetchall()
        return {label: (status, value, detail) for label, status, value, detail in rows}

    def add_held_out(self, study: str, trial: int, label: str, status: str, value_mm: float | None,
                     detail: str) -> None:
        with self._writing():
            self.conn.execute("INSERT OR IGNORE INTO held_out VALUES (?, ?, ?, ?, ?, ?)",
                              (study, label, trial, status, value_mm, detail))

    @contextlib.contextmanager
    def _writing(self) -> Iterator[None]:
        try:
            with self.conn:
                yield
        except sqlite3.Error as exc:
            raise SweepError(f"--db {self.path}: cannot record a trial ({exc}); the trials recorded before "
                             "it are kept: rerun with --resume") from None

    def close(self) -> None:
        self.conn.close()


def read_trials(db: str | Path):
    """The trials of a tuning database as a pandas DataFrame (one row per trial; ``params`` and
    ``cases`` decoded into dicts), read-only."""
    import pandas as pd

    conn = open_readonly(Path(db), f"tuning database {db}")
    try:
        frame = pd.read_sql("SELECT * FROM trials ORDER BY study, number", conn)
    finally:
        conn.close()
    frame["params"] = frame["params"].map(json.loads)
    frame["cases"] = frame["cases"].map(lambda c: json.loads(c) if c else {})
    return frame
