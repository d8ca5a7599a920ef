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
  on the same numbers). Then each event's window, its rows plus :func:`event_margins` before
  and after (every row the isolation, the onset placement and the mode read), is computed
  again the same way, and :func:`tdofdi_cli.detect.report_events` runs on arrays that hold
  those windows only (:func:`lazy_zeros`: pages never written take no memory).
  An event of any length, up to the log's end, keeps its alarms and its window.
- **Residual export** (:func:`residual_pieces`): the same blocks, written one after the
  other (``tdofdi residuals``, ``detect --residuals-out``).

What is held for the whole log: the time and grid index of every sample (16 bytes), the
rows that cross and the event windows (about 0.4 MB an event at 1 kHz with 6 joints), when
the log streams (a long CSV file, :mod:`tdofdi_cli.logs.stream`); otherwise the log itself
(:class:`JointLog`: positions, torques, grid and time, 16 n + 16 bytes a sample) too. The
momentum observer (a recursive filter), ``--implementation reference`` (eq. 19 sample by
sample) and ``--plot`` (a figure of the whole log) take the whole-log path; the report is
the same either way.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tdofdi_cli.channels import (
    ANCHOR,
    SIGNATURE_SAMPLES,
    crossings,
    filter_length,
    quiet_seconds,
    reach,
    slow_lengths,
    statistics,
)
from tdofdi_cli.envelope import Envelope
from tdofdi_cli.logs.stream import StreamedLog
from tdofdi_cli.logs.types import JointLog, lazy_zeros
from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import ObserverConfig, Residuals, compute_residuals


def history(config: ObserverConfig, sample_time: float, log_step: float) -> int:
    """Rows before a block that its first row's residuals and statistics read (see the
    module docstring), plus one: the prediction error is defined one row before r."""
    m = filter_length(log_step)
    a, b = slow_lengths(log_step)
    per_sample = log_step / sample_time
    widths = (2 * m, a + b) if config.delay_compensation else (m, a)
    return config.warmup + max(reach(w, per_sample) for w in widths) + 1


def event_margins(config: ObserverConfig, sample_time: float, log_step: float) -> tuple[int, int]:
    """Rows before an event's first crossing and after its last that detection reads:
    the onset placed back by up to the slow channel's change window (a + 2b samples) or 2m,
    the isolation's baseline (3 PRE periods) and the mode's (PRE_SECONDS), the signature and
    the mode's windows after the onset (WINDOW, POST_SECONDS, RAMP_SECONDS, DRIFT_SECONDS)."""
    from tdofdi_cli import detect, modes

    m = filter_length(log_step)
    a, b = slow_lengths(log_step)
    per_second = int(np.ceil(1.0 / sample_time))  # rows are at least a period apart
    pre = max(3 * detect.PRE, int(np.ceil(modes.PRE_SECONDS * per_second)), modes.CLEAN_START)
    back = max(a + 2 * b, 2 * m) + pre + 3 * detect.PRE + config.warmup + 4
    after = max(modes.POST_SECONDS, modes.RAMP_SECONDS, modes.DRIFT_SECONDS) * per_second
    fwd = SIGNATURE_SAMPLES + int(np.ceil(after)) + max(modes.SENSOR_WINDOW, 2 * m) + 4
    return back, fwd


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


