"""Sample time and controller grid from logged timestamps.

Timestamps are handled relative to the first one (``t - t0`` of two nearby float64 values is
exact), and the sample time is the least-squares slope of time against grid index over the
whole log, not a difference of two raw epoch values: at 1.7e9 s a float64 carries only about
0.2 µs, which is 2e-4 of a 1 ms period per difference, but nothing after the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tdofdi_cli.errors import BadLog


@dataclass(frozen=True)
class Timebase:
    sample_time: float
    grid: np.ndarray  # (N,) int64 index of each sample on the controller grid
    jitter: np.ndarray  # (N,) s, time minus its grid time


def median_step(t_rel: np.ndarray) -> float:
    """Median of the positive timestamp increments, s."""
    steps = np.diff(t_rel)
    steps = steps[steps > 0]
    if steps.size == 0:
        raise BadLog("cannot estimate the sample time: the timestamps never increase")
    return float(np.median(steps))


def fit_grid(t_rel: np.ndarray, sample_time: float | None = None) -> Timebase:
    """Place each sample on the grid k*T; fit T unless it is given.

    ``t_rel`` must be sorted. The fit is least squares of t against k with k rounded from the
    median step, iterated once so that a slightly wrong first guess does not misplace the end
    of a long log.
    """
    if sample_time is not None:
        k = np.rint(t_rel / sample_time).astype(np.int64)
        return Timebase(sample_time, k, t_rel - k * sample_time)
    T = median_step(t_rel)
    # A first guess off by δ (relative) misrounds k beyond about 0.5/δ samples (δ = 2e-4 for
    # epoch stamps), so the fit grows its span from a prefix that guess places right.
    span = min(t_rel.size, 1024)
    while True:
        seg = t_rel[:span]
        k = np.rint(seg / T).astype(np.int64)
        kc = k - k.mean()
        denom = float(kc @ kc)
        if denom > 0:
            T = float(kc @ (seg - seg.mean()) / denom)
        if span == t_rel.size:
            break
        span = min(t_rel.size, span * 4)
    k = np.rint(t_rel / T).astype(np.int64)
    return Timebase(T, k, t_rel - k * T)
