"""The real Franka Panda log (fixtures/real/panda, GPL-3.0 data): jitter, repeats and skips
found; residuals healthy.

Figures (measured on this log): 20,544 rows; 1,235 repeated samples dropped; 1,564 skips
(1,669 samples) and 4 gaps placed from the logged velocities; max |r_tau| of joints 1-4 about
40-80 N m (the 6-digit position quantisation floor) against 14,000-36,000 N m with a naive
constant-T reading.
"""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.logs import JointLog, read_log

from .conftest import PANDA_LOG as LOG
from .conftest import PANDA_URDF as URDF
from .helpers import run

JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


@pytest.fixture(scope="module")
def handled():
    return read_log(str(LOG), JOINTS)


@pytest.fixture(scope="module")
def model():
    from tdofdi_cli.model import NominalModel

    return NominalModel.load(urdf=str(URDF), joints=JOINTS)


def _torque_residuals(log, model) -> np.ndarray:
    from tdofdi_cli.observer import ObserverConfig, compute_residuals

    r = compute_residuals(log, model, ObserverConfig()).torque
    return np.abs(r[np.isfinite(r).all(axis=1)])


def test_defects_found(handled):
    d = handled.defects
    assert d["rows"] == 20544
    assert not d["jitter"]["clean_clock"] and d["jitter"]["step_max_ms"] > 8
    assert 1000 < d["repeated_positions"] < 1300
    assert d["placement"] == "velocities"
    # steps of 2 periods all along (1400-1700 of them): stepped over, as a logger's pattern
    assert d["logging"]["steps"] == [1, 2] and d["skips"] == 0
    assert 1400 < round((d["logging"]["mean_step"] - 1) * d["samples"]) < 1900
    assert abs(handled.sample_time - 1e-3) < 1e-6
    text = " ".join(handled.warnings)
    assert "jitter" in text and "repeat" in text and "misses samples all along" in text


def test_residuals_stay_healthy(handled, model):
    a = _torque_residuals(handled, model)
    assert len(a) > 0.7 * handled.samples
    # The healthy level: the 99.9th percentile; no spike may stand far above it.
    p999 = np.percentile(a, 99.9, axis=0)
    assert (a.max(axis=0) <= 3 * p999 + 1.0).all()
    assert a[:, :4].max() < 150  # N m; the naive reading reaches tens of thousands


def test_naive_reading_is_not_healthy(handled, model):
    """The same rows on a constant-T grid, nothing dropped: spikes of thousands of N m."""
    import pandas as pd

    f = pd.read_csv(LOG)
    n = len(f)
    naive = JointLog(
        path=str(LOG),
        format="csv",
        joints=JOINTS,
        time=np.arange(n) * 1e-3,
        start_time=0.0,
        position=f[[f"pos.{j}" for j in JOINTS]].to_numpy(),
        torque=f[[f"tau.{j}" for j in JOINTS]].to_numpy(),
        sample_time=1e-3,
        grid=np.arange(n),
    )
    a = _torque_residuals(naive, model)
    assert a[:, :4].max() > 5000


def test_a_drifting_sensor_never_moves_the_time_base(tmp_path):
    """Joint 6 reading drifts at 0.2 rad/s from 10 s: the velocity-based placement follows
    the majority of the joints, so T stays 1 ms (not 0.968 ms, which detect would refuse as
    "thresholds do not match: sample time"), and the drift is reported."""
    import json

    import pandas as pd

    frame = pd.read_csv(LOG)
    ok = tmp_path / "panda.csv"
    frame.to_csv(ok, index=False)
    drift = tmp_path / "panda-drift.csv"
    bad = frame.copy()
    bad["pos.panda_joint6"] += 0.2 * np.clip(bad["time"].to_numpy() - 10.0, 0.0, None)
    bad.to_csv(drift, index=False)
    model = ("--urdf", str(URDF), "--joints", ",".join(JOINTS))

    def sample_time(path) -> float:
        res = run("inspect", "--format", "json", *model, str(path))
        assert res.exit_code == 0, res.stderr
        return json.loads(res.stdout)["sample_time"]

    assert sample_time(drift) == pytest.approx(sample_time(ok), rel=1e-4)
    th = tmp_path / "th.json"
    assert run("calibrate", *model, str(ok), "-o", str(th)).exit_code == 0
    res = run("detect", "--format", "json", "--thresholds", str(th), str(drift))
    assert res.exit_code == 1, res.stderr
    (rep,) = json.loads(res.stdout)
    f = rep["faults"][0]
    assert (f["joint"], f["type"]) == ("panda_joint6", "sensor")
    assert abs(f["onset_offset"] - 10.0) < 0.01
    res = run("detect", "--format", "json", "--thresholds", str(th), str(ok))
    assert res.exit_code == 0 and json.loads(res.stdout)[0]["status"] == "healthy"
