"""What one log, one worker or one container can do to a command never costs the others: the
inputs' bytes stay, every other log is reported, and what went wrong is one line naming the
cause, with no traceback and no internal error."""

from __future__ import annotations

import csv
import gc
import io
import json
from pathlib import Path

import pytest

from tests.conftest import assert_one_line_error, closed_loop_log, write_csv
from tests.helpers import processes, repeated_log, run


def assert_no_internal_error(result) -> None:
    assert "Traceback" not in result.stderr
    assert "internal error" not in result.stderr + result.stdout


# -- figures the readings cannot give ------------------------------------------------------------


@pytest.fixture(scope="module")
def td_thresholds(logs, tmp_path_factory) -> str:
    """Thresholds of the td observer (whose isolation finds the bias below, at its onset)."""
    path = tmp_path_factory.mktemp("td") / "td.json"
    healthy = [logs[f"healthy{i}"] for i in range(3)]
    result = run("-q", "calibrate", "--observer", "td", *healthy, "-o", str(path))
    assert result.exit_code == 0, result.stderr
    return str(path)


@pytest.fixture(scope="module")
def start_bias(tmp_path_factory) -> str:
    """A 10 mrad bias on joint2's reading from the log's second sample: no reading before
    the onset to measure the bias from."""
    d = tmp_path_factory.mktemp("start")
    return str(write_csv(d / "start.csv", closed_loop_log(seed=5, scale=0.28, sensor=(1, 1e-2, 1))))


@pytest.mark.parametrize("fmt", ["json", "jsonl", "csv", "table"])
def test_a_size_the_readings_cannot_give_is_null_with_its_reason_in_every_format(
    fmt, logs, td_thresholds, start_bias
):
    batch = [start_bias, logs["validation"], logs["sensor"]]
    before = [Path(p).read_bytes() for p in batch]
    result = run("-q", "detect", "--thresholds", td_thresholds, "--format", fmt, *batch)
    assert result.exit_code == 1, result.stderr
    assert_no_internal_error(result)
    assert "nan" not in result.stdout.lower().replace("unestimated", "")
    assert [Path(p).read_bytes() for p in batch] == before
    if fmt == "table":
        assert "size not estimated" in result.stdout
        assert "3 logs: 1 healthy, 2 fault, 0 error" in result.stdout
        return
    if fmt == "csv":
        rows = list(csv.DictReader(io.StringIO(result.stdout)))
        assert {r["log"] for r in rows} == set(batch)
        first = [r for r in rows if r["log"] == start_bias and r["kind"] == "fault"][0]
        assert first["size"] == ""
        return
    text = result.stdout
    reports = json.loads(text) if fmt == "json" else [json.loads(x) for x in text.splitlines()]
    assert [r["log"] for r in reports] == batch
    assert [r["status"] for r in reports] == ["fault", "healthy", "fault"]
    fault = reports[0]["faults"][0]
    assert (fault["joint"], fault["type"]) == ("joint2", "sensor")
    assert fault["size"] is None
    assert fault["unestimated"]["figures"] == ["size"]
    assert "onset" in fault["unestimated"]["reason"]
    assert reports[2]["faults"][0]["size"] is not None


def test_non_finite_figures_anywhere_in_a_report_are_null_and_said_to_be():
    from tdofdi_cli.report import finite

    report = {
        "log": "a.csv",
        "status": "fault",
        "duration": float("inf"),
        "faults": [{"joint": "joint1", "size": 1.0, "ratio": float("nan"), "unit": "N m"}],
        "alarms": [],
        "joints": [{"joint": "joint1", "status": "fault", "peak_over_threshold": float("nan")}],
        "warnings": [],
    }
    finite(report)
    json.dumps(report, allow_nan=False)
    assert report["duration"] is None
    assert report["faults"][0]["ratio"] is None
    assert report["faults"][0]["unestimated"]["figures"] == ["ratio"]
    assert report["joints"][0]["peak_over_threshold"] is None
    assert any("duration" in w for w in report["warnings"])
    assert any("joint1's peak_over_threshold" in w for w in report["warnings"])


