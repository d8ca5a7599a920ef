"""Real logs as host recorders write them: tdofdi through the command line, beside a simple
momentum observer, over random draws of the class (``tests/hostclass.py``).

    python benchmarks/host_logs.py [--draws 50] [--seed 0] [--jobs 2] [--source sim|panda|kinova]
                                   [--options "--observer td"] [--keep DIR] [--show]

Each draw is one robot (simulated, or the real Panda or Kinova recordings cut into pieces)
and its own recorder(s): fault-free calibration logs, then unseen healthy logs, collisions,
pushes at rest and a payload the model lacks, every log a CSV file on disk. tdofdi runs as a
user runs it: ``tdofdi calibrate CAL... -o th.json`` with the model's options only, then
``tdofdi detect --thresholds th.json --format jsonl LOG...`` (``--options`` adds options to
both, e.g. ``--observer td``; ``TDOFDI`` in the environment names another command, e.g.
an earlier version on ``PYTHONPATH``).

The simple baseline on the same files (:func:`baseline`): a generalized-momentum observer
stepped on each sample's own interval from the stamps as they are (sorted, repeated rows
dropped), backward-difference velocity, gain 15 1/s, restarted after gaps over 50 ms, no
friction model; bounds 1.5 times the calibration logs' largest |r| per joint; crossings
within 0.3 s one event, its onset the first crossing, every event an actuator fault.

Scores, over all draws: false faults on healthy logs (and outside the injected torque on the
others) per hour; collisions and pushes found as actuator faults with their onset within
0.1 s of the start, and found as exactly one fault; payload logs reported as a fault.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests import hostclass as hc  # noqa: E402

ONSET_TOLERANCE = 0.1  # s
AFTER_END = 0.5  # s after an external torque's end that its own faults may still start


# -- the simple baseline -------------------------------------------------------------------------
def _read(path: Path, joints: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import pandas as pd

    f = pd.read_csv(path)
    t = f["time"].to_numpy(float)
    q = f[[f"pos.{j}" for j in joints]].to_numpy(float)
    u = f[[f"tau.{j}" for j in joints]].to_numpy(float)
    o = np.argsort(t, kind="stable")
    t, q, u = t[o], q[o], u[o]
    keep = np.r_[True, (np.diff(t) > 0) & np.any(np.diff(q, axis=0) != 0, axis=1)]
    return t[keep] - t[keep][0], q[keep], u[keep]


def momentum_residual(
    path: Path, model: Any, K: float = 15.0, gap: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """(time, r) of the simple momentum observer, Euler steps on each sample's interval."""
    import pinocchio as pin

    t, q, u = _read(path, model.joints)
    r = np.zeros(model.n)
    out = np.full((len(t), model.n), np.nan)
    prev = None  # (p, n_p, u) of the sample before
    for k in range(1, len(t)):
        dt = t[k] - t[k - 1]
        if dt > gap:
            prev, r = None, np.zeros(model.n)
            continue
        v = (q[k] - q[k - 1]) / dt
        qc, vm = model.configuration(q[k]), model.to_model(v)
        M = pin.crba(model.model, model.data, qc)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(model.model, model.data, qc, vm)
        g = pin.computeGeneralizedGravity(model.model, model.data, qc)
        p = model.to_log(M @ vm)
        n_p = model.to_log(np.asarray(g) - np.asarray(C).T @ vm)
        if prev is not None:
            r = r + K * (p - prev[0] - dt * (prev[2] - prev[1] + r))
            out[k] = r
        prev = (p, n_p, u[k])
    return t, out


def baseline(draw: hc.Draw) -> list[dict[str, Any]]:
    """Reports (tdofdi's fields) of the simple baseline on the draw's test logs."""
    from tdofdi_cli.model import NominalModel

    model = NominalModel.load(**draw.load)
    peak = np.zeros(model.n)
    for p in draw.calibration:
        _, r = momentum_residual(p, model)
        peak = np.maximum(peak, np.nanmax(np.abs(r), axis=0))
    bound = 1.5 * peak
    reports = []
    for case in draw.cases:
        t, r = momentum_residual(case.path, model)
        over = np.nan_to_num(np.abs(r)) > bound
        idx = np.flatnonzero(over.any(axis=1))
        faults = []
        if idx.size:
            groups = np.split(idx, np.flatnonzero(np.diff(t[idx]) > 0.3) + 1)
            for g in groups:
                j = int(np.argmax((np.abs(r[g]) / bound).max(axis=0)))
                faults.append(
                    {"joint": model.joints[j], "type": "actuator", "onset_offset": float(t[g[0]])}
                )
        reports.append(
            {
                "log": str(case.path),
                "status": "fault" if faults else "healthy",
                "faults": faults,
                "duration": float(t[-1]),
            }
        )
    return reports


# -- tdofdi through the command line -----------------------------------------------------------
def _tdofdi() -> list[str]:
    return shlex.split(os.environ.get("TDOFDI", f"{sys.executable} -m tdofdi_cli"))


