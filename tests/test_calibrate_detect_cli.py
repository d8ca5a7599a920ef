"""``tdofdi calibrate`` and ``tdofdi detect`` end to end through click's CliRunner.

Small closed-loop logs from ``conftest.closed_loop_log`` (1 s at 1 kHz), written as CSV once
per session (conftest's ``logs`` and ``thresholds``, which other modules use too): three
fault-free runs on different trajectories, one with a sensor bias on joint5, one with an
actuator offset on joint3.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from .conftest import CLI_ONSET as ONSET  # sample of the injected faults
from .conftest import PUMA_JOINTS
from .helpers import jsonl, png_size, run


# -- calibrate ------------------------------------------------------------------------------
def test_calibrate_writes_thresholds(thresholds, logs):
    data = json.loads(Path(thresholds).read_text())
    assert data["tdofdi_thresholds"] == 1
    assert data["config"]["model"]["joints"] == list(PUMA_JOINTS)
    assert data["config"]["sample_time"] == pytest.approx(1e-3)
    n = len(data["components"])
    assert data["components"][:12] == [f"r_pos.{j}" for j in PUMA_JOINTS] + [
        f"r_tau.{j}" for j in PUMA_JOINTS
    ]
    assert len(data["lower"]) == len(data["upper"]) == n
    assert all(lo < 0 < hi for lo, hi in zip(data["lower"], data["upper"]))
    assert [x["log"] for x in data["leave_one_out"]] == [logs[f"healthy{i}"] for i in range(3)]


def test_calibrate_refuses_to_overwrite_without_force(thresholds, logs):
    before = Path(thresholds).read_text()
    result = run("calibrate", logs["healthy0"], "-o", thresholds)
    assert result.exit_code == 2
    assert "exists" in result.stderr and "--force" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert Path(thresholds).read_text() == before
    # --force replaces it (with thresholds from one log: a different file)
    result = run("-q", "calibrate", logs["healthy0"], "-o", thresholds, "--force")
    assert result.exit_code == 0, result.stderr
    assert Path(thresholds).read_text() != before
    Path(thresholds).write_text(before)  # the session's thresholds, for the other tests


def test_calibrate_without_logs_is_an_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = run("calibrate")
    assert result.exit_code == 2
    assert "no calibration logs" in result.stderr


# -- detect: exit codes ----------------------------------------------------------------------
def test_exit_0_when_every_log_is_healthy(thresholds, logs):
    result = run("detect", "--thresholds", thresholds, logs["validation"], logs["healthy1"])
    assert result.exit_code == 0, result.stdout + result.stderr
    reports = jsonl(result.stdout)  # not a terminal: jsonl
    assert [r["status"] for r in reports] == ["healthy", "healthy"]
    assert all(j["status"] == "ok" for r in reports for j in r["joints"])


def test_exit_1_on_a_fault_with_its_joint_type_and_onset(thresholds, logs):
    result = run("detect", "--thresholds", thresholds, logs["sensor"], logs["actuator"])
    assert result.exit_code == 1, result.stderr
    sensor, actuator = jsonl(result.stdout)
    assert sensor["status"] == actuator["status"] == "fault"
    f = sensor["faults"][0]
    assert (f["joint"], f["type"], f["unit"]) == ("joint5", "sensor", "rad")
    assert f["onset_offset"] == pytest.approx(ONSET * 1e-3, abs=3e-3)
    assert f["size"] == pytest.approx(2e-4, rel=0.3)
    f = actuator["faults"][0]
    assert (f["joint"], f["type"], f["unit"]) == ("joint3", "actuator", "N m")
    assert f["onset_offset"] == pytest.approx(ONSET * 1e-3, abs=3e-3)
    joints = {j["joint"]: j["status"] for j in actuator["joints"]}
    assert joints["joint3"] == "fault"


@pytest.mark.parametrize("first", ["fault", "healthy"])
def test_a_reader_that_stops_early_leaves_every_logs_verdict_in_the_exit_status(
    thresholds, logs, first
):
    """``tdofdi detect ... | head -c 10``: the pipe closes after the first bytes; the logs
    after that are still detected, and the status is 1 for a fault in any of them."""
    import subprocess
    import sys

    order = [logs["sensor"], logs["healthy1"]]
    if first == "healthy":
        order.reverse()
    cmd = [sys.executable, "-m", "tdofdi_cli", "-q", "detect", "--format", "jsonl"]
    proc = subprocess.Popen(
        [*cmd, "--thresholds", str(thresholds), *map(str, order)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.read(10)
    proc.stdout.close()  # as head does
    err = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.wait(timeout=300) == 1, err
    assert "Traceback" not in err


@pytest.mark.parametrize("command", ["detect", "calibrate"])
def test_a_closed_stderr_changes_neither_the_output_nor_the_status(
    thresholds, logs, tmp_path, command
):
    """``2>&-``: the warnings and progress have nowhere to go; the report, the thresholds
    file and the exit status are those of an open stderr."""
    import os
    import subprocess
    import sys

    base = [sys.executable, "-m", "tdofdi_cli"]
    if command == "detect":
        args = ["detect", "--format", "jsonl", "--thresholds", str(thresholds)]
        args += [str(logs["healthy1"]), str(logs["sensor"])]
    else:
        args = ["calibrate", str(logs["healthy1"]), str(logs["validation"])]
        args += ["-o", str(tmp_path / "th.json")]
    closed = subprocess.run(
        [*base, *args], stdout=subprocess.PIPE, preexec_fn=lambda: os.close(2), timeout=300
    )
    if command == "calibrate":
        os.replace(tmp_path / "th.json", tmp_path / "closed.json")
    open_ = subprocess.run([*base, *args], capture_output=True, timeout=300)
    assert closed.returncode == open_.returncode == (1 if command == "detect" else 0)
    if command == "detect":
        assert closed.stdout == open_.stdout
        assert [r["status"] for r in jsonl(closed.stdout.decode())] == ["healthy", "fault"]
    else:
        a = json.loads((tmp_path / "closed.json").read_text())
        b = json.loads((tmp_path / "th.json").read_text())
        assert a["upper"] == b["upper"]


def test_exit_2_on_an_unreadable_log_and_the_others_still_reported(thresholds, logs, tmp_path):
    bad = tmp_path / "broken.csv"
    bad.write_text("time,pos.joint1\n0,zero\n")
    missing = str(tmp_path / "missing.csv")
    result = run("detect", "--thresholds", thresholds, logs["sensor"], str(bad), missing)
    assert result.exit_code == 2
    reports = jsonl(result.stdout)
    assert [r["log"] for r in reports] == [logs["sensor"], str(bad), missing]
    assert [r["status"] for r in reports] == ["fault", "error", "error"]
    assert reports[1]["error"] and reports[2]["error"]
    assert "broken.csv" in result.stderr and "missing.csv" in result.stderr
    assert "Traceback" not in result.stderr


def test_mismatched_thresholds_say_what_differs(thresholds, logs):
    result = run("detect", "--thresholds", thresholds, "--momentum-gain", "30", logs["validation"])
    assert result.exit_code == 2
    (report,) = jsonl(result.stdout)
    assert report["status"] == "error"
    assert "momentum_gain" in report["error"] and "30" in report["error"]
    assert "thresholds do not match" in result.stderr
    # another model: its joints differ
    result = run("detect", "--thresholds", thresholds, "--joints", "joint1,joint2", logs["sensor"])
    assert result.exit_code == 2
    assert "joints" in jsonl(result.stdout)[0]["error"]


def test_unreadable_thresholds_file_is_one_line(logs, tmp_path):
    bad = tmp_path / "th.json"
    bad.write_text("{not json")
    result = run("detect", "--thresholds", str(bad), logs["validation"])
    assert result.exit_code == 2
    assert result.stdout == ""
    assert len(result.stderr.strip().splitlines()) == 1 and "not JSON" in result.stderr


# -- detect: formats -------------------------------------------------------------------------
def test_formats_json_jsonl_csv_table(thresholds, logs):
    args = ["detect", "--thresholds", thresholds, logs["sensor"], logs["validation"]]
    as_jsonl = jsonl(run(*args, "--format", "jsonl").stdout)
    as_json = json.loads(run(*args, "--format", "json").stdout)
    assert as_json == as_jsonl
    for r in as_json:
        for key in ("log", "status", "sample_time", "samples", "start_time", "faults", "alarms"):
            assert key in r
        assert [j["joint"] for j in r["joints"]] == list(PUMA_JOINTS)
    rows = list(csv.DictReader(io.StringIO(run(*args, "--format", "csv").stdout)))
    assert [(r["log"], r["status"], r["joint"], r["type"]) for r in rows] == [
        (logs["sensor"], "fault", "joint5", "sensor"),
        (logs["validation"], "healthy", "", ""),
    ]
    assert float(rows[0]["onset_offset"]) == pytest.approx(as_json[0]["faults"][0]["onset_offset"])
    table = run(*args, "--format", "table").stdout
    assert "FAULT" in table and "HEALTHY" in table and "mrad" in table
    assert sum(line.strip().startswith("joint") for line in table.splitlines()) == 2 * (6 + 1)


def test_stdout_carries_only_the_report(thresholds, logs):
    """With ``-v`` the core's log lines go to stderr; stdout is the log's report, one JSON
    line, and nothing else."""
    result = run("-v", "detect", "--thresholds", thresholds, logs["sensor"])
    assert result.exit_code == 1, result.stderr
    (report,) = jsonl(result.stdout)
    assert report["log"] == logs["sensor"] and report["status"] == "fault"
    assert "tdofdi: model puma560" in result.stderr and "tdofdi:" not in result.stdout


# -- detect: residual export and plot --------------------------------------------------------
def test_residuals_out_csv(thresholds, logs, tmp_path):
    import pandas as pd

    out = tmp_path / "res.csv"
    result = run("detect", "--thresholds", thresholds, logs["sensor"], "--residuals-out", str(out))
    assert result.exit_code == 1
    frame = pd.read_csv(out)
    names = [f"r_pos.{j}" for j in PUMA_JOINTS] + [f"r_tau.{j}" for j in PUMA_JOINTS]
    assert list(frame.columns) == ["time", *names]
    assert len(frame) == 1000


def test_residuals_out_mcap_reads_back(thresholds, logs, tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "res.mcap"
    result = run(
        "detect", "--thresholds", thresholds, logs["actuator"], "--residuals-out", str(out)
    )
    assert result.exit_code == 1
    (report,) = jsonl(result.stdout)
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"/tdofdi/residuals", "/tdofdi/thresholds", "/tdofdi/events"}
        for c in topics.values():
            assert c.message_encoding == "json"
            schema = summary.schemas[c.schema_id]
            assert schema.encoding == "jsonschema"
            assert json.loads(schema.data)["type"] == "object"
        counts = {c.topic: summary.statistics.channel_message_counts[c.id] for c in topics.values()}
        # one message per sample with a residual (3 warm-up samples have none)
        assert counts["/tdofdi/residuals"] == 1000 - 3
        assert counts["/tdofdi/thresholds"] == 2
        assert counts["/tdofdi/events"] == len(report["faults"]) + len(report["alarms"])
        samples, events = [], []
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            assert message.publish_time == message.log_time
            body = json.loads(message.data)
            if channel.topic == "/tdofdi/residuals":
                samples.append((message.log_time, body))
            elif channel.topic == "/tdofdi/events":
                events.append((message.log_time, body))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    t0, first = samples[0]
    assert t0 == 3_000_000  # sample 3 at T = 1 ms, ns
    assert first["time"] == pytest.approx(0.003)
    assert set(first["r_pos"]) == set(PUMA_JOINTS) and set(first["r_tau"]) == set(PUMA_JOINTS)
    assert all(b - a == 1_000_000 for (a, _), (b, _) in zip(samples, samples[1:]))
    kinds = [e["kind"] for _, e in events]
    assert kinds.count("fault") == 1
    fault = next(e for _, e in events if e["kind"] == "fault")
    assert fault["joint"] == "joint3"
    assert next(t for t, e in events if e["kind"] == "fault") == round(fault["onset_time"] * 1e9)
    assert json.loads(meta["tdofdi"]["report"]) == report


def test_several_logs_need_a_stem_placeholder(thresholds, logs, tmp_path):
    args = ["detect", "--thresholds", thresholds, logs["sensor"], logs["validation"]]
    result = run(*args, "--residuals-out", str(tmp_path / "r.mcap"))
    assert result.exit_code == 2 and "{stem}" in result.stderr
    assert not list(tmp_path.iterdir())
    result = run(
        *args,
        "--residuals-out",
        str(tmp_path / "{stem}.mcap"),
        "--plot",
        str(tmp_path / "{stem}.png"),
    )
    assert result.exit_code == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "sensor.mcap",
        "sensor.png",
        "validation.mcap",
        "validation.png",
    ]


def test_detect_plot_is_a_png(thresholds, logs, tmp_path):
    out = tmp_path / "fig.png"
    result = run("detect", "--thresholds", thresholds, logs["actuator"], "--plot", str(out))
    assert result.exit_code == 1
    w, h = png_size(out)
    assert 800 <= w <= 3000 and 600 <= h <= 3000
    assert 30_000 < out.stat().st_size < 3_000_000


def test_outputs_are_checked_before_any_work(thresholds, logs, tmp_path):
    result = run("detect", "--thresholds", thresholds, logs["sensor"], "--plot", logs["sensor"])
    assert result.exit_code == 2 and "one of the logs" in result.stderr
    assert result.stdout == ""
    result = run(
        "detect",
        "--thresholds",
        thresholds,
        logs["sensor"],
        "--residuals-out",
        str(tmp_path / "nowhere" / "r.mcap"),
    )
    assert result.exit_code == 2 and "does not exist" in result.stderr
    assert result.stdout == ""


def test_missing_thresholds_say_how_to_make_them(logs, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = run("detect", logs["validation"])
    assert result.exit_code == 2 and result.stdout == ""
    assert "thresholds.json" in result.stderr and "tdofdi calibrate" in result.stderr


def test_calibrate_never_writes_over_a_log(logs, tmp_path):
    log = tmp_path / "run.csv"
    log.write_bytes(Path(logs["healthy0"]).read_bytes())
    result = run("calibrate", str(log), "-o", str(log), "--force")
    assert result.exit_code == 2 and "one of the logs" in result.stderr
    assert log.read_bytes() == Path(logs["healthy0"]).read_bytes()


def test_detect_takes_the_model_from_the_thresholds(logs, tmp_path):
    # Calibrated on a URDF (here: the PUMA without its rotor inertia, so another model):
    # detect with no model option uses that URDF; naming another model is refused, first.
    from tdofdi_cli.robots import BUILTIN_ROBOTS, builtin_urdf_text

    urdf = tmp_path / "cell.urdf"
    urdf.write_text(builtin_urdf_text(BUILTIN_ROBOTS["puma560"]))
    th = tmp_path / "cell.json"
    healthy = [logs[f"healthy{i}"] for i in range(3)]
    assert run("calibrate", *healthy, "--urdf", str(urdf), "-o", str(th)).exit_code == 0
    result = run("detect", "--thresholds", str(th), logs["validation"], "--format", "jsonl")
    assert result.exit_code == 0, result.output
    assert jsonl(result.stdout)[0]["status"] == "healthy"
    result = run("detect", "--thresholds", str(th), logs["validation"], "--robot", "puma560")
    assert result.exit_code == 2
    assert "thresholds do not match: model" in jsonl(result.stdout)[0]["error"]
