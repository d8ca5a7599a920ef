"""Fault modes, their figures and their ends, alarms as consequences, wall-clock times: the
report a maintenance engineer reads, through the command line.

Logs are written by ``tdofdi simulate`` (the paper's PUMA 560 trajectory, 3 s, faults from
1.5 s or intermittent from 1.2 s to 1.8 s), thresholds by ``tdofdi calibrate`` on three
fault-free runs of other trajectories and seeds, reports by ``tdofdi detect --format json``;
MCAP logs carry epoch stamps (simulate's default start 1.7e9 s), CSV logs time from 0.
The injected values are the truth the figures are checked against.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from .helpers import run
from .workers import in_workers, tdofdi

DURATION = "3"
FAULTS = {
    "bias": "sensor:3:bias=0.002@1.2-1.8",
    "drift": "sensor:5:drift=0.1@1.5",
    "freeze": "sensor:2:freeze@1.5-1.7",
    "offset": "actuator:5:offset=-1@1.2-1.8",
    "scale": "actuator:3:scale=0.4@1.5",
    "null": "actuator:5:null@1.5",
    "start": "actuator:2:offset=20@0",
    "early": "actuator:5:offset=-1@0.05",
}
START = 1.7e9  # simulate's default start time of MCAP logs, s since the epoch


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("modes")
    simulations = []  # the tdofdi simulate commands, run in one worker process per core
    for seed, dq in [(1, "0.7,0.7,-0.7,0,-1.4,1.4"), (2, "-0.6,0.5,0.6,0.2,1.2,-1.2"),
                     (3, "0.55,-0.6,-0.5,-0.2,-1.0,1.5")]:  # fmt: skip
        simulations.append(("-q", "simulate", "-o", str(d / f"cal{seed}.mcap"), "--seed",
                            str(seed), "--dq", dq, "--duration", DURATION))  # fmt: skip
    for name, spec in FAULTS.items():
        out = d / (f"{name}.csv" if name == "bias" else f"{name}.mcap")
        simulations.append(("-q", "simulate", "-o", str(out), "--seed", "9", "--fault", spec,
                            "--duration", DURATION))  # fmt: skip
    for code, stderr in in_workers(tdofdi, simulations):
        assert code == 0, stderr
    cal = [str(d / f"cal{s}.mcap") for s in (1, 2, 3)]
    r = run("-q", "calibrate", *cal, "-o", str(d / "th.json"))
    assert r.exit_code == 0, r.stderr
    return d


@pytest.fixture(scope="module")
def reports(folder: Path) -> dict[str, dict]:
    logs = [str(folder / (f"{n}.csv" if n == "bias" else f"{n}.mcap")) for n in FAULTS]
    r = run("-q", "detect", "--thresholds", str(folder / "th.json"), "--format", "json", *logs)
    assert r.exit_code == 1, r.stderr
    return {Path(x["log"]).stem: x for x in json.loads(r.stdout)}


def only_fault(report: dict) -> dict:
    assert report["status"] == "fault"
    assert len(report["faults"]) == 1, report["faults"]
    return report["faults"][0]


def test_bias_size_and_its_end(reports: dict) -> None:
    f = only_fault(reports["bias"])
    assert (f["joint"], f["type"], f["mode"]) == ("joint3", "sensor", "bias")
    assert f["size"] == pytest.approx(0.002, rel=0.15)
    assert "rate" not in f and "ratio" not in f
    assert f["onset_offset"] == pytest.approx(1.2, abs=0.005)
    assert f["end_offset"] == pytest.approx(1.8, abs=0.005)
    assert f["end_time"] == pytest.approx(f["end_offset"])  # CSV time from 0
    # the recovery is the fault's end, not an alarm the fault caused on its own joint
    assert not [a for a in reports["bias"]["alarms"] if a["joint"] == "joint3"]


def test_drift_rate_and_the_error_reached_at_the_end(reports: dict) -> None:
    f = only_fault(reports["drift"])
    assert (f["joint"], f["type"], f["mode"]) == ("joint5", "sensor", "drift")
    assert f["rate"] == pytest.approx(0.1, rel=0.15)
    last = reports["drift"]["duration"]
    assert f["size"] == pytest.approx(0.1 * (last - 1.5), rel=0.15)  # rad, at the end
    assert "end_offset" not in f


def test_freeze_reading_and_its_end(reports: dict) -> None:
    f = only_fault(reports["freeze"])
    assert (f["joint"], f["type"], f["mode"]) == ("joint2", "sensor", "freeze")
    assert isinstance(f["frozen_at"], float)
    assert f["end_offset"] == pytest.approx(1.7, abs=0.005)


def test_offset_size_and_its_end(reports: dict) -> None:
    f = only_fault(reports["offset"])
    assert (f["joint"], f["type"], f["mode"]) == ("joint5", "actuator", "offset")
    assert f["size"] == pytest.approx(-1.0, rel=0.2)
    assert f["end_offset"] == pytest.approx(1.8, abs=0.01)
    assert not [a for a in reports["offset"]["alarms"] if a["joint"] == "joint5"]


def test_an_offset_already_there_at_the_logs_start_is_its_level(reports: dict) -> None:
    """A fault there from the first sample has no healthy stretch before it to step from:
    its size is its level against the model, and ``from_start`` says so; one that starts
    50 ms in steps from the rows before it, as mid-log."""
    f = only_fault(reports["start"])
    assert (f["joint"], f["type"], f["mode"]) == ("joint2", "actuator", "offset")
    assert f["size"] == pytest.approx(20.0, rel=0.1) and f["from_start"] is True
    assert f["onset_offset"] < 0.05
    f = only_fault(reports["early"])
    assert (f["joint"], f["type"], f["mode"]) == ("joint5", "actuator", "offset")
    assert f["size"] == pytest.approx(-1.0, rel=0.25) and "from_start" not in f
    assert f["onset_offset"] == pytest.approx(0.05, abs=0.01)


PULSES = {  # an actuator offset of 50 to 400 ms: (joint, size, end)
    "actuator:5:offset=-1@1.5-1.55": ("joint5", -1.0, 1.55),
    "actuator:5:offset=-1@1.5-1.6": ("joint5", -1.0, 1.6),
    "actuator:5:offset=-1@1.5-1.9": ("joint5", -1.0, 1.9),
    "actuator:2:offset=20@1.5-1.7": ("joint2", 20.0, 1.7),
    "actuator:2:offset=-30@1.5-1.6": ("joint2", -30.0, 1.6),
    "actuator:3:offset=10@1.5-1.7": ("joint3", 10.0, 1.7),
}


# Two pulses in the quick suite (the shortest, and the largest on the heaviest joint), the
# other four with ``-m slow``.
QUICK_PULSES = ("actuator:5:offset=-1@1.5-1.55", "actuator:2:offset=-30@1.5-1.6")


@pytest.mark.parametrize(
    "specs",
    [
        pytest.param(QUICK_PULSES, id="quick"),
        pytest.param(
            tuple(p for p in PULSES if p not in QUICK_PULSES), id="others", marks=pytest.mark.slow
        ),
    ],
)
def test_a_torque_pulse_is_one_fault_with_its_size_and_its_end(
    folder: Path, specs: tuple[str, ...]
) -> None:
    """A short actuator offset: where it is large, the slow channel is still over its bound
    when it ends, so no later event ends it and the offset's fit must find the step back
    (before, such pulses were offsets 50 % too large, or scale faults, without an end; a
    50 ms one a ramp of the wrong sign). One fault each, its size the offset's and its end
    the injected one."""
    logs = [str(folder / f"pulse{list(PULSES).index(spec)}.mcap") for spec in specs]
    simulations = [("-q", "simulate", "-o", out, "--seed", "9", "--fault", spec,
                    "--duration", DURATION) for out, spec in zip(logs, specs)]  # fmt: skip
    for code, stderr in in_workers(tdofdi, simulations):  # one worker process per core
        assert code == 0, stderr
    r = run("-q", "detect", "--thresholds", str(folder / "th.json"), "--format", "json", *logs)
    assert r.exit_code == 1, r.stderr
    reports = json.loads(r.stdout)
    assert len(reports) == len(specs)
    for spec, report in zip(specs, reports):
        joint, size, end = PULSES[spec]
        f = only_fault(report)
        assert (f["joint"], f["type"], f["mode"]) == (joint, "actuator", "offset"), (spec, f)
        assert f["size"] == pytest.approx(size, rel=0.1), spec
        assert f["end_offset"] == pytest.approx(end, abs=0.005), spec
        assert not [a for a in report["alarms"] if a["joint"] == joint], spec


def test_scale_ratio(reports: dict) -> None:
    f = only_fault(reports["scale"])
    assert (f["joint"], f["type"], f["mode"]) == ("joint3", "actuator", "scale")
    assert f["ratio"] == pytest.approx(0.4, abs=0.12)


def test_null_ratio(reports: dict) -> None:
    f = only_fault(reports["null"])
    assert (f["joint"], f["type"], f["mode"]) == ("joint5", "actuator", "null")
    assert abs(f["ratio"]) < 0.2


def test_alarms_are_consequences(reports: dict) -> None:
    alarms = [a for r in reports.values() for a in r["alarms"]]
    for a in alarms:
        assert a["type"] == "consequence"
        assert a["cause_type"] in ("sensor", "actuator")
        assert a["caused_by"] != a["joint"]
    for r in reports.values():
        faults = {(f["joint"], f["type"]) for f in r["faults"]}
        assert {(a["caused_by"], a["cause_type"]) for a in r["alarms"]} <= faults


def test_iso_times_when_the_log_time_is_absolute(reports: dict) -> None:
    f = only_fault(reports["freeze"])  # MCAP: epoch stamps
    assert reports["freeze"]["start_time"] == pytest.approx(START)
    assert f["onset_iso"].startswith("2023-11-14T22:13:21.5") and f["onset_iso"].endswith("Z")
    assert f["end_iso"].startswith("2023-11-14T22:13:21.7")
    assert "onset_iso" not in only_fault(reports["bias"])  # CSV: time from 0


def test_figures_have_four_significant_digits(reports: dict) -> None:
    for r in reports.values():
        for f in r["faults"]:
            for key in ("size", "rate", "ratio"):
                if key in f:
                    digits = f"{abs(f[key]):.10e}".split("e")[0].replace(".", "").rstrip("0")
                    assert len(digits) <= 4, (key, f[key])


def test_table_shows_mode_figures_and_times(folder: Path) -> None:
    logs = [str(folder / n) for n in ("drift.mcap", "scale.mcap", "bias.csv")]
    r = run("-q", "detect", "--thresholds", str(folder / "th.json"), "--format", "table", *logs)
    assert r.exit_code == 1
    text = r.stdout
    assert "drift" in text and "rad/s" in text
    assert "scale" in text and "ratio" in text
    assert "bias" in text and "ends 1.8" in text
    assert "2023-11-14T22:13:21.5" in text  # wall-clock onset of the MCAP logs


def test_a_ramp_and_a_push_at_rest_are_ramps_with_their_level_and_rise(folder: Path) -> None:
    """A torque error that rises over 0.3 s (a ramped actuator fault while moving; a hand
    pushing the arm at rest) is a ``ramp``: its level and rise time are reported. Thresholds
    with the simulated plant's friction in n̂ (``--friction urdf``), so that the slow channel
    sees the ramp rather than the unmodelled friction."""
    cal = [str(folder / f"cal{s}.mcap") for s in (1, 2, 3)]
    th = folder / "th-friction.json"
    r = run("-q", "calibrate", *cal, "-o", str(th), "--friction", "urdf")
    assert r.exit_code == 0, r.stderr
    cases = {
        "ramp": (["--fault", "actuator:2:ramp=40/0.3@1.5"], 40.0, 1.5),
        "push": (["--fault", "actuator:5:push=-3/0.3@3.4", "--hold", "2"], -3.0, 3.4),
    }
    for name, (opts, level, onset) in cases.items():
        out = folder / f"{name}-rising.csv"
        r = run("-q", "simulate", "-o", str(out), "--seed", "9", "--duration", DURATION, *opts)
        assert r.exit_code == 0, r.stderr
        r = run("-q", "detect", "--thresholds", str(th), "--format", "json", str(out))
        assert r.exit_code == 1, r.stderr
        f = only_fault(json.loads(r.stdout)[0])
        assert (f["type"], f["mode"]) == ("actuator", "ramp"), f
        assert f["size"] == pytest.approx(level, rel=0.15)
        assert 0.15 < f["rise_time"] < 0.45
        assert onset - 0.02 <= f["onset_offset"] < onset + 0.1  # a ramp starts gently
