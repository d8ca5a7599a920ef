"""A long log read once for its time base, then handed out block by block.

:func:`read_log` with ``stream=True`` (detection and residuals, :mod:`tdofdi_cli.blocks`)
reads a CSV file of :data:`csvlog.CHUNKED_BYTES` or more this way (an MCAP file or a bag:
:mod:`.topicstream`, the same steps):

1. **Time base** (:func:`plan_csv`): the file is parsed chunk after chunk; each chunk's
   implausible fields are marked (:class:`plausible.Tally`, the warning and refusal of
   :func:`plausible.screen` decided on the whole log) and only the time column and, per row,
   whether the row is usable are kept (9 bytes a row, in temporary files:
   :class:`.spill.Column`). Then :func:`defects.condition` runs on
   the whole log with stand-ins for the values: the row's number as its only "position"
   (NaN where the row is not usable), so that every log-wide decision (NaN rows, repeated
   stamps, sample time, grid fit, jitter, logging pattern, skips, gaps, warnings, counts) is
   the very computation of the whole-log path, and the stand-ins that remain are the rows
   kept. What a stand-in cannot decide, :func:`plan_csv` refuses, and the log is read whole
   instead (the same report, memory that grows with the log): out-of-order stamps (sorting
   moves rows across the file), short runs of repeated positions (whether the arm moved
   needs the readings), and a log whose stamps fit no grid and that has velocities (they
   place the samples then).
2. **Values** (:class:`StreamedLog`): the values the first pass parsed, kept in a temporary
   file (:class:`.spill.Spill`; the file parsed again, chunk after chunk, when the temporary
   folder has no room), are read back (its :class:`RawRows`: the rows :func:`defects.condition`
   was given, in its order), and the kept rows' positions, torques (and velocities) are handed
   out as blocks of rows (:meth:`StreamedLog.rows`); detection writes its event windows' rows
   into the log's arrays, which hold those rows only, as the blocks pass
   (:class:`tdofdi_cli.blocks.WindowCapture`; :meth:`StreamedLog.fill` reads rows again, for
   what the capture lacks).

What stays per sample: the time and the grid index of each kept row (16 bytes), and, while
the time base is made, the stamps and a few flags; every one of these arrays of the log's
length is file-backed (:func:`.spill.log_zeros`), and its pages go back to the page cache as
the pieces (:func:`.pieces.spans`) and the blocks pass, so that the memory of a streamed log
does not grow with its length: only the disk it takes in the temporary folder does (about
16 n + 25 bytes a sample of n joints, the spill of its values included).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from tdofdi_cli.anchor import ANCHOR
from tdofdi_cli.logs.csvlog import CsvReader, MixedTime
from tdofdi_cli.logs.defects import (
    MAX_REPEAT_RUN,
    POLL_PROBE,
    REPEAT_CONTEXT,
    NeedsValues,
    RawSamples,
    same_as_before,
)
from tdofdi_cli.logs.pieces import repeats, spans
from tdofdi_cli.logs.spill import Column, Spill, log_zeros, paged_zeros, spill_budget
from tdofdi_cli.logs.types import JointLog


class Unstreamable(Exception):
    """The log needs its values for a log-wide decision: read it whole."""


Chunk = tuple[int, np.ndarray, np.ndarray, np.ndarray | None]


class RawRows(Protocol):
    """Where a streamed log's values come from: the raw rows (those :func:`defects.condition`
    was given, in that order), read again from the file on every call."""

    def chunks(self) -> Iterator[Chunk]:
        """(first raw row, positions, torques, velocities or None), chunk after chunk in
        order, in the model's joint order."""
        ...


class CsvRows:
    """The raw rows of a CSV file (:meth:`CsvReader.chunks`)."""

    def __init__(self, reader: CsvReader) -> None:
        self.reader = reader

    def chunks(self) -> Iterator[Chunk]:
        for r0, arrays in self.reader.chunks():
            q, u = arrays[0], arrays[1]
            assert q is not None and u is not None
            yield r0, q, u, arrays[2]