@pytest.mark.parametrize("fmt", ["json", "jsonl", "csv", "table"])
def test_a_report_that_cannot_be_written_is_that_logs_error_not_the_batchs(fmt):
    from tdofdi_cli.detect import error_report
    from tdofdi_cli.report import render_stream

    good = {**error_report("good.csv", "x"), "status": "healthy", "sample_time": 0.001}
    good.pop("error")
    good.update(samples=10, duration=0.009, start_time=0.0)
    # a fault with no joint and a size that is no number: no format can write it
    bad = {**good, "log": "bad.csv", "status": "fault", "faults": [{"size": object()}]}
    reports = [bad, dict(good)]
    text = "".join(render_stream(iter(reports), fmt))
    assert reports[0]["status"] == "error"  # the caller's list sees it: the exit status
    assert "its report could not be written" in reports[0]["error"]
    assert reports[1]["status"] == "healthy"
    assert "good.csv" in text and "bad.csv" in text


# -- a worker that dies --------------------------------------------------------------------------


def die_on(signame: str, result, th) -> None:
    """``outputs`` of :func:`tdofdi_cli.parallel.detect_reports` (run in the worker after
    each log's detection) that kills its own worker with ``signame`` on the log named
    victim: a worker's death at a known log, whatever the machine's timing."""
    import os
    import resource
    import signal

    if Path(result.path).stem == "victim":
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # SIGBUS: no core file
        os.kill(os.getpid(), getattr(signal, signame))


@pytest.mark.parametrize("signame", ["SIGKILL", "SIGBUS"])
def test_a_worker_that_dies_costs_its_log_only(signame, logs, thresholds, tmp_path):
    import functools
    import shutil

    from tdofdi_cli.parallel import detect_reports
    from tdofdi_cli.pipeline import Analysis
    from tdofdi_cli.settings import Settings
    from tdofdi_cli.thresholds import load_thresholds

    victim = str(shutil.copy(logs["healthy1"], tmp_path / "victim.csv"))
    paths = [logs["sensor"], victim, logs["validation"], logs["actuator"], logs["healthy2"]]
    analysis = Analysis(Settings(), thresholds=load_thresholds(thresholds))
    reports = list(detect_reports(analysis, paths, 2, functools.partial(die_on, signame)))
    assert [r["log"] for r in reports] == paths
    assert [r["status"] for r in reports] == ["fault", "error", "healthy", "fault", "healthy"]
    assert signame in reports[1]["error"] and "worker process" in reports[1]["error"]
    assert "internal error" not in reports[1]["error"]


def _session(sid: int) -> list[str]:
    """The processes of session ``sid`` (running or defunct), as /proc/PID/stat lines."""
    return [stat for _, stat in processes(3, sid)]


def _children(pid: int) -> list[int]:
    return [child for child, _ in processes(1, pid)]


@pytest.fixture(scope="module")
def long_log(logs, tmp_path_factory) -> Path:
    """A log of 60 s: long enough that its worker is still at it when killed."""
    return repeated_log(logs["validation"], 60, tmp_path_factory.mktemp("long") / "long.csv")


