"""Logs as host recorders write them (tdofdi_cli/simulate/recorder.py), the user's way: every
log a file written by ``tdofdi simulate --recorder``, ``tdofdi calibrate`` and ``tdofdi
detect`` with their defaults on separate files. The figures over random draws of the whole
class are ``benchmarks/host_logs.py``'s (benchmarks/README.md, "Logs as host recorders
write them"); here, one robot and its recorders, fixed, so that a change shows.

- calibration on three fault-free runs recorded at 80, 160 and 300 Hz (logs at different
  rates calibrate together);
- an unseen fault-free run at 120 Hz is healthy;
- a 40 N m collision on the shoulder (0.5 s, rising over 0.1 s) and a 40 N m push on the arm
  at rest are each one actuator fault on that joint, onset within 0.1 s of the start;
- a 3 kg payload the model lacks is a fault;
- the same rows written in shuffled chunks give the same report as in order.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tdofdi_cli.logs import instants
from tdofdi_cli.simulate.recorder import Recorder, record

from .blockcases import streaming
from .helpers import run
from .workers import in_workers, tdofdi

__all__ = ["streaming"]  # the fixture, used by name

# The recorder of every log but its rate: receive jitter, a few late deliveries, repeated
# reads, 4-decimal positions, µs stamps.
HOST = "jitter=0.1,late=0.003,late_periods=3,repeats=0.01,decimals=4,torque_decimals=3"
MOVES = [  # (dq, duration, hold): quintic moves with a rest at the end
    ("0.6,0.5,-0.5,0.3,-0.8,0.9", "3", "1.5"),
    ("-0.5,0.6,0.4,-0.3,0.9,-0.7", "3.5", "1.5"),
    ("0.4,-0.5,0.6,0.2,0.7,0.8", "2.5", "1.5"),
    ("-0.6,-0.4,-0.5,0.4,-0.6,-0.9", "3", "2"),
]


def _simulate(out: Path, seed: int, move: int, rate: int, *extra: str) -> tuple[str, ...]:
    dq, duration, hold = MOVES[move]
    return (
        "-q", "simulate", "-o", str(out), "--seed", str(seed), "--dq", dq, "--duration",
        duration, "--hold", hold, "--recorder", f"rate={rate},{HOST}", "--truth",
        str(out.with_suffix(".json")), *extra,
    )  # fmt: skip


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("host")
    jobs = [
        _simulate(d / "cal-80.csv", 1, 0, 80),
        _simulate(d / "cal-160.csv", 2, 1, 160),
        _simulate(d / "cal-300.csv", 3, 2, 300),
        _simulate(d / "healthy.csv", 4, 3, 120),
        _simulate(d / "collision.csv", 5, 3, 120, "--fault", "actuator:2:push=40/0.1@1.2-1.7"),
        _simulate(d / "push.csv", 6, 3, 120, "--fault", "actuator:2:push=-40/0.2@3.5-4.3"),
        _simulate(d / "payload.csv", 7, 3, 120, "--payload-mass", "4"),
    ]
    for code, stderr in in_workers(tdofdi, jobs):
        assert code == 0, stderr
    r = run("-q", "calibrate", *(str(d / f"cal-{h}.csv") for h in (80, 160, 300)), "-o",
            str(d / "th.json"))  # fmt: skip
    assert r.exit_code == 0, r.stderr
    return d


def detect(folder: Path, *names: str) -> list[dict[str, Any]]:
    paths = [str(folder / n) for n in names]
    r = run("-q", "detect", "--thresholds", str(folder / "th.json"), "--format", "jsonl", *paths)
    assert r.exit_code in (0, 1), r.stderr
    return [json.loads(line) for line in r.stdout.splitlines()]


def test_logs_at_different_rates_calibrate_together(folder: Path) -> None:
    th = json.loads((folder / "th.json").read_text())
    steps = sorted(x["log_step"] for x in th["statistics"]["logs"])
    assert steps == pytest.approx([1 / 300, 1 / 160, 1 / 80], rel=0.1)
    assert th["config"]["observer"]["observer"] == "momentum"


def test_an_unseen_healthy_run_is_healthy(folder: Path) -> None:
    (rep,) = detect(folder, "healthy.csv")
    assert rep["status"] == "healthy", rep["faults"]
    assert rep["step_median"] == pytest.approx(1 / 120, rel=0.1)


@pytest.mark.parametrize("name", ["collision.csv", "push.csv"])
def test_an_external_torque_is_one_actuator_fault_at_its_start(folder: Path, name: str) -> None:
    (rep,) = detect(folder, name)
    truth = json.loads((folder / name).with_suffix(".json").read_text())["faults"][0]
    start, end = truth["onset_offset"], truth["end_offset"]
    near = [f for f in rep["faults"] if start - 0.1 <= f["onset_offset"] <= end + 0.5]
    assert len(near) == 1 and len(rep["faults"]) == 1, rep["faults"]
    f = near[0]
    assert (f["joint"], f["type"]) == ("joint2", "actuator")
    assert abs(f["onset_offset"] - start) <= 0.1


def test_a_payload_the_model_lacks_is_a_fault(folder: Path) -> None:
    (rep,) = detect(folder, "payload.csv")
    assert rep["status"] == "fault"
    assert all(f["type"] == "actuator" for f in rep["faults"])


def test_shuffled_rows_give_the_report_of_the_sorted_ones(folder: Path) -> None:
    import pandas as pd

    frame = pd.read_csv(folder / "collision.csv")
    ordered = frame.sort_values("time", kind="stable")
    ordered.to_csv(folder / "sorted.csv", index=False, float_format="%.17g")
    rng = np.random.default_rng(0)
    chunks = [ordered.iloc[a : a + 37] for a in range(0, len(ordered), 37)]
    rng.shuffle(chunks)
    pd.concat(chunks).to_csv(folder / "shuffled.csv", index=False, float_format="%.17g")
    a, b = detect(folder, "sorted.csv", "shuffled.csv")
    assert a["faults"] == b["faults"] and a["alarms"] == b["alarms"] and a["joints"] == b["joints"]
    assert any("sorted by time" in w for w in b["warnings"])


# -- the instants ---------------------------------------------------------------------------------
def _poller(rec: Recorder, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps sorted, true instants, readings) of a 20 s sum-of-sines motion of 3 joints
    sampled at 1 kHz and recorded by ``rec``, repeated rows dropped."""
    t = np.arange(0.0, 20.0, 1e-3)
    q = np.stack([0.5 * np.sin(2 * np.pi * f * t) for f in (0.2, 0.31, 0.43)], axis=1)
    rng = np.random.default_rng(seed)
    out = record(t, q, np.zeros_like(q), None, rec, rng)
    order = np.argsort(out.stamps, kind="stable")
    s, true, pos = out.stamps[order] - out.stamps.min(), out.instant[order], out.position[order]
    keep = np.r_[True, (np.diff(s) > 0) & np.any(np.diff(pos, axis=0) != 0, axis=1)]
    return s[keep], true[keep], pos[keep]


