"""Per-event work bounded by the event's window: the bounded-window helpers of
detection against the whole-log computations they replace (timing is benchmarks/'s job:
``python benchmarks/end_to_end.py --only events``)."""

from __future__ import annotations

import numpy as np

from tdofdi_cli.logs.types import segment_end, segment_start


def _segment_start_by_diff(grid: np.ndarray, k: int) -> int:
    """The whole-prefix computation: the last break before k."""
    breaks = np.flatnonzero(np.diff(grid[: k + 1]) != 1)
    return int(breaks[-1] + 1) if breaks.size else 0


def test_segment_start_by_binary_search_is_the_last_break_before_the_sample():
    rng = np.random.default_rng(0)
    for _ in range(50):
        steps = rng.choice([1, 1, 1, 1, 2, 3, 40], size=int(rng.integers(1, 300)))
        grid = np.concatenate([[0], np.cumsum(steps)])
        for k in range(len(grid)):
            assert segment_start(grid, k) == _segment_start_by_diff(grid, k)
            breaks = np.flatnonzero(np.diff(grid[k:]) != 1)  # the first break after k
            assert segment_end(grid, k) == (k + int(breaks[0]) if breaks.size else len(grid) - 1)
