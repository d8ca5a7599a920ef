"""Logs named by URL: every command reads ``memory://`` and ``file://`` URLs
through fsspec as it reads local files, names the log by its URL, and gives an unreadable URL
its own one-line error report without costing the other logs. (``s3://`` and the other
object stores go through the same ``fsspec.open``; they need their own packages, s3fs and
the like, which the project does not install, so they are not tested here.)"""

from __future__ import annotations

import gc
import json
import tempfile
from pathlib import Path

import fsspec
import numpy as np
import pytest

from tdofdi_cli.logs.remote import is_url

from .conftest import closed_loop_log, write_csv
from .helpers import run


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Two calibration logs and three logs to check, on disk and in fsspec's memory store."""
    d = tmp_path_factory.mktemp("remote")
    files = {
        "cal0.csv": closed_loop_log(duration=0.6, seed=0),
        "cal1.csv": closed_loop_log(duration=0.6, seed=1),
        "sensor.csv": closed_loop_log(duration=0.6, seed=5, sensor=(4, 2e-4, 300)),
        "healthy.csv": closed_loop_log(duration=0.6, seed=5, scale=0.28),
    }
    mem = fsspec.filesystem("memory")
    for name, log in files.items():
        write_csv(d / name, log)
        mem.pipe(f"/fleet/{name}", (d / name).read_bytes())
    yield d
    mem.rm("/fleet", recursive=True)


def test_urls_are_told_from_paths():
    assert is_url("s3://bucket/robot/log.mcap") and is_url("file:///data/log.csv")
    assert not is_url("log.csv") and not is_url("/data/s3:/x.csv") and not is_url("-")


def test_calibrate_and_detect_from_urls_give_the_local_results(store, tmp_path):
    local_th, url_th = tmp_path / "local.json", tmp_path / "url.json"
    cal = ["cal0.csv", "cal1.csv"]
    result = run("-q", "calibrate", *(str(store / c) for c in cal), "-o", str(local_th))
    assert result.exit_code == 0, result.stderr
    result = run("-q", "calibrate", *(f"memory://fleet/{c}" for c in cal), "-o", str(url_th))
    assert result.exit_code == 0, result.stderr
    a, b = json.loads(local_th.read_text()), json.loads(url_th.read_text())
    assert a["lower"] == b["lower"] and a["upper"] == b["upper"]
    assert [x["log"] for x in b["leave_one_out"]] == [f"memory://fleet/{c}" for c in cal]

    names = ["sensor.csv", "missing.csv", "healthy.csv"]
    urls = [f"memory://fleet/{n}" for n in names]
    result = run("detect", "--thresholds", str(local_th), "--format", "jsonl", *urls)
    assert result.exit_code == 2, result.stderr  # the missing one; the others are reported
    got = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["log"] for r in got] == urls
    assert [r["status"] for r in got] == ["fault", "error", "healthy"]
    assert got[1]["error"] == "memory://fleet/missing.csv: no such file"
    assert "Traceback" not in result.stderr
    local = run("detect", "--thresholds", str(local_th), "--format", "jsonl", str(store / names[0]))
    want = json.loads(local.stdout)
    assert {k: v for k, v in got[0].items() if k != "log"} == {
        k: v for k, v in want.items() if k != "log"
    }


def test_file_urls_and_residuals_named_by_the_url(store, tmp_path):
    url = (store / "healthy.csv").as_uri()
    assert url.startswith("file://")
    out = tmp_path / "res.csv"
    result = run("-q", "residuals", url, "-o", str(out))
    assert result.exit_code == 0, result.stderr
    local = tmp_path / "res-local.csv"
    assert run("-q", "residuals", str(store / "healthy.csv"), "-o", str(local)).exit_code == 0
    assert out.read_text() == local.read_text()
    result = run("inspect", "--format", "json", url)
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["log"] == url
    assert str(Path("/tmp")) not in result.stdout.replace(url, "")  # no temporary copy's name


@pytest.mark.parametrize(
    ("url", "says"),
    [
        ("memory://fleet/none.mcap", "no such file"),
        ("nosuchprotocol://bucket/log.csv", "cannot read this URL"),
    ],
)
def test_an_unreadable_url_is_one_line_and_exit_2(store, url, says):
    result = run("inspect", url, catch_exceptions=True)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"tdofdi: error: {url}: {says}")
    assert "Traceback" not in result.output


def test_a_long_csv_log_named_by_url_is_read_block_by_block(tmp_path, monkeypatch):
    """A long CSV log is read twice, for its time base and then block by block
    (:mod:`tdofdi_cli.logs.stream`): from a URL, its local copy lives until the log is done
    with, and the report is the local file's."""
    import tdofdi_cli.logs.csvlog as csvlog
    from tdofdi_cli.logs import read_log
    from tdofdi_cli.logs.stream import StreamedLog
    from tdofdi_cli.model import NominalModel

    from .blockcases import EDGE
    from .synthetic import kinematic_log

    monkeypatch.setattr(csvlog, "CHUNKED_BYTES", 0)  # every CSV file is "long"
    monkeypatch.setattr(csvlog, "CHUNK_ROWS", 5000)
    model = NominalModel.load()
    healthy = write_csv(tmp_path / "healthy.csv", kinematic_log(model, np.arange(20000), seed=11))
    th = tmp_path / "th.json"
    assert run("-q", "calibrate", str(healthy), "-o", str(th)).exit_code == 0
    log = kinematic_log(model, np.arange(3 * EDGE + 500), seed=3)
    log.torque[EDGE + 7 :, 1] += 12.0  # an actuator fault in the second block, to the end
    long = write_csv(tmp_path / "long.csv", log)
    fsspec.filesystem("memory").pipe("/fleet/long.csv", long.read_bytes())
    url = "memory://fleet/long.csv"
    streamed = read_log(url, model.joints, stream=True)
    assert isinstance(streamed, StreamedLog) and streamed.path == url
    assert np.array_equal(streamed.rows(EDGE, EDGE + 10).torque, log.torque[EDGE : EDGE + 10])
    del streamed
    settings = tmp_path / "tdofdi.toml"
    settings.write_text(f"block_size = {EDGE}\n")
    got = {}
    for name in (str(long), url):
        result = run("detect", "--config", str(settings), "--thresholds", str(th), name)
        assert result.exit_code == 1, result.stderr
        got[name] = json.loads(result.stdout.replace(name, "LOG"))
    assert got[str(long)] == got[url]
    first = got[url]["faults"][0]
    assert (first["joint"], first["type"]) == ("joint2", "actuator")
    gc.collect()
    assert not list(Path(tempfile.gettempdir()).glob("tdofdi-url-*"))  # the copies are gone