def test_detect_jobs_2_reports_the_others_when_a_worker_is_killed_and_leaves_no_process(
    logs, thresholds, long_log
):
    """``tdofdi detect -j 2``, the worker of the first log killed by pid while it reads or
    detects it: that log's error names the signal, every other log is reported in order,
    and once the command exits no process of it is left, running or defunct."""
    import os
    import signal
    import subprocess
    import sys
    import time

    paths = [str(long_log), logs["sensor"], logs["validation"], logs["healthy2"]]
    before = [Path(p).read_bytes() for p in paths]
    cmd = [sys.executable, "-m", "tdofdi_cli", "-q", "detect", "-j", "2", "--format", "jsonl"]
    proc = subprocess.Popen(
        [*cmd, "--thresholds", thresholds, *paths],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,  # its processes: those of its session
    )
    first = None
    deadline = time.monotonic() + 120
    while first is None and time.monotonic() < deadline and proc.poll() is None:
        for child in _children(proc.pid):
            workers = _children(child)  # the forkserver's children: the workers, in order
            if workers:
                first = workers[0]  # handed the first log when it started
        time.sleep(0.01)
    assert first is not None, "no worker seen"
    time.sleep(0.3)
    os.kill(first, signal.SIGKILL)
    out, err = proc.communicate(timeout=300)
    left = _session(proc.pid)
    assert left == [], left
    assert proc.returncode == 2, err
    reports = [json.loads(line) for line in out.decode().splitlines()]
    assert [r["log"] for r in reports] == paths
    assert [r["status"] for r in reports] == ["error", "fault", "healthy", "healthy"]
    assert "SIGKILL" in reports[0]["error"]
    lines = err.decode().strip().splitlines()
    assert len(lines) == 1 and "SIGKILL" in lines[0] and str(long_log) in lines[0], lines
    assert "Traceback" not in err.decode() and "internal error" not in err.decode()
    assert [Path(p).read_bytes() for p in paths] == before


# -- paths a container names ---------------------------------------------------------------------


def _simulated_bag(folder: Path, fmt: str = "rosbag2-mcap", seed: int = 3, *force: str) -> Path:
    result = run("-q", "simulate", "-o", str(folder), "--format", fmt, "--duration", "1",
                 "--seed", str(seed), *force)  # fmt: skip
    assert result.exit_code == 0, result.stderr
    return folder


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    return _simulated_bag(tmp_path_factory.mktemp("bag") / "B")


@pytest.fixture(params=["parent", "absolute", "symlink"])
def escaping_bag(request, bag, tmp_path) -> tuple[Path, Path]:
    """A bag folder whose storage file is ``victim.mcap`` beside it: named ``../victim.mcap``,
    by its absolute path, or reached through a symbolic link in the folder."""
    import shutil

    folder = tmp_path / "B"
    shutil.copytree(bag, folder)
    victim = tmp_path / "victim.mcap"
    (folder / "B.mcap").rename(victim)
    meta = folder / "metadata.yaml"
    if request.param == "symlink":
        (folder / "B.mcap").symlink_to(victim)
    else:
        name = "../victim.mcap" if request.param == "parent" else str(victim)
        meta.write_text(meta.read_text().replace("  - B.mcap", f"  - {name}"))
    return folder, victim


def test_a_bag_naming_a_file_outside_its_folder_is_refused_and_that_file_kept(
    escaping_bag, logs, thresholds, tmp_path
):
    folder, victim = escaping_bag
    before = victim.read_bytes()
    out = run("detect", "--thresholds", thresholds, "--residuals-out", str(victim), str(folder))
    assert_one_line_error(out, str(victim), "one of the logs", "not overwriting it")
    assert victim.read_bytes() == before
    # read: that log's error names the file and the cause; the other log is reported
    out = run("-q", "detect", "--thresholds", thresholds, str(folder), logs["validation"])
    assert out.exit_code == 2
    assert_no_internal_error(out)
    reports = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["status"] for r in reports] == ["error", "healthy"]
    assert "outside the bag folder" in reports[0]["error"]
    assert "victim.mcap" in reports[0]["error"]
    for command in (["inspect"], ["residuals", "-o", str(tmp_path / "r.csv")]):
        out = run(*command, str(folder))
        assert_one_line_error(out, "outside the bag folder")
    assert victim.read_bytes() == before
    assert not (tmp_path / "r.csv").exists()