def _step_error(at: np.ndarray, true: np.ndarray) -> np.ndarray:
    """|error| of each step over its true length."""
    h = np.diff(true)
    return np.abs(np.diff(at) - h)[h > 0] / h[h > 0]


def test_a_late_delivery_and_its_queue_are_spread_back() -> None:
    s, true, _ = _poller(Recorder(rate=100.0, jitter=0.02, late=0.01, late_periods=3.0))
    raw = _step_error(s, true)
    step = float(np.median(np.diff(s)))
    at, _ = instants.anchored(s, step)
    spread = _step_error(at, true)
    assert raw.max() > 2.0  # a queue: steps of microseconds for ten milliseconds
    assert np.percentile(spread, 99.5) < 0.5 and np.median(spread) < 0.2


def test_a_queue_delivers_in_order_however_late() -> None:
    """Rows behind a late delivery are received after it and after each other: sorted by
    stamp, the rows are in the order they were sampled, with long Pareto delays too."""
    rng = np.random.default_rng(7)
    time = np.arange(20000) * 1e-3
    q = np.cumsum(np.ones((len(time), 1)), axis=0)
    rec = Recorder(rate=300.0, jitter=0.3, late=0.02, late_periods=5.0, stamp_resolution=0)
    out = record(time, q, q, None, rec, rng)
    order = np.argsort(out.stamps, kind="stable")
    assert np.all(np.diff(out.instant[order]) >= 0)
    assert np.diff(np.sort(out.stamps)).min() < 1e-4  # queues were there