@dataclass
class StreamedLog(JointLog):
    """A JointLog whose ``position``, ``torque`` (and ``velocity``) are arrays of the log's
    shape that hold only the rows read into them (:meth:`fill`; zeros elsewhere, in pages
    that take no memory until written: :func:`.spill.paged_zeros`); :meth:`rows` reads any rows
    from the file (``source``)."""

    source: RawRows | None = None
    dropped: np.ndarray | None = None  # raw rows not kept (NaN rows, repeated stamps)
    want_velocity: bool = False
    _cursor: _Cursor | None = None

    def rows(self, lo: int, hi: int) -> JointLog:
        """Rows [lo, hi) as a plain JointLog (grid and time as in the whole log)."""
        q, u, v = self.cursor().get(lo, hi)
        return replace_rows(self, lo, hi, q, u, v)

    def fill(self, lo: int, hi: int) -> None:
        """Read rows [lo, hi) into ``position``, ``torque`` (and ``velocity``)."""
        lo, hi = max(0, lo), min(self.samples, hi)
        step = 65536
        for a in range(lo, hi, step):
            b = min(hi, a + step)
            q, u, v = self.cursor().get(a, b)
            self.position[a:b], self.torque[a:b] = q, u
            if self.velocity is not None and v is not None:
                self.velocity[a:b] = v

    def first_change(self, j: int, k: int, stop: int) -> int | None:
        """The first row in [k, stop] whose reading of joint j differs from row k's (read
        from the file past the rows held)."""
        ref = None
        step = 65536
        for a in range(k, min(stop + 1, self.samples), step):
            b = min(stop + 1, self.samples, a + step)
            q = self.cursor().get(a, b)[0][:, j]
            if ref is None:
                ref = q[0]
            moved = np.flatnonzero(q != ref)
            if moved.size:
                return a + int(moved[0])
        return None

    def cursor(self) -> _Cursor:
        if self._cursor is None:
            self._cursor = _Cursor(self)
        return self._cursor

    def materialize(self) -> JointLog:
        """The whole log in memory (a figure, calibration: what needs every row at once)."""
        q, u, v = self.cursor().get(0, self.samples)
        return replace_rows(self, 0, self.samples, q, u, v, keep_meta=True)


def replace_rows(
    log: JointLog,
    lo: int,
    hi: int,
    q: np.ndarray,
    u: np.ndarray,
    v: np.ndarray | None,
    keep_meta: bool = False,
) -> JointLog:
    """A plain JointLog of rows [lo, hi) of ``log`` with these values."""
    return JointLog(
        path=log.path,
        format=log.format,
        joints=log.joints,
        time=log.time[lo:hi],
        start_time=log.start_time,
        position=q,
        torque=u,
        sample_time=log.sample_time,
        grid=log.grid[lo:hi],
        max_step=log.max_step,
        velocity=v,
        warnings=list(log.warnings) if keep_meta else [],
        defects=dict(log.defects) if keep_meta else {},
        signals=dict(log.signals) if keep_meta else {},
        clock=log.clock,
    )


# Rows a cursor keeps before the rows last asked for: an anchor and a block's history.
RETAIN = ANCHOR + 4096


class _Cursor:
    """The kept rows of a streamed log, read in order from the file; a request for rows
    before those held starts the file again."""

    def __init__(self, log: StreamedLog) -> None:
        self.log = log
        self.chunks: list[tuple[int, np.ndarray, np.ndarray, np.ndarray | None]] = []
        self.source: Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray | None]] | None = None
        self.next_row = 0  # kept rows read so far

    def _restart(self) -> None:
        self.chunks, self.next_row = [], 0
        self.source = _kept_chunks(self.log)

    def get(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        if (
            self.source is None
            or (self.chunks and lo < self.chunks[0][0])
            or (not self.chunks and lo < self.next_row)
        ):
            self._restart()
        assert self.source is not None
        while self.next_row < hi:
            k0, q, u, v = next(self.source)
            self.chunks.append((k0, q, u, v))
            self.next_row = k0 + len(q)
        # forget the chunks wholly before lo less a block's history and an anchor (requests
        # come in order; an event window's blocks start at the anchor before it)
        keep_from = lo - RETAIN
        while self.chunks and self.chunks[0][0] + len(self.chunks[0][1]) <= keep_from:
            self.chunks.pop(0)
        parts = [c for c in self.chunks if c[0] < hi and c[0] + len(c[1]) > lo]
        first = parts[0][0]
        q = np.concatenate([c[1] for c in parts])[lo - first : hi - first]
        u = np.concatenate([c[2] for c in parts])[lo - first : hi - first]
        v = None
        if parts[0][3] is not None:
            v = np.concatenate([c[3] for c in parts])[lo - first : hi - first]
        return q, u, v


def _kept_chunks(
    log: StreamedLog,
) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray | None]]:
    """(first kept row, positions, torques, velocities) of the kept rows, chunk by chunk."""
    assert log.source is not None and log.dropped is not None
    kept = 0
    for r0, q, u, v in log.source.chunks():
        n = len(q)
        a, b = np.searchsorted(log.dropped, [r0, r0 + n])
        keep = np.ones(n, dtype=bool)
        keep[log.dropped[a:b] - r0] = False
        q, u = q[keep], u[keep]
        v = v[keep] if (v is not None and log.want_velocity) else None
        yield kept, q, u, v
        kept += len(q)