def test_the_guard_covers_the_files_a_bag_names_when_the_bag_is_named_by_its_metadata(
    escaping_bag, thresholds
):
    folder, victim = escaping_bag
    before = victim.read_bytes()
    meta = str(folder / "metadata.yaml")
    out = run("detect", "--thresholds", thresholds, "--residuals-out", str(victim), meta)
    assert_one_line_error(out, "one of the logs", "not overwriting it")
    out = run("detect", "--thresholds", thresholds, "--plot", str(folder / "p.png"), meta)
    assert_one_line_error(out, "inside one of the logs")
    assert victim.read_bytes() == before


@pytest.fixture(scope="module")
def urdf_thresholds(logs, tmp_path_factory) -> tuple[Path, str]:
    """Thresholds calibrated with --urdf: they name that URDF, and detect takes it."""
    from tdofdi_cli.robots import BUILTIN_ROBOTS, builtin_urdf_text

    d = tmp_path_factory.mktemp("urdf")
    urdf = d / "robot.urdf"
    urdf.write_text(builtin_urdf_text(BUILTIN_ROBOTS["puma560"]))
    th = str(d / "th.json")
    healthy = [logs["healthy0"], logs["healthy1"]]
    result = run("-q", "calibrate", "--urdf", str(urdf), *healthy, "-o", th)
    assert result.exit_code == 0, result.stderr
    return urdf, th


@pytest.mark.parametrize(
    "command",
    [["detect", "--residuals-out"], ["detect", "--plot"], ["residuals", "-o"], ["plot", "-o"]],
)
def test_an_output_never_overwrites_the_urdf_the_thresholds_name(command, urdf_thresholds, logs):
    urdf, th = urdf_thresholds
    before = urdf.read_bytes()
    out = run(*command, str(urdf), "--thresholds", th, logs["validation"])
    assert_one_line_error(out, "the URDF the thresholds name", "not overwriting it")
    assert urdf.read_bytes() == before


def test_simulate_force_on_a_bag_folder_replaces_the_bag_only(tmp_path):
    folder = _simulated_bag(tmp_path / "B", fmt="rosbag2-sqlite3")
    (folder / "notes.txt").write_text("the user's notes\n")
    (folder / "sub").mkdir()
    (folder / "sub" / "data.csv").write_text("1,2\n")
    victim = tmp_path / "victim.mcap"
    victim.write_bytes(b"not tdofdi's")
    _simulated_bag(folder, "rosbag2-mcap", 4, "--force")
    assert sorted(p.name for p in folder.iterdir()) == [
        "B.mcap", "metadata.yaml", "notes.txt", "sub"
    ]  # fmt: skip
    # the old bag's storage file went (B.db3); a file its metadata names outside stays
    meta = folder / "metadata.yaml"
    meta.write_text(meta.read_text().replace("  - B.mcap", "  - ../victim.mcap"))
    _simulated_bag(folder, "rosbag2-mcap", 5, "--force")
    assert victim.read_bytes() == b"not tdofdi's"
    assert (folder / "notes.txt").read_text() == "the user's notes\n"
    assert (folder / "sub" / "data.csv").read_text() == "1,2\n"
    assert run("inspect", "--format", "json", str(folder)).exit_code == 0


# -- CSV logs read in chunks, wide headers -------------------------------------------------------


def _edited(src: str, folder: Path, name: str, edit) -> str:
    lines = Path(src).read_text().splitlines()
    out = folder / name
    out.write_text("\n".join(edit(lines)) + "\n")
    return str(out)


def _inf_in(column: int):
    def edit(lines: list[str]) -> list[str]:
        cells = lines[300].split(",")
        cells[column] = "inf"
        lines[300] = ",".join(cells)
        return lines

    return edit


def _wide(lines: list[str]) -> list[str]:
    """7000 more columns (a header of some 77 kB) between the time and the joints' columns."""
    head, *rows = lines
    t, rest = head.split(",", 1)
    extra = ",".join(f"extra{i:05d}" for i in range(7000))
    return [f"{t},{extra},{rest}"] + [r.replace(",", "," * 7001, 1) for r in rows]