def test_the_readings_tell_the_steps_of_a_poller_at_another_rate() -> None:
    # 233 Hz from 1 kHz: steps of 4 or 5 controller periods, stamps 4.3 ms apart
    s, true, q = _poller(Recorder(rate=233.0, jitter=0.05, decimals=6))
    step = float(np.median(np.diff(s)))
    at, cuts = instants.anchored(s, step)
    runs = instants.segments(at, step, cuts)
    told = instants.motion(instants.smoothed(at, step, runs), q, runs, 2e-5)
    assert np.median(_step_error(told, true)) < 0.25 * np.median(_step_error(at, true))
    assert instants.roughness(told, q, runs) < instants.roughness(at, q, runs)


def _placed(rec: Recorder, seed: int) -> tuple[Any, np.ndarray]:
    """The JointLog tdofdi reads from a 3-joint motion at 1 kHz that ``rec`` recorded, and
    each placed sample's true instant."""
    from tdofdi_cli.logs.defects import RawSamples, condition

    t = np.arange(0.0, 12.0, 1e-3)
    q = np.stack([0.5 * np.sin(2 * np.pi * f * t + f) for f in (0.2, 0.31, 0.43)], axis=1)
    out = record(t, q, np.zeros_like(q), None, rec, np.random.default_rng(seed))
    raw = RawSamples(
        time=out.stamps - out.stamps.min(), t0=0.0, position=out.position, torque=out.position
    )
    log = condition(raw, "poller", "test", ("a", "b", "c"))
    true = np.array(
        [out.instant[np.flatnonzero((out.position == p).all(axis=1))[0]] for p in log.position]
    )
    return log, true


@pytest.mark.slow
def test_a_poller_with_regular_stamps_is_placed_by_the_steps_its_readings_tell() -> None:
    """Loggers polling a 1 kHz controller at rates drawn from 110-900 Hz with clean stamps
    (samples 1-9 controller periods apart, stamps evenly spaced): in most draws the placed
    steps are at least twice as close to the true ones as the stamps' (where the readings
    cannot tell 6 ms steps from 7 ms ones, about as close), and never farther."""
    better = 0
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        rate = float(np.exp(rng.uniform(np.log(110.0), np.log(900.0))))
        rec = Recorder(rate=rate, jitter=0.0, latency=0.001, decimals=6, stamp_resolution=1e-6)
        log, true = _placed(rec, seed)
        h_true = np.diff(true)
        placed = np.abs(np.diff(log.time) - h_true).mean()
        stamps = np.abs(1.0 / rate - h_true).mean()
        assert placed <= 1.01 * stamps, (rate, placed, stamps)
        better += placed < 0.5 * stamps
    assert better >= 9


