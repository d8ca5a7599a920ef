"""Acceptance of ``--observer momentum`` on the paper's experiments (METHOD.md), closed loop.

The same simulated plant, calibration runs and test runs as tests/test_detect_acceptance.py
(tests/acceptance.py: payload, friction, 1 µrad encoders, torque noise), with the momentum
observer and the URDF's friction in n̂ (the plant's friction is the URDF's, so what is left
unmodelled is the payload). benchmarks/compare_observers.py compares the two methods over the
whole joints x fault-modes matrix.
"""

from __future__ import annotations

from functools import lru_cache

import pytest

from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings
from tdofdi_cli.thresholds import Thresholds

from .acceptance import calibration_logs, model, run

SETTINGS = Settings(observer="momentum", friction="urdf")
# 5 ms in the quick suite; 1 ms, the same test on five times the samples, with ``-m slow``.
PERIODS = [pytest.param(1e-3, marks=pytest.mark.slow), 5e-3]


def ids(T: float) -> str:
    return f"T={T * 1e3:g}ms"


@lru_cache(maxsize=2)
def thresholds(T: float) -> Thresholds:
    return Analysis(SETTINGS, model=model()).calibrate(list(calibration_logs(T)))


def report(T: float, faults: list[str]) -> dict:
    _, log = run(T, seed=1, faults=faults)  # the paper's q0, Δq, 5 s
    return Analysis(SETTINGS, thresholds=thresholds(T), model=model()).detect(log).report


@pytest.mark.parametrize("T", PERIODS, ids=ids)
def test_paper_runs_with_the_momentum_observer(T: float) -> None:
    rep = report(T, [])
    assert rep["status"] == "healthy" and rep["alarms"] == []
    # sensor drift δq = 0.1 (t - 2) rad on joint 5 from 2 s: the position channel, at once
    rep = report(T, ["sensor:joint5:drift=0.1@2.0"])
    first = rep["faults"][0]
    assert (first["joint"], first["type"]) == ("joint5", "sensor")
    assert 2.0 <= first["onset_offset"] <= 2.0 + max(0.005, 2 * T)
    # null torque on joint 2 (17 N m of load) from 2 s: r rises at K_O, the onset is e's
    # change point, detection follows within a few 1/K_O
    rep = report(T, ["actuator:joint2:null@2.0"])
    first = rep["faults"][0]
    assert (first["joint"], first["type"]) == ("joint2", "actuator")
    assert 2.0 <= first["onset_offset"] <= 2.0 + max(0.005, 2 * T)
    assert first.get("detection_offset", first["onset_offset"]) <= 2.0 + 3 / 50.0