class BlockPath:
    """One log's block-wise processing: the log, the observer, the block size and history."""

    def __init__(
        self,
        log: JointLog,
        model: NominalModel,
        config: ObserverConfig,
        block_size: int,
        groups: int = 4,
    ) -> None:
        self.log = log
        self.model = model
        self.config = config
        self.block = max(ANCHOR, -(-int(block_size) // ANCHOR) * ANCHOR)
        self.groups = groups
        self.log_step = log.log_step
        self.history = history(config, log.sample_time, self.log_step)
        self.envelope: Envelope | None = None  # gathered while the blocks are computed

    def compute(self, start: int, stop: int) -> Block:
        """Rows [start, stop), start a multiple of :data:`ANCHOR`, from rows [start - H,
        stop): bit for bit the whole log's numbers."""
        assert start % ANCHOR == 0
        lo = max(0, start - self.history)
        n = self.model.n
        spare = (self.groups - 2) * n if self.groups >= 3 else 0
        rows = self.log.rows(lo, stop) if isinstance(self.log, StreamedLog) else None
        part = rows_of(self.log, lo, stop) if rows is None else rows
        res = compute_residuals(
            part,
            self.model,
            self.config,
            prediction=True,
            spare_columns=spare,
        )
        res.log_step = self.log_step
        res.row0 = lo
        stats = statistics(res, share=True, groups=self.groups) if self.groups >= 3 else res.values
        k = start - lo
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
            log_step=self.log_step,
            row0=start,
        )
        return Block(start, stop, piece, stats[k:])

    def blocks(self, start: int = 0, stop: int | None = None) -> Iterator[Block]:
        """The blocks covering rows [start, stop) (start rounded down to an anchor)."""
        stop = self.log.samples if stop is None else min(stop, self.log.samples)
        s = start - start % ANCHOR
        while s < stop:
            e = min(stop, (s // self.block + 1) * self.block)
            yield self.compute(s, e)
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
    from tdofdi_cli.detect import PRE, envelope_warnings, report_events, segment_start

    log, n, groups = path.log, path.model.n, path.groups
    width = groups * n if groups >= 3 else 2 * n
    peak = np.zeros(width)
    hits: list[np.ndarray] = []
    window = filter_length(log.log_step)
    path.envelope = Envelope(log.grid, log.sample_time, window, n)
    for blk in path.blocks():
        over, top = crossings(blk.stats, th.lower, th.upper)
        np.maximum(peak, top, out=peak)
        rows = np.flatnonzero(over.any(axis=1))
        if rows.size:
            hits.append(rows + blk.start)
        if on_block is not None:
            on_block(blk)
        del over
    envelope = envelope_warnings(log, th, path.envelope.result())
    path.envelope = None
    idx = np.concatenate(hits) if hits else np.zeros(0, dtype=np.int64)
    events = _events(idx, log.time, quiet_seconds(path.log_step))

    # Arrays of the whole log's shape holding the event windows only.
    N = log.samples
    values = lazy_zeros((N, width))
    pred = lazy_zeros((N, n))
    over_all = lazy_zeros((N, width), dtype=bool)
    back, fwd = event_margins(path.config, log.sample_time, path.log_step)
    windows = _merged([(max(0, a - back), min(N, b + fwd + 1)) for a, b in events])
    if isinstance(log, StreamedLog):
        # the readings before the run that holds a window's start (a jump's reference): first,
        # in one pass (they may lie before earlier windows)
        refs = []
        for lo, _ in windows:
            run = segment_start(log.grid, lo)
            refs.append((int(np.searchsorted(log.grid, log.grid[run] - 3 * PRE)), run))
        for lo, hi in _merged([r for r in refs if r[1] > r[0]]):
            log.fill(lo, hi)
    # Each window's blocks (computed from the anchor before it), written for its own rows
    # only: the arrays hold the windows, whatever the blocks around them.
    for lo, hi in windows:
        for blk in path.blocks(lo, hi):
            a, b = max(lo, blk.start), min(hi, blk.stop)
            at, k = slice(a, b), slice(a - blk.start, b - blk.start)
            values[at, : 2 * n] = blk.residuals.values[k]
            if groups >= 3:
                values[at, 2 * n :] = blk.stats[k, 2 * n :]
            assert blk.residuals.prediction is not None
            pred[at] = blk.residuals.prediction[k]
            over_all[at] = crossings(blk.stats[k], th.lower, th.upper)[0]
        if isinstance(log, StreamedLog):  # the window's readings and commands
            log.fill(lo, hi)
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
        log_step=path.log_step,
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
    )
    return report, res, values


def _events(idx: np.ndarray, time: np.ndarray, quiet: float) -> list[tuple[int, int]]:
    """:func:`channels.find_events` on the rows that cross (the same numbers, the same
    operations)."""
    if idx.size == 0:
        return []
    splits = np.flatnonzero(np.diff(time[idx]) > quiet * (1 + 1e-9)) + 1
    return [(int(g[0]), int(g[-1])) for g in np.split(idx, splits)]


def _merged(windows: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Overlapping [lo, hi) windows joined (windows sorted by lo)."""
    out: list[tuple[int, int]] = []
    for lo, hi in sorted(windows):
        if out and lo <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out