def run_tdofdi(
    draw: hc.Draw, folder: Path, options: list[str], cal_options: list[str]
) -> tuple[list[dict[str, Any]], str]:
    th = folder / f"thresholds-{os.getpid()}.json"
    cmd = [*_tdofdi(), "-q", "calibrate", *map(str, draw.calibration), "-o", str(th), "--force"]
    cal = subprocess.run(
        [*cmd, *draw.model, *options, *cal_options], capture_output=True, text=True
    )
    if cal.returncode != 0:
        err = cal.stderr.strip().splitlines()[-1] if cal.stderr.strip() else "calibrate failed"
        return [
            {"log": str(c.path), "status": "error", "faults": [], "error": f"calibrate: {err}"}
            for c in draw.cases
        ], err
    cmd = [*_tdofdi(), "-q", "detect", "--thresholds", str(th), "--format", "jsonl"]
    det = subprocess.run(
        [*cmd, *map(str, (c.path for c in draw.cases)), *options], capture_output=True, text=True
    )
    reports = [json.loads(line) for line in det.stdout.splitlines() if line.strip()]
    if len(reports) != len(draw.cases):
        err = det.stderr.strip().splitlines()[-1] if det.stderr.strip() else "detect failed"
        return [
            {"log": str(c.path), "status": "error", "faults": [], "error": f"detect: {err}"}
            for c in draw.cases
        ], err
    return reports, ""


# -- scores --------------------------------------------------------------------------------------
def score(case: hc.Case, report: dict[str, Any]) -> dict[str, Any]:
    """What a report says of one test log, against its truth."""
    tr = case.truth
    faults = report.get("faults") or []
    duration = float(report.get("duration") or 0.0)
    out: dict[str, Any] = {"kind": tr.kind, "error": report.get("status") == "error"}
    if tr.kind in ("collision", "push"):
        assert tr.onset is not None and tr.end is not None
        mine = [
            f
            for f in faults
            if tr.onset - ONSET_TOLERANCE <= f["onset_offset"] <= tr.end + AFTER_END
        ]
        found = [
            f
            for f in mine
            if f["type"] == "actuator" and abs(f["onset_offset"] - tr.onset) <= ONSET_TOLERANCE
        ]
        out["found"] = bool(found)
        out["one"] = bool(found) and len(mine) == 1
        out["joint"] = bool(found) and found[0]["joint"] == tr.joint
        out["onset_error"] = mine[0]["onset_offset"] - tr.onset if mine else None
        out["false"] = len(faults) - len(mine)
        out["healthy_hours"] = max(0.0, duration - (tr.end + AFTER_END - tr.onset)) / 3600
    elif tr.kind == "payload":
        out["found"] = bool(faults)
        out["false"] = 0
        out["healthy_hours"] = 0.0
    else:
        out["false"] = len(faults)
        out["healthy_hours"] = duration / 3600
    return out


def one_draw(args: tuple[int, str | None, list[str], list[str], str | None]) -> dict[str, Any]:
    seed, source, options, cal_options, keep = args
    with tempfile.TemporaryDirectory(prefix="tdofdi-host-") as tmp:
        folder = Path(keep) / f"draw-{seed}-{source or 'any'}" if keep else Path(tmp)
        t0 = time.time()
        draw = hc.draw(seed, folder, source)
        mine, err = run_tdofdi(draw, folder, options, cal_options)
        base = baseline(draw)
        for b, m in zip(base, mine):
            m.setdefault("duration", b["duration"])
        cases = []
        for c, m, b in zip(draw.cases, mine, base):
            steps = np.diff(_read(c.path, draw.joints)[0])
            cases.append(
                {
                    "name": c.path.name,
                    "truth": vars(c.truth),
                    "rate": float(1.0 / np.median(steps)),
                    "regular": float(np.mean(np.abs(steps / np.median(steps) - 1.0) < 0.25)),
                    "tdofdi": score(c, m),
                    "baseline": score(c, b),
                    "reported": [
                        (f["joint"], f["type"], round(f["onset_offset"], 3))
                        for f in m.get("faults", [])
                    ],
                    "error": m.get("error"),
                }
            )
        return {
            "draw": draw.name,
            "source": draw.source,
            "error": err,
            "cases": cases,
            "seconds": time.time() - t0,
        }


def summarise(results: list[dict[str, Any]], who: str) -> dict[str, Any]:
    """Counts over every case of ``results`` for ``who`` (tdofdi or baseline)."""
    s: dict[str, Any] = defaultdict(int)
    hours = 0.0
    errors: list[float] = []
    for r in results:
        for c in r["cases"]:
            x = c[who]
            hours += x.get("healthy_hours", 0.0)
            s["false"] += x["false"]
            s["errors"] += int(x["error"])
            k = x["kind"]
            s[f"{k} logs"] += 1
            if k in ("collision", "push"):
                s[f"{k} found"] += int(x["found"])
                s[f"{k} one"] += int(x["one"])
                if x["onset_error"] is not None:
                    errors.append(abs(x["onset_error"]))
            elif k == "payload":
                s["payload found"] += int(x["found"])
            else:
                s["healthy with a fault"] += int(x["false"] > 0)
    s["healthy hours"] = hours
    s["false per hour"] = s["false"] / hours if hours else 0.0
    if errors:
        s["onset error median ms"] = 1e3 * float(np.median(errors))
        s["onset error p90 ms"] = 1e3 * float(np.percentile(errors, 90))
    return dict(s)


