"""Truncated, damaged and foreign files: read what can be read, exit 2 only when nothing is."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs import read_log

from .helpers import run
from .logfiles import JOINTS, N, fixed_order_messages, make, write_bag1, write_mcap

ARGS = ["--joints", ",".join(JOINTS)]


def _cut(src: Path, dst: Path, frac: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * frac)])
    return dst


@pytest.mark.parametrize("fmt", ["mcap-cdr", "bag"])
def test_truncated_file_reads_what_is_there(fmt, tmp_path):
    p = make(fmt, tmp_path)
    cut = _cut(p, tmp_path / ("cut" + p.suffix), 0.6)
    log = read_log(str(cut), JOINTS)
    assert 0.3 * N < log.samples < N
    assert log.defects["damage"]["damaged"]
    assert any(w.startswith("file damaged") and "lost" in w for w in log.warnings)
    res = run("inspect", str(cut), *ARGS, "--format", "json")
    assert res.exit_code == 0
    rep = json.loads(res.stdout)
    assert rep["damage"]["damaged"] and rep["usable"]


def test_damaged_bytes_in_the_middle(tmp_path):
    for fmt in ("mcap-cdr", "bag"):
        p = make(fmt, tmp_path)
        b = bytearray(p.read_bytes())
        i = len(b) // 2
        b[i : i + 3000] = np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8).tobytes()
        bad = tmp_path / f"bad-{fmt}{p.suffix}"
        bad.write_bytes(bytes(b))
        log = read_log(str(bad), JOINTS)
        assert log.defects["damage"]["damaged"] and 0 < log.samples < N


@pytest.mark.parametrize("frac", [0.9, 0.5])
def test_truncated_rosbag2_sqlite(frac, tmp_path):
    d = make("rosbag2-sqlite3", tmp_path)
    db = next(d.glob("*.db3"))
    _cut(db, db, frac)
    log = read_log(str(d), JOINTS)
    dmg = log.defects["damage"]
    assert dmg["damaged"] and "malformed" in dmg["error"]
    assert 0 < log.samples < N and dmg["messages_lost"] > 0


@pytest.mark.parametrize("what", ["random", "cut-header", "empty", "zip", "folder"])
def test_nothing_usable_exits_2_without_traceback(what, tmp_path):
    if what == "random":
        p = tmp_path / "noise.mcap"
        p.write_bytes(os.urandom(20000))
    elif what == "cut-header":
        p = _cut(make("mcap-cdr", tmp_path), tmp_path / "head.mcap", 0.01)
    elif what == "empty":
        p = tmp_path / "empty.bag"
        p.write_bytes(b"")
    elif what == "zip":
        p = tmp_path / "log.csv"
        p.write_bytes(b"PK\x03\x04" + os.urandom(500))
    else:
        p = tmp_path / "dir"
        p.mkdir()
    for cmd in (["inspect", *ARGS], ["residuals"]):  # residuals: the built-in model
        res = run(*cmd, str(p))
        assert res.exit_code == 2, (cmd, res.output)
        assert "Traceback" not in res.output
        assert res.stderr.startswith("tdofdi: error:")
        if what in ("random", "zip", "folder"):
            assert "expected a CSV text log, an MCAP file" in res.stderr


def test_cut_off_bag_header_only(tmp_path):
    p = make("bag", tmp_path)
    cut = tmp_path / "tiny.bag"
    cut.write_bytes(p.read_bytes()[:40])
    with pytest.raises(BadLog, match="nothing usable"):
        read_log(str(cut), JOINTS)
    shutil.rmtree(tmp_path / "r2", ignore_errors=True)


@pytest.mark.parametrize("fmt", ["mcap-cdr", "mcap-ros1", "bag", "db3", "csv"])
def test_mangled_files_never_raise_anything_but_badlog(fmt, tmp_path):
    """Cuts, overwritten runs, scattered bytes, deleted runs: a result or a BadLog, no other
    exception (a wider version of this ran 240 mutations clean)."""
    from tdofdi_cli.errors import TdofdiError
    from tdofdi_cli.logs import inspect_log

    data = make(fmt, tmp_path).read_bytes()
    rng = np.random.default_rng(11)
    for trial in range(8):
        b = bytearray(data)
        kind = trial % 4
        i = int(rng.integers(0, len(b)))
        if kind == 0:
            b = b[:i]
        elif kind == 1:
            n = min(int(rng.integers(1, 200)), len(b) - i)
            b[i : i + n] = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        elif kind == 2:
            for j in rng.integers(0, len(b), 20):
                b[j] = int(rng.integers(0, 256))
        else:
            del b[i : i + int(rng.integers(1, 5000))]
        p = tmp_path / f"m{trial}.bin"
        p.write_bytes(bytes(b))
        for fn in (read_log, inspect_log):
            try:
                fn(str(p), JOINTS)
            except TdofdiError:
                pass


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_mcap_cut_inside_its_only_chunk_keeps_the_messages_before_the_cut(compression, tmp_path):
    from mcap.writer import CompressionType

    p = tmp_path / "one-chunk.mcap"
    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
        compression
    ]
    write_mcap(p, messages=fixed_order_messages(), chunk_size=1 << 24, compression=kind)
    cut = _cut(p, tmp_path / "cut.mcap", 0.7)
    log = read_log(str(cut), JOINTS)
    assert log.defects["damage"]["damaged"]
    assert 0.3 * N < log.samples < N


@pytest.mark.parametrize("compression", ["lz4", "bz2"])
def test_compressed_bag_cut_off_keeps_the_start_of_its_last_chunk(compression, tmp_path):
    """lz4 frames decode block by block (64 KB): the start of a cut chunk is kept. bz2 decodes
    only whole 900 KB blocks: a one-chunk bag cut off leaves nothing, said as such."""
    p = tmp_path / "c.bag"
    write_bag1(p, compression=compression)
    cut = _cut(p, tmp_path / "cut.bag", 0.7)
    if compression == "lz4":
        log = read_log(str(cut), JOINTS)
        assert log.defects["damage"]["damaged"] and 0.2 * N < log.samples < N
    else:
        with pytest.raises(BadLog, match="nothing usable"):
            read_log(str(cut), JOINTS)
