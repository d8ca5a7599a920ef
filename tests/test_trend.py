"""Condition monitoring as users run it: ``tdofdi simulate --day --wear`` writes daily logs,
``tdofdi detect --history`` keeps every log's figures, ``tdofdi trend`` says which joint wears.

The figures a log gives are checked against the plant's own friction (the simulator's
truth), the block-wise path against the whole log, the database against interruption and
concurrency, the trend's rule against seeded series of the class (healthy ones with a
day-to-day spread, worn ones rising 1 % a day), and a daily history end to end.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.history import Point, Series
from tdofdi_cli.trend import DAY, judge

from .conftest import assert_one_line_error
from .helpers import run

START = 1.7e9


# A short PUMA 560 program out and back, at 250 Hz: every joint moves both ways.
PROGRAM = ("--back", "--duration", "0.8", "--hold", "0.2", "--sample-time", "0.004")
PROGRAM += ("--dq", "0.5,0.5,-0.5,0.5,-0.6,0.6", "--settle", "0.1")


def simulate(path: Path, *extra: str) -> Path:
    result = run("-q", "simulate", "-o", str(path), *PROGRAM, *extra)
    assert result.exit_code == 0, result.output
    return path


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Thresholds from three fault-free runs of the program."""
    folder = tmp_path_factory.mktemp("cell")
    cal = [simulate(folder / f"cal{i}.csv", "--seed", str(i), "--day", "0") for i in range(3)]
    th = folder / "th.json"
    assert run("-q", "calibrate", *map(str, cal), "-o", str(th)).exit_code == 0
    return {"folder": folder, "th": th}


def detect(th: Path, db: Path, *logs: Path, fmt: str = "json") -> object:
    args = ["-q", "detect", "--thresholds", str(th), "--history", str(db), "--format", fmt]
    return run(*args, *map(str, logs))


def entries(db: Path) -> list[tuple[str, str, str]]:
    with contextlib.closing(sqlite3.connect(db)) as c:
        return c.execute("SELECT path, thresholds, cell FROM logs ORDER BY id").fetchall()


# -- the figures of one log ------------------------------------------------------------------
def test_a_logs_friction_figure_is_the_plants(cell: dict[str, Path], tmp_path: Path) -> None:
    truth = tmp_path / "truth.json"
    log = simulate(
        tmp_path / "worn.csv",
        "--day",
        "30",
        "--wear",
        "joint2:coulomb=0.01@10",
        "--friction-scale",
        "1.05",
        "--truth",
        str(truth),
        "--seed",
        "7",
    )
    wear = json.loads(truth.read_text())["wear"][0]
    assert wear["joint"] == "joint2" and wear["factor"] == pytest.approx(1.2)
    coulomb = json.loads(truth.read_text())["config"]["coulomb_friction"]
    assert coulomb[1] == pytest.approx(wear["value"])
    result = detect(cell["th"], tmp_path / "h.db", log)
    report = json.loads(result.stdout)[0]
    figures = {j["joint"]: j for j in report["condition"]["joints"]}
    # Every joint's Coulomb friction as the plant has it (1.05 x the URDF's; joint2 worn).
    for i, name in enumerate(figures):
        assert figures[name]["friction_coulomb"] == pytest.approx(coulomb[i], rel=0.05), name
    assert figures["joint2"]["travel"] == pytest.approx(1.0, rel=0.02)  # 0.5 rad out and back
    assert report["start_time"] == pytest.approx(START + 30 * DAY)
    assert all("peaks" in j and "r_pos" in j["peaks"] for j in report["joints"])


def test_the_block_path_gives_the_whole_logs_figures(tmp_path: Path) -> None:
    from tdofdi_cli.pipeline import Analysis
    from tdofdi_cli.settings import resolve_settings
    from tdofdi_cli.thresholds import load_thresholds

    log = simulate(tmp_path / "c.csv", "--hold", "3.7", "--sample-time", "0.001")
    th = tmp_path / "th.json"
    assert run("-q", "calibrate", str(log), "-o", str(th)).exit_code == 0
    db = str(tmp_path / "h.db")
    out = {}
    for rows in (8192, 1 << 20):  # 9 s at 1 kHz: blocks of 8192 rows, then the whole log
        settings = resolve_settings({"history": db, "block_size": rows}, None)
        analysis = Analysis(settings, thresholds=load_thresholds(str(th)))
        result = analysis.detect(str(log))
        assert (result.blocks is not None) == (rows == 8192)
        out[rows] = result.report["condition"]
    blocks, whole = out[8192], out[1 << 20]
    assert blocks["digest"] == whole["digest"]
    for a, b in zip(blocks["joints"], whole["joints"]):
        for key, value in a.items():
            assert value == (
                pytest.approx(b[key], rel=1e-9) if isinstance(value, float) else b[key]
            )


