"""Benchmark results in an embedded SQLite database: one transaction per episode, resumable.

Why SQLite: a bench run can be killed at any moment (SIGKILL, power, CI timeout). Each finished
episode is committed in its own transaction together with its run's progress, so after a restart the
database holds every episode that finished, exactly once, and nothing half-written; the runner then
only asks for the seeds that are missing. Only the parent process writes; workers return results.

One bench at a time: a bench holds an exclusive lock on its database file (``flock``) from opening to
closing, and a second bench on the same ``--db`` exits with code 2 ("in use by another bench") before any
work, so no seed is ever run twice and none is lost. The lock dies with its process, SIGKILL included.

A database remembers what it is for (the ``meta`` table: schema version, workcell version, scenario
name and a digest of the scenario file). Opening it for anything else, or opening a file that is not
a healthy SQLite database, raises :class:`~workcell.core.errors.InputError` and leaves the file untouched.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import sqlite3
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workcell.core.errors import InputError
from workcell.core.output import dumps

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1
_SQLITE_MAGIC = b"SQLite format 3\x00"

_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE runs (
    run_id      INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at  REAL NOT NULL,       -- Unix time, s
    backend     TEXT NOT NULL,
    workers     INTEGER NOT NULL,
    episodes    INTEGER NOT NULL DEFAULT 0,   -- episodes this run committed
    elapsed_s   REAL NOT NULL DEFAULT 0.0     -- wall time from start to its last commit
);
CREATE TABLE episodes (
    seed        INTEGER PRIMARY KEY,
    run_id      INTEGER NOT NULL REFERENCES runs(run_id),
    finished_at REAL NOT NULL,
    wall_time_s REAL,
    sim_time_s  REAL,
    document    TEXT NOT NULL        -- the episode's JSON, as `workcell run` writes it
);
"""


@dataclass(frozen=True)
class DbIdentity:
    """What a results database belongs to; a mismatch on any field refuses the database."""

    scenario: str
    """The scenario's name (``apple``) or the resolved path of its TOML file."""
    scenario_digest: str
    """SHA-256 of the scenario file's bytes: an edited scenario is a different benchmark."""
    workcell_version: str
    """``workcell.__version__``: results of another version are not mixed in."""

    def as_meta(self) -> dict[str, str]:
        return {
            "schema_version": str(SCHEMA_VERSION),
            "scenario": self.scenario,
            "scenario_digest": self.scenario_digest,
            "workcell_version": self.workcell_version,
        }


@dataclass(frozen=True)
class RunStats:
    """One bench invocation as recorded: how many episodes it committed in how much wall time."""

    run_id: int
    backend: str
    workers: int
    episodes: int
    elapsed_s: float