def test_a_long_poller_log_that_streams_is_placed_as_the_whole_log(
    tmp_path: Path, streaming: None
) -> None:
    """A poller's CSV long enough to stream (every CSV here): its clean grid is checked on
    its first rows' readings, and it is placed by the steps they tell, as read whole."""
    from tdofdi_cli.logs import read_log
    from tdofdi_cli.logs.stream import StreamedLog

    t = np.arange(0.0, 12.0, 1e-3)
    q = np.stack([0.5 * np.sin(2 * np.pi * f * t + f) for f in (0.2, 0.31, 0.43)], axis=1)
    rec = Recorder(rate=435.0, jitter=0.0, latency=0.001, decimals=6, stamp_resolution=1e-6)
    out = record(t, q, 0.1 * q, None, rec, np.random.default_rng(3))
    order = np.argsort(out.stamps, kind="stable")
    path = tmp_path / "poller.csv"
    with path.open("w") as f:
        f.write("time,pos.a,pos.b,pos.c,tau.a,tau.b,tau.c\n")
        for k in order:
            f.write(
                ",".join(
                    [
                        f"{out.stamps[k]:.6f}",
                        *(f"{x:.9g}" for x in out.position[k]),
                        *(f"{x:.9g}" for x in out.torque[k]),
                    ]
                )
            )
            f.write("\n")
    joints = ("a", "b", "c")
    streamed = read_log(str(path), joints, stream=True)
    whole = read_log(str(path), joints)
    assert not isinstance(streamed, StreamedLog)  # its time base needs its values
    np.testing.assert_array_equal(streamed.time, whole.time)
    regular = np.abs(np.diff(whole.time) - np.median(np.diff(whole.time))).max()
    assert regular > 0.5e-3  # placed on the steps the readings tell, not the stamps' grid


def test_late_deliveries_in_a_steady_log_do_not_make_a_finer_grid() -> None:
    """A 58 Hz logger, its stamps within 0.04 ms of its poll instants, but for rows delivered
    late, just before the next one (steps of 33 ms, then 1 ms): its step is its own, not a
    1.6 ms grid's (on which the late rows would sit one grid period after their
    predecessors, their velocity ten times too high)."""
    from tdofdi_cli.logs.defects import RawSamples, condition

    rng = np.random.default_rng(3)
    P = 1 / 57.8
    k = np.arange(700)
    true = k * P
    stamps = true + 0.002 + rng.normal(0.0, 4e-5, len(k))
    late = rng.choice(np.arange(5, 695), 6, replace=False)
    stamps[late] += 0.94 * P
    q = np.stack([0.5 * np.sin(2 * np.pi * f * true + f) for f in (0.2, 0.31, 0.43)], axis=1)
    raw = RawSamples(time=stamps - stamps[0], t0=0.0, position=q, torque=q)
    log = condition(raw, "late", "test", ("a", "b", "c"))
    assert log.sample_time == pytest.approx(P, rel=0.02)
    v = np.diff(log.position, axis=0) / np.diff(log.time)[:, None]
    assert np.abs(v).max() < 2 * np.pi * 0.43 * 0.5 * 1.5  # no velocity spike at the late rows


# -- many collisions in one log -------------------------------------------------------------------
# A 6-joint arm at 100 Hz on a host recorder (late rows, repeated reads, shuffled chunks, a
# 0.19 s stall), calibrated on one fault-free run of its program.
ROBOT_A = (
    "rate=100,jitter=0.05,late=0.03,late_periods=0.5,repeats=0.02,chunk=50,shuffle=0.3,"
    "decimals=4,torque_decimals=3,gaps_per_minute=1,gap_seconds=0.19/0.19"
)
PROGRAM = ("--robot", "ur10e", "--dq", "0.8,-0.6,0.7,0.5,-0.9,0.8", "--back", "--hold", "2")


def _collisions(seed: int, count: int) -> list[str]:
    """``count`` collisions at random: 0.45-0.7 s each on joints 1-4, 8-91 N m (4-15 on the
    wrist), 3.2-4.6 s apart."""
    rng = np.random.default_rng(seed)
    top = {1: 91.0, 2: 91.0, 3: 60.0, 4: 15.0}
    t, out = 3.0, []
    for _ in range(count):
        j = int(rng.integers(1, 5))
        size = float(rng.uniform(8.0 if j < 4 else 4.0, top[j])) * float(rng.choice([-1, 1]))
        length = float(rng.uniform(0.45, 0.7))
        out += ["--fault", f"actuator:{j}:push={size:.2f}/0.15@{t:.2f}-{t + length:.2f}"]
        t += float(rng.uniform(3.2, 4.6))
    return out


