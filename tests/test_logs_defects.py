"""Log defects, each alone and all combined: found, counted, and kept out of the residuals."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs import read_log
from tdofdi_cli.logs.defects import RawSamples, condition

from .logfiles import JOINTS, run_messages, write_mcap

T = 0.001
N = 2000


def clean(n: int = N, t0: float = 1.7e9):
    """A smooth 3-joint run at 1 kHz with logged velocities (time relative to t0)."""
    k = np.arange(n)
    t = k * T
    q = np.stack([0.8 * np.sin(1.5 * t + i) for i in range(3)], axis=1)
    v = np.stack([1.2 * np.cos(1.5 * t + i) for i in range(3)], axis=1)
    u = np.stack([5 * np.sin(2 * t + i) for i in range(3)], axis=1)
    return t, q, v, u


def log_of(t, q, v, u, **kw):
    raw = RawSamples(time=t.copy(), t0=0.0, position=q.copy(), torque=u.copy(), velocity=v)
    return condition(raw, "test", "test", JOINTS, **kw)


def test_clean_log_has_no_defects():
    log = log_of(*clean())
    d = log.defects
    assert log.samples == N and d["placement"] == "timestamps" and d["jitter"]["clean_clock"]
    for key in (
        "nan_rows",
        "out_of_order",
        "repeated_stamps",
        "repeated_positions",
        "skips",
        "gaps",
    ):
        assert d[key] == 0, key
    assert log.segments() == [(0, N)] and log.warnings == []


def test_nan_rows_are_gaps():
    t, q, v, u = clean()
    q[500, 1] = np.nan
    u[900:903] = np.nan
    log = log_of(t, q, v, u)
    assert log.defects["nan_rows"] == 4
    assert len(log.segments()) == 3
    assert log.samples == N - 4


def test_out_of_order_stamps_are_sorted():
    t, q, v, u = clean()
    idx = np.arange(N)
    idx[[700, 701]] = idx[[701, 700]]
    log = log_of(t[idx], q[idx], v[idx], u[idx])
    assert log.defects["out_of_order"] == 1
    np.testing.assert_array_equal(log.position, q)
    assert log.segments() == [(0, N)]


def test_repeated_stamps_and_positions_dropped():
    t, q, v, u = clean()
    rows = np.insert(np.arange(N), [300, 800, 800], [299, 799, 799])
    tt = t[rows].copy()
    tt[300] = t[299] + 0.0004  # a repeat of the positions with its own (PC) stamp
    log = log_of(tt, q[rows], v[rows], u[rows])
    assert log.defects["repeated_stamps"] == 2  # rows 800, 801 repeat row 799's stamp
    assert log.defects["repeated_positions"] == 1
    np.testing.assert_array_equal(log.position, q)
    assert log.segments() == [(0, N)]


def test_a_whole_repeated_row_among_regular_stamps_is_dropped():
    """A host recorder that reads the same state twice, the second read stamped late among
    otherwise regular stamps (a clean clock): positions and torques all repeat, and the row
    is dropped; a slow joint's identical positions through a coarse encoder, whose torques
    change, stay samples."""
    t, q, _, u = clean()
    rows = np.insert(np.arange(N), 700, 699)  # row 700 reads row 699's state again
    tt = t[rows].copy()
    tt[700] = t[699] + 0.9 * T  # delivered late; row 701 follows 0.1 T after it
    log = log_of(tt, q[rows], None, u[rows])
    assert log.defects["jitter"]["clean_clock"] is True
    assert log.defects["repeated_positions"] == 1 and log.samples == N
    np.testing.assert_array_equal(log.position, q)
    slow = q.copy()
    slow[:, 0] = np.round(slow[:, 0], 2)  # coarse: runs of identical readings while it moves
    assert log_of(t, slow, None, u).samples == N


def test_one_joint_moving_alone_has_its_repeats_dropped():
    """Only joint 0 moves (the others at rest, their torques zero, as in a single-joint
    sweep): a row where it alone changed is a sample, one where it repeats is a repeat."""
    t, q3, _, _ = clean()
    rng = np.random.default_rng(1)
    tt = np.sort(t + rng.normal(0, 0.2 * T, N))  # a jittery host clock
    q = np.zeros((N, 7))  # seven joints: two of them may be faulty (defects.faulty_joints)
    q[:, 0] = q3[:, 0]
    rows = np.insert(np.arange(N), [400, 1300], [399, 1299])
    stamps = np.insert(tt, [400, 1300], [tt[399] + 0.5 * T, tt[1299] + 0.5 * T])
    raw = RawSamples(time=stamps, t0=0.0, position=q[rows], torque=np.zeros((N + 2, 7)))
    log = condition(raw, "test", "test", tuple(f"j{i}" for i in range(7)))
    assert log.defects["repeated_positions"] == 2 and log.samples == N


def test_rest_and_frozen_sensor_are_not_repeats():
    t, q, v, u = clean()
    q[1000:1050] = q[1000]  # frozen reading while the velocity says it moves: a fault
    log = log_of(t, q, v, u)
    assert log.defects["repeated_positions"] == 0 and log.samples == N


def test_gaps_and_skips_from_timestamps():
    t, q, v, u = clean()
    keep = np.ones(N, bool)
    keep[[400, 1200, 1201]] = False  # skips of 2 and 3 periods
    keep[1500:1600] = False  # a gap
    log = log_of(t[keep], q[keep], None if v is None else v[keep], u[keep])
    d = log.defects
    assert d["skips"] == 2 and d["skipped_samples"] == 3
    assert d["gaps"] == 1 and d["gap_samples"] == 100
    np.testing.assert_array_equal(log.grid, np.flatnonzero(keep))
    assert len(log.segments()) == 4


def test_jitter_and_skips_hidden_from_timestamps_found_by_velocities():
    """A PC logger: jittered stamps, and skipped robot samples the stamps do not show."""
    t, q, v, u = clean()
    rng = np.random.default_rng(3)
    keep = np.ones(N, bool)
    skipped = rng.choice(np.arange(10, N - 10), 60, replace=False)
    keep[skipped] = False
    grid = np.flatnonzero(keep)
    m = len(grid)
    pc_t = np.arange(m) * T + rng.normal(0, 0.25e-3, m)  # one row per PC period
    pc_t = np.sort(pc_t)
    log = log_of(pc_t, q[keep], v[keep], u[keep])
    d = log.defects
    assert d["placement"] == "velocities" and not d["jitter"]["clean_clock"]
    assert d["skipped_samples"] + d["gap_samples"] == 60
    np.testing.assert_array_equal(log.grid, grid - grid[0])
    # Without velocities, the readings themselves tell the steps (instants.motion): half of
    # them within 5 % of a period of the true ones and 99 % within half a period, the skips
    # two periods long, where the stamps' own steps are off by their jitter (0.25 T each).
    log2 = log_of(pc_t, q[keep], None, u[keep])
    assert log2.defects["placement"] == "motion"
    err = np.abs(np.diff(log2.time) - np.diff(grid) * T)
    assert np.median(err) < 0.05 * T and np.percentile(err, 99) < 0.5 * T
    assert np.median(np.abs(np.diff(pc_t) - np.diff(grid) * T)) > 0.15 * T


def test_all_defects_combined():
    t, q, v, u = clean()
    rng = np.random.default_rng(5)
    keep = np.ones(N, bool)
    keep[[100, 900, 901]] = False  # skips
    keep[1300:1340] = False  # gap
    truth = np.flatnonzero(keep)
    rows = np.insert(truth, [50, 600], [truth[49], truth[599]])  # repeated samples
    # A PC logger's stamps: one row per 0.7 .. 1.3 ms, blind to the robot's skips and gaps.
    tt = np.cumsum(rng.uniform(0.7e-3, 1.3e-3, len(rows)))
    qq, vv, uu = q[rows].copy(), v[rows].copy(), u[rows].copy()
    qq[700, 0] = np.nan  # a NaN row
    order = np.arange(len(rows))
    order[[200, 201]] = order[[201, 200]]  # two rows recorded out of order
    log = log_of(tt[order], qq[order], vv[order], uu[order])
    d = log.defects
    assert d["repeated_positions"] == 2
    assert d["nan_rows"] == 1
    assert d["out_of_order"] == 1
    assert d["placement"] == "velocities" and not d["jitter"]["clean_clock"]
    assert d["skips"] == 3 and d["gaps"] == 1  # two skips and the NaN row's
    # Every kept sample sits at its true grid index (relative to the first).
    idx = [int(np.flatnonzero((q == p).all(axis=1))[0]) for p in log.position]
    np.testing.assert_array_equal(log.grid, np.array(idx) - idx[0])


def test_sample_time_given_and_epoch_stamps():
    t, q, v, u = clean()
    log = log_of(t, q, v, u, sample_time=0.001)
    assert log.sample_time == 0.001
    # Epoch-based stamps (as a CSV would give them): estimate stays exact to 1e-9 relative.
    raw = RawSamples(time=(t + 1.7e9) - 1.7e9, t0=1.7e9, position=q, torque=u, velocity=v)
    log = condition(raw, "x", "x", JOINTS)
    assert abs(log.sample_time - T) < 1e-12 and log.start_time == 1.7e9


def test_too_few_samples():
    t, q, v, u = clean(3)
    with pytest.raises(BadLog, match="usable samples"):
        log_of(t, q, v, u)


def test_csv_defects_end_to_end(tmp_path):
    t, q, v, u = clean(500)
    frame = {"time": t + 1.7e9}
    for i, j in enumerate(JOINTS):
        frame[f"pos.{j}"] = q[:, i]
        frame[f"tau.{j}"] = u[:, i]
    df = pd.DataFrame(frame)
    df = pd.concat([df.iloc[:200], df.iloc[199:200], df.iloc[201:]])  # repeat + skip
    df.iloc[300, 1] = np.nan
    p = tmp_path / "d.csv"
    df.to_csv(p, index=False, float_format="%.17g")
    log = read_log(str(p), JOINTS)
    assert log.defects["repeated_stamps"] == 1 and log.defects["nan_rows"] == 1
    assert log.defects["skips"] >= 1


def test_topic_log_with_defects(tmp_path):
    """MCAP: a dropped message (skip), a duplicate (repeat), a swapped pair (out of order)."""
    msgs = run_messages(2, skip={100, 300, 301}, dup={200})
    js = [i for i, m in enumerate(msgs) if m[1] == "/joint_states"]
    a, b = js[400], js[401]
    msgs[a], msgs[b] = msgs[b], msgs[a]  # recorded out of order
    p = tmp_path / "d.mcap"
    write_mcap(p, messages=msgs)
    log = read_log(str(p), JOINTS)
    d = log.defects
    assert d["repeated_stamps"] == 1
    assert d["skips"] == 2 and d["skipped_samples"] == 3
    assert d["missing_commands"] == 0  # the duplicate is dropped before pairing
    assert d["out_of_order"] == 1


def test_coarse_encoder_on_a_clean_clock_is_not_a_repeat():
    """A slow arm through a 1 µrad encoder reads the same value twice: real samples."""
    t, q, v, u = clean()
    q = np.round(q * 0.0002 / 1e-6) * 1e-6  # 5000x smaller motion, quantised to 1 µrad
    assert ((np.diff(q, axis=0) == 0).all(axis=1)).any()
    log = log_of(t, q, None, u)
    assert log.defects["repeated_positions"] == 0 and log.samples == N


def test_velocities_in_other_units_are_not_used_for_placement():
    t, q, v, u = clean()
    rng = np.random.default_rng(2)
    pc_t = np.cumsum(rng.uniform(0.6e-3, 1.4e-3, N))
    log = log_of(pc_t, q, np.degrees(v), u)  # deg/s logged as if rad/s
    assert log.defects["placement"] != "velocities"
    assert any("do not match the position increments" in w for w in log.warnings)