def plan_csv(
    reader: CsvReader,
    path: str,
    joints: tuple[str, ...],
    sample_time: float | None,
    want_velocity: bool,
) -> StreamedLog:
    """The time base of a CSV log from one pass over its file (see the module docstring);
    Unstreamable when it needs the values."""
    from tdofdi_cli.logs.defects import condition
    from tdofdi_cli.logs.plausible import Tally

    n = len(joints)
    tally = Tally()
    ints, floats, usable = Column(np.int64), Column(np.float64), Column(bool)
    runs = RepeatRuns(n)
    has_vel = False
    spill = Spill(spill_budget())  # the values, for the second pass (parsed once)
    probe: list[np.ndarray] = []  # the first rows' positions (defects.condition's probe)
    probed = 0
    try:
        try:
            for _, arrays in reader.chunks():
                q, u, v, ti, tf = arrays
                assert q is not None and u is not None
                has_vel = v is not None
                spill.add(q, u, v)
                if probed < PROBE_ROWS:
                    probe.append(np.array(q[: PROBE_ROWS - probed]))
                    probed += len(probe[-1])
                # the time column as the screen sees it: finite, or NaN where infinite
                tt = tf if tf is not None else np.zeros(len(q))
                tally.chunk(tt, {"position": q, "torque": u, "velocity": v})
                ok = np.isfinite(q).all(axis=1) & np.isfinite(u).all(axis=1) & np.isfinite(tt)
                if want_velocity and v is not None:
                    ok &= np.isfinite(v).all(axis=1)
                usable.add(ok)
                runs.chunk(q[ok], u[ok], v is not None)
                if ti is not None:
                    ints.add(ti)
                if tf is not None:
                    floats.add(tf)
        except MixedTime as err:
            raise Unstreamable("the time column is integer in some chunks only") from err
        runs.finish()
        rows = usable.n
        good = usable.array()
        ti_all = ints.array() if ints.n else None
        tf_all = floats.array() if floats.n else None
        for c in (usable, ints, floats):
            c.close()
        t, t0, warnings, signals = reader.times(ti_all, tf_all, rows)  # (tf_all: overwritten)
        del ti_all, tf_all
        if not in_order(t, good):
            raise Unstreamable("out-of-order timestamps")
        runs.check(t, good, sample_time, has_vel)
        raw = RawSamples(
            time=t,
            t0=t0,
            position=stand_ins(good, t),
            torque=np.broadcast_to(np.zeros(1), (rows, 1)),
            velocity=None,
            warnings=warnings,
        )
        raw.signals = signals
        tally.finish(raw, path, joints)
        del t, good
        try:
            plan = condition(
                raw,
                path,
                reader.cmap.name,
                joints,
                sample_time,
                False,
                stand_in=True,
                consume=True,
                probe=np.vstack(probe) if probe else None,
            )
        except NeedsValues as err:
            raise Unstreamable(
                "its time base needs its values (timestamps on no fixed-rate grid)"
            ) from err
        del raw
        source: RawRows = spill if spill.complete else CsvRows(reader)
        return streamed_log(plan, rows, source, want_velocity and has_vel)
    except BaseException:  # a parse error, a log that cannot stream: no file left open
        spill.close()
        raise
    finally:
        for c in (usable, ints, floats):
            c.close()