@pytest.fixture(scope="module")
def collisions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("collisions")
    common = (*PROGRAM, "--recorder", ROBOT_A)
    jobs = [
        ("-q", "simulate", "-o", str(d / "cal.csv"), "--seed", "11", "--duration", "18", *common),
        ("-q", "simulate", "-o", str(d / "healthy.csv"), "--seed", "13", "--duration", "14",
         *common),
        ("-q", "simulate", "-o", str(d / "coll.csv"), "--seed", "12", "--duration", "14",
         "--truth", str(d / "coll.json"), *common, *_collisions(5, 8)),
    ]  # fmt: skip
    for code, stderr in in_workers(tdofdi, jobs):
        assert code == 0, stderr
    r = run("-q", "calibrate", "--robot", "ur10e", str(d / "cal.csv"), "-o", str(d / "th.json"))
    assert r.exit_code == 0, r.stderr
    return d


def test_every_collision_of_a_log_is_one_actuator_fault_and_nothing_else(
    collisions: Path,
) -> None:
    """Eight collisions in one log, on four joints, several on the same joint: each is one
    actuator fault on its joint, onset within 0.1 s of its start, ended before the next
    collision on that joint; no other fault; the same program without them is healthy."""
    r = run("-q", "detect", "--thresholds", str(collisions / "th.json"), "--format", "jsonl",
            str(collisions / "coll.csv"), str(collisions / "healthy.csv"))  # fmt: skip
    coll, healthy = (json.loads(line) for line in r.stdout.splitlines())
    assert healthy["status"] == "healthy", healthy["faults"]
    truth = json.loads((collisions / "coll.json").read_text())["faults"]
    assert len(truth) == 8 and len({f["joint"] for f in truth}) >= 3
    faults = sorted(coll["faults"], key=lambda f: f["onset_offset"])
    assert len(faults) == len(truth), [(f["joint"], f["onset_offset"]) for f in faults]
    for f, c in zip(faults, sorted(truth, key=lambda c: c["onset_offset"])):
        assert (f["joint"], f["type"]) == (c["joint"], "actuator")
        assert abs(f["onset_offset"] - c["onset_offset"]) <= 0.1
        later = [
            g for g in truth if g["joint"] == c["joint"] and g["onset_offset"] > c["onset_offset"]
        ]
        if later and "end_offset" in f:
            assert f["end_offset"] < later[0]["onset_offset"]


# -- a controller logged by a PC at a fraction of its rate ----------------------------------------
# A 500 Hz controller whose torques carry 18 N m of Coulomb friction (motor currents), logged
# every 5 or 6 periods, and by a host recorder at 94 Hz with 1 ms stamps; pushes at rest.
ROBOT_B = ("--robot", "ur10e", "--sample-time", "0.002", "--back", "--hold", "1.5",
           "--payload-mass", "0.5")  # fmt: skip
B_MOVES = ("0.6,0.5,-0.5,0.3,-0.8,0.9", "-0.5,0.6,0.4,-0.3,0.9,-0.7", "0.4,-0.5,0.6,0.2,0.7,0.8",
           "-0.6,-0.4,-0.5,0.4,-0.6,-0.9")  # fmt: skip
B_HOST = ("--recorder", "rate=94,jitter=0.05,stamp_resolution=0.001,decimals=4")


def _b_run(out: Path, seed: int, host: bool, *extra: str) -> tuple[str, ...]:
    logging = B_HOST if host else ("--log-every", "5,6")
    return ("-q", "simulate", "-o", str(out), "--seed", str(seed), *ROBOT_B, "--dq",
            B_MOVES[seed % 4], "--duration", str(2 + seed % 3), "--friction-scale",
            f"1.{seed % 5}", *logging, *extra)  # fmt: skip


