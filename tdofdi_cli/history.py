"""The history of a fleet's logs: every reported log's condition figures per joint, in SQLite.

``detect --history FILE`` appends one entry per log it reports (:func:`record`), before the
report is written: a run killed mid-batch leaves every log whose report was printed. Each log
is one transaction; the database is in WAL mode with a busy timeout, so two runs at once both
land and a reader never blocks a writer. ``tdofdi trend`` reads it (:func:`series`).

Schema (version :data:`SCHEMA_VERSION`, in table ``meta``)::

    meta(key TEXT PRIMARY KEY, value TEXT)            -- schema_version
    logs(id INTEGER PRIMARY KEY,
         digest TEXT,      -- SHA-256 of the log's time, position and torque values
         thresholds TEXT,  -- SHA-256 of the thresholds file's content (model, observer, bounds)
         cell TEXT,        -- the robot or cell (setting ``cell``)
         path TEXT,        -- the log as the user named it
         time REAL,        -- s since the epoch: the log's first sample when its time is
                           -- absolute, else when it was recorded here (time_source)
         time_source TEXT, -- "log" or "recorded"
         start_time REAL, duration REAL, samples INTEGER,
         status TEXT,      -- the report's: healthy, fault
         model TEXT, observer TEXT,
         recorded REAL,    -- when detect wrote it, s since the epoch
         UNIQUE(digest, thresholds, cell))
    joints(log INTEGER REFERENCES logs(id) ON DELETE CASCADE, joint TEXT,
           status TEXT,                       -- ok, alarm, fault
           peak_over_bound REAL,              -- the largest |statistic| / bound
           peaks TEXT,                        -- JSON: the same per channel
           error_rms REAL, error_p95 REAL, error_p99 REAL,   -- N m, over the motion
           friction_coulomb REAL, friction_viscous REAL,     -- N m, N m s/rad
           travel REAL, moving_seconds REAL,                 -- rad, s
           PRIMARY KEY (log, joint))

The same log given twice (the same digest, thresholds and cell) is one entry: the later run
replaces it. A history built with other thresholds is told apart by ``thresholds``.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import time as _time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from tdofdi_cli.condition import LogCondition
from tdofdi_cli.errors import BadOptions
from tdofdi_cli.wallclock import is_absolute

SCHEMA_VERSION = 1
# How long a writer waits for another run's transaction, s.
BUSY_SECONDS = 60.0
# The figures of a joint that a history keeps and a trend follows (columns of ``joints``).
FIGURES = (
    "peak_over_bound",
    "error_rms",
    "error_p95",
    "error_p99",
    "friction_coulomb",
    "friction_viscous",
    "travel",
    "moving_seconds",
)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS logs (
    id INTEGER PRIMARY KEY,
    digest TEXT NOT NULL,
    thresholds TEXT NOT NULL,
    cell TEXT NOT NULL,
    path TEXT NOT NULL,
    time REAL NOT NULL,
    time_source TEXT NOT NULL,
    start_time REAL,
    duration REAL,
    samples INTEGER,
    status TEXT NOT NULL,
    model TEXT,
    observer TEXT,
    recorded REAL NOT NULL,
    UNIQUE (digest, thresholds, cell)
);
CREATE TABLE IF NOT EXISTS joints (
    log INTEGER NOT NULL REFERENCES logs(id) ON DELETE CASCADE,
    joint TEXT NOT NULL,
    status TEXT NOT NULL,
    peak_over_bound REAL,
    peaks TEXT,
    error_rms REAL,
    error_p95 REAL,
    error_p99 REAL,
    friction_coulomb REAL,
    friction_viscous REAL,
    travel REAL,
    moving_seconds REAL,
    PRIMARY KEY (log, joint)
);
CREATE INDEX IF NOT EXISTS logs_by_cell ON logs (cell, thresholds, time);
"""


