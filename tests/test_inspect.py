"""``tdofdi inspect`` through click's CliRunner; JSON output parsed, not matched as text."""

from __future__ import annotations

import json

import pytest

from .conftest import PANDA_LOG
from .conftest import PUMA_JOINTS as PUMA
from .helpers import run
from .logfiles import JOINTS, T0_NS, N, make, write_bag1, write_mcap

KEYS = {
    "steps",
    "log",
    "format",
    "size_bytes",
    "topics",
    "joints",
    "usable",
    "error",
    "signals",
    "samples",
    "start_time",
    "duration",
    "sample_time",
    "sample_time_source",
    "jitter",
    "placement",
    "pairing",
    "logging",
    "defects",
    "damage",
    "warnings",
    "end_time",
    "start_iso",
    "end_iso",
    "container",
}


def inspect_json(*args):
    res = run("inspect", *args, "--format", "json")
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


@pytest.mark.parametrize("fmt", ["csv", "mcap-cdr", "bag", "rosbag2-mcap"])
def test_json_report(fmt, tmp_path):
    p = make(fmt, tmp_path)
    rep = inspect_json(str(p), "--joints", ",".join(JOINTS))
    assert set(rep) == KEYS
    assert rep["usable"] and rep["error"] is None
    assert rep["joints"]["used"] == list(JOINTS) and rep["joints"]["source"] == "model"
    assert rep["samples"]["kept"] == N
    assert abs(rep["sample_time"] - 1e-3) < 1e-9
    assert rep["defects"]["skips"] == 0 and rep["damage"]["damaged"] is False
    if fmt != "csv":
        topics = {t["topic"]: t for t in rep["topics"]}
        assert topics["/joint_states"]["messages"] == N
        assert abs(topics["/joint_states"]["rate_hz"] - 1000) < 1
        assert topics["/gripper/joint_states"]["joint_names"] == ["finger_left", "finger_right"]
        assert rep["signals"]["position"]["topic"] == "/joint_states"
        assert rep["signals"]["torque"]["topic"] == "/effort_controller/commands"


def test_without_model_describes_the_logs_joints_but_agrees_with_residuals(tmp_path):
    # No model named: the default model's joints, as residuals/calibrate/detect would use.
    # A log with other joints is described with its own (source "log") and is not usable,
    # which is what residuals then finds: inspect does not say "usable yes".
    p = str(make("mcap-cdr", tmp_path))
    rep = inspect_json(p)
    assert not rep["usable"] and rep["joints"]["source"] == "log"
    assert sorted(rep["joints"]["used"]) == sorted(JOINTS)
    res = run("residuals", p, catch_exceptions=True)
    assert res.exit_code == 2


def test_unknown_joints_reported_not_fatal(tmp_path):
    rep = inspect_json(str(make("mcap-cdr", tmp_path)), "--joints", "a,b,c")
    assert not rep["usable"] and "a, b, c" in rep["error"]
    assert rep["joints"]["missing"] == ["a", "b", "c"]
    assert rep["joints"]["source"] == "log"  # the log's own joints were analysed


def test_table_and_stderr(tmp_path):
    p = make("bag", tmp_path)
    res = run("inspect", str(p), "--joints", ",".join(JOINTS))
    assert res.exit_code == 0
    assert "/effort_controller/commands" in res.stdout and "sample time" in res.stdout
    # an unambiguous pick is in the signals, not a warning
    assert "picked" in res.stdout and "picked" not in res.stderr


def test_real_log_inspect():
    rep = inspect_json(str(PANDA_LOG))
    assert rep["placement"] == "velocities"
    assert rep["defects"]["repeated_positions"] > 1000
    assert rep["logging"]["steps"] == [1, 2]  # steps of 2 periods all along: the pattern


def test_columns_option_maps_another_csv_layout(tmp_path):
    import numpy as np

    k = np.arange(200)
    lines = ["t_ms,q_a,q_b,u_a,u_b"] + [
        f"{x},{np.sin(x / 100)},{np.cos(x / 100)},{x / 10},{-x / 10}" for x in k
    ]
    p = tmp_path / "other.csv"
    p.write_text("\n".join(lines) + "\n")
    rep = inspect_json(
        str(p), "--joints", "a,b", "--columns", "time=t_ms,time_unit=ms,pos=q_{joint},tau=u_{joint}"
    )
    assert rep["usable"] and rep["format"] == "csv-mapped"
    assert abs(rep["sample_time"] - 1e-3) < 1e-12 and rep["samples"]["kept"] == 200
    res = run("inspect", str(p), "--joints", "a,b", "--columns", "pos=x")
    assert res.exit_code == 2 and "--columns" in res.stderr


