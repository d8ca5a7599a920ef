"""The time base on real logs, the user's way: logs written to disk, commands run with their
defaults (CliRunner).

- timestamp jitter (uniform ±0.1 T and ±0.25 T, Gaussian σ 0.05 T and 0.1 T, and σ 0.125 T
  clipped at ±0.25 T): no invented skips, T and the duration right, fault onsets within one
  period; host receive jitter (Gaussian σ 0.2 T and 0.25 T clipped at 0.45 T): the clean
  log's verdict, and its onsets within 5 ms, on healthy, sensor and actuator runs;
- a 500 Hz controller logged every 5 or 6 periods (closed-loop, ``simulate --log-every``,
  positions quantised to 1e-4 rad): calibrate accepts logs of different mean rates, the
  thresholds record the controller period and the pattern, a 60 N m push is found;
- integer ns and ms time columns recognised; implausible units refused naming the unit;
- a ROS 2 MCAP whose commands have no header stamp and are recorded before or after their
  JointState at random: paired on the header clock, residuals equal to the same log as CSV.

The drifting sensor on the real Panda log is in ``tests/test_real_log.py``; the variable-step
observer's agreement tests are in ``tests/test_observer.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.simulate import SimConfig, simulate
from tdofdi_cli.writers import write_log

from .conftest import assert_one_line_error
from .helpers import run, slow_unless
from .workers import in_workers, tdofdi

T = 1e-3
ONSET = 1.5  # s, injected faults


def inspect(path: Path, *extra: str) -> dict:
    res = run("inspect", "--format", "json", *extra, str(path))
    assert res.exit_code == 0, res.stderr
    return json.loads(res.stdout)


def detect(path: Path, th: Path, *extra: str) -> dict:
    res = run("detect", "--format", "json", "--thresholds", str(th), *extra, str(path))
    assert res.exit_code in (0, 1), res.stderr
    (rep,) = json.loads(res.stdout)
    return rep


def move(i: int) -> dict:
    """Calibration and test runs on different quintic moves (the paper's start)."""
    rng = np.random.default_rng(40 + i)
    dq = tuple(rng.uniform(0.3, 0.8, 6) * rng.choice([-1.0, 1.0], 6))
    return {"dq": dq, "duration": 3.0}


def _write_calibration_run(i: int, path: Path) -> None:
    write_log(simulate(SimConfig(seed=10 + i, **move(i))), path)


@pytest.fixture(scope="module")
def clean_thresholds(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("cal")
    paths = [d / f"cal{i}.csv" for i in range(3)]
    in_workers(_write_calibration_run, [(i, p) for i, p in enumerate(paths)])
    th = d / "th.json"
    res = run("calibrate", *map(str, paths), "-o", str(th))
    assert res.exit_code == 0, res.stderr
    return th


def _faulty_run(spec: str):
    return simulate(SimConfig(seed=20, faults=(spec,), **move(7)))


@pytest.fixture(scope="module")
def faulty_runs():
    specs = {"sensor": f"sensor:5:drift=0.1@{ONSET}", "actuator": f"actuator:5:null@{ONSET}"}
    runs = in_workers(_faulty_run, [(spec,) for spec in specs.values()])  # one per core
    return dict(zip(specs, runs))


@pytest.fixture(scope="module")
def clean_report(clean_thresholds, tmp_path_factory):
    """``clean_report(sim)``: the report of ``sim``'s log without jitter, detected once per
    run (every jitter of a run is judged against it)."""
    folder, done = tmp_path_factory.mktemp("clean"), {}

    def report(sim):
        if id(sim) not in done:
            clean = folder / f"clean-{len(done)}.csv"
            write_log(sim, clean)
            done[id(sim)] = (sim, detect(clean, clean_thresholds))
        return done[id(sim)][1]

    return report


JITTER = {
    "uniform 0.1T": lambda rng, n: rng.uniform(-0.1 * T, 0.1 * T, n),
    "uniform 0.25T": lambda rng, n: rng.uniform(-0.25 * T, 0.25 * T, n),
    "gauss 0.05T": lambda rng, n: rng.normal(0.0, 0.05 * T, n),
    "gauss 0.1T": lambda rng, n: rng.normal(0.0, 0.1 * T, n),
    "gauss up to 0.25T": lambda rng, n: np.clip(rng.normal(0.0, 0.125 * T, n), -T / 4, T / 4),
}


# The widest of each law in the quick suite, the others with ``-m slow``.
WIDEST = ("uniform 0.25T", "gauss up to 0.25T")


@pytest.mark.parametrize("jitter", slow_unless(WIDEST, list(JITTER)))
@pytest.mark.parametrize("kind", ["sensor", "actuator"])
def test_jittered_clock_keeps_the_grid_and_the_onset(
    jitter, kind, faulty_runs, clean_thresholds, clean_report, tmp_path
):
    sim = faulty_runs[kind]
    log = sim.to_joint_log("x")
    log.time = log.time + JITTER[jitter](np.random.default_rng(3), log.samples)
    path = tmp_path / "jittered.csv"
    write_log(log, path)

    rep = inspect(path)
    assert rep["defects"]["skips"] == 0 and rep["defects"]["gaps"] == 0  # none invented
    assert rep["defects"]["segments"] == 1
    assert rep["sample_time"] == pytest.approx(T, rel=1e-5)
    assert rep["duration"] == pytest.approx((sim.samples - 1) * T, abs=0.5 * T)
    assert rep["jitter"]["std_ms"] < 0.2  # the stamps' jitter, not misplaced samples

    report = detect(path, clean_thresholds)
    truth = clean_report(sim)
    assert report["status"] == truth["status"] == "fault"
    first, want = report["faults"][0], truth["faults"][0]
    assert (first["joint"], first["type"]) == (want["joint"], want["type"]) == ("joint5", kind)
    # onset within one period of the clean log's (which is within 3 periods of the injection)
    assert abs(first["onset_offset"] - want["onset_offset"]) <= 1.01 * T
    assert abs(want["onset_offset"] - ONSET) <= 3.01 * T


def test_given_sample_time_that_the_clock_contradicts_is_a_warning(tmp_path):
    sim = simulate(SimConfig(seed=3, duration=0.5, sample_time=2e-3, log_every=(5, 6)))
    path = tmp_path / "sub.csv"
    write_log(sim, path)
    rep = inspect(path, "--sample-time", "0.01")  # the log is read, on its own 2 ms grid
    assert rep["sample_time"] == pytest.approx(2e-3, rel=1e-9)
    assert any("2 ms grid" in w and "10 ms" in w for w in rep["warnings"])


# -- a controller logged at a fraction of its rate ----------------------------------------
SUB = ("--sample-time", "0.002", "--log-every", "5,5,6", "--encoder-resolution", "1e-4")


@pytest.fixture(scope="module")
def subsampled(tmp_path_factory):
    d = tmp_path_factory.mktemp("sub")
    cal = [d / f"cal{i}.csv" for i in range(3)]
    push, healthy = d / "push.csv", d / "healthy.csv"
    simulations = []  # the tdofdi simulate commands, run in one worker process per core
    for i, dq in enumerate(["0.6,0.5,-0.5,0.3,-0.8,0.9", "-0.5,0.6,0.4,-0.3,0.7,-0.6"]):
        simulations.append(
            ("simulate", "-o", str(cal[i]), *SUB, "--seed", str(30 + i), "--dq", dq,
             "--duration", "4")
        )  # fmt: skip
    # a third calibration log at 1-in-5 on the same 2 ms grid: another mean rate (10 ms)
    simulations.append(
        ("simulate", "-o", str(cal[2]), "--sample-time", "0.002", "--log-every", "5",
         "--encoder-resolution", "1e-4", "--seed", "33", "--duration", "4",
         "--dq", "0.4,-0.6,0.5,0.3,0.6,-0.7")
    )  # fmt: skip
    simulations.append(
        ("simulate", "-o", str(push), *SUB, "--seed", "40", "--fault",
         "actuator:2:offset=60@2.0", "--truth", str(d / "push.json"))
    )  # fmt: skip
    simulations.append(("simulate", "-o", str(healthy), *SUB, "--seed", "41"))
    for code, stderr in in_workers(tdofdi, simulations):
        assert code == 0, stderr
    th = d / "th.json"
    res = run("calibrate", *map(str, cal), "-o", str(th))
    assert res.exit_code == 0, res.stderr
    return {"cal": cal, "th": th, "push": push, "healthy": healthy}


def test_subsampled_logger_is_read_on_the_controller_grid(subsampled):
    rep = inspect(subsampled["cal"][0])
    assert rep["sample_time"] == pytest.approx(2e-3, rel=1e-9)
    assert rep["logging"]["steps"] == [5, 6] and rep["logging"]["max_step"] == 6
    assert rep["defects"]["segments"] == 1  # regular steps of the pattern: no restarts
    assert rep["defects"]["skips"] == 0 and rep["defects"]["gaps"] == 0
    assert any("5-or-6 controller periods" in w for w in rep["warnings"])


def test_calibrate_accepts_one_controller_grid_at_different_mean_rates(subsampled):
    # the fixture's calibrate exited 0 on these logs
    a, b = inspect(subsampled["cal"][0]), inspect(subsampled["cal"][2])
    assert a["logging"]["mean_step"] == pytest.approx(16 / 3, abs=0.2)  # 10.7 ms mean
    assert b["sample_time"] == pytest.approx(0.01)  # alone, every 5th period reads as 10 ms
    th = json.loads(subsampled["th"].read_text())
    assert th["config"]["sample_time"] == pytest.approx(2e-3)
    assert th["config"]["logging"]["steps"] == [5, 6]


def test_push_on_a_subsampled_log_is_found(subsampled):
    rep = detect(subsampled["push"], subsampled["th"])
    assert rep["status"] == "fault"
    f = rep["faults"][0]
    assert (f["joint"], f["type"]) == ("joint2", "actuator")
    assert abs(f["onset_offset"] - 2.0) <= 0.025  # within two logged steps (10-12 ms)
    assert detect(subsampled["healthy"], subsampled["th"])["status"] == "healthy"


# -- time units ------------------------------------------------------------------------------
def integer_time(src: Path, dst: Path, scale: float, offset: int = 0) -> Path:
    lines = src.read_text().splitlines()
    out = [lines[0]]
    for line in lines[1:]:
        head, _, rest = line.partition(",")
        out.append(f"{offset + int(round(float(head) * scale))},{rest}")
    dst.write_text("\n".join(out) + "\n")
    return dst


@pytest.mark.parametrize(
    "unit, scale, offset", [("ns", 1e9, 1_700_000_000_000_000_000), ("ms", 1e3, 0)]
)
def test_integer_time_columns_are_recognised(
    unit, scale, offset, faulty_runs, clean_thresholds, tmp_path
):
    seconds = tmp_path / "seconds.csv"
    write_log(faulty_runs["sensor"], seconds)
    path = integer_time(seconds, tmp_path / f"{unit}.csv", scale, offset)
    rep = inspect(path)
    assert rep["signals"]["time_unit"].startswith(unit)
    assert rep["sample_time"] == pytest.approx(T, rel=1e-9)
    assert rep["jitter"]["clean_clock"] and rep["defects"]["segments"] == 1
    got, want = detect(path, clean_thresholds), detect(seconds, clean_thresholds)
    assert got["status"] == want["status"] == "fault"
    assert got["faults"][0]["joint"] == want["faults"][0]["joint"] == "joint5"
    assert got["faults"][0]["onset_offset"] == pytest.approx(want["faults"][0]["onset_offset"])


def test_implausible_time_units_are_refused_naming_the_unit(faulty_runs, tmp_path):
    seconds = tmp_path / "seconds.csv"
    write_log(faulty_runs["sensor"], seconds)
    ns = integer_time(seconds, tmp_path / "ns.csv", 1e9)
    assert_one_line_error(run("inspect", "--time-unit", "s", str(ns)), "look like ns")
    assert_one_line_error(run("inspect", "--time-unit", "ms", str(ns)), "look like ns")
    for bad in ("nan", "inf"):
        assert run("inspect", "--sample-time", bad, str(ns)).exit_code == 2


def test_a_sample_counter_is_a_sample_index_with_sample_time(faulty_runs, tmp_path):
    seconds = tmp_path / "seconds.csv"
    write_log(faulty_runs["sensor"], seconds)
    path = integer_time(seconds, tmp_path / "index.csv", 1e3)  # 0, 1, 2, ...
    rep = inspect(path, "--sample-time", "0.002")
    assert rep["sample_time"] == 0.002 and rep["duration"] == pytest.approx(
        (faulty_runs["sensor"].samples - 1) * 0.002
    )
    assert "sample index" in rep["signals"]["time_unit"]


# -- ROS 2: commands without header stamps, recorded before or after the JointState ---------
def test_unstamped_commands_are_paired_on_the_header_clock(faulty_runs, clean_thresholds, tmp_path):
    sim = faulty_runs["actuator"]
    rng = np.random.default_rng(1)
    state = rng.uniform(0.1, 0.4, sim.samples) * T
    command = state + rng.uniform(-0.3, 0.3, sim.samples) * T  # before or after, at random
    mcap, csv = tmp_path / "run.mcap", tmp_path / "run.csv"
    write_log(sim, mcap, start_time=1.7e9, receive_delays=(state, command))
    write_log(sim, csv)

    rep = inspect(mcap)
    p = rep["pairing"]
    assert p["rule"] == "next" and "header clock" in p["clock"]
    assert p["one_command"] == sim.samples and p["no_command"] == 0
    assert p["log_time_offset_ms"] == pytest.approx(0.25, abs=0.03)
    assert not any("exactly one command" in w for w in rep["warnings"])
    assert rep["defects"]["missing_commands"] == 0

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert run("residuals", str(mcap), "-o", str(a)).exit_code == 0
    assert run("residuals", str(csv), "-o", str(b)).exit_code == 0
    ra = np.genfromtxt(a, delimiter=",", skip_header=1)[:, 1:]
    rb = np.genfromtxt(b, delimiter=",", skip_header=1)[:, 1:]
    np.testing.assert_array_equal(ra, rb)

    got, want = detect(mcap, clean_thresholds), detect(csv, clean_thresholds)
    assert got["status"] == want["status"] == "fault"

    def same(faults: list) -> list:
        clock = ("onset_time", "onset_iso", "end_time", "end_iso")  # the log's own clock
        return [{k: v for k, v in f.items() if k not in clock} for f in faults]

    assert same(got["faults"]) == same(want["faults"])  # the bag's epoch start, CSV's 0


# Host-stamped 1 kHz logs: Gaussian receive jitter of σ up to 0.25 T, clipped at 0.45 T (the
# stamps stay in order). What must hold: the clean log's verdict and, within 5 ms, its onset.
WIDE_JITTER = {
    "gauss 0.2T": lambda rng, n: np.clip(rng.normal(0.0, 0.2 * T, n), -0.45 * T, 0.45 * T),
    "gauss 0.25T": lambda rng, n: np.clip(rng.normal(0.0, 0.25 * T, n), -0.45 * T, 0.45 * T),
}


@pytest.fixture(scope="module")
def healthy_run():
    return simulate(SimConfig(seed=21, **move(8)))


@pytest.mark.parametrize("jitter", slow_unless(("gauss 0.25T",), list(WIDE_JITTER)))
@pytest.mark.parametrize("kind", ["sensor", "actuator", "healthy"])
def test_host_jitter_keeps_the_clean_logs_verdict_and_onset(
    jitter, kind, faulty_runs, healthy_run, clean_thresholds, clean_report, tmp_path
):
    sim = healthy_run if kind == "healthy" else faulty_runs[kind]
    truth = clean_report(sim)
    for seed in (3, 4):
        log = sim.to_joint_log("x")
        log.time = log.time + WIDE_JITTER[jitter](np.random.default_rng(seed), log.samples)
        path = tmp_path / f"jittered-{seed}.csv"
        write_log(log, path)
        report = detect(path, clean_thresholds)
        assert report["status"] == truth["status"], (seed, report["faults"])
        got = [(f["joint"], f["type"]) for f in report["faults"]]
        assert got == [(f["joint"], f["type"]) for f in truth["faults"]], (seed, got)
        for f, want in zip(report["faults"], truth["faults"]):
            assert abs(f["onset_offset"] - want["onset_offset"]) <= 5e-3 + 1e-9, seed
    if kind != "healthy":
        assert truth["faults"][0]["joint"] == "joint5" and truth["faults"][0]["type"] == kind