# Raw rows whose positions the first pass keeps for the poller's check (twice the check's
# samples: rows the time base drops among them).
PROBE_ROWS = 2 * POLL_PROBE


def in_order(t: np.ndarray, good: np.ndarray) -> bool:
    """Whether the times of the usable rows never go back, piece by piece."""
    last = -np.inf
    for s in spans(len(t)):
        x = t[s][good[s]]
        if x.size:
            if x[0] < last or bool(np.any(x[1:] < x[:-1])):
                return False
            last = float(x[-1])
    return True


def stand_ins(good: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(rows, 1): each raw row's number as its only "position", NaN where it is not usable,
    so that the rows :func:`defects.condition` keeps are known. A column of zeros that takes
    no memory when it keeps them all: every row usable and no stamp that repeats the one
    before (the rows it drops otherwise; its repeated positions are short runs, which
    :class:`RepeatRuns` leaves to the whole-log path)."""
    if all(bool(good[s].all()) for s in spans(len(good))) and not len(repeats(t)):
        return np.broadcast_to(np.zeros(1), (len(good), 1))
    stand_in = log_zeros((len(good), 1))
    for s in spans(len(good)):
        x = np.arange(s.start, s.stop, dtype=float)
        x[~good[s]] = np.nan
        stand_in[s, 0] = x
    return stand_in


def streamed_log(plan: JointLog, rows: int, source: RawRows, velocity: bool) -> StreamedLog:
    """The streamed log of ``plan`` (:func:`defects.condition` on :func:`stand_ins` of
    ``rows`` raw rows): its time base, and its values to be read from ``source``."""
    kept = plan.position[:, 0]
    if plan.samples == rows:  # every row kept (the stand-ins may be zeros then)
        dropped = np.zeros(0, dtype=np.int64)
    elif kept.strides[0] == 0:
        raise Unstreamable("rows dropped where none was expected")
    else:
        held = log_zeros(rows, bool)
        for s in spans(len(kept)):
            held[kept[s].astype(np.int64)] = True
        dropped = np.concatenate(
            [np.zeros(0, dtype=np.int64)]
            + [np.flatnonzero(~held[s]) + s.start for s in spans(rows)]
        )
        del held
    del kept
    N, n = plan.samples, len(plan.joints)
    return StreamedLog(
        path=plan.path,
        format=plan.format,
        joints=plan.joints,
        time=plan.time,
        start_time=plan.start_time,
        position=paged_zeros((N, n)),
        torque=paged_zeros((N, n)),
        sample_time=plan.sample_time,
        grid=plan.grid,
        max_step=plan.max_step,
        velocity=paged_zeros((N, n)) if velocity else None,
        warnings=plan.warnings,
        defects=plan.defects,
        signals=plan.signals,
        source=source,
        dropped=dropped,
        want_velocity=velocity,
    )


class RepeatRuns:
    """The short runs (at most MAX_REPEAT_RUN rows) of rows that repeat the row before (all
    joints but the faulty ones read the same: ``defects._repeat_rows``' rule), over a log's
    usable rows chunk after chunk, as [start, stop) in usable-row numbers, each with whether
    every torque of its rows repeats too."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.last = np.zeros((0, n))
        self.last_u = np.zeros((0, n))
        self.rows = 0  # usable rows seen
        self.run_start: int | None = None  # the open run's first row
        self.run_torque = True  # whether the open run's torques repeat so far
        self.short: list[tuple[int, int, bool]] = []

    def chunk(self, q: np.ndarray, u: np.ndarray, velocities: bool) -> None:
        """The next usable rows' positions and torques; ``velocities``: the log has them
        (:func:`.defects.same_as_before` then reads the positions alone)."""
        if len(q) == 0:
            return
        # the rows before the chunk (the motion into its first rows)
        full, full_u = np.vstack([self.last, q]), np.vstack([self.last_u, u])
        same = np.r_[False, same_as_before(full, None if velocities else full_u)]
        same = same[len(self.last) :]
        same_u = np.r_[False, (full_u[1:] == full_u[:-1]).all(axis=1)][len(self.last) :]
        self.last, self.last_u = full[-REPEAT_CONTEXT:].copy(), full_u[-REPEAT_CONTEXT:].copy()
        base = self.rows
        self.rows += len(q)
        d = np.diff(np.concatenate([[0], same.astype(np.int8), [0]]))
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        if self.run_start is not None and not (same.size and same[0]):
            self._close(self.run_start, base, self.run_torque)  # it ended at the chunk's edge
            self.run_start = None
        for a, b in zip(starts, stops):
            a_abs = base + int(a)
            torque = bool(same_u[a:b].all())
            if a == 0 and self.run_start is not None:
                a_abs = self.run_start  # the open run goes on
                torque = torque and self.run_torque
            self.run_start = None
            if b == len(same):
                self.run_start, self.run_torque = a_abs, torque  # open at the chunk's end
            else:
                self._close(a_abs, base + int(b), torque)

    def _close(self, a: int, b: int, torque: bool) -> None:
        if b - a <= MAX_REPEAT_RUN:
            self.short.append((a, b, torque))
            if len(self.short) > 100000:
                raise Unstreamable("many short runs of repeated positions")

    def finish(self) -> None:
        if self.run_start is not None:
            self._close(self.run_start, self.rows, self.run_torque)
            self.run_start = None

    def check(
        self, t: np.ndarray, usable: np.ndarray, sample_time: float | None, velocities: bool
    ) -> None:
        """Unstreamable where a short run of repeated rows needs the readings: it is dropped
        only where the arm moved (a run of rows that repeat their stamp too, ``t`` the raw
        rows' times, ``usable`` theirs, is the stamps' business alone). On a clean clock and
        without logged velocities only runs whose torques repeat too can be dropped
        (:func:`.defects._repeat_rows`: identical positions with their own stamps and other
        torques are a slow joint's samples through a coarse encoder, an arm at rest's)."""
        runs = self.short
        if not velocities and runs and _clean(t, usable, sample_time):
            runs = [r for r in runs if r[2]]
        if not runs:
            return
        at = np.unique(np.concatenate([np.arange(a - 1, b) for a, b, _ in runs]))
        tg = dict(zip(at.tolist(), _usable_times(t, usable, at).tolist()))
        for a, b, _ in runs:
            if any(tg[k] != tg[k - 1] for k in range(a, b)):
                raise Unstreamable("short runs of repeated positions")


def _clean(t: np.ndarray, usable: np.ndarray, sample_time: float | None) -> bool:
    """Whether the usable rows' stamps are a clean clock, as :func:`.defects.condition`
    judges it for the repeated readings (its guess of the period: ``sample_time``, or the
    median step); the times held in a file-backed array, piece by piece."""
    from tdofdi_cli.logs.defects import clean_clock
    from tdofdi_cli.logs.timebase import median_step

    tu = log_zeros(int(sum(int(np.count_nonzero(usable[s])) for s in spans(len(t)))))
    at = 0
    for s in spans(len(t)):
        x = t[s][usable[s]]
        tu[at : at + len(x)] = x
        at += len(x)
    if len(tu) < 2:
        return False
    T = float(sample_time) if sample_time is not None else median_step(tu)
    return clean_clock(tu, T)


def _usable_times(t: np.ndarray, usable: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The times of the usable rows numbered ``at`` (sorted; 0 the first usable row),
    piece by piece."""
    out = np.empty(len(at))
    seen = 0  # usable rows before the piece
    for s in spans(len(t)):
        rows = np.flatnonzero(usable[s])
        a, b = np.searchsorted(at, [seen, seen + len(rows)])
        out[a:b] = t[s][rows[at[a:b] - seen]]
        seen += len(rows)
    return out


def read_streamed(
    path: str,
    joints: tuple[str, ...],
    sample_time: float | None,
    want_velocity: bool,
    columns: Any,
    time_unit: str,
) -> StreamedLog | None:
    """The streamed log of a long CSV file, or None when it must be read whole."""
    from tdofdi_cli.logs.csvlog import csv_reader

    reader = csv_reader(path, joints, sample_time, want_velocity, columns, time_unit)
    try:
        return plan_csv(reader, path, joints, sample_time, want_velocity)
    except Unstreamable:
        return None