def test_stdin_csv_and_signal_options(tmp_path):
    p = make("csv", tmp_path)
    res = run("inspect", "-", "--format", "json", input=p.read_bytes())
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["samples"]["kept"] == N
    rep = inspect_json(
        str(make("mcap-cdr", tmp_path)),
        "--joints",
        ",".join(JOINTS),
        "--time-source",
        "log",
        "--torque-pairing",
        "previous",
    )
    assert rep["signals"]["time"] == "log times"
    assert rep["signals"]["pairing"].startswith("previous")


def test_text_that_is_no_log_exits_2(tmp_path):
    p = tmp_path / "notes.txt"
    p.write_text("just some notes\nnot a log\n")
    res = run("inspect", str(p))
    assert res.exit_code == 2 and res.stderr.startswith("tdofdi: error:")


def test_each_invocation_reads_its_own_stdin(tmp_path):
    p = make("csv", tmp_path)
    lines = p.read_text().splitlines()
    short = "\n".join(lines[:301]) + "\n"
    for text, rows in ((p.read_text(), N), (short, 300)):
        res = run("inspect", "-", "--format", "json", input=text)
        assert json.loads(res.stdout)["samples"]["kept"] == rows


# -- what the file says about itself (mcap info / ros2 bag info) -------------------------------
# The generated run: N JointState messages, N/10 gripper JointStates, N commands; the first
# message is logged 50 us after T0_NS (2023-11-14T22:13:20.123 UTC).
MESSAGES = N + N // 10 + N
START_ISO = "2023-11-14T22:13:20.123Z"


def test_mcap_container_like_mcap_info(tmp_path):
    from mcap.writer import CompressionType

    p = tmp_path / "lz4.mcap"
    write_mcap(p, "cdr", compression=CompressionType.LZ4)
    rep = inspect_json(str(p))
    c = rep["container"]
    assert c["storage"] == "mcap" and c["profile"] == "ros2" and c["library"] == "tests"
    assert c["compression"] == "lz4" and c["chunks"] > 1  # 4 KiB chunks
    assert c["messages"] == MESSAGES == sum(t["messages"] for t in rep["topics"])
    assert c["start_iso"] == START_ISO and c["start_time"] == pytest.approx(T0_NS / 1e9 + 5e-5)
    assert c["duration"] == pytest.approx((N - 1) * 1e-3 + 1.5e-4, abs=1e-6)
    assert rep["start_iso"].startswith("2023-11-14T22:13:20.1")  # the first sample kept
    res = run("inspect", str(p))
    for line in ("storage      mcap", "compression  lz4", f"start        {START_ISO}"):
        assert line in res.stdout
    assert "KiB (" in res.stdout and f"{N} msgs" in res.stdout


def test_ros1_bag_container_with_compressed_chunks(tmp_path):
    p = tmp_path / "lz4.bag"
    write_bag1(p, compression="lz4")
    c = inspect_json(str(p))["container"]
    assert c["storage"] == "ros1" and c["version"] == "2.0"
    assert c["compression"] == "lz4" and c["chunks"] >= 1
    assert c["messages"] == MESSAGES and c["start_iso"] == START_ISO


@pytest.mark.parametrize("fmt, storage", [("rosbag2-sqlite3", "sqlite3"), ("rosbag2-mcap", "mcap")])
def test_ros2_bag_container_like_ros2_bag_info(fmt, storage, tmp_path):
    p = make(fmt, tmp_path)
    c = inspect_json(str(p))["container"]
    assert c["storage"] == storage and c["version"] == 8 and c["compression"].startswith("none")
    assert c["files"] == [f"{fmt}.{'db3' if storage == 'sqlite3' else 'mcap'}"]
    assert c["messages"] == MESSAGES and c["start_iso"] == START_ISO


def test_bare_db3_container(tmp_path):
    c = inspect_json(str(make("db3", tmp_path)))["container"]
    assert c["storage"] == "sqlite3" and c["files"] == ["bare.data"]
    assert c["messages"] == MESSAGES


def test_csv_container_rows_columns_layout_time_unit(tmp_path):
    rep = inspect_json(str(make("csv", tmp_path)))
    c = rep["container"]
    assert c["storage"] == "csv" and c["rows"] == N and c["layout"] == "csv"
    assert c["columns"] == 1 + 3 * len(JOINTS) and c["column_names"][0] == "time"
    assert c["time_column"] == "time" and c["time_unit"] == "s"
    assert c["start_iso"] == "2023-11-14T22:13:20.123Z"  # the CSV's times are epoch seconds
    res = run("inspect", str(make("csv", tmp_path)))
    assert f"rows         {N} rows, 10 columns" in res.stdout


