"""A fault that recurs all through a log: a 5 N m torque pulse of 0.2 s on the PUMA 560's
heaviest joint every second (``tests/synthetic.py``: a smooth motion whose torques follow
the nominal model, positions read by a 1 µrad encoder). Through the command line: thresholds
from two healthy runs, each pulse one actuator ``offset`` fault with its size and its end.

Two things went wrong here before. The pulse ends before the slow channel drops below its
bound, so no later event ends it: the offset's fit has to find the step back (without it,
no end, and sizes 50 % too large). And one encoder count moves joint 2's prediction error by
about 4.7 N m at 1 kHz: a median of its few samples after the onset is one of its levels,
and a pulse read as a 2.4 N m step that looked half gone was called a sensor drift.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tdofdi_cli.model import NominalModel
from tdofdi_cli.writers import write_log

from .helpers import run
from .synthetic import synthetic_log, with_torque_pulses


def test_every_pulse_is_one_actuator_offset_with_its_size_and_end(tmp_path: Path) -> None:
    model = NominalModel.load()
    cal = []
    for seed in (1, 2):
        cal.append(tmp_path / f"cal{seed}.csv")
        write_log(synthetic_log(model, 60_000, seed=seed), cal[-1])
    th = tmp_path / "th.json"
    r = run("-q", "calibrate", *map(str, cal), "-o", str(th))
    assert r.exit_code == 0, r.stderr
    log = tmp_path / "pulses.csv"
    write_log(with_torque_pulses(synthetic_log(model, 60_000), every=1.0), log)
    r = run("-q", "detect", "--thresholds", str(th), "--format", "json", str(log))
    assert r.exit_code == 1, r.stderr
    report = json.loads(r.stdout)[0]
    faults = report["faults"]
    assert len(faults) == 60, [(f["onset_offset"], f["type"]) for f in faults]
    for k, f in enumerate(faults):
        onset = 0.5 + k
        assert (f["joint"], f["type"], f["mode"]) == ("joint2", "actuator", "offset"), f
        assert f["onset_offset"] == pytest.approx(onset, abs=0.005)
        assert f["end_offset"] == pytest.approx(onset + 0.2, abs=0.005)
        assert f["size"] == pytest.approx(5.0, rel=0.1)
    assert not report["alarms"]
