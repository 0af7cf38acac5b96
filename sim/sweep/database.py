"""A sweep's SQLite file: one row per finished run, written by the client alone, one transaction each.

A file is checked read-only before anything is written to it (:func:`inspect_database`): another
program's database is refused as it was found, and ``--resume`` with another spec than the one
recorded (``sweep_meta.spec_digest`` and ``spec``) is refused naming what differs.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
from collections.abc import Mapping
from pathlib import Path

from ospnn.core.config import flatten
from ospnn.sim.learning import LEARNING_COLUMNS, learning_columns
from ospnn.sim.metrics import METRIC_COLUMNS, metric_columns
from ospnn.sim.sweep.errors import SweepError
from ospnn.sim.sweep.spec import SweepSpec
from ospnn.sim.sweep.worker import RunOutcome

FIXED_BEFORE = ("run_key", "controller")
"""The columns before the axes."""
FIXED_AFTER = ("status", "diverged", "detail", *METRIC_COLUMNS, "wall_s", "config_digest", *LEARNING_COLUMNS)
"""The columns after the axes. The learning columns came last (issue 20): a database written before
them gets them added, empty for its earlier rows, when it is opened to record more."""
DB_FORMAT = "ospnn-sweep-1"
"""``sweep_meta.format`` of an ospnn sweep database."""


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


_SQL_TYPES = {"real": "REAL", "integer": "INTEGER", "flag": "INTEGER", "text": "TEXT", "list": "TEXT"}


def _db_value(value):
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    if isinstance(value, bool):
        return int(value)
    return value


LOCK_TIMEOUT_S = 60.0
"""How long a database locked by another process is waited for (s)."""
RESUME_HINT = "rerun the same command with --resume to run the rest"
"""How ``ospnn sweep`` resumes (the studies resume by themselves and say so)."""


def spec_record(spec: SweepSpec) -> dict:
    """What a database records of the spec that made it (``sweep_meta.spec``, JSON): the parts
    :meth:`SweepSpec.digest` hashes, so that another spec is named by what differs."""
    axes = {a.key: list(a.values) for a in spec.grid}
    axes.update({a.key: {"distribution": a.distribution, "parameters": [a.a, a.b]} for a in spec.random})
    record = {"base": spec.base.to_dict(), "controllers": list(spec.controllers), "axes": axes,
              "draws": {"samples": spec.samples, "seed": spec.seed} if spec.random else None,
              "variants": {v.name: {"changes": v.changes, "controllers": list(v.controllers)} for v in spec.variants}}
    return json.loads(json.dumps(record))


def _shown(value, width: int = 60) -> str:
    text = json.dumps(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def spec_differences(stored: Mapping, current: Mapping) -> list[str]:
    """What differs between two :func:`spec_record` s, one phrase each ("there" is ``stored``)."""
    out = []
    base_there, base_here = flatten(stored.get("base", {})), flatten(current["base"])
    keys = [k for k in dict.fromkeys([*base_there, *base_here]) if base_there.get(k) != base_here.get(k)]
    for key in keys[:3]:
        out.append(f"base {key} = {_shown(base_there.get(key))} there, {_shown(base_here.get(key))} here")
    if len(keys) > 3:
        out.append(f"{len(keys) - 3} more base values")
    for part in ("controllers", "draws"):
        if stored.get(part) != current[part]:
            out.append(f"{part} {_shown(stored.get(part))} there, {_shown(current[part])} here")
    axes_there, axes_here = stored.get("axes", {}), current["axes"]
    for key in dict.fromkeys([*axes_there, *axes_here]):
        if axes_there.get(key) != axes_here.get(key):
            out.append(f"axis '{key}' {_shown(axes_there.get(key))} there, {_shown(axes_here.get(key))} here")
    variants_there, variants_here = stored.get("variants", {}), current["variants"]
    for name in dict.fromkeys([*variants_there, *variants_here]):
        if variants_there.get(name) != variants_here.get(name):
            out.append(f"variant '{name}' " + ("only there" if name not in variants_here else "only here"
                                               if name not in variants_there else "differs"))
    return out


def open_readonly(path: Path, label: str) -> sqlite3.Connection:
    """A read-only connection to an existing SQLite file that leaves it and its folder as they were.

    The header is read first (a file that is not SQLite is refused without SQLite opening it); a
    WAL-mode file without its ``-wal``/``-shm`` companions (closed cleanly: everything is in the
    file) is opened ``immutable``, since a read-only connection would create them beside it.

    Raises
    ------
    SweepError
        Not an SQLite file, or unreadable (``label`` names it in the message).
    """
    try:
        with open(path, "rb") as f:
            header = f.read(100)
    except OSError as exc:
        raise SweepError(f"{label}: not a usable SQLite database: {exc}") from None
    if len(header) < 100 or not header.startswith(b"SQLite format 3\x00"):
        raise SweepError(f"{label}: not a usable SQLite database: file is not a database")
    wal = header[18] == 2
    companions = any(os.path.lexists(f"{path}{s}") for s in ("-wal", "-shm"))
    mode = "immutable=1" if wal and not companions else "mode=ro"
    try:
        return sqlite3.connect(f"{Path(path).absolute().as_uri()}?{mode}", uri=True, timeout=LOCK_TIMEOUT_S)
    except sqlite3.Error as exc:
        raise SweepError(f"{label}: not a usable SQLite database: {exc}") from None


def _sqlite_failure(exc: sqlite3.Error, label: str) -> SweepError:
    text = str(exc)
    if "locked" in text or "busy" in text:
        return SweepError(f"{label}: the database is locked by another process (waited {LOCK_TIMEOUT_S:g} s; "
                          f"SQLite: {text})")
    return SweepError(f"{label}: not a usable SQLite database: {text}")


def _check_owner(conn: sqlite3.Connection, path: Path, spec: SweepSpec, resume: bool, same_spec: bool,
                 existed: bool) -> tuple[dict | None, int]:
    """Whose database ``conn`` is: (its ``sweep_meta``, rows) for an ospnn sweep database this
    spec may use, (None, 0) for one without tables; else :class:`SweepError` (nothing written)."""
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    if "runs" not in tables:
        if existed and tables:
            raise SweepError(f"--db {path}: an SQLite database of something else (tables {sorted(tables)})")
        return None, 0
    meta = dict(conn.execute("SELECT key, value FROM sweep_meta")) if "sweep_meta" in tables else {}
    if meta.get("format") != DB_FORMAT:
        raise SweepError(f"--db {path}: not an ospnn sweep database")
    axes = [[k, kind] for k, kind in spec.kinds.items()]
    stored = json.loads(meta["axes"])
    if stored != axes:
        raise SweepError(f"--db {path} holds a sweep over the axes "
                         f"{[k for k, _ in stored]}; this spec sweeps {list(spec.kinds)}: use another --db")
    rows = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    if rows and not resume:
        raise SweepError(f"--db {path} already holds {rows} runs: pass --resume to continue that "
                         "sweep, or choose another --db")
    if rows and same_spec and meta.get("spec_digest") != spec.digest():
        if "spec" in meta:
            differences = spec_differences(json.loads(meta["spec"]), spec_record(spec))
        else:  # written before the spec itself was recorded
            differences = [f"spec digest {meta.get('spec_digest')} there, {spec.digest()} here"]
        raise SweepError(f"--db {path} holds {rows} runs of another spec (sweep {meta.get('name')!r}): "
                         f"{'; '.join(differences) or 'the spec digests differ'}: resume with the spec that made "
                         "it, or choose another --db")
    return meta, rows


def inspect_database(path: str | Path, spec: SweepSpec, resume: bool, *, same_spec: bool = True) -> set[str]:
    """Check, read-only, that ``spec`` may record into ``path``; return the run keys already there.

    Nothing is written: a file that is not an ospnn sweep database (another program's SQLite
    file, or not SQLite at all) is refused exactly as it was found. A missing or empty file is a
    new database (no keys).

    Parameters
    ----------
    same_spec
        Refuse a database holding runs of another spec (the digest stored at creation differs:
        another base, axis values, draws, controllers or variants), naming what differs. The
        studies pass False: their databases keep the runs of every version of a study.

    Raises
    ------
    SweepError
        Not SQLite or not ospnn's; other axes; rows without ``resume``; rows of another spec;
        locked by another process for :data:`LOCK_TIMEOUT_S`.
    """
    path = Path(path)
    if not path.exists() or (path.is_file() and path.stat().st_size == 0):
        return set()
    if not path.is_file():
        raise SweepError(f"--db {path}: not a file")
    conn = open_readonly(path, f"--db {path}")
    try:
        meta, rows = _check_owner(conn, path, spec, resume, same_spec, existed=True)
        return {r[0] for r in conn.execute("SELECT run_key FROM runs")} if meta is not None else set()
    except sqlite3.Error as exc:
        raise _sqlite_failure(exc, f"--db {path}") from None
    finally:
        conn.close()


class SweepDatabase:
    """The sweep's SQLite file: table ``runs`` (one row per finished run) and ``sweep_meta``.

    WAL journal, one transaction per row, ``run_key`` UNIQUE (a repeated result is ignored):
    a killed writer leaves every committed row and no partial one (``synchronous=NORMAL`` in
    WAL mode is durable against process crashes; a power cut may lose the last rows).

    Opening checks the file read-only first (:func:`inspect_database`), so another program's
    file is never written, not even its journal mode; a new file is created only then. A row
    that cannot be written (a full disk, a read-only file) ends the sweep with one line: the
    rows already committed stay, and ``resume_hint`` says how to go on.
    """

    def __init__(self, path: Path, spec: SweepSpec, resume: bool, *, same_spec: bool = True,
                 resume_hint: str = RESUME_HINT):
        self.path = Path(path)
        self.kinds = spec.kinds
        self.resume_hint = resume_hint
        existed = self.path.exists() and self.path.stat().st_size > 0
        inspect_database(self.path, spec, resume, same_spec=same_spec)  # read-only: refused before any write
        label = f"--db {self.path}"
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.conn = sqlite3.connect(self.path, timeout=LOCK_TIMEOUT_S, isolation_level=None)
        except (sqlite3.Error, OSError) as exc:
            raise SweepError(f"{label}: not a usable SQLite database: {exc}") from None
        try:
            self.conn.execute("PRAGMA journal_mode=WAL")
            self.conn.execute("PRAGMA synchronous=NORMAL")
            axes = [[k, kind] for k, kind in self.kinds.items()]
            with self.transaction():  # checked again under the write lock: another sweep may have made it
                meta, rows = _check_owner(self.conn, self.path, spec, resume, same_spec, existed)
                record = [("name", spec.name), ("random_axes", json.dumps(list(spec.random_keys))),
                          ("spec_digest", spec.digest()), ("controllers", json.dumps(list(spec.controllers))),
                          ("spec", json.dumps(spec_record(spec)))]
                if meta is None:
                    columns = [f"{_quote('run_key')} TEXT NOT NULL UNIQUE", f"{_quote('controller')} TEXT NOT NULL",
                               *(f"{_quote(k)} {_SQL_TYPES[kind]}" for k, kind in self.kinds.items()),
                               f"{_quote('status')} TEXT NOT NULL", f"{_quote('diverged')} INTEGER",
                               f"{_quote('detail')} TEXT", *(f"{_quote(c)} REAL" for c in METRIC_COLUMNS),
                               f"{_quote('wall_s')} REAL", f"{_quote('config_digest')} TEXT",
                               *(f"{_quote(c)} REAL" for c in LEARNING_COLUMNS)]
                    self.conn.execute("CREATE TABLE sweep_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
                    self.conn.execute(f"CREATE TABLE runs ({', '.join(columns)})")
                    self.conn.executemany("INSERT INTO sweep_meta VALUES (?, ?)",
                                          [("format", DB_FORMAT), ("axes", json.dumps(axes)), *record])
                else:  # columns added since the database was made: appended, empty for its rows
                    present = {r[1] for r in self.conn.execute("PRAGMA table_info(runs)")}
                    for c in LEARNING_COLUMNS:
                        if c not in present:
                            self.conn.execute(f"ALTER TABLE runs ADD COLUMN {_quote(c)} REAL")
                if meta is not None and rows == 0 and same_spec and meta.get("spec_digest") != spec.digest():
                    # an empty database of another spec: it is this spec's now, and says so
                    self.conn.executemany("INSERT OR REPLACE INTO sweep_meta VALUES (?, ?)", record)
        except sqlite3.Error as exc:
            failure = self._failure(exc, "cannot set up the database")
            self.conn.close()
            raise failure from None
        except BaseException:
            self.conn.close()
            raise
        self.columns = (*FIXED_BEFORE, *self.kinds, *FIXED_AFTER)
        self._insert = (f"INSERT INTO runs ({', '.join(map(_quote, self.columns))}) VALUES "
                        f"({', '.join('?' * len(self.columns))}) ON CONFLICT(run_key) DO NOTHING")

    @contextlib.contextmanager
    def transaction(self):
        """One ``BEGIN IMMEDIATE`` transaction: committed when the block ends, rolled back on an error."""
        self.conn.execute("BEGIN IMMEDIATE")
        try:
            yield
            self.conn.execute("COMMIT")
        except BaseException:
            # SQLite may have rolled back already (a full disk does): nothing left to undo then
            with contextlib.suppress(sqlite3.Error):
                self.conn.execute("ROLLBACK")
            raise

    def _failure(self, exc: sqlite3.Error, doing: str) -> SweepError:
        """One line for a write that failed: the reason, the rows kept, how to go on."""
        text = str(exc)
        if "locked" in text or "busy" in text:
            return _sqlite_failure(exc, f"--db {self.path}")
        try:
            kept = f"the {self.count()} rows already recorded are kept"
        except sqlite3.Error:
            kept = "the rows already recorded are kept"
        reason = ("the disk is full" if "full" in text else "the database is read-only" if "readonly" in text
                  else "a write failed")
        return SweepError(f"--db {self.path}: {doing}: {reason} (SQLite: {text}); {kept}: "
                          f"{'free some space, then ' if 'full' in text else ''}{self.resume_hint}")

    def count(self) -> int:
        """Rows recorded."""
        return self.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]

    def done(self) -> set[str]:
        """Run keys already recorded."""
        return {r[0] for r in self.conn.execute("SELECT run_key FROM runs")}

    def write(self, outcome: RunOutcome, values: Mapping) -> bool:
        """Record one run in its own transaction; False when its key was already there.

        Raises
        ------
        SweepError
            The row cannot be written (a full disk, a read-only file, a lock held too long);
            the rows committed before stay.
        """
        row = {"run_key": outcome.run_key, "controller": outcome.controller, "status": outcome.status,
               "diverged": None if outcome.diverged is None else int(outcome.diverged), "detail": outcome.detail,
               **metric_columns(outcome),
               "wall_s": outcome.wall_s, "config_digest": outcome.config_digest,
               **learning_columns(outcome.learning)}
        row.update({k: _db_value(v) for k, v in values.items()})
        try:
            with self.transaction():
                cur = self.conn.execute(self._insert, [row[c] for c in self.columns])
        except sqlite3.Error as exc:
            raise self._failure(exc, "cannot record a run") from None
        return cur.rowcount == 1

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()


def read_sweep(db: str | Path):
    """The ``runs`` table as a pandas DataFrame, one row per run in the order they finished.

    Axis columns are named by their dotted keys; list-valued axes come back as lists.
    """
    import pandas as pd

    path = Path(db)
    if not path.is_file():
        raise SweepError(f"no sweep database at {path}")
    with contextlib.closing(sqlite3.connect(path)) as conn:
        frame = pd.read_sql("SELECT * FROM runs ORDER BY rowid", conn)
        meta = dict(conn.execute("SELECT key, value FROM sweep_meta"))
    for key, kind in json.loads(meta["axes"]):
        if kind == "list":
            frame[key] = frame[key].map(lambda v: None if v is None else json.loads(v))
        elif kind == "flag":
            frame[key] = frame[key].astype(bool)
    frame.attrs.update(name=meta["name"], axes=[k for k, _ in json.loads(meta["axes"])],
                       random_axes=json.loads(meta["random_axes"]), kinds=dict(json.loads(meta["axes"])))
    return frame
