"""Order statistics piece by piece (tdofdi_cli.logs.pieces) are NumPy's, to the bit.

The time base decides from these medians and percentiles; a streamed log and a log held whole
are conditioned by the same functions, and these pin them to ``np.percentile`` and
``np.median`` on values that exercise every path: few values, many equal ones, a far outlier
that puts all the others in one histogram bin, a periodic sequence that a strided sample
misreads, and jittered clock steps.
"""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.logs import pieces, spill
from tdofdi_cli.logs.defects import clean_clock
from tdofdi_cli.logs.timebase import median_step


def _cases() -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(7)
    n = 300_001
    jittered = np.cumsum(rng.uniform(0.9e-3, 1.1e-3, n))
    return [
        ("one", np.array([3.0])),
        ("two", np.array([2.0, -1.0])),
        ("normal", rng.normal(size=n)),
        ("ties", rng.integers(0, 5, size=n).astype(float)),
        ("outliers", np.r_[1e-3 + rng.uniform(-1e-9, 1e-9, n), 10.0, 1e6, -1e6]),
        ("constant", np.full(n, 1e-3)),
        ("periodic", np.tile(np.arange(7.0), n // 7)),
        ("steps", np.diff(jittered)),
        ("many", rng.standard_cauchy(size=1_200_000)),
    ]


@pytest.mark.parametrize(("name", "x"), _cases(), ids=[c[0] for c in _cases()])
def test_percentiles_and_medians_are_numpys(name: str, x: np.ndarray) -> None:
    source = pieces.pieces_of(x)
    for q in (0.0, 1.0, 25.0, 50.0, 75.0, 99.0, 99.9, 100.0):
        assert pieces.percentile(source, q) == np.percentile(x, q), (name, q)
    assert pieces.median(source) == np.median(x), name
    ks = sorted({0, len(x) // 3, len(x) - 1})
    assert pieces.ranks(source, ks) == [float(v) for v in np.sort(x)[ks]]


def test_diffs_of_finite_positive_steps() -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(-0.2e-3, 2e-3, 200_003))
    t[::11] = np.nan
    d = np.diff(t[np.isfinite(t)])
    got = np.concatenate(list(pieces.diffs(t, finite=True, positive=True, scale=2.0)()))
    assert np.array_equal(got, d[d > 0] / 2.0)
    whole = np.concatenate(list(pieces.diffs(t)()))
    assert np.array_equal(whole, np.diff(t), equal_nan=True)


def test_time_base_statistics_match_the_whole_array_formulas() -> None:
    """median_step and clean_clock against their definitions on whole arrays."""
    rng = np.random.default_rng(11)
    for jitter in (0.0, 0.05e-3, 0.3e-3):
        t = np.arange(250_000) * 1e-3 + rng.uniform(-jitter, jitter, 250_000)
        t = np.sort(t)
        steps = np.diff(t)
        assert median_step(t) == np.median(steps[steps > 0])
        frac = np.abs(steps / 1e-3 - np.rint(steps / 1e-3))
        assert clean_clock(t, 1e-3) == bool(np.percentile(frac[steps > 0], 99.0) < 0.2)


def test_time_base_of_a_long_log_takes_no_memory_of_its_length(monkeypatch) -> None:
    """defects.condition on a streamed log's stand-ins (jittered stamps, a gap): its peak of
    memory from the heap is the same for 1 M and 3 M samples, a few MB, the time and grid
    it returns included: they are file-backed (logs.spill.log_zeros), their pages the page
    cache's. With whole-array medians and percentiles it took 46 B a sample, with the time
    and grid in memory 21."""
    import tracemalloc

    from tdofdi_cli.logs.defects import RawSamples, condition
    from tdofdi_cli.logs.stream import stand_ins

    monkeypatch.setattr(spill, "PAGED_FROM", 0)  # (as for a log past it: 1 M values)
    peaks = []
    for n in (1_000_000, 3_000_000):
        rng = np.random.default_rng(0)
        t = np.arange(n) * 1e-3 + rng.uniform(-0.2e-3, 0.2e-3, n)
        t[n // 4 :] += 0.05
        raw = RawSamples(
            time=t,
            t0=0.0,
            position=stand_ins(np.ones(n, dtype=bool), t),
            torque=np.broadcast_to(np.zeros(1), (n, 1)),
        )
        tracemalloc.start()
        try:
            log = condition(raw, "long.csv", "csv", ("j1",), None, False, stand_in=True)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
        assert log.defects["gaps"] == 1 and log.samples == n
        assert spill.paged(log.time) and spill.paged(log.grid)
    assert peaks[1] < 1.3 * peaks[0] and peaks[1] < 8e6, peaks


def test_breaks_and_repeats_are_the_whole_array_formulas() -> None:
    rng = np.random.default_rng(5)
    g = np.cumsum(rng.choice([0, 1, 1, 1, 2, 7], size=300_001))
    d = np.diff(g)
    want = np.flatnonzero((d < 1) | (d > 2)) + 1
    assert np.array_equal(pieces.breaks(g, lambda s: (s >= 1) & (s <= 2)), want)
    same = np.r_[False, g[1:] == g[:-1]]
    assert np.array_equal(pieces.repeats(g), np.flatnonzero(same))
    assert pieces.breaks(np.arange(1), lambda s: s > 0).size == 0
