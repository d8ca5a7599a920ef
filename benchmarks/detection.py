"""Detection through the command line, as a user runs it: the simulated matrix (joint x fault
mode x T), the Panda log in two files and the Kinova Gen3 recordings, with tdofdi's rule
beside the paper's (eqs. 33-34 on the per-sample residual, from ``tdofdi residuals`` and the
same thresholds file), false alarms per hour of healthy logs, and onset delays.

    python benchmarks/detection.py [--only sim|panda|kinova|sweep] [--T 1e-3,5e-3] [--keep DIR]

``--only sweep``: the smallest fault found (right joint and type) per mode and joint, halving
the matrix's sizes (bias 1 mrad, slow drift 5 mrad/s, offset and ramp a quarter of each joint's
load, a push at rest four times it) down to 1/16 (the push to 1/64 of its start), stopping at
the first size missed, on the thresholds of the simulated calibration at the first T (with
``--options``, e.g. ``"--friction none"``, on both the calibration and the detection).

Every log is a file on disk; ``tdofdi calibrate`` and ``tdofdi detect`` run with their
defaults (the robot's model and CSV columns named, nothing else). The harness is
``tests/cli_acceptance.py``, shared with ``tests/test_acceptance_cli.py``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests import cli_acceptance as acc  # noqa: E402


def table(title: str, outs: list[acc.Outcome], th: Path, options: list[str]) -> None:
    print(f"\n## {title}")
    print(f"{'case':52s} {'tdofdi':34s} {'paper rule':30s} delay[ms]")
    for o in outs:
        f = o.first
        mine = "healthy" if f is None else f"{f['joint']} {f['type']} @{f['onset_offset']:.3f}"
        if f is not None and f.get("channel"):
            mine += f" [{f['channel']}]"
        paper = acc.paper_rule(th, _path(o), *options)
        ptxt = "healthy" if paper is None else f"{paper[0]} {paper[1]} @{paper[2]:.3f}"
        pok = _paper_correct(o.truth, paper)
        mark = "ok " if o.correct and not o.false_alarm else "BAD"
        d = o.delay
        dt = "" if d is None else f"{1e3 * d:7.1f}"
        ptxt = ("ok " if pok else "-- ") + ptxt
        print(f"{mark} {o.truth.label[:48]:48s} {mine[:34]:34s} {ptxt:30s} {dt}")
    good = sum(o.correct and not o.false_alarm for o in outs)
    pgood = sum(_paper_correct(o.truth, acc.paper_rule(th, _path(o), *options)) for o in outs)
    print(f"   tdofdi right {good}/{len(outs)}; paper's rule right {pgood}/{len(outs)}")


_PATHS: dict[int, Path] = {}


def _path(o: acc.Outcome) -> Path:
    return Path(o.report["log"])


def _paper_correct(truth: acc.Truth, paper: tuple[str, str, float] | None) -> bool:
    if truth.joint is None:
        return paper is None
    if paper is None:
        return False
    return paper[2] >= truth.onset - acc.EARLY and (paper[0], paper[1]) == (truth.joint, truth.type)  # type: ignore[operator]


def false_alarms_per_hour(outs: list[acc.Outcome]) -> tuple[int, float]:
    healthy = [o for o in outs if o.truth.joint is None]
    alarms = sum(len(o.report.get("faults") or []) for o in healthy)
    hours = sum(o.report.get("duration") or 0.0 for o in healthy) / 3600
    return alarms, hours


def sim(T: float, folder: Path, options: list[str], calibrate_only: list[str]) -> None:
    t0 = time.perf_counter()
    cal = acc.sim_calibration(folder, T)
    th = folder / "thresholds.json"
    _, err = acc.calibrate(cal, th, *options, *calibrate_only)
    cases = {**acc.sim_healthy(folder, T), **acc.sim_matrix(folder, T)}
    outs = acc.outcomes(th, cases, *options)
    title = f"simulated PUMA 560, T = {T * 1e3:g} ms {' '.join(options + calibrate_only)}"
    table(title, outs, th, options)
    a, h = false_alarms_per_hour(outs)
    print(f"   healthy: {a} false faults in {h * 3600:.1f} s; calibrate said:")
    print("   " + "\n   ".join(err.strip().splitlines()))
    print(f"   ({time.perf_counter() - t0:.0f} s)")


def panda(folder: Path) -> None:
    first, cases = acc.panda_files(folder)
    th = folder / "panda-thresholds.json"
    _, err = acc.calibrate([first], th, *acc.PANDA_MODEL)
    outs = acc.outcomes(th, cases)
    table("Panda: calibrate on the first half, detect on the second", outs, th, acc.PANDA_MODEL)
    print("   " + "\n   ".join(err.strip().splitlines()))


def kinova(folder: Path) -> None:
    cal, cases = acc.kinova_files(folder)
    th = folder / "kinova-thresholds.json"
    _, err = acc.calibrate(cal, th, *acc.KINOVA_MODEL)
    outs = acc.outcomes(th, cases, *acc.KINOVA_READ)
    table("Kinova Gen3", outs, th, acc.KINOVA_MODEL)
    a, h = false_alarms_per_hour(outs)
    print(f"   healthy: {a} false faults in {h * 3600:.1f} s")
    print("   " + "\n   ".join(err.strip().splitlines()))


SWEEP = {
    "bias": ("sensor", "bias={v:g}", [1e-3 / 2**k for k in range(5)]),
    "slow drift": ("sensor", "drift={v:g}", [5e-3 / 2**k for k in range(5)]),
    "offset": ("actuator", "offset={v:g}", [1.0 / 2**k for k in range(5)]),
    "ramp": ("actuator", "ramp={v:g}/0.3", [1.0 / 2**k for k in range(5)]),
    # a push on the arm at rest, from 4x the joint's load down (the matrix's size)
    "push at rest": ("actuator", "push={v:g}/0.3", [4.0 / 2**k for k in range(7)]),
}


def sweep(T: float, folder: Path, options: list[str]) -> None:
    import numpy as np

    tag = "-".join(o.lstrip("-") for o in options) or "defaults"
    th = folder / f"thresholds-{tag}.json"
    if not th.exists():
        acc.calibrate(acc.sim_calibration(folder, T), th, *options)
    rng = np.random.default_rng(99)
    print(
        f"\n## smallest fault found, T = {T * 1e3:g} ms, {' '.join(options) or 'defaults'} "
        "(offset, ramp, push: x the joint's load; '-': the largest size missed)"
    )
    print(f"{'mode':12s} " + " ".join(f"{j:>10s}" for j in acc.PUMA))
    for mode, (kind, text, sizes) in SWEEP.items():
        row = []
        for j in range(6):
            scale = acc.OFFSET[j] if kind == "actuator" else 1.0
            found = None
            for v in sizes:
                traj = acc.random_trajectory(rng, (1.6, 2.0))
                if mode == "push at rest":
                    traj["hold"] = 2.0
                    onset = float(np.round((traj["duration"] + 0.5) / T) * T)
                    when = f"@{onset:g}-{onset + 1.0:g}"
                else:
                    traj["hold"] = 0.5
                    onset = float(np.round(rng.uniform(0.5, 1.1) / T) * T)
                    when = f"@{onset:g}"
                spec = f"{kind}:{j + 1}:{text.format(v=v * scale)}{when}"
                path = folder / f"sweep-{mode.replace(' ', '-')}-{j}-{v:g}.csv"
                if not path.exists():
                    acc._sim(path, T, 7000 + len(row) * 10 + sizes.index(v), (spec,), traj)
                truth = acc.Truth(acc.PUMA[j], kind, onset, spec)
                o = acc.outcomes(th, {spec: (path, truth)}, *options)[0]
                if not (o.correct and not o.false_alarm):
                    break
                found = v * scale
            row.append("-" if found is None else f"{found:.3g}")
        print(f"{mode:12s} " + " ".join(f"{x:>10s}" for x in row), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", choices=["sim", "panda", "kinova", "sweep"])
    ap.add_argument("--T", default="1e-3,5e-3")
    ap.add_argument("--keep", default=None)
    ap.add_argument("--options", default="", help="more calibrate/detect options (sim)")
    ap.add_argument("--calibrate-options", default="", help="more calibrate options (sim)")
    args = ap.parse_args()
    base = Path(args.keep or tempfile.mkdtemp(prefix="tdofdi-detection-"))
    base.mkdir(parents=True, exist_ok=True)
    if args.only in (None, "panda"):
        (base / "panda").mkdir(exist_ok=True)
        panda(base / "panda")
    if args.only in (None, "kinova"):
        (base / "kinova").mkdir(exist_ok=True)
        kinova(base / "kinova")
    if args.only == "sweep":
        T = float(args.T.split(",")[0])
        d = base / f"sim-{T * 1e3:g}ms"
        d.mkdir(exist_ok=True)
        sweep(T, d, args.options.split())
    if args.only in (None, "sim"):
        for T in map(float, args.T.split(",")):
            d = base / f"sim-{T * 1e3:g}ms"
            d.mkdir(exist_ok=True)
            sim(T, d, args.options.split(), args.calibrate_options.split())


if __name__ == "__main__":
    main()