BANDS = ((0, 100), (100, 200), (200, 600), (600, 1e9))
# A log whose steps are this often within 25 % of their median has "regular" stamps (small
# jitter, few late deliveries); the others "irregular".
REGULAR = 0.95


def _band(case: dict[str, Any]) -> str:
    for lo, hi in BANDS:
        if lo <= case["rate"] < hi:
            return f"{lo:g}-{hi:g} Hz" if hi < 1e9 else f">= {lo:g} Hz"
    return "?"


def _timing(case: dict[str, Any]) -> str:
    return "regular stamps" if case.get("regular", 0.0) >= REGULAR else "irregular stamps"


def table(runs: dict[str, list[dict[str, Any]]], by: str = "rate") -> str:
    """Markdown: per method (the labelled runs, and the simple baseline of the first) and
    per band of the logs' rates (``by`` "rate") or of their stamps' regularity ("timing"),
    the healthy logs with a false fault and false faults per hour of healthy log, and per
    fault kind how many were found (actuator, onset within 0.1 s; a payload: any fault) and
    found as one fault."""
    group = _band if by == "rate" else _timing
    first = next(iter(runs.values()))
    methods = {
        **{k: (v, "tdofdi") for k, v in runs.items()},
        "simple baseline": (first, "baseline"),
    }
    lines = [
        f"| method | {'rates' if by == 'rate' else 'stamps'} | logs refused or in error | "
        "healthy logs with a false fault | false faults per hour | collisions found (one "
        "fault) | pushes found (one fault) | payloads found |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, (results, who) in methods.items():
        bands = sorted({group(c) for r in results for c in r["cases"]})
        for band in [*bands, "all"]:
            sel = [
                {**r, "cases": [c for c in r["cases"] if band == "all" or group(c) == band]}
                for r in results
            ]
            s = summarise(sel, who)

            def frac(key: str, of: str, s: dict[str, Any] = s) -> str:
                return f"{s.get(key, 0)}/{s.get(of, 0)}"

            logs = sum(s.get(f"{k} logs", 0) for k in ("healthy", "collision", "push", "payload"))
            lines.append(
                f"| {name} | {band} | {s.get('errors', 0)}/{logs} | "
                f"{frac('healthy with a fault', 'healthy logs')} | "
                f"{s.get('false per hour', 0.0):.0f} | "
                f"{frac('collision found', 'collision logs')} ({s.get('collision one', 0)}) | "
                f"{frac('push found', 'push logs')} ({s.get('push one', 0)}) | "
                f"{frac('payload found', 'payload logs')} |"
            )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--source", default=None)
    ap.add_argument("--options", default="", help="options of calibrate and detect")
    ap.add_argument("--cal-options", default="", help="options of calibrate only")
    ap.add_argument("--keep", default=None, help="keep (and reuse) the draws' logs here")
    ap.add_argument("--show", action="store_true", help="print every case")
    ap.add_argument("--json", default=None, help="write the results here")
    ap.add_argument(
        "--table", nargs="+", metavar="LABEL=RESULTS.json", help="print the table of earlier runs"
    )
    a = ap.parse_args()
    if a.table:
        runs = {}
        for item in a.table:
            label, _, path = item.partition("=")
            runs[label] = json.loads(Path(path).read_text())
        print(table(runs, "rate"))
        print()
        print(table(runs, "timing"))
        return
    seeds = range(a.seed, a.seed + a.draws)
    jobs = [
        (s, a.source, shlex.split(a.options), shlex.split(a.cal_options), a.keep) for s in seeds
    ]
    t0 = time.time()
    with ProcessPoolExecutor(a.jobs) as pool:
        results = list(pool.map(one_draw, jobs))
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1))
    for r in results:
        bad = any(not c["tdofdi"].get("found", True) or c["tdofdi"]["false"] for c in r["cases"])
        if not (a.show or bad):
            continue
        print(f"{r['draw']}  ({r['seconds']:.0f} s) {r['error']}")
        for c in r["cases"]:
            t, b, tr = c["tdofdi"], c["baseline"], c["truth"]
            what = tr["kind"]
            if tr["joint"]:
                what += f" {tr['joint']} {tr['size']:.0f} N m @{tr['onset']:.2f}"
            print(
                f"   {c['name']:16s} {c['rate']:5.0f} Hz {what:38s} "
                f"tdofdi {t.get('found', '-')!s:5s} false {t['false']}  "
                f"baseline {b.get('found', '-')!s:5s} false {b['false']}  {c['reported'][:4]}"
            )
    print(f"\n{len(results)} draws in {time.time() - t0:.0f} s; {a.options!r} {a.cal_options!r}")
    for who in ("tdofdi", "baseline"):
        s = summarise(results, who)
        text = ", ".join(
            f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in sorted(s.items())
        )
        print(f"{who:9s} {text}")


if __name__ == "__main__":
    main()
