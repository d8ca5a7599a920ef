"""Sample-time fit on long logs with epoch timestamps."""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.logs.timebase import grid_period


def test_long_epoch_log_keeps_every_sample_on_its_grid_point():
    # At 1.7e9 s each stamp carries ~0.2 µs of rounding, so the median step is 2e-4 off a 1 ms
    # period: without refinement, samples beyond ~2,500 land on the wrong grid point.
    t = 1.7e9 + np.arange(600_000) * 1e-3
    tb = grid_period(t - t[0])
    assert tb is not None
    assert abs(tb.sample_time - 1e-3) < 1e-12
    assert np.array_equal(tb.grid, np.arange(600_000))


def draws(quick: int, total: int) -> list:
    """The seeds of a multi-draw test in two parameters: the first ``quick`` in the quick
    suite, the rest up to ``total`` with ``-m slow``."""
    return [
        pytest.param(range(quick), id=f"draws 0-{quick - 1}"),
        pytest.param(range(quick, total), id=f"draws {quick}-{total - 1}", marks=pytest.mark.slow),
    ]


@pytest.mark.parametrize("seeds", draws(3, 20))
def test_jittered_stamps_fit_their_grid_without_invented_skips(seeds):
    """Stamps within a quarter period of their grid point (uniform, or Gaussian up to 0.1 T):
    every sample on its own grid point, where rounding the steps (each carrying the jitter
    of two stamps) invents skips (20 draws)."""
    T, n = 1e-3, 20_000
    for seed in seeds:
        rng = np.random.default_rng(seed)
        for jitter in (rng.uniform(-0.25 * T, 0.25 * T, n), rng.normal(0, 0.1 * T, n)):
            t = np.sort(np.arange(n) * T + jitter)
            tb = grid_period(t - t[0])
            assert tb is not None and tb.sample_time == pytest.approx(T, rel=1e-6)
            np.testing.assert_array_equal(tb.grid, np.arange(n))


def test_subsampled_stamps_give_the_controller_period():
    rng = np.random.default_rng(0)
    k = np.concatenate([[0], np.cumsum(rng.choice([5, 6], 3000))])
    t = k * 2e-3 + rng.normal(0, 5e-5, k.size)
    tb = grid_period(t - t[0])
    assert tb is not None and tb.sample_time == pytest.approx(2e-3, rel=1e-6)
    np.testing.assert_array_equal(tb.grid, k)


def test_stamps_that_lag_in_bursts_fit_no_grid():
    """A PC-side logger whose stamps lag by whole periods now and then (the real Panda log):
    no grid, the velocities place the samples (tdofdi_cli.logs.defects)."""
    rng = np.random.default_rng(1)
    t = np.arange(5000) * 1e-3 + rng.exponential(0.4e-3, 5000) * (rng.random(5000) < 0.3)
    assert grid_period(np.sort(t) - t.min()) is None


def test_the_stamps_print_resolution_is_not_taken_for_a_controller_grid() -> None:
    """A jittery 1 kHz log whose time column is printed to 6 significant digits (the real
    Panda log after 10 s): every stamp is a multiple of 0.1 ms, which is no controller grid."""
    import numpy as np

    from tdofdi_cli.logs.timebase import grid_period, stamp_resolution

    rng = np.random.default_rng(3)
    t = 10.0 + np.arange(5000) * 1e-3 + rng.normal(0, 4e-4, 5000) * (rng.random(5000) < 0.3)
    t = np.sort(np.array([float(f"{x:.6g}") for x in t]))
    rel = t - t[0]
    assert stamp_resolution(rel) == pytest.approx(1e-4)
    fit = grid_period(rel)
    assert fit is None or fit.sample_time > 0.9e-3
    # a sub-sampled logger printed at 1 ms still gives its 2 ms controller grid
    steps = rng.choice([10, 12], 2000) * 1e-3
    ts = np.concatenate([[0.0], np.cumsum(steps)])
    ts = np.array([float(f"{x:.3f}") for x in ts])
    fit = grid_period(ts)
    assert fit is not None and fit.sample_time == pytest.approx(2e-3)


@pytest.mark.parametrize("seeds", draws(5, 40))
@pytest.mark.parametrize("sigma", [0.2, 0.25])
def test_a_grid_is_found_under_host_jitter_of_nearly_half_a_period(sigma, seeds):
    """Gaussian receive jitter of σ 0.2-0.25 T clipped at 0.45 T: every stamp is within half
    a period of its grid point, and the grid is found (over 40 draws), with the period."""
    T = 1e-3
    for seed in seeds:
        t = np.arange(3000) * T
        t += np.clip(
            np.random.default_rng(seed).normal(0.0, sigma * T, t.size), -0.45 * T, 0.45 * T
        )
        fit = grid_period(t - t[0], loose=True)
        assert fit is not None and fit.within_half, seed
        assert fit.sample_time == pytest.approx(T, rel=1e-4)
        assert np.array_equal(np.diff(fit.grid), np.ones(t.size - 1, dtype=np.int64))


def test_exact_subsampled_stamps_are_not_moved_to_a_coarser_grid():
    """A controller of period P logged every a or a + 1 periods, stamps exact: the steps
    also fit grids of a multiple of P with every other stamp a fraction of that period off
    its point (10 and 12 ms on 4 ms: every stamp 1 ms off). The grid found is P's, and no
    stamp moves (drawn over periods, divisors, lengths and seeds; P coarser than the
    stamps' print resolution, which is no grid: a period equal to it is none to find)."""
    rng = np.random.default_rng(12)
    for _ in range(60):
        P = float(rng.choice([1.25e-3, 2e-3, 2.5e-3, 4e-3]))
        a = int(rng.integers(2, 9))
        n = int(rng.integers(150, 3000))
        k = np.concatenate([[0], np.cumsum(rng.choice([a, a + 1], n))])
        t = np.round(k * P, 6)
        fit = grid_period(t - t[0]) or grid_period(t - t[0], loose=True)
        assert fit is not None and fit.sample_time == pytest.approx(P, rel=1e-6), (P, a, n)
        np.testing.assert_array_equal(fit.grid, k)


def test_epoch_stamps_printed_to_the_millisecond_have_that_resolution():
    """Epoch stamps (1.7e9 s) printed with 3 decimals: relative to the first they are off
    whole milliseconds by the float64 error of the parse (up to 2.4e-7 s), and their
    resolution is still 1 ms, which is no controller grid."""
    from tdofdi_cli.logs.timebase import stamp_resolution

    rng = np.random.default_rng(4)
    steps = rng.integers(5, 10, 400) * 1e-3
    t = np.array([float(f"{x:.3f}") for x in 1.7e9 + np.concatenate([[0.0], np.cumsum(steps)])])
    assert stamp_resolution(t - t[0]) == pytest.approx(1e-3)
    fit = grid_period(t - t[0])
    assert fit is None or fit.sample_time > 1.4e-3