# -- the history -------------------------------------------------------------------------------
def test_the_same_log_twice_is_one_entry_and_other_thresholds_are_apart(
    cell: dict[str, Path], tmp_path: Path
) -> None:
    log = simulate(tmp_path / "a.csv", "--seed", "11", "--day", "3")
    copy = tmp_path / "same-log-renamed.csv"
    copy.write_bytes(log.read_bytes())
    db = tmp_path / "h.db"
    assert detect(cell["th"], db, log).exit_code == 0
    assert detect(cell["th"], db, copy, log).exit_code == 0
    assert len(entries(db)) == 1
    # Thresholds with a wider margin: the same log is another series' entry.
    wide = tmp_path / "wide.json"
    cal = sorted(cell["folder"].glob("cal*.csv"))
    assert run("-q", "calibrate", "--margin", "3", *map(str, cal), "-o", str(wide)).exit_code == 0
    assert detect(wide, db, log).exit_code == 0
    assert len({th for _, th, _ in entries(db)}) == 2
    lines = run("trend", str(db), "--format", "jsonl").stdout.splitlines()
    assert len({json.loads(line)["thresholds"] for line in lines}) == 2
    # Another cell keeps its own entry of the same log, and is trended on its own.
    res = run(
        "-q", "detect", "--thresholds", str(cell["th"]), "--history", str(db), "--cell", "east",
        str(log),
    )  # fmt: skip
    assert res.exit_code == 0
    assert sorted(c for _, _, c in entries(db)) == ["default", "default", "east"]
    east = run("trend", str(db), "--cell", "east", "--format", "jsonl").stdout.splitlines()
    assert east and {json.loads(line)["cell"] for line in east} == {"east"}


def test_worker_processes_report_and_the_command_writes_the_history(
    cell: dict[str, Path], tmp_path: Path
) -> None:
    logs = [simulate(tmp_path / f"j{d}.csv", "--seed", str(d), "--day", str(d)) for d in range(3)]
    db = tmp_path / "h.db"
    result = run("-q", "detect", "--thresholds", str(cell["th"]), "--history", str(db), "-j", "2",
                 "--format", "jsonl", *map(str, logs))  # fmt: skip
    assert result.exit_code == 0, result.output
    reports = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["log"] for r in reports] == list(map(str, logs))
    assert sorted(p for p, _, _ in entries(db)) == sorted(map(str, logs))
    one = run("-q", "detect", "--thresholds", str(cell["th"]), "--format", "json", str(logs[0]))
    assert "condition" not in json.loads(one.stdout)[0]  # no history, no figures kept


def _detect_process(th: Path, db: Path, logs: list[Path]) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "tdofdi_cli", "-q", "detect", "--thresholds", str(th)]
    cmd += ["--history", str(db), "--format", "jsonl", *map(str, logs)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_two_runs_at_once_both_land_and_a_killed_run_keeps_what_it_printed(
    cell: dict[str, Path], tmp_path: Path
) -> None:
    logs = [simulate(tmp_path / f"d{d}.csv", "--seed", str(d), "--day", str(d)) for d in range(8)]
    db = tmp_path / "h.db"
    a = _detect_process(cell["th"], db, logs[:4])
    b = _detect_process(cell["th"], db, logs[4:])
    (_, a_err), (_, b_err) = a.communicate(timeout=120), b.communicate(timeout=120)
    assert a.returncode == 0 and b.returncode == 0, (a_err, b_err)
    assert sorted(p for p, _, _ in entries(db)) == sorted(map(str, logs))
    # Killed after its second report: every report printed is in the history, and it opens.
    db2 = tmp_path / "h2.db"
    c = _detect_process(cell["th"], db2, logs * 3)
    assert c.stdout is not None
    printed = [json.loads(c.stdout.readline())["log"] for _ in range(2)]
    os.kill(c.pid, signal.SIGKILL)
    c.communicate(timeout=30)  # its pipes closed
    kept = [p for p, _, _ in entries(db2)]
    assert set(printed) <= set(kept)
    with contextlib.closing(sqlite3.connect(db2)) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert run("trend", str(db2), "--format", "json").exit_code == 0


def test_runs_that_create_one_history_at_once_all_open_it(tmp_path: Path) -> None:
    """Eight processes opening a new history at the same instant: none is refused."""
    path = tmp_path / "h.db"
    code = (
        "import sys, time; from tdofdi_cli.history import connect\n"
        "time.sleep(max(0.0, float(sys.argv[2]) - time.time()))\n"
        "with connect(sys.argv[1]) as db: pass\n"
    )
    start = f"{__import__('time').time() + 1.5}"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(path), start],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for _ in range(8)
    ]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0] * 8, [e.decode()[-300:] for _, e in outs]


