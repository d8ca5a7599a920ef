"""Long MCAP files and bags stream (``tdofdi_cli.logs.topicstream``): the
time base from the topics' times, the samples' usability from a second reading, the values
block by block; ``tdofdi detect`` then reports what the whole-log path reports.

Every log is written to disk as an MCAP file (tdofdi's own writer, or rosbags' messages in an
MCAP container where the layout differs), thresholds come from ``tdofdi calibrate``, and the
two paths are compared on ``tdofdi detect --format json``'s output: the streamed one with
every file "long" (``STREAMED_BYTES = 0``), 5000-message reading chunks and 8192-row blocks
(edges at gaps, at fault onsets, inside events; a fault to the end of the log), the
whole-log one with the defaults. Memory is the benchmark's to show
(``python benchmarks/end_to_end.py --only mcap-rss``).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs import spill, topicstream
from tdofdi_cli.logs.stream import StreamedLog
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.model import NominalModel
from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings
from tdofdi_cli.writers import write_log

from .blockcases import EDGE, block_case, defective
from .helpers import run, slow_unless
from .synthetic import kinematic_log


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.load()


@pytest.fixture(scope="module")
def thresholds(model, tmp_path_factory) -> Path:
    """Thresholds from ``tdofdi calibrate`` on a healthy MCAP log."""
    d = tmp_path_factory.mktemp("th")
    healthy = d / "healthy.mcap"
    write_log(kinematic_log(model, np.arange(20000), seed=11, full=True), healthy)
    th = d / "th.json"
    r = run("-q", "calibrate", str(healthy), "-o", str(th), catch_exceptions=True)
    assert r.exit_code == 0, r.output
    return th


def _configs(tmp: Path) -> tuple[Path, Path]:
    small, plain = tmp / "small.toml", tmp / "plain.toml"
    small.write_text(f"block_size = {EDGE}\n")
    plain.write_text("")
    return small, plain


def _detect(config: Path, th: Path, path: Path, *opts: str) -> tuple[int, str]:
    args = ["detect", "--config", str(config), "--thresholds", str(th), "--format", "json"]
    r = run(*args, *opts, str(path))
    return r.exit_code, r.stdout


def _both(monkeypatch, tmp: Path, th: Path, path: Path, *opts: str, settings=None):
    """(streamed, whole): exit code and stdout of ``tdofdi detect`` each way, and whether
    the streamed run's log streamed (read with ``settings``, those of ``opts``). Streamed,
    every array of the log's length is file-backed (as a long log's are)."""
    small, plain = _configs(tmp)
    monkeypatch.setattr(topicstream, "STREAMED_BYTES", 0)
    monkeypatch.setattr(topicstream, "CHUNK_MESSAGES", 5000)
    paged_from = spill.PAGED_FROM
    monkeypatch.setattr(spill, "PAGED_FROM", 0)
    streamed = _detect(small, th, path, *opts)
    monkeypatch.setattr(spill, "PAGED_FROM", paged_from)
    try:
        analysis = Analysis(settings or Settings())
        did = isinstance(analysis.read(str(path), stream=True), StreamedLog)
    except BadLog:
        did = False
    monkeypatch.setattr(topicstream, "STREAMED_BYTES", 2**62)
    whole = _detect(plain, th, path, *opts)
    return streamed, whole, did


def _written(model, tmp: Path, name: str) -> Path:
    case = name if name != "fault to the end" else "onsets at edges"
    log, _, _ = block_case(model, case, full=True)
    if name == "jitter":  # stamps within ±0.2 periods of their grid points
        rng = np.random.default_rng(5)
        log = replace(log, time=log.time + rng.uniform(-0.2, 0.2, log.samples) * 1e-3)
    path = tmp / (name.replace(" ", "-") + ".mcap")
    write_log(log, path)
    return path


CASES = ["gaps at edges", "onsets at edges", "events across edges", "jitter"]


# One case of each sweep in the quick suite (the block edges' cases each run quick on CSV in
# test_blocks.py); the others with ``-m slow``.
@pytest.mark.parametrize("name", slow_unless(("onsets at edges",), CASES))
def test_a_streamed_mcap_log_gives_the_whole_logs_report(
    model, thresholds, tmp_path, monkeypatch, name
):
    """JointState positions paired with unstamped Float64MultiArray commands (tdofdi's
    writer: the position topic's header clock)."""
    path = _written(model, tmp_path, name)
    streamed, whole, did = _both(monkeypatch, tmp_path, thresholds, path)
    assert did
    assert streamed == whole
    report = json.loads(whole[1])[0]
    assert report["status"] == "fault" or name == "events across edges"
    assert report["faults"] or report["alarms"]
    if name == "onsets at edges":  # an actuator fault from row EDGE to the end of the log
        first = report["faults"][0]
        assert (first["joint"], first["type"]) == ("joint2", "actuator")
        assert abs(first["onset_offset"] - EDGE * 1e-3) <= 2e-3


# stream (a reading repeated with its own stamp on a clean clock, without logged velocities,
# is a sample: its values do not decide it)
DEFECTS = ["nan rows", "implausible", "repeated", "repeated positions"]
# read whole: sorting moves rows; a repeated reading (positions and torques) needs them
WHOLE = ["out of order", "repeated reading"]


@pytest.mark.parametrize("name", slow_unless(("repeated", "out of order"), DEFECTS + WHOLE))
def test_defects_stream_or_are_read_whole_with_the_same_report(
    model, thresholds, tmp_path, monkeypatch, name
):
    log, _, _ = block_case(model, "onsets at edges", full=True)
    path = tmp_path / "defective.mcap"
    write_log(defective(log, name), path)
    streamed, whole, did = _both(monkeypatch, tmp_path, thresholds, path)
    assert did == (name in DEFECTS)
    assert streamed == whole
    report = json.loads(whole[1])[0]
    assert report["status"] == "fault"
    if name != "repeated positions":
        assert report["warnings"]


def _commands_as_joint_states(path: Path, log: JointLog, missing: list[int]) -> None:
    """An MCAP log whose commands are the effort of a stamped JointState topic
    (``/joint_commands``: paired on header stamps), some of them missing."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    msgtype = "sensor_msgs/msg/JointState"
    empty = np.empty(0)
    gone = set(missing)
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="tests")
        text = ts.generate_msgdef(msgtype, ros_version=2)[0].encode()
        sid = w.register_schema(name=msgtype, encoding="ros2msg", data=text)
        chans = {
            topic: w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
            for topic in ("/joint_states", "/joint_commands")
        }
        stamps = 1_700_000_000_000_000_000 + np.round(log.time * 1e9).astype(np.int64)
        for k, stamp in enumerate(stamps.tolist()):
            sec, nsec = divmod(stamp, 1_000_000_000)
            hdr = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="")
            names = list(log.joints)
            state = JointState(
                header=hdr,
                name=names,
                position=log.position[k].copy(),
                velocity=empty,
                effort=empty,
            )
            cmd = JointState(
                header=hdr, name=names, position=empty, velocity=empty, effort=log.torque[k].copy()
            )
            for topic, msg, lag in (
                ("/joint_states", state, 50_000),
                ("/joint_commands", cmd, 200_000),
            ):
                if topic == "/joint_commands" and k in gone:
                    continue
                data = bytes(ts.serialize_cdr(msg, msgtype))
                w.add_message(
                    chans[topic], log_time=stamp + lag, data=data, publish_time=stamp + lag
                )
        w.finish()


def test_a_stamped_command_topic_paired_on_header_stamps(model, thresholds, tmp_path, monkeypatch):
    """Commands on a JointState topic whose name says so, paired on header stamps; samples
    whose command is missing are gaps (one at a block edge)."""
    log, _, _ = block_case(model, "onsets at edges", full=True)
    path = tmp_path / "commands.mcap"
    _commands_as_joint_states(path, log, missing=[EDGE - 1, EDGE + 700, 3 * EDGE])
    streamed, whole, did = _both(monkeypatch, tmp_path, thresholds, path)
    assert did and streamed == whole
    report = json.loads(whole[1])[0]
    assert report["status"] == "fault"
    assert any("no command" in w for w in report["warnings"])
    jlog = Analysis(Settings()).read(str(path))
    assert jlog.defects["missing_commands"] == 3
    assert jlog.signals["pairing"] == "next command by header stamps"


@pytest.mark.parametrize("damage", slow_unless(("truncated",), ["truncated", "damaged chunk"]))
def test_damaged_files_give_the_same_report_streamed(
    model, thresholds, tmp_path, monkeypatch, damage
):
    """A recording cut off at 70 % of its bytes, or bytes overwritten inside a chunk: what
    remains is detected, and the report says the file was damaged, either way."""
    path = _written(model, tmp_path, "fault to the end")
    data = bytearray(path.read_bytes())
    if damage == "truncated":
        data = data[: int(len(data) * 0.7)]
    else:
        mid = len(data) // 2
        data[mid : mid + 64] = bytes(64)
    path.write_bytes(bytes(data))
    streamed, whole, did = _both(monkeypatch, tmp_path, thresholds, path)
    assert did and streamed == whole
    report = json.loads(whole[1])[0]
    assert report["damage"]["damaged"]
    assert report["status"] == "fault"


def test_an_empty_remainder_is_the_same_error_streamed(model, thresholds, tmp_path, monkeypatch):
    path = _written(model, tmp_path, "fault to the end")
    path.write_bytes(path.read_bytes()[:3000])
    streamed, whole, _ = _both(monkeypatch, tmp_path, thresholds, path)
    assert streamed == whole
    assert streamed[0] == 2 and json.loads(streamed[1])[0]["status"] == "error"


@pytest.mark.parametrize("fmt", ["bag", "rosbag2-sqlite3"])
def test_bags_stream_too(model, thresholds, tmp_path, monkeypatch, fmt):
    log, _, _ = block_case(model, "gaps at edges", full=True)
    path = tmp_path / ("log.bag" if fmt == "bag" else "log-bag2")
    write_log(log, path, format=fmt)
    streamed, whole, did = _both(monkeypatch, tmp_path, thresholds, path)
    assert did and streamed == whole
    assert json.loads(whole[1])[0]["status"] == "fault"


def test_residuals_stream_from_an_mcap_log(model, tmp_path, monkeypatch):
    """``tdofdi residuals`` on a streamed MCAP log writes the whole log's text."""
    path = _written(model, tmp_path, "gaps at edges")
    small, plain = _configs(tmp_path)
    out = {}
    for name, config, limit in (("streamed", small, 0), ("whole", plain, 2**62)):
        monkeypatch.setattr(topicstream, "STREAMED_BYTES", limit)
        csv = tmp_path / f"{name}.csv"
        args = ["residuals", "--config", str(config), str(path), "-o", str(csv)]
        r = run(*args)
        assert r.exit_code == 0, r.output
        out[name] = csv.read_bytes()
    assert out["streamed"] == out["whole"]


@pytest.mark.parametrize("room", [True, False], ids=["spilled", "decoded again"])
def test_a_streamed_mcap_logs_values_are_the_whole_logs(model, tmp_path, monkeypatch, room):
    """rows, fill, first_change and materialize read the values the whole log holds: from
    the temporary file the second reading spilled them to, or, without room for it, from
    the file decoded again."""
    from tdofdi_cli.logs.spill import Spill

    log, _, _ = block_case(model, "gaps at edges", full=True)
    log = defective(log, "nan rows")
    path = tmp_path / "log.mcap"
    write_log(log, path)
    monkeypatch.setattr(topicstream, "CHUNK_MESSAGES", 3000)
    monkeypatch.setattr(topicstream, "STREAMED_BYTES", 0)
    if not room:
        monkeypatch.setattr(topicstream, "spill_budget", lambda: 0)
    analysis = Analysis(Settings())
    streamed = analysis.read(str(path), stream=True)
    whole = analysis.read(str(path))
    assert isinstance(streamed, StreamedLog) and not isinstance(whole, StreamedLog)
    assert isinstance(streamed.source, Spill) == room
    assert np.array_equal(streamed.time, whole.time) and np.array_equal(streamed.grid, whole.grid)
    assert streamed.warnings == whole.warnings
    assert json.dumps(streamed.defects, sort_keys=True) == json.dumps(whole.defects, sort_keys=True)
    assert streamed.signals == whole.signals
    m = streamed.materialize()
    assert np.array_equal(m.position, whole.position) and np.array_equal(m.torque, whole.torque)
    part = streamed.rows(EDGE - 10, 2 * EDGE + 10)
    assert np.array_equal(part.position, whole.position[EDGE - 10 : 2 * EDGE + 10])
    assert np.array_equal(part.torque, whole.torque[EDGE - 10 : 2 * EDGE + 10])
    streamed.fill(100, 200)
    assert np.array_equal(streamed.position[100:200], whole.position[100:200])
    assert not streamed.position[300:400].any()  # rows not read hold zeros
    assert streamed.first_change(2, 5, 50) == whole.first_change(2, 5, 50)


def _with_velocity(log: JointLog) -> JointLog:
    return replace(log, velocity=np.gradient(log.position, log.time, axis=0))


def test_logged_velocities_stream(model, tmp_path, monkeypatch):
    """``--velocity logged``: a sample whose velocity is missing or implausible is a gap, in
    both paths (the velocities' own screen and usable rows in the streamed one)."""
    healthy = tmp_path / "healthy.mcap"
    write_log(_with_velocity(kinematic_log(model, np.arange(20000), seed=11, full=True)), healthy)
    th = tmp_path / "th.json"
    args = ["-q", "calibrate", "--velocity", "logged", str(healthy), "-o", str(th)]
    r = run(*args)
    assert r.exit_code == 0, r.output
    log, _, _ = block_case(model, "onsets at edges", full=True)
    log = _with_velocity(log)
    log.velocity[[EDGE - 2, 2 * EDGE + 5], 3] = np.nan
    log.velocity[3 * EDGE + 11, 0] = 1e300
    path = tmp_path / "velocity.mcap"
    write_log(log, path)
    logged = replace(Settings(), velocity="logged")
    streamed, whole, did = _both(
        monkeypatch, tmp_path, th, path, "--velocity", "logged", settings=logged
    )
    assert did and streamed == whole
    report = json.loads(whole[1])[0]
    assert report["status"] == "fault"
    assert any("velocity beyond" in w for w in report["warnings"])
