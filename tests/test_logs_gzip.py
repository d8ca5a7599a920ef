"""gzip-compressed CSV logs: recognised by content (magic 1f 8b), read as the plain text is.

The vendored real logs (fixtures/real/*) are gzip-compressed; each is decompressed here to a
plain file and the two are read through the same path: the same samples, defects and report.
"""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.logs import read_log

from .conftest import KINOVA, PANDA_LOG, assert_one_line_error
from .helpers import run
from .logfiles import JOINTS, N, make

PANDA = tuple(f"panda_joint{i}" for i in range(1, 8))
GEN3 = tuple(f"joint_{i}" for i in range(1, 8))
GEN3_COLUMNS = "time=Time,time_unit=ms,pos=Position{n},tau=TorqueCur{n},vel=Velocity{n}"


def _gunzip(src: Path, dst: Path) -> Path:
    with gzip.open(src, "rb") as fh, open(dst, "wb") as out:
        shutil.copyfileobj(fh, out)
    return dst


def _gzip(src: Path, dst: Path) -> Path:
    dst.write_bytes(gzip.compress(src.read_bytes()))
    return dst


def _same(a, b) -> None:
    assert a.joints == b.joints and a.sample_time == b.sample_time
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.grid, b.grid)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.torque, b.torque)
    if a.velocity is None:
        assert b.velocity is None
    else:
        np.testing.assert_array_equal(a.velocity, b.velocity)
    assert a.defects == b.defects and a.warnings == b.warnings


def inspect_json(*args: str) -> dict:
    res = run("inspect", *args, "--format", "json")
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


@pytest.mark.parametrize("velocity", [True, False])  # every column parsed, or only some
def test_real_panda_gz_gives_the_plain_logs_samples(tmp_path, velocity):
    plain = _gunzip(PANDA_LOG, tmp_path / "panda.csv")
    gz = read_log(str(PANDA_LOG), PANDA, want_velocity=velocity)
    _same(gz, read_log(str(plain), PANDA, want_velocity=velocity))
    assert gz.format == "csv" and gz.samples > 19_000
    assert gz.defects["repeated_positions"] > 1000  # the real log's defects survive the trip


@pytest.mark.parametrize("layout", ["comma", "semicolon", "rtde"])
def test_gz_by_content_not_name_keeps_header_and_delimiter(tmp_path, layout):
    plain = make("rtde" if layout == "rtde" else "csv", tmp_path)
    if layout == "semicolon":
        semi = tmp_path / "semi.csv"
        semi.write_text(plain.read_text().replace(",", ";"))
        plain = semi
    named = _gzip(plain, tmp_path / "run.csv.gz")
    unnamed = _gzip(plain, tmp_path / "run.log")  # no telling extension
    ref = read_log(str(plain), JOINTS, want_velocity=True)
    assert ref.samples == N
    for p in (named, unnamed):
        _same(read_log(str(p), JOINTS, want_velocity=True), ref)


def test_inspect_on_gz_file_and_gz_stdin(tmp_path):
    plain = make("csv", tmp_path)
    gz = _gzip(plain, tmp_path / "run.csv.gz")
    ref = inspect_json(str(plain), "--joints", ",".join(JOINTS))
    rep = inspect_json(str(gz), "--joints", ",".join(JOINTS))
    assert rep["usable"] and rep["format"] == "csv"
    assert rep["size_bytes"] == gz.stat().st_size < plain.stat().st_size
    for key in ("samples", "sample_time", "defects", "signals", "joints", "warnings"):
        assert rep[key] == ref[key], key
    res = run("inspect", "-", "--format", "json", input=gz.read_bytes())
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["samples"] == ref["samples"]


def test_damaged_or_foreign_gz_is_one_line_error(tmp_path):
    plain = make("csv", tmp_path)
    data = gzip.compress(plain.read_bytes())
    cut = tmp_path / "cut.csv.gz"
    cut.write_bytes(data[: len(data) // 2])  # truncated: the stream ends early
    binary = tmp_path / "blob.gz"
    binary.write_bytes(gzip.compress(bytes(range(256)) * 64))  # gzip, but no CSV text inside
    for p, fragment in ((cut, "gzip"), (binary, "no CSV text")):
        res = run("inspect", str(p), catch_exceptions=True)
        assert_one_line_error(res, str(p), fragment)


@pytest.mark.parametrize("name", sorted(p.name for p in KINOVA.glob("*.csv.gz")))
def test_real_kinova_gz_read_with_a_column_mapping(tmp_path, name):
    gz = KINOVA / name
    rep = inspect_json(str(gz), "--joints", ",".join(GEN3), "--columns", GEN3_COLUMNS)
    assert rep["usable"] and rep["format"] == "csv-mapped"
    assert 1942 <= rep["samples"]["rows"] <= 6495  # the README's row counts
    assert abs(rep["sample_time"] - 1e-3) < 1e-9  # Time is the sample index, 1 ms apart
    plain = _gunzip(gz, tmp_path / "plain.csv")
    _same(
        read_log(str(gz), GEN3, want_velocity=True, columns=GEN3_COLUMNS),
        read_log(str(plain), GEN3, want_velocity=True, columns=GEN3_COLUMNS),
    )


def test_all_seven_kinova_recordings_are_vendored():
    assert len(list(KINOVA.glob("*.csv.gz"))) == 7
    assert (KINOVA / "LICENSE").is_file() and (KINOVA / "gen3.urdf").is_file()
    assert (PANDA_LOG.parent / "COPYING").is_file()


def test_the_text_size_of_a_gz_file_is_its_decompressed_size(tmp_path):
    from tdofdi_cli.logs.csvlog import text_size

    text = b"time,pos.joint1,tau.joint1\n" + b"".join(
        b"%.3f,1.570805,-7.815646\n" % (k * 1e-3) for k in range(150_000)
    )
    one = tmp_path / "one.csv.gz"
    one.write_bytes(gzip.compress(text))
    # two members, the last one short: its trailer alone records a few bytes of text
    two = tmp_path / "two.csv.gz"
    two.write_bytes(gzip.compress(text) + gzip.compress(b"150.000,1.5,0.1\n"))
    for path in (one, two):
        assert path.stat().st_size < len(text) / 5
        assert text_size(str(path)) == pytest.approx(len(text), rel=0.1)
    plain = tmp_path / "plain.csv"
    plain.write_bytes(text)
    assert text_size(str(plain)) == len(text)