def test_trend_refuses_what_is_not_a_history(tmp_path: Path) -> None:
    assert_one_line_error(run("trend", str(tmp_path / "none.db")), "no history")
    junk = tmp_path / "junk.db"
    junk.write_text("not a database\n" * 100)
    assert_one_line_error(run("trend", str(junk)), "not a tdofdi history")
    assert junk.read_text() == "not a database\n" * 100
    other = tmp_path / "other.db"
    with contextlib.closing(sqlite3.connect(other)) as c:
        c.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
        c.execute("INSERT INTO meta VALUES ('schema_version', '99')")
        c.commit()
    assert_one_line_error(run("trend", str(other)), "schema version 99")
    assert_one_line_error(run("trend"), "no history")
    assert_one_line_error(run("trend", str(other), "--since", "yesterday"), "not a date")


def test_simulate_refuses_a_bad_wear(tmp_path: Path) -> None:
    out = tmp_path / "x.csv"
    for spec, words in (
        ("joint2:coulomb=0.01", "JOINT:FIGURE=RATE@DAY"),
        ("joint2:inertia=0.01@3", "FIGURE must be"),
        ("joint9:coulomb=0.01@3", "no joint"),
    ):
        assert_one_line_error(run("simulate", "-o", str(out), "--wear", spec), words)
    assert_one_line_error(
        run("simulate", "-o", str(out), "--ideal", "--wear", "1:coulomb=0.01@1"), "--ideal"
    )
    assert not out.exists()


# -- the trend's rule over the class of series -------------------------------------------------
def _series(rng: np.random.Generator, days: int, rate: float, start: float) -> Series:
    """A daily figure of baseline 1-20 with a day-to-day spread of 1-4 %, a log most days
    (one in ten missing), rising ``rate`` a day from ``start``."""
    base, spread = rng.uniform(1, 20), rng.uniform(0.01, 0.04)
    points = []
    for d in range(days):
        if rng.random() < 0.1:
            continue
        wear = 1 + rate * max(0.0, d - start)
        t = START + d * DAY + rng.uniform(0, 0.9) * DAY
        points.append(Point(t, base * wear * (1 + rng.normal(0, spread))))
    return Series("c", "th", "j", "friction_coulomb", tuple(points))


def _first_flag(s: Series) -> int | None:
    for day in range(10, 61):
        cut = START + (day + 1) * DAY
        upto = Series(
            s.cell, s.thresholds, s.joint, s.figure, tuple(p for p in s.points if p.time < cut)
        )
        if judge(upto, 14.0, 1.5).trending:
            return day
    return None


def test_the_rule_flags_wear_within_two_weeks_and_no_healthy_series_on_any_day() -> None:
    rng = np.random.default_rng(5)
    worn = [_first_flag(_series(rng, 60, 0.01, 20.0)) for _ in range(40)]
    healthy = [_first_flag(_series(rng, 60, 0.0, 20.0)) for _ in range(200)]
    # A day-to-day spread of 4 % hides a rise of 15 % for a few days more: 38 of 40 by day 35.
    assert sum(d is not None and d <= 35 for d in worn) >= 38, worn
    assert all(d is not None and d <= 40 for d in worn), worn
    assert healthy == [None] * len(healthy)


def test_a_trending_figure_says_when_it_reaches_its_limit() -> None:
    points = tuple(Point(START + d * DAY, 10.0 * (1 + 0.02 * max(0, d - 10))) for d in range(30))
    t = judge(Series("c", "th", "j", "error_rms", points), 14.0, 1.5)
    assert t.trending and t.baseline == pytest.approx(10.0) and t.limit == pytest.approx(15.0)
    assert t.slope_per_day == pytest.approx(0.2)
    # 10 (1 + 0.02 (d - 10)) = 15 on day 35
    assert t.reaches_limit == pytest.approx(START + 35 * DAY, abs=60)
    d = t.to_dict()
    assert d["reaches_limit"] == "2023-12-19T22:13:20Z" and d["first"].endswith("Z")


def _report(day: int, value: float, status: str = "healthy") -> dict[str, object]:
    """A report with the condition figures of one joint (the rest of a report's fields as
    detect writes them do not matter to the history)."""
    figures = {
        "joint": "j1", "error_rms": value, "error_p95": value, "error_p99": value,
        "friction_coulomb": value, "friction_viscous": None, "travel": 1.0,
        "moving_seconds": 1.0,
    }  # fmt: skip
    return {
        "log": f"day{day}.csv",
        "status": status,
        "start_time": START + day * DAY,
        "duration": 10.0,
        "samples": 1000,
        "joints": [{"joint": "j1", "status": "ok", "peak_over_threshold": 0.5, "peaks": {}}],
        "condition": {
            "digest": f"d{day}",
            "model": "m",
            "observer": "momentum",
            "joints": [figures],
        },  # fmt: skip
    }


