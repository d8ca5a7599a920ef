"""Thresholds: bounds, quantisation floor, matching, leave-one-out, refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tdofdi_cli.errors import BadOptions, BadThresholds, ThresholdsMismatch
from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import ObserverConfig
from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings
from tdofdi_cli.thresholds import (
    Thresholds,
    bounds,
    calibrate,
    check_match,
    encoder_resolution,
    load_thresholds,
    save_thresholds,
)

from .conftest import closed_loop_log


@pytest.fixture(scope="module")
def model():
    return NominalModel.load()


@pytest.fixture(scope="module")
def analysis(model):
    return Analysis(Settings(), model=model)


@pytest.fixture(scope="module")
def runs(analysis):
    out = []
    for seed, scale in [(0, 0.3), (1, 0.5), (2, 0.2)]:
        log = closed_loop_log(seed=seed, scale=scale)
        log.path = f"run{seed}"
        out.append(analysis.calibration_run(log))
    return out


def test_extremes_bounds_with_margin_are_symmetric():
    data = np.array([[-1.0, -2.0], [3.0, 1.0]])
    lo, hi, _ = bounds([data], "extremes", 0.5, None, np.zeros(2), 1e-3)
    # each side pushed out by half the range, then the wider side on both
    np.testing.assert_allclose(hi, [3 + 0.5 * 4, 2 + 0.5 * 3])
    np.testing.assert_allclose(lo, -hi)


def test_peak_bounds_are_the_largest_magnitude_times_one_plus_the_margin():
    data = np.array([[-1.0, -2.0], [3.0, 1.0]])
    lo, hi, _ = bounds([data], "peak", 1.0, None, np.zeros(2), 1e-3)
    np.testing.assert_allclose(hi, [6.0, 4.0])
    np.testing.assert_allclose(lo, -hi)


def test_quantile_bounds_and_floor():
    rng = np.random.default_rng(0)
    data = rng.normal(0, 1, (100000, 1))
    lo, hi, _ = bounds([data], "quantile", 0.0, 0.99, np.zeros(1), 1e-3)
    assert lo[0] == pytest.approx(-2.326, abs=0.05) and hi[0] == pytest.approx(2.326, abs=0.05)
    lo, hi, _ = bounds([data * 1e-9], "extremes", 0.5, None, np.array([1.0]), 1e-3)
    assert lo[0] == -1.0 and hi[0] == 1.0  # never tighter than the floor


def test_encoder_resolution_is_estimated_and_floors_the_bounds(runs, model):
    res = encoder_resolution([r.log for r in runs])
    # The test plant quantises to 1 µrad: every gap between readings is a whole number of
    # counts, also on joint 3, which never moves slower than 3 counts per sample (its
    # smallest gap alone would say 3 µrad).
    np.testing.assert_allclose(res, 1e-6, rtol=1e-6)
    th = calibrate(runs, model, ObserverConfig())
    n = 6
    # r_pos: third difference of quantised positions reaches 4 Δ
    assert np.all(th.upper[:n] >= 4e-6 - 1e-15) and np.all(th.lower[:n] <= -4e-6 + 1e-15)
    # r_tau: 4 Δ M̂/T², M̂ the largest diagonal inertia seen
    Mmax = np.max([r.inertia_max for r in runs], axis=0)
    assert np.all(th.upper[n : 2 * n] >= 4e-6 * Mmax / 1e-6 - 1e-9)


def test_thresholds_file_records_configuration_and_round_trips(runs, model, tmp_path):
    th = calibrate(runs, model, ObserverConfig())
    path = tmp_path / "th.json"
    path.write_text(save_thresholds(th))
    data = json.loads(path.read_text())
    assert data["config"]["model"]["hash"] == model.digest
    assert data["config"]["model"]["joints"] == list(model.joints)
    assert data["config"]["sample_time"] == pytest.approx(1e-3)
    # the method (td or momentum), then its settings
    assert data["config"]["observer"] == {"observer": "td", **ObserverConfig().describe()}
    assert len(data["statistics"]["logs"]) == 3 and data["statistics"]["samples"] > 2900
    assert [x["log"] for x in data["leave_one_out"]] == ["run0", "run1", "run2"]
    back = load_thresholds(str(path))
    np.testing.assert_array_equal(back.upper, th.upper)
    assert back.components[:1] == ["r_pos.joint1"] and back.components[-1] == "h_tau.joint6"


def test_mismatch_says_what_differs(runs, model):
    th = calibrate(runs, model, ObserverConfig())
    check_match(th, model, ObserverConfig())  # the same: no error
    with pytest.raises(ThresholdsMismatch, match="dynamics gravity .thresholds. vs full"):
        check_match(th, model, ObserverConfig(dynamics="full"))
    with pytest.raises(ThresholdsMismatch, match="delay_compensation on .thresholds. vs off"):
        check_match(th, model, ObserverConfig(delay_compensation=False))
    with pytest.raises(ThresholdsMismatch, match="k1 1 .thresholds. vs 0.5"):
        check_match(th, model, ObserverConfig(k1=(0.5,)))
    with pytest.raises(ThresholdsMismatch, match="joints"):
        check_match(th, NominalModel.load(joints=["joint1", "joint2"]), ObserverConfig())


def test_logs_at_other_steps_calibrate_together(runs, model, analysis):
    config = ObserverConfig()
    slow = closed_loop_log(T=2e-3, duration=1.0, seed=5)
    other = analysis.calibration_run(slow)
    th = calibrate([runs[0], other], model, config)
    steps = sorted(x["log_step"] for x in th.statistics["logs"])
    assert steps == pytest.approx([1e-3, 2e-3])
    with pytest.raises(BadOptions, match="margin"):
        calibrate(runs, model, config, margin=-1)


def test_leave_one_out_counts_alarms_of_an_unusual_run(runs, model, analysis):
    config = ObserverConfig()
    wild = closed_loop_log(seed=9, scale=1.5, duration=0.6)  # much faster than the others
    wild.path = "wild"
    th = calibrate([*runs, analysis.calibration_run(wild)], model, config)
    loo = {x["log"]: x for x in th.leave_one_out}
    assert loo["wild"]["alarms"] >= 1 and loo["wild"]["peak_over_threshold"] > 1
    assert loo["run0"]["alarms"] == 0


def test_damaged_thresholds_file(tmp_path):
    path = tmp_path / "th.json"
    path.write_text("{not json")
    with pytest.raises(BadThresholds, match="not JSON"):
        load_thresholds(str(path))
    path.write_text(json.dumps({"tdofdi_thresholds": 1, "components": []}))
    with pytest.raises(BadThresholds, match="damaged"):
        load_thresholds(str(path))
    with pytest.raises(BadThresholds, match="cannot read"):
        load_thresholds(str(tmp_path / "missing.json"))
    assert Thresholds  # the class is the file's in-memory form


def test_leave_one_out_counts_a_spike_below_a_lower_bound_as_an_alarm(runs, model):
    """Leave-one-out uses detection's crossing rule, |ν| > 1: one residual sample far below
    its lower bound is an alarm (a signed rule, ν > 1, would count it as none)."""
    import copy

    spiky = copy.copy(runs[2])
    spiky.path = "spiky"
    spiky.residuals = copy.copy(runs[2].residuals)
    spiky.residuals.values = runs[2].residuals.values.copy()
    k = int(np.flatnonzero(spiky.residuals.valid)[100])
    others = calibrate(runs[:2], model, ObserverConfig())
    spiky.residuals.values[k, 1] = 5 * others.lower[1]  # r_pos.joint2, five bounds below
    th = calibrate([*runs[:2], spiky], model, ObserverConfig())
    loo = {x["log"]: x for x in th.leave_one_out}
    assert loo["spiky"]["alarms"] == 1
    assert loo["spiky"]["peak_over_threshold"] == pytest.approx(5.0)
    assert loo["run0"]["alarms"] == 0


def test_the_filtered_channel_is_watched_where_every_calibration_log_had_it(runs, model, analysis):
    """The momentum observer's filtered channel exists on a grid only: calibrated on a grid
    log beside a host-stamped one it is not watched (its bound would be that one log's);
    on grid logs alone it is, on logs whose step lies within theirs."""
    from dataclasses import replace

    from tdofdi_cli.channels import statistics
    from tdofdi_cli.momentum import MomentumConfig

    config = analysis.config
    assert isinstance(config, MomentumConfig)
    stamped = replace(runs[0], residuals=replace(runs[0].residuals, on_grid=False))
    mixed = calibrate([stamped, runs[1]], model, config)
    on_grid = calibrate(runs, model, config)
    f_tau = [i for i, c in enumerate(on_grid.components) if c.startswith("f_tau.")]
    assert f_tau and not any(mixed.watched(i) for i in f_tau)
    assert all(on_grid.watched(i) for i in f_tau)
    stats = statistics(runs[2].residuals)
    same, notes = on_grid.for_log(stats, 1e-3)
    assert all(same.watched(i) for i in f_tau) and notes == []
    slower, notes = on_grid.for_log(stats, 2e-3)  # twice the calibrated step
    assert not any(slower.watched(i) for i in f_tau)
    assert notes == [
        "the filtered torque channel is not watched: the calibration logs that had it were "
        "at steps of 1 ms, this log's are 2 ms"
    ]
    others = [i for i in range(len(on_grid.components)) if i not in f_tau]
    np.testing.assert_array_equal(slower.upper[others], on_grid.upper[others])
