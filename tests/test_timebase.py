"""Sample-time fit on long logs with epoch timestamps."""

from __future__ import annotations

import numpy as np

from tdofdi_cli.logs.timebase import fit_grid


def test_long_epoch_log_keeps_every_sample_on_its_grid_point():
    # At 1.7e9 s each stamp carries ~0.2 µs of rounding, so the median step is 2e-4 off a 1 ms
    # period: without refinement, samples beyond ~2,500 land on the wrong grid point.
    t = 1.7e9 + np.arange(600_000) * 1e-3
    tb = fit_grid(t - t[0])
    assert abs(tb.sample_time - 1e-3) < 1e-12
    assert np.array_equal(tb.grid, np.arange(600_000))