class ResultsDb:
    """An open results database. Use :func:`open_results_db`; close with :meth:`close` or ``with``."""

    def __init__(self, path: str, connection: sqlite3.Connection, lock_fd: int | None = None) -> None:
        self.path = path
        self._db = connection
        self._lock_fd = lock_fd
        self._run_id: int | None = None
        self._run_started_monotonic = 0.0

    # --- context manager ---------------------------------------------------------------------
    def __enter__(self) -> ResultsDb:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._db.close()
        if self._lock_fd is not None:  # after SQLite's own file handles are closed (POSIX lock semantics)
            os.close(self._lock_fd)
            self._lock_fd = None

    # --- runs ----------------------------------------------------------------------------------
    def start_run(self, backend: str, workers: int) -> int:
        """Record the start of one bench invocation; episodes committed after this belong to it."""
        with _transaction(self._db):
            cursor = self._db.execute(
                "INSERT INTO runs (started_at, backend, workers) VALUES (?, ?, ?)",
                (time.time(), backend, int(workers)),
            )
        self._run_id = int(cursor.lastrowid)
        self._run_started_monotonic = time.monotonic()
        return self._run_id

    def runs(self) -> list[RunStats]:
        rows = self._db.execute(
            "SELECT run_id, backend, workers, episodes, elapsed_s FROM runs ORDER BY run_id"
        ).fetchall()
        return [RunStats(int(r[0]), str(r[1]), int(r[2]), int(r[3]), float(r[4])) for r in rows]

    # --- episodes ------------------------------------------------------------------------------
    def done_seeds(self) -> set[int]:
        return {int(row[0]) for row in self._db.execute("SELECT seed FROM episodes")}

    def missing_seeds(self, seeds: Iterable[int]) -> list[int]:
        """The seeds of ``seeds`` not yet in the database, in the given order."""
        done = self.done_seeds()
        return [s for s in seeds if s not in done]

    def add_episode(self, episode: Mapping[str, Any]) -> None:
        """Commit one finished episode and its run's progress in a single transaction.

        A seed that is already stored is an error (``sqlite3.IntegrityError``): the runner never asks
        for a seed twice, so a duplicate means a bug, and silently replacing results would hide it.
        """
        if self._run_id is None:
            raise RuntimeError("start_run() before add_episode()")
        seed = int(episode["seed"])
        elapsed_s = time.monotonic() - self._run_started_monotonic
        with _transaction(self._db):  # one transaction: the episode row and the run's counters, or neither
            self._db.execute(
                "INSERT INTO episodes (seed, run_id, finished_at, wall_time_s, sim_time_s, document)"
                " VALUES (?, ?, ?, ?, ?, ?)",
                (
                    seed,
                    self._run_id,
                    time.time(),
                    _float_or_none(episode.get("wall_time_s")),
                    _float_or_none(episode.get("sim_time_s")),
                    dumps(episode),
                ),
            )
            self._db.execute(
                "UPDATE runs SET episodes = episodes + 1, elapsed_s = ? WHERE run_id = ?",
                (elapsed_s, self._run_id),
            )

    def episodes(self, seeds: Iterable[int] | None = None) -> list[dict[str, Any]]:
        """Stored episode documents, ordered by seed; only ``seeds`` when given."""
        rows = self._db.execute("SELECT seed, document FROM episodes ORDER BY seed").fetchall()
        wanted = None if seeds is None else set(seeds)
        return [_upgraded(json.loads(doc)) for seed, doc in rows if wanted is None or seed in wanted]

    def episode_runs(self) -> dict[int, int]:
        """seed -> run_id of the invocation that produced it (for checking that resumes repeat nothing)."""
        return {int(s): int(r) for s, r in self._db.execute("SELECT seed, run_id FROM episodes")}


RENAMED_FIELDS = {"stage_time_s": "stage_wall_time_s"}
"""Episode fields renamed since a database may have stored them (old name -> new): the per-stage wall time
was ``stage_time_s`` beside the fruit's ``stage_sim_time_s``. The stored text is left as it was."""


def _upgraded(document: dict[str, Any]) -> dict[str, Any]:
    """A stored episode document in today's field names (see :data:`RENAMED_FIELDS`)."""
    for old, new in RENAMED_FIELDS.items():
        if old in document and new not in document:
            document[new] = document.pop(old)
    return document


def _float_or_none(value: Any) -> float | None:
    return None if value is None else float(value)


def _refuse(path: str, field: str | None, problem: str) -> InputError:
    return InputError(path, field, f"{problem}; the file was left untouched (use another --db path)")


