"""Condition monitoring over simulated daily histories: does ``tdofdi trend`` flag the joint
that wears, and only it, and nothing on healthy cells? Beside it, a simple baseline.

    python benchmarks/trend.py [--histories 20] [--seed 0] [--days 60] [--rate 0.01]
                               [--start 20] [--by 35] [--jobs 2] [--keep DIR] [--json FILE]

Each history is one cell of ``tests/wearclass.py`` (a random robot, program, rate, noise and
day-to-day friction spread of 1-4 %), run as a user runs it: ``tdofdi calibrate`` on three
runs before day 0, then ``tdofdi detect --history h.db`` on every day's log. Every seed gives
a worn history (one joint's Coulomb friction rising ``--rate`` a day from day ``--start``) and
its healthy twin (the same cell and days, no wear). The trend is judged as a nightly job
would, after every day from day 10 on, on the history up to that day (the library's
``tdofdi_cli.trend`` on the database's series; the last day also through ``tdofdi trend``,
whose exit status must agree).

Scores: worn histories whose worn joint is flagged by day ``--by``, the day it is first
flagged, histories where another joint is ever flagged; healthy histories with any flag on
any day. The simple baseline on the same histories: a figure is flagged when the median of
its last 7 days exceeds the median of its first 14 by 10 %.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests import wearclass as wc  # noqa: E402

FIRST_JUDGED = 10  # day
SIMPLE_RISE = 0.10
DAY = 86400.0


def _tdofdi(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [*shlex.split(f"{sys.executable} -m tdofdi_cli"), "-q", *args]
    return subprocess.run(cmd, capture_output=True, text=True)


def simple_flags(series: list[Any]) -> set[str]:
    """Joints the simple baseline flags: the last 7 days' median over the first 14's by 10 %."""
    out = set()
    for s in series:
        if len(s.points) < 8:
            continue
        t = np.array([p.time for p in s.points])
        y = np.array([p.value for p in s.points])
        base = np.median(y[t <= t[0] + 14 * DAY])
        recent = np.median(y[t >= t[-1] - 7 * DAY])
        if base > 0 and recent > base * (1 + SIMPLE_RISE):
            out.add(s.joint)
    return out


def run_history(
    folder: Path, cell: Any, days: list[Path], cal: list[Path], reuse: bool = False
) -> dict[str, Any]:
    """Calibrate, detect every day into a history, and judge the trend after every day
    (``reuse``: judge the history a run before kept)."""
    from tdofdi_cli import history
    from tdofdi_cli.settings import default
    from tdofdi_cli.trend import TRENDED, trends

    th, db = folder / "th.json", folder / "h.db"
    if not (reuse and db.is_file()):
        db.unlink(missing_ok=True)
        args = ("calibrate", "--robot", cell.robot, *map(str, cal), "-o", str(th), "--force")
        done = _tdofdi(*args)
        if done.returncode != 0:
            return {"error": done.stderr.strip()}
        _tdofdi("detect", "--thresholds", str(th), "--history", str(db), *map(str, days))
    with history.connect(str(db), create=False) as h:
        all_series = history.series(h, TRENDED)
        faults = h.execute("SELECT COUNT(*) FROM logs WHERE status = 'fault'").fetchone()[0]
    first = min(p.time for s in all_series for p in s.points)
    day0 = wc.START + np.floor((first - wc.START) / DAY) * DAY
    flags: dict[int, list[str]] = {}
    simple: dict[int, list[str]] = {}
    last_day = int(round((max(p.time for s in all_series for p in s.points) - day0) / DAY))
    for day in range(FIRST_JUDGED, last_day + 1):
        cut = day0 + (day + 1) * DAY
        upto = [replace(s, points=tuple(p for p in s.points if p.time < cut)) for s in all_series]
        found = trends(upto, default("trend_days"), default("trend_limit"))
        flags[day] = sorted({t.joint for t in found if t.trending})
        simple[day] = sorted(simple_flags(upto))
    cli = _tdofdi("trend", str(db), "--format", "jsonl")
    cli_flags = sorted(
        {r["joint"] for r in map(json.loads, cli.stdout.splitlines()) if r["trending"]}
    )
    return {
        "flags": flags,
        "simple": simple,
        "faults": faults,
        "cli_exit": cli.returncode,
        "cli_agrees": cli_flags == flags[last_day],
    }


def one_seed(
    seed: int,
    days: int,
    rate: float,
    start: float,
    keep: str | None,
    reuse: bool = False,
    reuse_logs: bool = False,
) -> dict[str, Any]:
    """A worn history and its healthy twin for ``seed`` (``reuse``: the histories kept in
    ``keep`` by a run before, judged again; ``reuse_logs``: its logs detected again)."""
    base = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="tdofdi-trend-"))
    folder = base / f"cell-{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    worn = wc.draw(seed, worn=True, rate=rate, start=start)
    healthy = replace(worn, worn=None, rate=0.0)
    reuse = reuse and all((folder / k / "h.db").is_file() for k in ("healthy", "worn"))
    t0 = time.time()
    cal, logs_healthy, logs_worn = [], [], []

    def day(cell: Any, d: int, path: Path) -> Path:
        return path if reuse_logs and path.is_file() else wc.write_day(cell, d, path)

    if not reuse:
        cal = [day(healthy, d, folder / f"cal{d}.csv") for d in (-3, -2, -1)]
        logs_healthy = [day(healthy, d, folder / f"day{d:02d}.csv") for d in range(days)]
        logs_worn = [
            p if d < start else day(worn, d, folder / f"worn{d:02d}.csv")
            for d, p in enumerate(logs_healthy)
        ]
    sim = time.time() - t0
    both = {}
    for kind, logs in (("healthy", logs_healthy), ("worn", logs_worn)):
        sub = folder / kind
        sub.mkdir(exist_ok=True)
        both[kind] = run_history(sub, worn, logs, cal, reuse)
    return {
        "seed": seed,
        "robot": worn.robot,
        "sample_time": worn.sample_time,
        "spread": worn.spread,
        "worn_joint": worn.worn_joint,
        "sim_seconds": sim,
        **both,
    }


def score(results: list[dict[str, Any]], by: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for method in ("flags", "simple"):
        caught, first_days, other, healthy_flagged = 0, [], 0, 0
        for r in results:
            w, h, joint = r["worn"], r["healthy"], r["worn_joint"]
            if "error" in w or "error" in h:
                continue
            days = sorted(int(d) for d in w[method])
            hit = [d for d in days if joint in w[method][d]]
            if hit and hit[0] <= by:
                caught += 1
            if hit:
                first_days.append(hit[0])
            if any(set(w[method][d]) - {joint} for d in days):
                other += 1
            if any(h[method][d] for d in days):
                healthy_flagged += 1
        out[method] = {
            "histories": len(results),
            "worn_caught_by_day": caught,
            "first_flag_median": float(np.median(first_days)) if first_days else None,
            "first_flag_max": max(first_days) if first_days else None,
            "missed": len(results) - len(first_days),
            "worn_other_joint_flagged": other,
            "healthy_flagged": healthy_flagged,
        }
    out["cli_agrees"] = sum(
        r[k].get("cli_agrees", False) for r in results for k in ("worn", "healthy")
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--histories", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--days", type=int, default=60)
    ap.add_argument("--rate", type=float, default=0.01)
    ap.add_argument("--start", type=float, default=20.0)
    ap.add_argument("--by", type=int, default=35)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--keep", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument(
        "--reuse", action="store_true", help="judge again the histories --keep holds already"
    )
    ap.add_argument(
        "--reuse-logs", action="store_true", help="detect again the logs --keep holds already"
    )
    a = ap.parse_args()
    seeds = range(a.seed, a.seed + a.histories)
    t0 = time.time()
    with ProcessPoolExecutor(a.jobs) as ex:
        results = list(
            ex.map(
                one_seed,
                seeds,
                *zip(*[(a.days, a.rate, a.start, a.keep, a.reuse, a.reuse_logs)] * a.histories),
            )
        )
    summary = score(results, a.by)
    print(
        f"{a.histories} worn + {a.histories} healthy histories of {a.days} days, "
        f"wear {a.rate:.1%}/day from day {a.start:g}; {time.time() - t0:.0f} s"
    )
    print(
        f"{'method':<22} {'worn caught by day ' + str(a.by):>22} {'first flag median/max':>22} "
        f"{'missed':>7} {'other joint':>12} {'healthy flagged':>16}"
    )
    for method, label in (("flags", "tdofdi trend"), ("simple", "simple baseline")):
        s = summary[method]
        print(
            f"{label:<22} {s['worn_caught_by_day']:>19}/{s['histories']:<2} "
            f"{str(s['first_flag_median']) + ' / ' + str(s['first_flag_max']):>22} "
            f"{s['missed']:>7} {s['worn_other_joint_flagged']:>12} "
            f"{s['healthy_flagged']:>13}/{s['histories']:<2}"
        )
    print(
        f"tdofdi trend (command) agrees with the last day's verdict: {summary['cli_agrees']}"
        f"/{2 * a.histories}"
    )
    for r in results:
        w = r["worn"]
        if "error" in w or "error" in r["healthy"]:
            print(f"seed {r['seed']}: error {w.get('error') or r['healthy'].get('error')}")
            continue
        hit = [d for d in sorted(w["flags"]) if r["worn_joint"] in w["flags"][d]]
        wrong = sorted({j for d in w["flags"] for j in w["flags"][d]} - {r["worn_joint"]})
        healthy = sorted({j for d in r["healthy"]["flags"] for j in r["healthy"]["flags"][d]})
        print(
            f"  seed {r['seed']:>3} {r['robot']:<8} T={r['sample_time'] * 1e3:g} ms "
            f"spread {r['spread']:.1%}: worn {r['worn_joint']} first flagged day "
            f"{hit[0] if hit else '-'}; other joints {wrong or '-'}; "
            f"healthy twin {healthy or '-'}; "
            f"faults reported {w['faults']} worn / {r['healthy']['faults']} healthy"
        )
    if a.json:
        Path(a.json).write_text(json.dumps({"summary": summary, "results": results}, indent=1))


if __name__ == "__main__":
    main()
