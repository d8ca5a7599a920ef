"""The in-memory form of a robot log, whatever file it came from."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tdofdi_cli.logs.pieces import breaks, count, diffs, median


@dataclass
class JointLog:
    """Joint positions and commanded torques on the controller's sample grid.

    ``time`` is in seconds after ``start_time`` (the log time of the first sample, kept apart
    so that epoch timestamps lose no precision). ``torque[k]`` is the command that acts over
    [t_k, t_k + T) (the paper's held-constant input). ``grid[k]`` is the index of sample k on
    the controller's grid of period ``sample_time``: samples k-1 and k are consecutive
    controller periods iff ``grid[k] - grid[k-1] == 1``. ``max_step`` is the longest grid step
    within a segment: 1 for a fixed-rate log (anything else is a gap where the observer
    restarts); for a sub-sampled logger (a 500 Hz controller logged every 5 or 6 periods) the
    largest step of its pattern, and the observer steps by each sample's own interval
    (:attr:`steps`); longer steps are data loss and restart it. ``velocity`` holds logged
    velocities (rad/s) when the log has them and they were asked for.

    ``warnings`` are plain sentences on what was found and how it was handled (signals picked,
    defects, damage); ``defects`` holds the counts (keys in :func:`tdofdi_cli.logs.inspect_log`:
    rows, samples, nan_rows, out_of_order, repeated_stamps, repeated_positions, skips,
    skipped_samples, gaps, gap_samples, segments, missing_commands, jitter, placement, and
    damage for topic logs); ``signals`` says which topics/columns, time source and pairing
    were used.
    """

    path: str
    format: str
    joints: tuple[str, ...]
    time: np.ndarray
    start_time: float
    position: np.ndarray
    torque: np.ndarray
    sample_time: float
    grid: np.ndarray
    max_step: int = 1
    velocity: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    defects: dict[str, Any] = field(default_factory=dict)
    signals: dict[str, Any] = field(default_factory=dict)
    clock: str = "grid"

    @property
    def samples(self) -> int:
        return len(self.time)

    @property
    def on_grid(self) -> bool:
        """Whether the samples sit on a controller grid (``time`` = ``grid`` T); otherwise
        ``time`` holds their instants (host stamps, :mod:`tdofdi_cli.logs.instants`) and
        ``grid`` counts samples, stepping by 2 at each gap."""
        return self.clock == "grid"

    @property
    def variable_step(self) -> bool:
        """Whether consecutive samples within a segment may be more or less than one
        controller period apart (a sub-sampled logger; instants off any grid)."""
        return self.max_step > 1 or not self.on_grid

    @property
    def steps(self) -> np.ndarray:
        """(N,) s: each sample's interval since the one before (NaN for the first)."""
        out = np.full(self.samples, np.nan)
        if self.on_grid:
            out[1:] = np.diff(self.grid) * self.sample_time
        else:
            out[1:] = np.diff(self.time)
        return out

    @property
    def log_step(self) -> float:
        """The typical interval between logged samples, s: the median step within segments
        (the sample time of a fixed-rate log; about 5.3 periods for a 500 Hz controller
        logged every 5 or 6 periods). Windows counted in samples (the filtered channel, the
        quantisation floor) use it."""
        if not self.variable_step or self.samples < 2:
            return self.sample_time
        if not self.on_grid:
            return self.sample_time  # the instants' median step
        steps = diffs(self.grid)

        def regular() -> Iterator[np.ndarray]:
            for d in steps():
                yield d[(d >= 1) & (d <= self.max_step)]

        n = count(regular)
        return median(regular, n) * self.sample_time if n else self.sample_time

    def first_change(self, j: int, k: int, stop: int) -> int | None:
        """The first sample in [k, stop] whose reading of joint j differs from sample k's
        (a frozen reading's end), or None."""
        q = self.position[:, j]
        moved = np.flatnonzero(q[k : stop + 1] != q[k])
        return int(k + moved[0]) if moved.size else None

    def segments(self) -> list[tuple[int, int]]:
        """[start, stop) index ranges the observer runs through without a restart."""
        if self.samples == 0:
            return []
        cut = breaks(self.grid, lambda d: (d >= 1) & (d <= self.max_step))
        edges = np.concatenate([[0], cut, [self.samples]])
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def segment_start(grid: np.ndarray, k: int) -> int:
    """Index of the first sample of the run of consecutive periods that holds sample k.

    A binary search, O(log k): the grid strictly increases (JointLog), so samples i..k are
    consecutive periods exactly when grid[k] - grid[i] == k - i, true from the run's first
    sample on and false before it."""
    lo, hi = 0, k
    gk = int(grid[k])
    while lo < hi:
        mid = (lo + hi) // 2
        if gk - int(grid[mid]) == k - mid:
            hi = mid
        else:
            lo = mid + 1
    return lo


def segment_end(grid: np.ndarray, k: int) -> int:
    """Index of the last sample of the run of consecutive periods that holds sample k: the
    mirror of :func:`segment_start`, O(log(N - k))."""
    lo, hi = k, len(grid) - 1
    gk = int(grid[k])
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if int(grid[mid]) - gk == mid - k:
            lo = mid
        else:
            hi = mid - 1
    return lo