def test_relative_csv_times_have_no_dates(tmp_path):
    p = tmp_path / "relative.csv"
    p.write_text("time,pos.a,tau.a\n" + "".join(f"{k * 1e-3},0.1,1.0\n" for k in range(10)))
    rep = inspect_json(str(p))
    assert rep["container"]["start_iso"] is None and rep["start_iso"] is None
    res = run("inspect", str(p), catch_exceptions=True)
    assert "start        0 s (relative clock)" in res.stdout


# -- thresholds files -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def thresholds_file(tmp_path_factory):
    from .conftest import closed_loop_log, write_csv

    d = tmp_path_factory.mktemp("th")
    logs = [
        str(
            write_csv(d / f"healthy{seed}.csv", closed_loop_log(seed=seed, scale=0.3 - 0.02 * seed))
        )
        for seed in (0, 1)
    ]
    path = d / "cell3.thresholds"  # any name: recognised by content
    res = run("-q", "calibrate", *logs, "-o", str(path), catch_exceptions=True)
    assert res.exit_code == 0, res.output
    return path


def test_inspect_thresholds_json(thresholds_file):
    written = json.loads(thresholds_file.read_text())
    res = run("inspect", str(thresholds_file), "--format", "json", catch_exceptions=True)
    assert res.exit_code == 0, res.output
    rep = json.loads(res.stdout)
    assert rep["format"] == "thresholds" and rep["version"] == 1
    assert rep["model"] == written["config"]["model"] and rep["joints"] == list(PUMA)
    assert rep["sample_time"] == written["config"]["sample_time"]
    assert rep["observer"] == written["config"]["observer"]
    assert rep["calibration"]["margin"] == written["margin"]
    assert [b["component"] for b in rep["bounds"]] == written["components"]
    assert [b["lower"] for b in rep["bounds"]] == written["lower"]
    units = {b["component"].split(".")[0]: b["unit"] for b in rep["bounds"]}
    assert units == {"r_pos": "rad", "r_tau": "N m", "f_tau": "N m", "s_tau": "N m", "h_tau": "N m"}
    assert [entry["log"] for entry in rep["calibration_logs"]] == [
        entry["log"] for entry in written["statistics"]["logs"]
    ]
    fa = rep["false_alarms"]
    loo_alarms = sum(entry["alarms"] for entry in written["leave_one_out"])
    assert fa["alarms"] == loo_alarms and fa["logs"] == 2
    held_out = sum(e["samples"] * e["sample_time"] for e in written["statistics"]["logs"])
    assert fa["duration"] == pytest.approx(held_out)
    assert fa["rate_upper_95_per_hour"] > fa["rate_per_hour"] >= 0


def test_inspect_thresholds_table(thresholds_file):
    res = run("inspect", str(thresholds_file), catch_exceptions=True)
    assert res.exit_code == 0, res.output
    assert "model        puma560" in res.stdout and "bounds" in res.stdout
    assert "r_pos.joint5" in res.stdout and "f_tau.joint6" in res.stdout
    assert "leave-one-out:" in res.stdout and "false alarms" in res.stdout
    assert "rows" not in res.stdout  # not read as a CSV log


def test_damaged_thresholds_file_is_one_error_line(thresholds_file, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(thresholds_file.read_text().replace('"lower"', '"lowr"'))
    res = run("inspect", str(bad), catch_exceptions=True)
    assert res.exit_code == 2 and res.stderr.count("\n") == 1 and "damaged" in res.stderr


# -- counts read as English: "1 row", "2 rows" ------------------------------------------------
def test_singular_counts(tmp_path):
    from tdofdi_cli.wallclock import plural

    assert [plural(n, "row") for n in (0, 1, 2)] == ["0 rows", "1 row", "2 rows"]
    one = tmp_path / "one.csv"
    one.write_text("time,pos.a,tau.a\n0.0,0.1,1.0\n")
    res = run("inspect", str(one), "--joints", "a", catch_exceptions=True)
    # read, but too short: described with exit 0, as inspect's help says
    assert res.exit_code == 0 and "1 usable sample;" in res.stdout
    nan = tmp_path / "nan.csv"
    rows = [f"{k * 1e-3},{0.1 + k * 1e-4},1.0" for k in range(20)]
    rows[10] = f"{10e-3},,1.0"
    nan.write_text("time,pos.a,tau.a\n" + "\n".join(rows) + "\n")
    rep = inspect_json(str(nan))
    assert any(w.startswith("1 row with empty, NaN or implausible fields") for w in rep["warnings"])
    res = run("inspect", str(nan), catch_exceptions=True)
    assert "1 rows" not in res.stdout + res.stderr and "19 samples of 20 rows" in res.stdout