def test_trend_formats_and_exit_status(tmp_path: Path) -> None:
    from tdofdi_cli import history

    db = tmp_path / "h.db"
    with history.connect(str(db)) as con:
        for day in range(40):
            value = 10.0 * (1 + 0.03 * max(0, day - 20)) * (1 + 0.01 * (-1) ** day)
            assert history.record(con, _report(day, value), "a" * 64, "cell-7")
            assert history.record(con, _report(day, 3.0 + 0.01 * (-1) ** day), "a" * 64, "east")
        assert not history.record(con, {"log": "x", "status": "error", "error": "no"}, "a", "c")
    rows = [json.loads(x) for x in run("trend", str(db), "--format", "jsonl").stdout.splitlines()]
    keys = {"cell", "joint", "figure", "logs", "first", "last", "value", "baseline"}
    keys |= {"slope_per_day", "slope_stderr", "trending", "limit", "reaches_limit"}
    assert all(keys <= set(r) for r in rows)
    rising = {(r["cell"], r["figure"]) for r in rows if r["trending"]}
    assert rising == {("cell-7", f) for f in ("friction_coulomb", "error_rms", "error_p99")}
    assert run("trend", str(db), "--format", "json").exit_code == 1
    east = run(
        "trend", str(db), "--cell", "east", "--format", "csv", "--plot", str(tmp_path / "e.png")
    )
    assert east.exit_code == 0 and east.stdout.splitlines()[0].startswith("cell,joint,figure")
    assert (tmp_path / "e.png").read_bytes()[:4] == b"\x89PNG"
    table = run("trend", str(db), "--format", "table").stdout
    assert "trending: j1" in table and "trending: none" in table
    since = json.loads(run("trend", str(db), "--since", "2023-12-09", "--format", "json").stdout)
    assert {r["logs"] for r in since} == {15}  # days 25-39 (day 25 is 2023-12-09T22:13Z)
    # The plot is an output: it never replaces the history.
    assert_one_line_error(run("trend", str(db), "--plot", str(db)), "--plot")


# -- a daily history end to end --------------------------------------------------------------
@pytest.mark.slow
def test_a_daily_history_flags_the_worn_joint_and_a_healthy_one_nothing(
    cell: dict[str, Path], tmp_path: Path
) -> None:
    """24 days of the program; on the worn cell joint3's Coulomb friction rises 4 % a day
    from day 8, the healthy cell runs the same days. One detect per day, then trend."""
    rng = np.random.default_rng(3)
    dbs = {"worn": tmp_path / "worn.db", "healthy": tmp_path / "healthy.db"}
    for day in range(24):
        scale = f"{1 + rng.normal(0, 0.02):.4f}"
        common = ("--seed", str(100 + day), "--day", str(day), "--friction-scale", scale)
        for kind, db in dbs.items():
            wear = ("--wear", "joint3:coulomb=0.04@8") if kind == "worn" else ()
            log = simulate(tmp_path / f"{kind}-{day}.csv", *common, *wear)
            assert detect(cell["th"], db, log, fmt="jsonl").exit_code in (0, 1)
            log.unlink()
    worn = run("trend", str(dbs["worn"]), "--format", "jsonl", "--plot", str(tmp_path / "w.png"))
    assert worn.exit_code == 1
    rows = [json.loads(line) for line in worn.stdout.splitlines()]
    assert {r["joint"] for r in rows if r["trending"]} == {"joint3"}
    coulomb = next(r for r in rows if r["joint"] == "joint3" and r["figure"] == "friction_coulomb")
    assert coulomb["trending"] and coulomb["logs"] == 24
    assert coulomb["slope_per_day"] == pytest.approx(0.04 * coulomb["baseline"], rel=0.35)
    assert (tmp_path / "w.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    healthy = run("trend", str(dbs["healthy"]), "--format", "jsonl")
    assert healthy.exit_code == 0, healthy.stdout
    assert not any(json.loads(line)["trending"] for line in healthy.stdout.splitlines())
    one = run("trend", str(dbs["worn"]), "--joint", "joint1", "--format", "csv")
    assert one.exit_code == 0 and all(",joint1," in r for r in one.stdout.splitlines()[1:])
    since = run("trend", str(dbs["worn"]), "--since", "2023-11-30", "--format", "json")
    assert max(r["logs"] for r in json.loads(since.stdout)) < 24
    table = run("trend", str(dbs["worn"]), "--format", "table")
    assert "trending: joint3" in table.stdout