@pytest.mark.slow
def test_a_sub_sampled_controller_with_friction_calibrates_on_mixed_steps_and_finds_pushes(
    tmp_path: Path,
) -> None:
    """16 fault-free runs (14 logged every 5 or 6 periods, 2 by a 94 Hz host recorder with
    1 ms stamps) calibrate together; 11 unseen runs are healthy; a push at rest on the
    shoulder and one on the base are each one actuator fault on their joint, onset within
    0.1 s."""
    jobs = [_b_run(tmp_path / f"cal-{s}.csv", s, s > 14) for s in range(1, 17)]
    jobs += [_b_run(tmp_path / f"healthy-{s}.csv", s, s % 3 == 0) for s in range(21, 32)]
    for n, (joint, size, at) in enumerate([(2, 25, "7.5-8.5"), (1, -20, "7.8-8.6")], 1):
        jobs.append(
            _b_run(
                tmp_path / f"push-{n}.csv",
                40 + n,
                False,
                "--duration",
                "3",
                "--hold",
                "3",
                "--fault",
                f"actuator:{joint}:push={size}/0.2@{at}",
                "--truth",
                str(tmp_path / f"push-{n}.json"),
            )  # fmt: skip
        )
    for code, stderr in in_workers(tdofdi, jobs):
        assert code == 0, stderr
    cal = sorted(str(p) for p in tmp_path.glob("cal-*.csv"))
    r = run("-q", "calibrate", "--robot", "ur10e", *cal, "-o", str(tmp_path / "th.json"))
    assert r.exit_code == 0, r.stderr
    healthy = sorted(str(p) for p in tmp_path.glob("healthy-*.csv"))
    pushes = [str(tmp_path / "push-1.csv"), str(tmp_path / "push-2.csv")]
    r = run("-q", "detect", "--thresholds", str(tmp_path / "th.json"), "--format", "jsonl",
            *healthy, *pushes)  # fmt: skip
    reports = [json.loads(line) for line in r.stdout.splitlines()]
    assert [x["status"] for x in reports[:11]] == ["healthy"] * 11, [x["faults"] for x in reports]
    for rep, n in zip(reports[11:], (1, 2)):
        truth = json.loads((tmp_path / f"push-{n}.json").read_text())["faults"][0]
        assert len(rep["faults"]) == 1, rep["faults"]
        f = rep["faults"][0]
        assert (f["joint"], f["type"]) == (truth["joint"], "actuator")
        assert abs(f["onset_offset"] - truth["onset_offset"]) <= 0.1


def test_the_readings_instants_always_increase(monkeypatch: pytest.MonkeyPatch) -> None:
    """Readings whose steps drift from the stamps faster than the offsets' median follows
    (here: told 4.5 and 0.25 times the stamps' steps, in turns of 12 samples) would place
    samples out of order: that run keeps the instants it was given; a run whose steps agree
    is placed by them."""
    n = 200
    t = np.arange(n) * 1e-3
    q = np.zeros((n, 2))

    def told(tt: np.ndarray, qq: np.ndarray, moving_step: float) -> np.ndarray:
        h = np.diff(tt)
        wild = np.where((np.arange(len(h)) // 12) % 2 == 0, 4.5, 0.25) * h
        return wild if len(tt) > 100 else h * np.where(np.arange(len(h)) % 2 == 0, 0.8, 1.2)

    monkeypatch.setattr(instants, "implied_steps", told)
    runs = [(0, 150), (150, 200)]
    out = instants.motion(t, q, runs, 1e-4)
    assert np.all(np.diff(out) > 0)
    np.testing.assert_array_equal(out[:150], t[:150])  # the wild run: as given
    assert not np.allclose(out[150:], t[150:])  # the other: placed by its readings