@pytest.mark.parametrize("streamed", [False, True], ids=["whole", "chunked"])
def test_a_csv_log_read_in_chunks_reads_as_a_short_one(
    streamed, logs, thresholds, tmp_path, monkeypatch
):
    """A CSV log read in chunks (from csvlog.CHUNKED_BYTES on: 64 MB, lowered here) gives
    what the same log read whole gives: an infinite time or position dropped with a
    warning, a header line longer than the first read found whole."""
    from tdofdi_cli.logs import csvlog

    src = logs["validation"]
    batch = [
        _edited(src, tmp_path, "inf-time.csv", _inf_in(0)),
        _edited(src, tmp_path, "inf-position.csv", _inf_in(2)),
        _edited(src, tmp_path, "wide.csv", _wide),
        src,
    ]
    assert len(Path(batch[2]).read_text().split("\n", 1)[0]) > csvlog.HEAD_BYTES
    before = [Path(p).read_bytes() for p in batch]
    if streamed:
        monkeypatch.setattr(csvlog, "CHUNKED_BYTES", 0)
    out = run("detect", "--thresholds", thresholds, "--format", "jsonl", *batch)
    assert out.exit_code == 0, out.stderr
    assert_no_internal_error(out)
    reports = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["status"] for r in reports] == ["healthy"] * 4
    samples = reports[3]["samples"]
    assert [r["samples"] for r in reports] == [samples - 1, samples - 1, samples, samples]
    assert "1 rows with an infinite time" in " ".join(reports[0]["warnings"])
    assert "1 rows with an infinite position" in " ".join(reports[1]["warnings"])
    assert [Path(p).read_bytes() for p in batch] == before


def test_a_header_line_past_the_limit_is_refused_naming_the_cause(tmp_path, monkeypatch):
    from tdofdi_cli.logs import csvlog

    monkeypatch.setattr(csvlog, "HEADER_BYTES", 2**20)
    path = tmp_path / "no-lines.csv"
    path.write_text("time," + ",".join(f"c{i}" for i in range(200_000)))  # 1.4 MB, one line
    gc.collect()  # what earlier tests left to the collector is not this command's to report
    out = run("inspect", str(path))
    assert_one_line_error(out, "no header line within the first 1 MiB")


# -- rows without readings ---------------------------------------------------------------------


@pytest.mark.parametrize("pattern", ["every 2nd", "every 3rd", "random 10 %", "a block"])
def test_rows_without_readings_leave_the_other_rows_at_their_stamps(
    pattern, logs, thresholds, tmp_path
):
    """Positions emptied on some rows (stamps intact): the rows left keep their stamps, so the
    log's duration, the fault's joint, type and onset are those of the whole log."""
    import numpy as np

    with open(logs["actuator"], newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    n = len(body)
    rng = np.random.default_rng(len(pattern))
    drop = {
        "every 2nd": np.arange(1, n, 2),
        "every 3rd": np.arange(1, n, 3),
        "random 10 %": np.flatnonzero(rng.random(n) < 0.1),
        "a block": np.arange(200, 260),
    }[pattern]
    drop = drop[drop < n - 1]
    pos = [i for i, name in enumerate(header) if name.startswith("pos.")]
    for r in drop:
        for i in pos:
            body[r][i] = "nan"
    path = tmp_path / "holes.csv"
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows([header, *body])
    whole = json.loads(run("-q", "detect", "--thresholds", thresholds, logs["actuator"]).stdout)
    result = run("-q", "detect", "--thresholds", thresholds, str(path))
    assert_no_internal_error(result)
    report = json.loads(result.stdout)
    assert report["duration"] == pytest.approx(whole["duration"], abs=2e-3)
    assert report["samples"] == n - len(drop)
    first = report["faults"][0]
    truth = whole["faults"][0]
    assert (
        (first["joint"], first["type"]) == (truth["joint"], truth["type"]) == ("joint3", "actuator")
    )
    assert first["onset_offset"] == pytest.approx(truth["onset_offset"], abs=0.01)
    assert {f["joint"] for f in report["faults"]} == {"joint3"}
