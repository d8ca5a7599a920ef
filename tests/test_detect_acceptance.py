"""The paper's baseline on the simulator's closed-loop plant (the acceptance matrix, the
paper's experiments and the real logs run through the command line: test_acceptance_cli.py).

The plant is continuous-time (RK4, 10+ sub-steps per period), with a payload the nominal model
does not know, viscous and Coulomb friction, 1 µrad encoders, torque noise and computed-torque
control on the measured positions. Thresholds come from eight fault-free runs on random
trajectories (tests/acceptance.py); every test run uses another trajectory and seed.
"""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.channels import statistics
from tdofdi_cli.model import NominalModel
from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings

from .acceptance import (
    run,
    thresholds,
)

# 5 ms in the quick suite; 1 ms, the same test on five times the samples, with ``-m slow``.
PERIODS = [pytest.param(1e-3, marks=pytest.mark.slow), 5e-3]


def ids(T):
    return f"T={T * 1e3:g}ms"


@pytest.mark.parametrize("T", PERIODS, ids=ids)
def test_without_delay_compensation_the_residual_drifts_into_false_alarms(T):
    """The paper's baseline (η̂_d = 0) on the fault-free paper run: its torque residual carries
    the model error itself (the payload's gravity, the friction): tens of N m on the shoulder,
    where the delayed estimate leaves a zero-mean residual. Against the selected thresholds
    (those of the compensated observer, as in the paper's Figs. 4-6) it is a false alarm over
    most of the motion.

    What this plant does not reproduce: thresholds calibrated on the baseline itself. Its drift
    is a deterministic function of the motion, so eight calibration runs cover it and the
    leave-one-out count stays at zero; the price is bounds many times wider, i.e. a blunter
    detector. Both figures are asserted below.
    """
    _, log = run(T, seed=1)
    model = NominalModel.load()
    baseline = Analysis(Settings(observer="td", delay_compensation=False), model=model)
    base = baseline.residuals(log, detection=True)
    th = thresholds(T)
    # the compensated observer as detection runs it: with the friction calibration identified
    comp = Analysis(Settings(observer="td"), thresholds=th, model=model).residuals(
        log, detection=True
    )
    n = 6
    drift = np.nanmean(np.abs(base.torque[:, :3]), axis=0)
    level = np.abs(np.nanmean(comp.torque[:, :3], axis=0))
    assert drift.max() > 10.0 and level.max() < 0.05
    stats_base, stats_comp = statistics(base), statistics(comp)
    over = np.nan_to_num(np.abs(th.normalised(stats_base)), nan=0.0)[:, n : 2 * n] > 1
    assert over.any(axis=1).mean() > 0.3  # the false alarm: most samples past a bound
    assert not (np.nan_to_num(np.abs(th.normalised(stats_comp)), nan=0.0) > 1).any()
    wide = thresholds(T, delay_compensation=False)
    ratio = wide.upper[n : 2 * n] / th.upper[n : 2 * n]
    assert ratio[:3].max() > 2.0  # calibrating the baseline costs sensitivity