def thresholds_digest(th: Any) -> str:
    """The SHA-256 of a thresholds object's content (canonical JSON of ``to_dict``)."""
    text = json.dumps(th.to_dict(), sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


@contextmanager
def connect(path: str, create: bool = True) -> Iterator[sqlite3.Connection]:
    """The history database at ``path`` (created with ``create``), schema checked."""
    from tdofdi_cli.files import check_file

    if not create and not os.path.lexists(path):
        raise BadOptions(f"no history {path}: run tdofdi detect --history {path} first")
    if os.path.lexists(path):
        check_file(path, "history", BadOptions)  # a FIFO, a device: no database
    try:
        db = sqlite3.connect(path, timeout=BUSY_SECONDS, isolation_level=None)
    except sqlite3.Error as err:
        raise BadOptions(f"history {path}: {err}") from None
    try:
        try:
            row = _set_up(db, create)
        except sqlite3.DatabaseError as err:
            raise BadOptions(f"history {path} is not a tdofdi history: {err}") from None
        if row is None or row[0] != str(SCHEMA_VERSION):
            found = "none" if row is None else row[0]
            raise BadOptions(
                f"history {path} has schema version {found}; this tdofdi reads {SCHEMA_VERSION}"
            )
        yield db
    finally:
        db.close()


def _set_up(db: sqlite3.Connection, create: bool) -> Any:
    """WAL mode, the schema (with ``create``) and the schema version row. Switching to WAL
    while another run creates the database fails at once with "database is locked" (the
    busy timeout does not cover it): tried again until :data:`BUSY_SECONDS` have passed."""
    deadline = _time.monotonic() + BUSY_SECONDS
    while True:
        try:
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA foreign_keys=ON")
            if create:
                db.executescript(
                    f"BEGIN IMMEDIATE;{_SCHEMA}INSERT OR IGNORE INTO meta VALUES "
                    f"('schema_version', '{SCHEMA_VERSION}');COMMIT;"
                )
            return db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        except sqlite3.OperationalError as err:
            busy = "locked" in str(err) or "busy" in str(err)
            if not busy or _time.monotonic() > deadline:
                raise
            if db.in_transaction:
                db.execute("ROLLBACK")
            _time.sleep(0.02)


def record(db: sqlite3.Connection, report: dict[str, Any], thresholds: str, cell: str) -> bool:
    """Add one log's report (with its ``condition``) to the history, in one transaction;
    False (nothing written) for a report without figures (an error)."""
    figures = report.get("condition")
    if report.get("status") == "error" or not figures:
        return False
    condition = LogCondition.from_dict(figures)
    start = report.get("start_time")
    now = _time.time()
    absolute = is_absolute(start)
    t = float(start) if absolute and start is not None else now
    joints = {j["joint"]: j for j in report.get("joints", [])}
    db.execute("BEGIN IMMEDIATE")
    try:
        db.execute(
            "DELETE FROM logs WHERE digest = ? AND thresholds = ? AND cell = ?",
            (condition.digest, thresholds, cell),
        )
        cur = db.execute(
            "INSERT INTO logs (digest, thresholds, cell, path, time, time_source, start_time,"
            " duration, samples, status, model, observer, recorded)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                condition.digest,
                thresholds,
                cell,
                str(report["log"]),
                t,
                "log" if absolute else "recorded",
                start,
                report.get("duration"),
                report.get("samples"),
                report["status"],
                condition.model,
                condition.observer,
                now,
            ),
        )
        log_id = cur.lastrowid
        for jc in condition.joints:
            j = joints.get(jc.joint, {})
            db.execute(
                "INSERT INTO joints VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    log_id,
                    jc.joint,
                    j.get("status", "ok"),
                    j.get("peak_over_threshold"),
                    json.dumps(j.get("peaks", {})),
                    jc.error_rms,
                    jc.error_p95,
                    jc.error_p99,
                    jc.friction_coulomb,
                    jc.friction_viscous,
                    jc.travel,
                    jc.moving_seconds,
                ),
            )
        db.execute("COMMIT")
    except BaseException:
        db.execute("ROLLBACK")
        raise
    return True


@dataclass(frozen=True)
class Point:
    """One log's value of one figure: when (s since the epoch) and how much."""

    time: float
    value: float


@dataclass(frozen=True)
class Series:
    """A figure of one joint of one cell, over the logs of one thresholds file, in time order."""

    cell: str
    thresholds: str
    joint: str
    figure: str
    points: tuple[Point, ...]


def series(
    db: sqlite3.Connection,
    figures: tuple[str, ...],
    cell: str | None = None,
    joint: str | None = None,
    since: float | None = None,
) -> list[Series]:
    """Every (cell, thresholds, joint, figure) series of the history with its finite values,
    in time order (a series with none is left out); optionally one cell, one joint, logs
    from ``since`` (s since the epoch)."""
    where: list[str] = []
    args: list[str | float] = []
    for column, value in (("l.cell", cell), ("j.joint", joint)):
        if value is not None:
            where.append(f"{column} = ?")
            args.append(value)
    if since is not None:
        where.append("l.time >= ?")
        args.append(since)
    clause = (" WHERE " + " AND ".join(where)) if where else ""
    cols = ", ".join(f"j.{f}" for f in figures)
    rows = db.execute(
        f"SELECT l.cell, l.thresholds, j.joint, l.time, {cols} FROM logs l"
        f" JOIN joints j ON j.log = l.id{clause}"
        " ORDER BY l.cell, l.thresholds, l.time, l.id, j.rowid",
        args,
    ).fetchall()
    joint_order: dict[tuple[str, str], list[str]] = {}
    gathered: dict[tuple[str, str, str, str], list[Point]] = {}
    for row in rows:
        c, th, jn, t = row[:4]
        order = joint_order.setdefault((c, th), [])
        if jn not in order:
            order.append(jn)
        for f, value in zip(figures, row[4:]):
            if value is not None and value == value:
                gathered.setdefault((c, th, jn, f), []).append(Point(float(t), float(value)))
    out = []
    for (c, th), names in joint_order.items():
        for jn in names:
            for f in figures:
                found = tuple(gathered.get((c, th, jn, f), []))
                if found:  # a figure no log gave (a joint that never moved both ways): none
                    out.append(Series(c, th, jn, f, found))
    return out
