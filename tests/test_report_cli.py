"""The report through ``tdofdi detect``: the CSV carries every field of every fault and alarm,
stderr carries each log's real warnings (prefixed by the log, silenced by -q), and
unambiguous signal picks are not warnings."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from .helpers import run


def test_csv_has_one_row_per_fault_and_alarm_with_every_field(logs, thresholds):
    paths = [logs["sensor"], logs["actuator"], logs["validation"]]
    js = run("-q", "detect", "--thresholds", thresholds, "--format", "json", *paths)
    cs = run("-q", "detect", "--thresholds", thresholds, "--format", "csv", *paths)
    assert js.exit_code == cs.exit_code == 1
    reports = json.loads(js.stdout)
    rows = list(csv.DictReader(io.StringIO(cs.stdout)))
    expected = []
    for r in reports:
        events = [("fault", f) for f in r["faults"]] + [("alarm", a) for a in r["alarms"]]
        expected += [(r["log"], kind, ev) for kind, ev in events] or [(r["log"], "", None)]
    assert [(row["log"], row["kind"]) for row in rows] == [(p, k) for p, k, _ in expected]
    assert any(k == "alarm" for _, k, _ in expected) and any(k == "" for _, k, _ in expected)
    for row, (_, _, ev) in zip(rows, expected):
        for key, value in (ev or {}).items():
            cell = " ".join(value) if isinstance(value, list) else str(value)
            assert row[key] == cell, key
    healthy = rows[-1]
    assert healthy["status"] == "healthy" and healthy["joint"] == "" and healthy["samples"]


def nan_log(src: str, folder: Path) -> str:
    lines = Path(src).read_text().splitlines()
    cells = lines[500].split(",")
    lines[500] = ",".join([cells[0]] + ["nan"] * (len(cells) - 1))  # one NaN row
    out = folder / "with-nan.csv"
    out.write_text("\n".join(lines) + "\n")
    return str(out)


def test_warnings_on_stderr_prefixed_by_the_log_and_silenced_by_q(
    logs,
    thresholds,
    tmp_path: Path,
) -> None:
    bad = nan_log(logs["validation"], tmp_path)
    r = run("detect", "--thresholds", thresholds, "--format", "json", bad, logs["sensor"])
    report = json.loads(r.stdout)
    assert any("NaN" in w for w in report[0]["warnings"])
    assert not any("NaN" in w for w in report[1]["warnings"])
    lines = [x for x in r.stderr.splitlines() if "warning" in x]
    expected = [f"tdofdi: warning: {r['log']}: {w}" for r in report for w in r["warnings"]]
    assert lines == expected
    assert any("NaN" in x or "nan" in x for x in lines)
    quiet = run("-q", "detect", "--thresholds", thresholds, "--format", "json", bad)
    assert quiet.stderr == "" and json.loads(quiet.stdout)[0]["warnings"] == report[0]["warnings"]
    quiet = run("detect", "-q", "--thresholds", thresholds, "--format", "json", bad)
    assert quiet.stderr == ""


def test_unambiguous_picks_are_not_warnings(thresholds, tmp_path: Path) -> None:
    log = str(tmp_path / "run.mcap")
    assert run("-q", "simulate", "-o", log, "--duration", "1").exit_code == 0
    r = run("detect", "--thresholds", thresholds, "--format", "json", log)
    report = json.loads(r.stdout)[0]
    assert report["status"] != "error", report
    assert not [w for w in report["warnings"] if "picked" in w]
    assert "picked" not in r.stderr
    # ... they are what -v shows, and what inspect lists among the signals
    r = run("detect", "-v", "--thresholds", thresholds, "--format", "json", log)
    assert "positions from /joint_states" in r.stderr and "picked" in r.stderr
    r = run("inspect", "--format", "json", log)
    signals = json.loads(r.stdout)["signals"]
    assert any("/joint_states" in p for p in signals["picked"])


def test_detect_and_plot_adopt_the_observer_settings_of_the_thresholds(
    logs,
    tmp_path: Path,
) -> None:
    th = str(tmp_path / "full.json")
    healthy = [logs[f"healthy{i}"] for i in range(3)]
    r = run(
        "-q", "calibrate", *healthy, "-o", th, "--observer", "td", "--inertia", "full",
        "--dynamics", "full",
    )  # fmt: skip
    assert r.exit_code == 0, r.stderr
    # no option repeated: the thresholds' observer settings are taken, as their model is
    r = run("detect", "-v", "--thresholds", th, "--format", "json", logs["validation"])
    assert r.exit_code == 0, r.stdout + r.stderr
    assert json.loads(r.stdout)[0]["status"] == "healthy"
    assert "dynamics full" in r.stderr and "inertia full" in r.stderr  # said at -v
    out = tmp_path / "v.png"
    r = run("-q", "plot", logs["validation"], "--thresholds", th, "-o", str(out))
    assert r.exit_code == 0 and out.stat().st_size > 0
    # a different value the user gives is refused, naming both
    r = run("-q", "detect", "--thresholds", th, "--format", "json", "--inertia", "diagonal",
            logs["validation"])  # fmt: skip
    assert r.exit_code == 2
    error = json.loads(r.stdout)[0]["error"]
    assert "inertia full (thresholds) vs diagonal" in error
    # the same in a settings file
    (tmp_path / "tdofdi.toml").write_text('dynamics = "gravity"\n')
    r = run("-q", "detect", "--config", str(tmp_path / "tdofdi.toml"), "--thresholds", th,
            "--format", "json", logs["validation"])  # fmt: skip
    assert r.exit_code == 2
    assert "dynamics full (thresholds) vs gravity" in json.loads(r.stdout)[0]["error"]
    # the same value as the thresholds' is fine
    r = run("-q", "detect", "--thresholds", th, "--format", "json", "--inertia", "full",
            logs["validation"])  # fmt: skip
    assert r.exit_code == 0
