"""Every log format, written by tests/logfiles.py with the rosbags and mcap writers, read back
into the same JointLog."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs import read_log
from tdofdi_cli.logs.messages import Decoder

from .logfiles import (
    JOINTS,
    LATENCY_NS,
    T0_NS,
    TOPIC_FORMATS,
    N,
    T,
    fixed_order_messages,
    make,
    ros_message,
    rosbags_typestore,
    run_data,
    run_messages,
    write_mcap,
)


@pytest.fixture(scope="module")
def reference():
    t, q, v, tau = run_data()
    return q, tau


@pytest.mark.parametrize("fmt", ["csv", "rtde", *TOPIC_FORMATS])
def test_every_format_gives_the_same_samples(fmt, tmp_path, reference):
    q, tau = reference
    joints = JOINTS if fmt != "rtde" else JOINTS
    log = read_log(str(make(fmt, tmp_path)), joints, want_velocity=True)
    assert log.samples == N
    np.testing.assert_array_equal(log.grid, np.arange(N))
    np.testing.assert_allclose(log.sample_time, T, rtol=1e-7)  # CSV epoch stamps: 0.2 µs
    np.testing.assert_array_equal(log.position, q)
    np.testing.assert_array_equal(log.torque, tau)  # the command, not the measured effort
    assert log.velocity is not None
    assert log.defects["repeated_positions"] == 0 and log.defects["skips"] == 0
    if fmt in TOPIC_FORMATS:
        assert log.signals["position"]["topic"] == "/joint_states"
        assert log.signals["torque"]["topic"] == "/effort_controller/commands"
        assert not any("picked" in w for w in log.warnings)  # not a warning
        assert any("picked" in p for p in log.signals["picked"])


def test_format_from_content_not_extension(tmp_path):
    p = make("mcap-cdr", tmp_path)
    disguised = tmp_path / "log.csv"
    shutil.copy(p, disguised)
    assert read_log(str(disguised), JOINTS).format == "mcap"


def test_previous_pairing_takes_the_command_before(tmp_path, reference):
    q, tau = reference
    log = read_log(
        str(make("mcap-cdr", tmp_path)), JOINTS, torque_pairing="previous", time_source="log"
    )
    # Sample k (log time +0.05 ms) takes the command of sample k-1 (+0.2 ms the period before).
    assert np.isnan(log.torque).sum() == 0
    np.testing.assert_array_equal(log.torque, tau[: N - 1])
    assert log.samples == N - 1  # sample 0 has no earlier command: a gap at the start


def test_time_source_log_uses_receive_times(tmp_path):
    p = str(make("mcap-cdr", tmp_path))
    a = read_log(p, JOINTS, time_source="header")
    b = read_log(p, JOINTS, time_source="log")
    assert a.signals["time"] == "header stamps" and b.signals["time"] == "log times"
    assert abs((b.start_time - a.start_time) - 50e-6) < 1e-6


def test_measured_effort_only_when_named(tmp_path):
    t, q, v, tau = run_data()
    msgs = [m for m in run_messages(2) if m[1] != "/effort_controller/commands"]
    p = tmp_path / "no-command.mcap"
    write_mcap(p, messages=msgs)
    with pytest.raises(BadLog, match="measured effort of /joint_states is not used"):
        read_log(str(p), JOINTS)
    log = read_log(str(p), JOINTS, torque_topic="/joint_states")
    np.testing.assert_allclose(log.torque, tau + 3.0)
    assert any("measured effort" in w for w in log.warnings)


def test_ambiguous_positions_list_candidates(tmp_path):
    msgs = run_messages(2)
    extra = [
        (ln + 10, "/robot2/joint_states", mt, f) for ln, tp, mt, f in msgs if tp == "/joint_states"
    ]
    p = tmp_path / "two.mcap"
    write_mcap(p, messages=sorted(msgs + extra, key=lambda m: m[0]))
    with pytest.raises(BadLog) as err:
        read_log(str(p), JOINTS)
    text = str(err.value)
    assert "/robot2/joint_states" in text and "600 messages" in text and "Hz" in text
    log = read_log(str(p), JOINTS, position_topic="/robot2/joint_states")
    assert log.signals["position"]["topic"] == "/robot2/joint_states"


def test_named_topics_decode_only_those(tmp_path):
    p = str(make("bag", tmp_path))
    log = read_log(
        p, JOINTS, position_topic="/joint_states", torque_topic="/effort_controller/commands"
    )
    assert log.samples == N and not any("picked" in w for w in log.warnings)
    with pytest.raises(BadLog, match="no topic '/nope'"):
        read_log(p, JOINTS, position_topic="/nope")


def test_desired_joint_state_and_controller_state_commands(tmp_path):
    t, q, v, tau = run_data()
    base = [m for m in run_messages(2) if m[1] != "/effort_controller/commands"]
    desired = [
        (ln + 100_000, "/desired_joint_states", mt, {**f, "effort": f["effort"] - 3.0})
        for ln, tp, mt, f in base
        if tp == "/joint_states"
    ]
    p = tmp_path / "desired.mcap"
    write_mcap(p, messages=sorted(base + desired, key=lambda m: m[0]))
    log = read_log(str(p), JOINTS)
    assert log.signals["torque"]["topic"] == "/desired_joint_states"
    np.testing.assert_allclose(log.torque, tau, atol=1e-12)

    # control_msgs/JointTrajectoryControllerState, output.effort, CDR in a rosbag2 folder.
    from rosbags.rosbag2 import Writer

    from tdofdi_cli.logs.messages import CONTROLLER_STATE, typestore

    ts = typestore("cdr")
    St = ts.types[CONTROLLER_STATE]
    P = ts.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    D = ts.types["builtin_interfaces/msg/Duration"]
    H, Ti = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    z = np.zeros(0)

    def pt(eff):
        return P(
            positions=z,
            velocities=z,
            accelerations=z,
            effort=eff,
            time_from_start=D(sec=0, nanosec=0),
        )

    d = tmp_path / "ctrl"
    with Writer(d, version=8) as w:
        cj = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        cc = w.add_connection("/arm_controller/controller_state", CONTROLLER_STATE, typestore=ts)
        for ln, tp, mt, f in base:
            if tp != "/joint_states":
                continue
            w.write(cj, ln, ts.serialize_cdr(ros_message(ts, mt, f, 2), mt))
            k = round((f["stamp"] - T0_NS) / 1e6)
            sec, nsec = divmod(f["stamp"], 10**9)
            msg = St(
                header=H(stamp=Ti(sec=sec, nanosec=nsec), frame_id=""),
                joint_names=["wrist", "shoulder", "elbow"],
                reference=pt(z),
                feedback=pt(z),
                error=pt(z),
                output=pt(tau[k, [2, 0, 1]]),
                desired=pt(z),
                actual=pt(z),
            )
            w.write(cc, ln + LATENCY_NS, ts.serialize_cdr(msg, CONTROLLER_STATE))
    log = read_log(str(d), JOINTS)
    assert log.signals["torque"]["field"] == "output.effort"
    assert log.signals["pairing"].startswith("next command by header stamps")
    np.testing.assert_array_equal(log.torque, tau)


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_fast_path_equals_rosbags_deserialiser(encoding):
    ros = 2 if encoding == "cdr" else 1
    ts = rosbags_typestore(ros)
    for _, _, msgtype, f in run_messages(ros, n=30):
        data = (ts.serialize_cdr if ros == 2 else ts.serialize_ros1)(
            ros_message(ts, msgtype, f, ros), msgtype
        )
        dec = Decoder(msgtype, encoding)
        fast, slow = dec.decode(data), dec.decode_slow(data)
        assert dec.slow_count == 1  # the fast path took the first
        assert fast.stamp == slow.stamp and fast.names == slow.names
        for a, b in (
            (fast.position, slow.position),
            (fast.velocity, slow.velocity),
            (fast.effort, slow.effort),
        ):
            np.testing.assert_array_equal(a, b)


def test_csv_column_mapping(tmp_path, reference):
    q, tau = reference
    t = np.arange(N) * T
    lines = ["stamp_ns;q1;q2;q3;u1;u2;u3"]
    for k in range(N):
        lines.append(
            ";".join([str(int(T0_NS + k * 1e6))] + [repr(float(x)) for x in (*q[k], *tau[k])])
        )
    p = tmp_path / "mapped.txt"
    p.write_text("\n".join(lines) + "\n")
    log = read_log(str(p), JOINTS, columns="time=stamp_ns,time_unit=ns,pos=q{n},tau=u{n}")
    assert log.format == "csv-mapped" and log.samples == N
    np.testing.assert_array_equal(log.position, q)
    np.testing.assert_allclose(log.time, t, atol=1e-9)
    from tdofdi_cli.errors import BadOptions

    with pytest.raises(BadOptions):
        read_log(str(p), JOINTS, columns="pos=q1")
    with pytest.raises(BadLog, match="no column 'pos.shoulder'"):
        read_log(str(p), JOINTS)


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def test_checked_in_run_in_every_format_gives_identical_residuals():
    """fixtures/healthy_a*: one simulated run in five formats (see fixtures/README.md)."""
    from tdofdi_cli.model import NominalModel
    from tdofdi_cli.observer import ObserverConfig, compute_residuals

    model = NominalModel.load()
    names = [
        "healthy_a.csv",
        "healthy_a.mcap",
        "healthy_a.bag",
        "healthy_a_sqlite3",
        "healthy_a_mcap",
    ]
    logs = [read_log(str(FIXTURES / n), model.joints) for n in names]
    res = [compute_residuals(log, model, ObserverConfig()).values for log in logs]
    for n, log, r in zip(names[1:], logs[1:], res[1:]):
        np.testing.assert_array_equal(log.position, logs[0].position, err_msg=n)
        np.testing.assert_array_equal(log.torque, logs[0].torque, err_msg=n)
        np.testing.assert_array_equal(log.grid, logs[0].grid, err_msg=n)
        np.testing.assert_allclose(r, res[0], rtol=1e-9, atol=1e-9, err_msg=n)


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"chunk_size": 1 << 20},
        {"index_types": 0},
        {"use_chunking": False},
        {"compression": "lz4"},
        {"compression": "none"},
    ],
)
def test_mcap_batch_and_per_message_paths_agree(options, tmp_path, reference):
    from mcap.writer import CompressionType, IndexType

    q, tau = reference
    opts = dict(options)
    if "index_types" in opts:
        opts["index_types"] = IndexType.NONE
    if "compression" in opts:
        opts["compression"] = {"lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
            opts["compression"]
        ]
    p = tmp_path / "fixed.mcap"
    write_mcap(p, messages=fixed_order_messages(), **opts)
    log = read_log(str(p), JOINTS, want_velocity=True)
    np.testing.assert_array_equal(log.position, q)
    np.testing.assert_array_equal(log.torque, tau)
    np.testing.assert_array_equal(log.grid, np.arange(N))
    assert log.defects["damage"]["damaged"] is False


def test_mcap_damaged_chunk_is_skipped_and_later_chunks_read(tmp_path):
    p = tmp_path / "fixed.mcap"
    write_mcap(p, messages=fixed_order_messages())
    data = bytearray(p.read_bytes())
    i = len(data) // 3
    j = data.index(b"zstd", i)  # inside the next chunk's header: damage its compressed data
    data[j + 30 : j + 60] = bytes(30)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    log = read_log(str(bad), JOINTS)
    dmg = log.defects["damage"]
    assert dmg["damaged"] and "damaged chunks skipped" in dmg["error"]
    assert dmg["messages_lost"] and dmg["messages_lost"] > 0
    assert N * 0.8 < log.samples < N
    assert log.grid[-1] == N - 1  # chunks after the damage were read
    assert log.defects["gaps"] + log.defects["skips"] >= 1


@pytest.mark.parametrize("encoding", ["cdr", "ros1"])
def test_batch_decode_equals_one_by_one(encoding):
    """Fixed-layout messages (ROS 1: header.seq counting up) decoded as one batch."""
    ros = 2 if encoding == "cdr" else 1
    ts = rosbags_typestore(ros)
    msgs = [m for m in fixed_order_messages()[:200] if m[1] == "/joint_states"]
    rows = []
    for seq, (_, _, msgtype, f) in enumerate(msgs):
        msg = ros_message(ts, msgtype, f, ros)
        if ros == 1:
            msg.header.seq = seq
        rows.append(bytes((ts.serialize_cdr if ros == 2 else ts.serialize_ros1)(msg, msgtype)))
    mat = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(len(rows), -1)
    dec = Decoder("sensor_msgs/msg/JointState", encoding)
    batch = dec.decode_batch(mat)
    assert batch is not None
    for k, data in enumerate(rows):
        one = Decoder("sensor_msgs/msg/JointState", encoding).decode_slow(data)
        assert batch.stamps[k] == one.stamp and batch.names == one.names
        np.testing.assert_array_equal(batch.position[k], one.position)
        np.testing.assert_array_equal(batch.velocity[k], one.velocity)
        np.testing.assert_array_equal(batch.effort[k], one.effort)


def test_csv_with_blanks_after_the_commas(tmp_path):
    lines = ["time, pos.a, pos.b, tau.a, tau.b"]
    lines += [f"{k * 0.001}, {k * 0.01}, {k * 0.02}, 1.0, 2.0" for k in range(50)]
    p = tmp_path / "blanks.csv"
    p.write_text("\n".join(lines) + "\n")
    log = read_log(str(p), ("a", "b"))
    assert log.samples == 50 and log.position[1, 1] == 0.02
