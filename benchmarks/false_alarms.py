"""False alarms per hour of healthy logs, through the command line.

    python benchmarks/false_alarms.py [--minutes 10] [--T 1e-3,5e-3] [--keep DIR] [--options ...]

The tail thresholds aim at one false alarm in 100 hours; the matrix's five healthy runs are
10-15 s, which says nothing about a rate. This script makes many healthy runs of the simulated
PUMA 560 (the closed-loop simulator with its default mismatch, friction, quantisation and
torque noise; random point-to-point moves with holds at rest, seeds that neither the
calibration nor the matrix uses) until ``--minutes`` of log per sample time, calibrates with
``tdofdi calibrate`` on the acceptance harness's eight calibration runs, and runs
``tdofdi detect`` with its defaults on every run, a file each. It prints the faults and
alarms found, the hours of log, the rate, and the 95 % upper bound of the rate when none is
found (3 / hours, the Poisson bound), beside the paper's rule (eqs. 33-34 on the per-sample
residual) on the same files and thresholds.

The logs do not depend on tdofdi's detection settings: with ``--keep DIR`` they are made once
and reused, so a change of defaults is measured on the same hours of log.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests import cli_acceptance as acc  # noqa: E402


def healthy_runs(folder: Path, T: float, minutes: float) -> list[Path]:
    """Healthy runs (seeds 50000+) totalling at least ``minutes`` of log, made if missing."""
    rng = np.random.default_rng(50000)
    paths: list[Path] = []
    total = 0.0
    i = 0
    while total < 60.0 * minutes:
        traj = acc.random_trajectory(rng, (1.2, 4.0))
        traj["hold"] = float(rng.uniform(0.3, 2.0))
        path = folder / f"fa-{i:04d}.csv"
        if not path.exists():
            acc._sim(path, T, 50000 + i, (), traj)
        paths.append(path)
        total += traj["duration"] + traj["hold"]
        i += 1
    return paths


def measure(T: float, folder: Path, minutes: float, options: list[str]) -> None:
    t0 = time.perf_counter()
    th = folder / "thresholds.json"
    cal = sorted(folder.glob("cal-*.csv")) or acc.sim_calibration(folder, T)  # made once
    acc.calibrate(cal, th, "--force", *options)
    paths = healthy_runs(folder, T, minutes)
    made = time.perf_counter() - t0
    reports = acc.detect(th, paths, *options)
    hours = sum(r.get("duration") or 0.0 for r in reports) / 3600
    faults = sum(len(r.get("faults") or []) for r in reports)
    alarms = sum(len(r.get("alarms") or []) for r in reports)
    flagged = sorted({f"{r['log'].rsplit('/', 1)[-1]}" for r in reports if r.get("faults")})
    paper = sum(acc.paper_rule(th, p, *options) is not None for p in paths)
    print(f"\n## T = {T * 1e3:g} ms {' '.join(options)}")
    print(f"   {len(paths)} healthy logs, {hours * 60:.1f} min of log")
    print(f"   tdofdi: {faults} faults ({alarms} alarms) = {rate(faults, hours)}")
    print(f"   paper's rule: {paper} logs with a fault = {rate(paper, hours)}")
    if flagged:
        print(f"   logs with a fault: {', '.join(flagged[:12])}")
    took = time.perf_counter() - t0 - made
    print(f"   ({made:.0f} s to make and calibrate, {took:.0f} s to detect)")


def rate(count: int, hours: float) -> str:
    if count == 0:
        return f"0 per hour (95 % upper bound {3.0 / hours:.2g} per hour)"
    return f"{count / hours:.3g} per hour"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--T", default="1e-3,5e-3")
    ap.add_argument("--keep", default=None)
    ap.add_argument("--options", default="", help="more calibrate/detect options")
    args = ap.parse_args()
    base = Path(args.keep or tempfile.mkdtemp(prefix="tdofdi-false-alarms-"))
    for T in map(float, args.T.split(",")):
        folder = base / f"sim-{T * 1e3:g}ms"
        folder.mkdir(parents=True, exist_ok=True)
        measure(T, folder, args.minutes, args.options.split())


if __name__ == "__main__":
    main()
