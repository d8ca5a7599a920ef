"""Block-wise residuals and detection: memory bounded by the block, not by the log's length.

A log longer than ``block_size`` rows (the setting) is observed, monitored and detected in
blocks of rows [s, e), s a multiple of the block size:

- **Observer and channels.** Block [s, e) is computed from the log's rows [s - H, e), H =
  :func:`history`: the observer's warm-up (eq. 12's backward difference and the delayed
  estimate (21) need samples k - warmup .. k only) plus the longest reach of the window
  statistics (f_tau's 2m samples, s_tau's 0.1 + 0.3 s, up to 1.5 times their samples of
  periods). The observer restarts at s - H and is warm by s - reach; the window statistics'
  running sums restart at every :data:`channels.ANCHOR`-th row of the log in both paths
  (:func:`channels.filtered_torque`), so a block's rows carry the very numbers of the
  whole log, bit for bit, not just to rounding.
- **Detection.** Each block's statistics are compared with the thresholds as they are made
  (the crossing rule, :func:`channels.crossings`); only the rows that cross and the peak of
  every column are kept. Events are the clusters of those rows (:func:`channels.find_events`
  on the same numbers, gathered block by block: :func:`channels.add_events`). The rows each
  event's window needs (its rows plus :func:`event_margins` before and after: every row the
  isolation, the onset placement and the mode read) are written, as the blocks go by, into
  arrays of the log's shape (:func:`.spill.paged_zeros`: a sparse temporary file's pages,
  taking nothing where never written) by :class:`WindowCapture`, which holds the last rows
  of the block before; :func:`tdofdi_cli.detect.report_events` runs on those. After every
  block, every event and every fault's mode the pages read or written go back to the page
  cache (:func:`.spill.release`), so a fault that recurs all through a long log does not
  pile its windows up in memory. Nothing is computed, nor a streamed log read, a second time
  for an event, and an event of any length, up to the log's end, keeps its alarms and its
  window.
- **Residual export** (:func:`residual_pieces`): the same blocks, written one after the
  other (``tdofdi residuals``, ``detect --residuals-out``).

What is held for the whole log: each event's first and last row and a block's last rows; when the
log streams (a long CSV file, an MCAP file or a bag: :mod:`tdofdi_cli.logs.stream`); its
time and grid index of every sample (16 bytes) and its event windows (about 1 MB an event
at 1 kHz with 6 joints) are in temporary files, their pages let go after every block and
event (:func:`.logs.spill.release`); otherwise the log itself (:class:`JointLog`:
positions, torques, grid and time, 16 n + 16 bytes a sample) too. The momentum observer's
recursive filter is computed by anchor chunks from a memory of rows before each, in both
paths (:func:`tdofdi_cli.momentum.anchored_low_pass`), so it streams too;
``--implementation reference`` (eq. 19 sample by sample) and ``--plot`` (a figure of the
whole log) take the whole-log path; the report is the same either way.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tdofdi_cli.anchor import whole_anchors
from tdofdi_cli.channels import (
    ANCHOR,
    SIGNATURE_SAMPLES,
    add_events,
    crossings,
    filter_length,
    held,
    held_lengths,
    held_rows,
    monitored_values,
    quiet_limit,
    quiet_seconds,
    reach,
    slow_lengths,
)
from tdofdi_cli.envelope import Envelope
from tdofdi_cli.logs.spill import paged_zeros, release
from tdofdi_cli.logs.stream import StreamedLog
from tdofdi_cli.logs.types import JointLog, segment_start
from tdofdi_cli.model import NominalModel
from tdofdi_cli.momentum import MomentumConfig, memory_rows
from tdofdi_cli.momentum import compute_residuals as momentum_residuals
from tdofdi_cli.observer import ObserverConfig, Residuals, compute_residuals


def history(config: ObserverConfig | MomentumConfig, sample_time: float, log_step: float) -> int:
    """Rows before a block that its first row's residuals and statistics read (see the
    module docstring), plus one: the prediction error is defined one row before r. The
    momentum observer's r of a row is computed from its anchor chunk's start less
    :func:`~tdofdi_cli.momentum.memory_rows` (:func:`~tdofdi_cli.momentum.anchored_low_pass`),
    and the window statistics read the chunk before: a chunk and that memory more."""
    m = filter_length(log_step)
    a, b = slow_lengths(log_step)
    c, d = held_lengths(log_step)
    per_sample = log_step / sample_time
    widths = (2 * m, a + b, c + d) if config.delay_compensation else (m, a, c)
    rows = config.warmup + max(reach(w, per_sample) for w in widths) + 1
    if isinstance(config, MomentumConfig):
        rows += ANCHOR + memory_rows(config, log_step)
    lag = config.lag if isinstance(config, MomentumConfig) else 0.0
    return max(rows, held_rows(log_step, lag))


def event_margins(
    config: ObserverConfig | MomentumConfig, sample_time: float, log_step: float
) -> tuple[int, int]:
    """Rows before an event's first crossing and after its last that detection reads:
    the onset placed back by up to the slow channel's change window (a + 2b samples) or 2m,
    the isolation's baseline (3 PRE periods) and the mode's (PRE_SECONDS), the signature and
    the mode's windows after the onset (SIGNATURE_SAMPLES, POST_SECONDS, RAMP_SECONDS,
    DRIFT_SECONDS)."""
    from tdofdi_cli import detect, modes

    m = filter_length(log_step)
    a, b = slow_lengths(log_step)
    c, d = held_lengths(log_step)
    per_second = int(np.ceil(1.0 / sample_time))  # rows are at least a period apart
    pre = max(3 * detect.PRE, int(np.ceil(modes.PRE_SECONDS * per_second)), modes.CLEAN_START)
    back = max(a + 2 * b, c + 2 * d, 2 * m) + pre + 3 * detect.PRE + config.warmup + 4
    after = max(modes.POST_SECONDS, modes.RAMP_SECONDS, modes.DRIFT_SECONDS) * per_second
    fwd = SIGNATURE_SAMPLES + int(np.ceil(after)) + max(SIGNATURE_SAMPLES, 2 * m) + 4
    return back, fwd


def pose_inertia(log: JointLog, model: NominalModel) -> np.ndarray | None:
    """M̂ at the log's first row with every reading (the held channel's coupling weights,
    :func:`tdofdi_cli.channels.held`: one pose for the whole log, whatever path reads it);
    None when no row has them all."""
    first = log.rows(0, min(log.samples, ANCHOR)) if isinstance(log, StreamedLog) else log
    q = first.position[: min(len(first.position), ANCHOR)]
    ok = np.flatnonzero(np.isfinite(q).all(axis=1))
    return model.inertia(q[ok[0]]) if ok.size else None


def with_held(
    res: Residuals, position: np.ndarray, inertia: np.ndarray | None, row0: int = 0
) -> Residuals:
    """``res`` with where each joint is held still (:func:`tdofdi_cli.channels.held`) over
    the rows of ``position`` (the log's rows from ``row0``)."""
    if inertia is not None:
        res.held = held(position, inertia, res.step, res.lag, row0)
    return res


def rows_of(log: JointLog, lo: int, hi: int) -> JointLog:
    """Rows [lo, hi) of a log, as a log (views; grid and time as in the whole log)."""
    return replace(
        log,
        time=log.time[lo:hi],
        position=log.position[lo:hi],
        torque=log.torque[lo:hi],
        grid=log.grid[lo:hi],
        velocity=None if log.velocity is None else log.velocity[lo:hi],
        warnings=[],
        defects={},
        signals={},
    )


@dataclass
class Block:
    """Rows [start, stop) of a log: their residuals (with the prediction error) and the
    monitored statistics (``stats``, (rows, groups n); the residuals' own values for 2)."""

    start: int
    stop: int
    residuals: Residuals
    stats: np.ndarray
    readings: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None  # q, u, v


class BlockPath:
    """One log's block-wise processing: the log, the observer, the block size and history;
    ``groups`` (2 or more, :func:`~tdofdi_cli.channels.monitored_groups`): the statistics
    monitored."""

    def __init__(
        self,
        log: JointLog,
        model: NominalModel,
        config: ObserverConfig | MomentumConfig,
        block_size: int,
        groups: int = 4,
    ) -> None:
        self.log = log
        self.model = model
        self.config = config
        self.block = whole_anchors(block_size)
        self.groups = groups
        self.log_step = log.log_step
        self.history = history(config, log.sample_time, self.log_step)
        self.inertia = pose_inertia(log, model)
        from tdofdi_cli.detect import Readings

        self.readings = Readings(model.n)  # every row's, as the blocks are computed
        self.envelope: Envelope | None = None  # gathered while the blocks are computed

    def compute(self, start: int, stop: int) -> Block:
        """Rows [start, stop), start a multiple of :data:`ANCHOR`, from rows [start - H,
        stop): bit for bit the whole log's numbers."""
        assert start % ANCHOR == 0
        lo = max(0, start - self.history)
        n = self.model.n
        spare = (self.groups - 2) * n
        rows = self.log.rows(lo, stop) if isinstance(self.log, StreamedLog) else None
        part = rows_of(self.log, lo, stop) if rows is None else rows
        if isinstance(self.config, MomentumConfig):
            res = momentum_residuals(part, self.model, self.config, spare_columns=spare, row0=lo)
        else:
            res = compute_residuals(
                part,
                self.model,
                self.config,
                prediction=True,
                spare_columns=spare,
            )
        res.log_step = self.log_step
        res.row0 = lo
        with_held(res, part.position, self.inertia, lo)
        stats = monitored_values(res, self.groups, share=True)
        k = start - lo
        self.readings.add(part.position[k:], part.torque[k:])
        if self.envelope is not None:  # the envelope's pieces of these rows
            for p in range(start, stop, ANCHOR):
                self.envelope.piece(p, part.position, part.torque, lo)
        assert res.prediction is not None
        piece = Residuals(
            joints=res.joints,
            time=self.log.time[start:stop],
            start_time=res.start_time,
            sample_time=res.sample_time,
            values=res.values[k:],
            grid=self.log.grid[start:stop],
            prediction=res.prediction[k:],
            delay_compensation=res.delay_compensation,
            observer=res.observer,
            log_step=self.log_step,
            row0=start,
            on_grid=res.on_grid,
            lag=res.lag,
        )
        v = None if part.velocity is None else part.velocity[k:]
        return Block(start, stop, piece, stats[k:], (part.position[k:], part.torque[k:], v))

    def blocks(self, start: int = 0, stop: int | None = None) -> Iterator[Block]:
        """The blocks covering rows [start, stop) (start rounded down to an anchor); after
        each, the pages of the log's time and grid it read go back to the page cache (a long
        log's are file-backed: logs.spill.log_zeros)."""
        stop = self.log.samples if stop is None else min(stop, self.log.samples)
        s = start - start % ANCHOR
        while s < stop:
            e = min(stop, (s // self.block + 1) * self.block)
            yield self.compute(s, e)
            release(self.log.time, self.log.grid)
            s = e


def residual_pieces(path: BlockPath) -> Iterator[Block]:
    """The log's residuals block after block (the export's input)."""
    yield from path.blocks()


def detect_blocks(
    path: BlockPath, th: Any, on_block: Any = None
) -> tuple[dict[str, Any], Residuals, np.ndarray]:
    """The detection report of ``path``'s log, block by block (see the module docstring).

    ``on_block``: called with every block as it is screened (a residual export that
    streams). Returns the report and the residuals and statistics that hold the event
    windows (rows elsewhere are zeros, never read)."""
    from tdofdi_cli.detect import envelope_warnings, report_events

    log, n, groups = path.log, path.model.n, path.groups
    width = groups * n
    peak = np.zeros(width)
    events: list[tuple[int, int]] = []
    window = filter_length(log.log_step)
    path.envelope = Envelope(log.grid, log.sample_time, window, n)
    # Arrays of the whole log's shape holding the event windows only, written as the
    # blocks go by (:class:`WindowCapture`).
    N = log.samples
    quiet = quiet_seconds(path.log_step)
    capture = WindowCapture(
        log,
        paged_zeros((N, width)),
        paged_zeros((N, n)),
        paged_zeros((N, width), dtype=bool),
        event_margins(path.config, log.sample_time, path.log_step),
        quiet,
    )
    mapped = (capture.values, capture.pred, capture.over, log.position, log.torque, log.velocity)

    def let_go() -> None:  # the pages read and written, to the page cache (logs.spill.release)
        release(*mapped, log.time, log.grid)

    changed: list[str] = []
    for i, blk in enumerate(path.blocks()):
        if i == 0:  # the log's own spread, from its first block (Thresholds.for_log)
            th, changed = th.for_log(blk.stats, log.log_step)
        over, top = crossings(blk.stats, th.lower, th.upper)
        np.maximum(peak, top, out=peak)
        rows = np.flatnonzero(over.any(axis=1)) + blk.start
        add_events(events, rows, log.time, quiet)
        capture.block(blk, over, rows)
        let_go()
        if on_block is not None:
            on_block(blk)
        del over, blk
    envelope = envelope_warnings(log, th, path.envelope.result())
    path.envelope = None
    values, pred, over_all = capture.finish(path, th, events)
    res = Residuals(
        joints=path.model.joints,
        time=log.time,
        start_time=log.start_time,
        sample_time=log.sample_time,
        values=values[:, : 2 * n],
        grid=log.grid,
        warnings=list(log.warnings),
        prediction=pred,
        delay_compensation=path.config.delay_compensation,
        observer=path.config.observer,
        log_step=path.log_step,
        on_grid=log.on_grid,
        lag=path.config.lag,
    )
    report = report_events(
        log,
        res,
        th,
        path.model,
        path.config,
        values,
        over_all,
        peak,
        events,
        envelope=envelope,
        between=let_go,
    )
    report["warnings"].extend(changed)
    return report, res, values


@dataclass
class _Rows:
    """Rows [start, start + len) of the blocks: residuals (2n), statistics, the crossing
    rule's result, prediction error and (a streamed log's) readings and commands."""

    start: int
    residuals: np.ndarray
    stats: np.ndarray
    over: np.ndarray
    pred: np.ndarray
    readings: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None

    @classmethod
    def of(cls, blk: Block, over: np.ndarray, readings: bool) -> _Rows:
        """A block's rows (its readings too when ``readings``)."""
        assert blk.residuals.prediction is not None
        r = blk.readings if readings else None
        return cls(blk.start, blk.residuals.values, blk.stats, over, blk.residuals.prediction, r)

    @property
    def stop(self) -> int:
        return self.start + len(self.residuals)

    def cut(self, lo: int) -> _Rows:
        """Rows [lo, stop), copied (a view would keep the whole block alive)."""
        k = slice(lo - self.start, None)
        r = self.readings
        kept = None
        if r is not None:
            kept = (r[0][k].copy(), r[1][k].copy(), None if r[2] is None else r[2][k].copy())
        return _Rows(
            lo,
            self.residuals[k].copy(),
            self.stats[k].copy(),
            self.over[k].copy(),
            self.pred[k].copy(),
            kept,
        )


class WindowCapture:
    """The rows of the event windows, written into arrays of the log's shape while the
    blocks go by: a long streamed log is read once for its values, and nothing is computed
    twice.

    Kept are the rows within the window margins (:func:`event_margins`) of every crossing,
    3 PRE periods more before it (the readings a jump is measured from), the rows between two
    crossings less than the quiet time apart (one event's own rows), and a streamed log's
    readings before the run of rows that holds a window's start (a jump's reference: the
    whole log's :func:`~tdofdi_cli.logs.types.segment_start`, however far back it lies). Rows of
    earlier blocks are held in ``tail``, the last :attr:`retain` rows. Whatever an event's
    window still lacks at the end (none, by construction; :attr:`recomputed` counts it) is
    computed again from the log."""

    def __init__(
        self,
        log: JointLog,
        values: np.ndarray,
        pred: np.ndarray,
        over: np.ndarray,
        margins: tuple[int, int],
        quiet: float,
    ) -> None:
        from tdofdi_cli.detect import PRE

        self.log, self.values, self.pred, self.over = log, values, pred, over
        self.streamed = isinstance(log, StreamedLog)
        self.back, self.fwd = margins
        self.ref = 3 * PRE  # grid periods of readings before a run (detect._position_jump)
        self.before = self.back + self.ref
        self.quiet = quiet_limit(quiet)  # channels.find_events' rule
        # rows a quiet time can span: rows are about log_step apart, and never closer than a
        # period less the stamps' jitter
        per_quiet = int(np.ceil(quiet / (0.5 * min(log.sample_time, log.log_step))))
        self.retain = self.before + per_quiet + 2
        self.tail: _Rows | None = None
        self.ahead: list[tuple[int, int]] = []  # wanted rows past the last block
        self.done = np.zeros(0, dtype=bool)  # written, over the tail's and block's rows
        self.written: list[tuple[int, int]] = []
        self.last_hit: int | None = None
        # the readings before a run that starts before the tail: run, first row, q, u, v
        self.saved: tuple[int, int, tuple[np.ndarray, np.ndarray, np.ndarray | None]] | None = None
        self.saved_run = 0
        self.recomputed = 0  # rows of event windows computed again at the end

    def block(self, blk: Block, over: np.ndarray, hits: np.ndarray) -> None:
        """Write the wanted rows that ``blk`` and the tail hold; keep the new tail."""
        cur = _Rows.of(blk, over, self.streamed)
        parts = [p for p in (self.tail, cur) if p is not None]
        first, stop = parts[0].start, cur.stop
        done = np.concatenate([self.done, np.zeros(len(cur.residuals), dtype=bool)])
        wanted = [(a, b) for a, b in self.ahead if b > first]
        wanted += self._wanted(hits, first)
        want = np.zeros(stop - first, dtype=bool)
        for a, b in wanted:
            want[max(a, first) - first : min(b, stop) - first] = True
        todo = want & ~done
        for a, b in _runs(todo):
            for p in parts:
                lo, hi = max(a + first, p.start), min(b + first, p.stop)
                if lo < hi:
                    self._write(p, lo, hi)
        done |= todo
        self.ahead = [(a, b) for a, b in wanted if b > stop]
        # the new tail: the last rows, and a jump's reference for the runs that start before
        new_first = max(first, stop - self.retain)
        if self.streamed:
            self._save_reference(parts, new_first)
        pieces = [p for p in parts if p.stop > new_first]
        if len(pieces) == 2 and pieces[1].start > new_first:
            self.tail = _joined(pieces[0].cut(new_first), pieces[1])
        else:
            self.tail = pieces[-1].cut(new_first)
        self.done = done[new_first - first :].copy()

    def _wanted(self, hits: np.ndarray, first: int) -> list[tuple[int, int]]:
        """The rows the crossings ``hits`` (sorted) ask for."""
        if hits.size == 0:
            return []
        N, t = self.log.samples, self.log.time
        H = hits if self.last_hit is None else np.concatenate([[self.last_hit], hits])
        close = np.diff(t[H]) <= self.quiet
        # each crossing's window, and the rows between crossings closer than quiet: joined
        lo = np.r_[np.maximum(hits - self.before, 0), H[:-1][close]]
        hi = np.r_[np.minimum(hits + self.fwd + 1, N), H[1:][close]]
        out = _union(lo, hi)
        if self.streamed:  # the readings before the run that holds each new window's start
            new = ~close if self.last_hit is not None else np.concatenate([[True], ~close])
            for h in hits[new]:
                out += self._reference(max(0, int(h) - self.back), first)
        self.last_hit = int(hits[-1])
        return out

    def _reference(self, lo: int, first: int) -> list[tuple[int, int]]:
        grid = self.log.grid
        run = segment_start(grid, lo)
        ref_lo = int(np.searchsorted(grid, grid[run] - self.ref))
        if ref_lo >= run:
            return []
        if ref_lo >= first:
            return [(ref_lo, run)]
        if self.saved is not None and self.saved[0] == run:
            _, a, readings = self.saved
            self._write_readings(a, readings)
            self.written.append((a, run))
        return []

    def _save_reference(self, parts: list[_Rows], new_first: int) -> None:
        """Keep the readings before the last run that starts before the tail's rows may
        hold its reference (3 PRE periods before it)."""
        if new_first + self.ref - 1 < 0:
            return
        grid = self.log.grid
        run = segment_start(grid, min(self.log.samples - 1, new_first + self.ref - 1))
        if run == self.saved_run:
            return
        self.saved_run = run
        a = int(np.searchsorted(grid, grid[run] - self.ref))
        if a >= run:
            self.saved = None
            return
        q: list[np.ndarray] = []
        u: list[np.ndarray] = []
        v: list[np.ndarray] = []
        for p in parts:
            lo, hi = max(a, p.start) - p.start, min(run, p.stop) - p.start
            if lo < hi and p.readings is not None:
                q.append(p.readings[0][lo:hi])
                u.append(p.readings[1][lo:hi])
                if p.readings[2] is not None:
                    v.append(p.readings[2][lo:hi])
        self.saved = (
            run,
            a,
            (np.concatenate(q), np.concatenate(u), np.concatenate(v) if v else None),
        )

    def _write(self, p: _Rows, lo: int, hi: int) -> None:
        n2 = self.pred.shape[1] * 2
        at, k = slice(lo, hi), slice(lo - p.start, hi - p.start)
        self.values[at, :n2] = p.residuals[k]
        if self.values.shape[1] > n2:
            self.values[at, n2:] = p.stats[k, n2:]
        self.pred[at] = p.pred[k]
        self.over[at] = p.over[k]
        if p.readings is not None:
            self._write_readings(lo, tuple(None if x is None else x[k] for x in p.readings))
        self.written.append((lo, hi))

    def _write_readings(self, lo: int, readings: tuple[np.ndarray | None, ...]) -> None:
        q, u, v = readings
        log = self.log
        assert q is not None and u is not None
        hi = lo + len(q)
        log.position[lo:hi], log.torque[lo:hi] = q, u
        if log.velocity is not None and v is not None:
            log.velocity[lo:hi] = v

    def finish(
        self, path: BlockPath, th: Any, events: list[tuple[int, int]]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arrays, with every event window's rows (computed again where the capture
        lacks any: none, by construction)."""
        self.tail, self.done = None, np.zeros(0, dtype=bool)
        N = self.log.samples
        windows = _merged([(max(0, a - self.back), min(N, b + self.fwd + 1)) for a, b in events])
        have = _merged(self.written)
        if self.streamed:  # the readings before the run that holds each window's start
            grid = self.log.grid
            refs = []
            for lo, _ in windows:
                run = segment_start(grid, lo)
                refs.append((int(np.searchsorted(grid, grid[run] - self.ref)), run))
            for lo, hi in _missing(_merged([r for r in refs if r[1] > r[0]]), have):
                self.recomputed += hi - lo
                assert isinstance(self.log, StreamedLog)
                self.log.fill(lo, hi)
        for lo, hi in _missing(windows, have):
            self.recomputed += hi - lo
            for blk in path.blocks(lo, hi):
                a, b = max(lo, blk.start), min(hi, blk.stop)
                over = crossings(blk.stats, th.lower, th.upper)[0]
                self._write(_Rows.of(blk, over, self.streamed), a, b)
        return self.values, self.pred, self.over


def _joined(a: _Rows, b: _Rows) -> _Rows:
    """Rows of ``a`` then ``b`` (adjacent), copied."""
    r = None
    if a.readings is not None and b.readings is not None:
        (qa, ua, va), (qb, ub, vb) = a.readings, b.readings
        v = None if va is None or vb is None else np.concatenate([va, vb])
        r = (np.concatenate([qa, qb]), np.concatenate([ua, ub]), v)
    return _Rows(
        a.start,
        np.concatenate([a.residuals, b.residuals]),
        np.concatenate([a.stats, b.stats]),
        np.concatenate([a.over, b.over]),
        np.concatenate([a.pred, b.pred]),
        r,
    )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _missing(windows: list[tuple[int, int]], have: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The parts of ``windows`` that ``have`` (both sorted, disjoint) does not cover."""
    out: list[tuple[int, int]] = []
    for lo, hi in windows:
        at = lo
        for a, b in have:
            if b <= at or a >= hi:
                continue
            if a > at:
                out.append((at, a))
            at = max(at, b)
        if at < hi:
            out.append((at, hi))
    return out


def _union(lo: np.ndarray, hi: np.ndarray) -> list[tuple[int, int]]:
    """The [lo, hi) windows joined where they overlap or touch (:func:`_merged` of arrays,
    without a loop over them)."""
    if not len(lo):
        return []
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    reach = np.maximum.accumulate(hi)
    first = np.flatnonzero(np.r_[True, lo[1:] > reach[:-1]])
    last = np.r_[first[1:] - 1, len(lo) - 1]
    return list(zip(lo[first].tolist(), reach[last].tolist()))


def _merged(windows: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Overlapping (or touching) [lo, hi) windows joined."""
    if not windows:
        return []
    w = np.array(windows, dtype=np.int64)
    return _union(w[:, 0], w[:, 1])
