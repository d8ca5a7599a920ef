"""Accuracy figures of the time base on real logs' defects.

Not a test: it writes logs with the defects real logs have into a temporary folder, runs the
commands on them with their defaults (click's CliRunner) and prints, per case, what inspect
and detect say. Run it on two checkouts to compare (``PYTHONPATH=<checkout> python
benchmarks/timebase_cases.py``); figures depend only on the code and the seeds.

Cases: timestamp jitter (uniform and Gaussian, 0.05-0.25 T); the real Panda log with joint 6
drifting at 0.2 rad/s (fixtures/real/panda, or ``TDOFDI_REAL``: another folder); a 500 Hz
controller logged every 5 or 6 periods with 4-decimal positions; integer ns and ms time
columns; a ROS 2 MCAP whose commands are unstamped and recorded before or after the joint
state at random.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from click.testing import CliRunner

from tdofdi_cli.cli.main import cli
from tdofdi_cli.simulate import SimConfig, simulate
from tdofdi_cli.writers import write_log

RUNNER = CliRunner()


def run(*args: str) -> tuple[int, str, str]:
    r = RUNNER.invoke(cli, list(args), catch_exceptions=True)
    err = getattr(r, "stderr", "") if hasattr(r, "stderr") else ""
    if r.exception and not isinstance(r.exception, SystemExit):
        return r.exit_code, r.stdout, f"{type(r.exception).__name__}: {r.exception}"
    return r.exit_code, r.stdout, err


def inspect(path: Path, *extra: str) -> dict[str, Any]:
    code, out, err = run("inspect", "--format", "json", *extra, str(path))
    try:
        return json.loads(out)
    except ValueError:
        return {"error": (err or out).strip()[:200]}


def detect(path: Path, th: Path, *extra: str) -> dict[str, Any]:
    code, out, err = run("detect", "--format", "json", "--thresholds", str(th), *extra, str(path))
    try:
        rep = json.loads(out)
        return rep[0] if isinstance(rep, list) else rep
    except ValueError:
        return {"status": "error", "error": (err or out).strip()[:200]}


def sim_csv(path: Path, cfg: SimConfig, time: np.ndarray | None = None) -> dict[str, Any]:
    sim = simulate(cfg)
    log = sim.to_joint_log(str(path))
    if time is not None:
        log.time = time[: log.samples]
    write_log(log, path, overwrite=True)
    return sim.truth()


def faults_of(rep: dict[str, Any]) -> str:
    fs = rep.get("faults") or []
    if rep.get("status") == "error":
        return "error: " + str(rep.get("error"))[:120]
    return rep.get("status", "?") + "".join(
        f" {f.get('joint')}:{f.get('type')}@{f.get('onset_offset')}" for f in fs
    )


def jitter_cases(tmp: Path) -> None:
    print("## timestamp jitter (1 kHz, 5 s; calibrated on 3 clean runs)")
    cal = []
    for i in range(3):
        p = tmp / f"cal{i}.csv"
        sim_csv(p, SimConfig(seed=100 + i, duration=3.0, dq=tuple(0.5 + 0.1 * i * np.ones(6))))
        cal.append(str(p))
    th = tmp / "th.json"
    print("calibrate:", run("calibrate", *cal, "-o", str(th), "--force")[0])
    T = 1e-3
    kinds = [
        ("gauss sd 0.05T", lambda r, n: r.normal(0, 0.05 * T, n)),
        ("gauss sd 0.1T", lambda r, n: r.normal(0, 0.1 * T, n)),
        (
            "gauss sd 0.125T clip 0.25T",
            lambda r, n: np.clip(r.normal(0, 0.125 * T, n), -T / 4, T / 4),
        ),
        ("uniform 0.1T", lambda r, n: r.uniform(-0.1 * T, 0.1 * T, n)),
        ("uniform 0.25T", lambda r, n: r.uniform(-0.25 * T, 0.25 * T, n)),
    ]
    for fault in ("sensor:5:drift=0.1@2.0", "actuator:5:null@2.0"):
        base = simulate(SimConfig(seed=7, faults=(fault,)))
        for name, gen in kinds:
            rows = []
            for seed in range(3):
                rng = np.random.default_rng(seed)
                log = base.to_joint_log("x")
                log.time = log.time + gen(rng, log.samples)
                p = tmp / f"jit-{seed}.csv"
                write_log(log, p, overwrite=True)
                ins = inspect(p)
                rep = detect(p, th)
                d = ins.get("defects", {})
                rows.append(
                    f"skipped {d.get('skipped_samples')}, "
                    f"T {ins.get('sample_time', 0) * 1e3:.5f} ms,"
                    f" dur {ins.get('duration')}, std {ins.get('jitter', {}).get('std_ms')} ms;"
                    f" {faults_of(rep)}"
                )
            print(f"{fault:24s} {name:28s}")
            for r in rows:
                print("    ", r)


def panda_case(tmp: Path) -> None:
    real = os.environ.get("TDOFDI_REAL")
    folder = Path(real) if real else Path(__file__).resolve().parents[1] / "fixtures/real/panda"
    src = next((p for p in (folder / "panda_excitation.csv", folder / "panda_excitation.csv.gz")
                if p.exists()), None)  # fmt: skip
    if src is None:
        print(f"## Panda: no panda_excitation.csv(.gz) in {folder}, skipped")
        return
    import pandas as pd

    print("## real Panda log, joint 6 drifting at 0.2 rad/s from 10 s")
    urdf = str(folder / "panda.urdf")
    joints = ",".join(f"panda_joint{i}" for i in range(1, 8))
    frame = pd.read_csv(src)
    ok = tmp / "panda.csv"
    frame.to_csv(ok, index=False)
    t = frame["time"].to_numpy()
    bad = frame.copy()
    bad["pos.panda_joint6"] = bad["pos.panda_joint6"] + 0.2 * np.clip(t - 10.0, 0, None)
    drift = tmp / "panda-drift.csv"
    bad.to_csv(drift, index=False)
    th = tmp / "panda-th.json"
    args = ("--urdf", urdf, "--joints", joints)
    print("calibrate:", run("calibrate", *args, str(ok), "-o", str(th), "--force")[0])
    for p in (ok, drift):
        ins = inspect(p, *args)
        rep = detect(p, th)
        d = ins.get("defects", {})
        print(
            f"  {p.name}: T {ins.get('sample_time', 0) * 1e3:.5f} ms, skipped "
            f"{d.get('skipped_samples')}, gaps {d.get('gaps')}; detect {faults_of(rep)}"
        )


def subsampled_case(tmp: Path) -> None:
    print("## 500 Hz controller logged every 5 or 6 periods, 4-decimal positions")
    T = 2e-3

    def write(path: Path, seed: int, fault: str | None, pattern_seed: int) -> None:
        cfg = SimConfig(sample_time=T, seed=seed, duration=4.0, faults=(fault,) if fault else ())
        sim = simulate(cfg)
        rng = np.random.default_rng(pattern_seed)
        steps = rng.choice([5, 6], size=sim.samples, p=[2 / 3, 1 / 3] if seed % 2 else [0.5, 0.5])
        idx = np.cumsum(np.concatenate([[0], steps]))
        idx = idx[idx < sim.samples]
        log = sim.to_joint_log(str(path))
        log.time, log.position = log.time[idx], np.round(log.position[idx], 4)
        log.torque, log.grid = log.torque[idx], log.grid[idx]
        write_log(log, path, overwrite=True)

    cal = []
    for i in range(3):
        p = tmp / f"sub-cal{i}.csv"
        write(p, 200 + i, None, i)
        cal.append(str(p))
    th = tmp / "sub-th.json"
    code, out, err = run("calibrate", *cal, "-o", str(th), "--force")
    print("  calibrate (defaults):", code, (err or "").strip().splitlines()[-1:] if code else "")
    if code:
        code, out, err = run("calibrate", "--sample-time", "0.01", *cal, "-o", str(th), "--force")
        print("  calibrate --sample-time 0.01:", code)
    if th.exists():
        d = json.loads(th.read_text())
        names = d.get("components", [])
        for name in ("r_tau.joint2", "f_tau.joint2"):
            if name in names:
                i = names.index(name)
                print(f"  bounds {name}: {d['lower'][i]:.4g} .. {d['upper'][i]:.4g} N m")
    push = tmp / "sub-push.csv"
    write(push, 300, "actuator:2:offset=60@2.0", 9)
    ok = tmp / "sub-ok.csv"
    write(ok, 301, None, 10)
    for p in (push, ok):
        print(f"  {p.name}: {faults_of(detect(p, th))}")
        print(f"  {p.name} --sample-time 0.01: {faults_of(detect(p, th, '--sample-time', '0.01'))}")


def units_case(tmp: Path) -> None:
    print("## integer time columns")
    cal = []
    for i in range(2):
        p = tmp / f"u-cal{i}.csv"
        sim_csv(p, SimConfig(seed=400 + i, duration=3.0))
        cal.append(str(p))
    th = tmp / "u-th.json"
    run("calibrate", *cal, "-o", str(th), "--force")
    sim = simulate(SimConfig(seed=402, faults=("sensor:3:drift=0.1@2.0",)))
    for unit, scale in (("ns", 1e9), ("ms", 1e3)):
        log = sim.to_joint_log("x")
        p = tmp / f"int-{unit}.csv"
        write_log(log, p, overwrite=True)
        text = p.read_text().splitlines()
        out = [text[0]]
        for line in text[1:]:
            head, _, rest = line.partition(",")
            out.append(f"{int(round(float(head) * scale + 1.7e9 * scale * (unit == 'ns')))},{rest}")
        p.write_text("\n".join(out) + "\n")
        ins = inspect(p)
        print(
            f"  {unit}: T {ins.get('sample_time')} s, "
            f"clean {(ins.get('jitter') or {}).get('clean_clock')}, "
            f"unit {(ins.get('signals') or {}).get('time_unit')}; detect {faults_of(detect(p, th))}"
        )
    code, out, err = run("inspect", "--sample-time", "nan", str(cal[0]))
    print("  --sample-time nan: exit", code)


def ros_case(tmp: Path) -> None:
    print("## ROS 2 MCAP, unstamped commands logged before or after the joint state at random")
    import tdofdi_cli.writers as w

    sim = simulate(SimConfig(seed=500, faults=("actuator:5:null@2.0",)))
    csv = tmp / "ros.csv"
    write_log(sim, csv, overwrite=True)
    rng = np.random.default_rng(1)
    # state received 0.1-0.4 T after its stamp, command -0.3..+0.3 T around the state
    n = sim.samples
    st = rng.uniform(0.1, 0.4, n)
    cm = st + rng.uniform(-0.3, 0.3, n)
    orig = w._messages

    def messages(s, ros_version):  # type: ignore[no-untyped-def]
        k = {"/joint_states": 0, w.COMMAND_TOPIC: 0}
        for _log_time, topic, msgtype, msg in orig(s, ros_version):
            i = k[topic]
            k[topic] += 1
            base = s.stamps_ns[i]
            lag = st[i] if topic == "/joint_states" else cm[i]
            yield base + int(lag * s.sample_time * 1e9), topic, msgtype, msg

    w._messages = messages
    try:
        mc = tmp / "ros.mcap"
        write_log(sim, mc, overwrite=True, start_time=1.7e9)
    finally:
        w._messages = orig
    cal = tmp / "ros-cal.csv"
    sim_csv(cal, SimConfig(seed=501, duration=3.0))
    th = tmp / "ros-th.json"
    run("calibrate", str(cal), "-o", str(th), "--force")
    ins = inspect(mc)
    print("  inspect pairing:", ins.get("signals", {}).get("pairing"), ins.get("pairing"))
    print("  warnings:", [x for x in ins.get("warnings", []) if "command" in x])
    print("  detect mcap:", faults_of(detect(mc, th)), "csv:", faults_of(detect(csv, th)))
    ra, rb = tmp / "ra.csv", tmp / "rb.csv"
    run("residuals", str(mc), "-o", str(ra))
    run("residuals", str(csv), "-o", str(rb))
    import pandas as pd

    a, b = pd.read_csv(ra), pd.read_csv(rb)
    cols = [c for c in a.columns if c.startswith("r_tau")]
    a["k"] = np.rint((a["time"] - 1.7e9) * 1e3).astype(int)
    b["k"] = np.rint(b["time"] * 1e3).astype(int)
    m = a.merge(b, on="k", suffixes=("_a", "_b"))
    da = m[[c + "_a" for c in cols]].to_numpy()
    db = m[[c + "_b" for c in cols]].to_numpy()
    ok = np.isfinite(da) & np.isfinite(db)
    diff = np.abs(da - db) > 1e-9 * (1 + np.abs(db))
    rng_ = np.nanmax(db) - np.nanmin(db)
    print(
        f"  torque-residual samples differing from CSV: {100 * diff[ok].mean():.1f} %, max "
        f"{100 * np.max(np.abs(da - db)[ok]) / rng_:.2f} % of the range"
    )


def main() -> None:
    which = sys.argv[1:] or ["jitter", "panda", "subsampled", "units", "ros"]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for name in which:
            globals()[f"{name}_case" if name != "jitter" else "jitter_cases"](tmp)
            sys.stdout.flush()


if __name__ == "__main__":
    main()