def open_results_db(path: str | Path, identity: DbIdentity) -> ResultsDb:
    """Open (or create) the results database at ``path`` for ``identity``.

    A new file gets the schema and the identity. An existing file must be a healthy SQLite database
    with this schema and the same identity; otherwise :class:`InputError` names the file and the
    mismatching field, and the file is not modified.
    """
    path = str(path)
    if path == ":memory:":  # no --db: the same bookkeeping, nothing kept
        db = _connect(path)
        with _transaction(db):
            _create(db, identity)
        return ResultsDb(path, db)
    file = Path(path)
    if file.is_dir():
        raise InputError("--db", None, f"{path} is a directory, not a database file")
    if file.exists() and not os.access(path, os.W_OK):
        raise InputError(path, None, "the database file is not writable")
    file.parent.mkdir(parents=True, exist_ok=True)
    lock_fd = _lock(path)  # before looking at the file: two benches started together must not both create it
    try:
        if file.stat().st_size > 0:
            return _open_existing(path, identity, lock_fd)
        db = _connect(path)
        with _transaction(db):  # schema and identity together: a killed creation leaves no half-schema
            _create(db, identity)
    except BaseException:
        os.close(lock_fd)
        raise
    log.info("created results database %s", path)
    return ResultsDb(path, db, lock_fd)


def _lock(path: str) -> int:
    """An exclusive, non-blocking ``flock`` on the database file (created empty if missing: an empty
    file is a new database). Held by another bench: :class:`InputError`, nothing touched."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = _lock_holder(fd)
        os.close(fd)
        raise InputError(path, None, f"in use by another bench{holder}; wait for it or use another --db path") \
            from None
    return fd


def _lock_holder(fd: int) -> str:
    """`` (pid N)`` of the process holding the flock on ``fd``'s file, where /proc/locks tells."""
    st = os.fstat(fd)
    inode = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        with open("/proc/locks", encoding="ascii") as handle:
            for line in handle:
                parts = line.split()
                if "FLOCK" in parts and parts[-3] == inode:
                    return f" (pid {parts[-4]})"
    except OSError:
        pass
    return ""


def _create(db: sqlite3.Connection, identity: DbIdentity) -> None:
    for statement in _SCHEMA.split(";"):
        if statement.strip():
            db.execute(statement)
    db.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", identity.as_meta().items())


def _connect(path: str) -> sqlite3.Connection:
    # Autocommit mode, with explicit transactions below: Python's implicit transactions leave DDL
    # outside them. FULL sync: a committed episode survives a kill of the process and of the machine.
    db = sqlite3.connect(path, isolation_level=None)
    _configure(db)
    return db


def _configure(db: sqlite3.Connection) -> None:
    db.execute("PRAGMA synchronous = FULL")
    db.execute("PRAGMA foreign_keys = ON")


@contextmanager
def _transaction(db: sqlite3.Connection) -> Iterator[None]:
    """BEGIN IMMEDIATE ... COMMIT, or ROLLBACK on any exception."""
    db.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        db.execute("ROLLBACK")
        raise
    db.execute("COMMIT")


def _open_existing(path: str, identity: DbIdentity, lock_fd: int) -> ResultsDb:
    if os.pread(lock_fd, len(_SQLITE_MAGIC), 0) != _SQLITE_MAGIC:  # read through the lock's handle: no close
        raise _refuse(path, None, "not a SQLite results database")
    # A read-write connection, used only to read until the file is known to be ours: SQLite itself
    # rolls back a hot journal left by a process killed mid-commit, restoring the last committed state.
    db = sqlite3.connect(path, isolation_level=None)
    try:
        _configure(db)
        status = db.execute("PRAGMA quick_check").fetchone()
        if status is None or status[0] != "ok":
            raise _refuse(path, None, f"the database is corrupt ({status[0] if status else 'no answer'})")
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not tables:  # an empty database (a creation killed before its first commit): nobody's data
            with _transaction(db):
                _create(db, identity)
            return ResultsDb(path, db, lock_fd)
        if not {"meta", "runs", "episodes"} <= tables:
            raise _refuse(path, None, "a SQLite file, but not a workcell results database")
        meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
        for key, expected in identity.as_meta().items():
            found = meta.get(key)
            if found != expected:
                raise _refuse(path, key, f"the database is for {found!r}, this run is for {expected!r}")
    except sqlite3.DatabaseError as exc:
        db.close()
        raise _refuse(path, None, f"the database is unreadable or corrupt ({exc})") from None
    except BaseException:
        db.close()
        raise
    return ResultsDb(path, db, lock_fd)
