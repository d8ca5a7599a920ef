"""Every output format reads back to the same samples, through mcap/rosbags and tdofdi's reader.

The samples are decoded by :func:`tests.readback.decode_samples`, a decoder independent of
tdofdi's reader.
"""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.errors import BadOptions
from tdofdi_cli.logs import read_log
from tdofdi_cli.simulate import SimConfig, simulate
from tdofdi_cli.writers import FORMATS, format_for, write_log

from .readback import decode_samples

NAMES = {
    "csv": "run.csv",
    "mcap": "run.mcap",
    "bag": "run.bag",
    "rosbag2-sqlite3": "run_sqlite3",
    "rosbag2-mcap": "run_mcap",
}


@pytest.fixture(scope="module")
def run():
    return simulate(
        SimConfig(duration=0.3, log_velocity=True, faults=("sensor:2:bias=0.01@0.1",)),
    )


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("velocity", [True, False])
def test_format_reads_back_directly(tmp_path, run, fmt, velocity):
    result = run if velocity else _without_velocity(run)
    path = tmp_path / NAMES[fmt]
    start = 0.0 if fmt == "csv" else 1.7e9
    assert (
        write_log(result, path, fmt if fmt.startswith("rosbag2") else None, start_time=start) == fmt
    )
    got = decode_samples(path, fmt)
    assert got["names"] == list(run.joints)
    np.testing.assert_array_equal(got["position"], result.q_measured)
    np.testing.assert_array_equal(got["torque"], result.torque_command)
    if velocity:
        np.testing.assert_array_equal(got["velocity"], result.velocity)
    else:
        assert got["velocity"] is None
    if fmt == "csv":
        np.testing.assert_array_equal(got["time"], result.time)
    else:
        stamps = 1_700_000_000 * 10**9 + np.arange(result.samples) * 1_000_000
        np.testing.assert_array_equal(got["time"], stamps)
        # the recorder's log times: state 50 µs, command 200 µs after the sample
        np.testing.assert_array_equal(got["state_log"], stamps + 50_000)
        np.testing.assert_array_equal(got["command_log"], stamps + 200_000)


def _without_velocity(result):
    from dataclasses import replace

    return replace(result, velocity=None)


@pytest.mark.parametrize("fmt", FORMATS)
def test_format_reads_back_through_tdofdi(tmp_path, run, fmt):
    path = tmp_path / NAMES[fmt]
    write_log(run, path, fmt, start_time=None if fmt == "csv" else 1.7e9)
    log = read_log(str(path), run.joints, want_velocity=True)
    np.testing.assert_array_equal(log.position, run.q_measured)
    np.testing.assert_array_equal(log.torque, run.torque_command)
    np.testing.assert_array_equal(log.velocity, run.velocity)
    np.testing.assert_array_equal(log.grid, np.arange(run.samples))
    assert log.sample_time == pytest.approx(1e-3, rel=1e-9)
    np.testing.assert_allclose(log.time, run.time, atol=1e-9)
    assert log.start_time == pytest.approx(0.0 if fmt == "csv" else 1.7e9, abs=1e-6)


def test_joint_log_writes_too(tmp_path, run):
    path = tmp_path / "copy.mcap"
    write_log(run.to_joint_log(), path)
    got = decode_samples(path, "mcap")
    np.testing.assert_array_equal(got["position"], run.q_measured)


def test_mcap_carries_the_truth(tmp_path, run):
    import json

    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    write_log(run, path)
    with open(path, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    truth = json.loads(meta["tdofdi"]["truth"])
    assert truth["faults"][0]["joint"] == "joint2"
    assert truth["faults"][0]["onset_offset"] == pytest.approx(0.1)


def test_format_from_name():
    assert format_for("a/b.CSV") == "csv"
    assert format_for("x.mcap") == "mcap" and format_for("x.bag") == "bag"
    assert format_for("folder", "rosbag2-mcap") == "rosbag2-mcap"
    with pytest.raises(BadOptions, match="cannot tell"):
        format_for("folder")
    with pytest.raises(BadOptions, match="unknown log format"):
        format_for("x.csv", "parquet")


def test_refuses_to_overwrite(tmp_path, run):
    path = tmp_path / "run.csv"
    path.write_text("precious")
    with pytest.raises(BadOptions, match="exists"):
        write_log(run, path)
    assert path.read_text() == "precious"
    write_log(run, path, overwrite=True)
    assert path.read_text().startswith("time,pos.joint1")
    # a folder that is not a ROS 2 bag is never replaced
    folder = tmp_path / "notabag"
    folder.mkdir()
    (folder / "keep.txt").write_text("x")
    with pytest.raises(BadOptions, match="not a ROS 2 bag"):
        write_log(run, folder, "rosbag2-sqlite3", overwrite=True)
    assert (folder / "keep.txt").exists()
    # a ROS 2 bag is replaced whole
    bag = tmp_path / "bag"
    write_log(run, bag, "rosbag2-sqlite3")
    write_log(run, bag, "rosbag2-mcap", overwrite=True)
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_failed_write_leaves_nothing(tmp_path, run):
    with pytest.raises(BadOptions, match="before the epoch"):
        write_log(run, tmp_path / "run.bag", start_time=-5.0)
    assert list(tmp_path.iterdir()) == []
