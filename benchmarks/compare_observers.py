"""The paper's time-delayed observer beside the generalized-momentum observer.

Every figure comes from one run of this script, on the same logs for every method:

- ``matrix-1ms``, ``matrix-5ms``: the acceptance matrix of tests/acceptance.py (6 joints x
  6 fault modes, onsets spread over the motion, closed-loop simulated PUMA 560 with a
  payload, friction, 1 µrad encoders and torque noise), at T = 1 and 5 ms, with thresholds
  from the same eight fault-free calibration runs; and four fault-free runs on other
  trajectories. Per method:
  healthy spread (peak |ν| = residual over its bound, per channel), false alarms, faults found
  on the right joint with the right type, detection delay (first crossing − injected onset),
  run time (residuals + detection, µs per sample, batch path, in-process).
- ``smallest``: the smallest fault per mode (sensor bias and drift, actuator offset and
  scale) on joints 2 and 5 that is detected and isolated (right joint, right type), scanning
  a ladder of sizes (x4 steps) on one 2 s run per size (onset 1 s).
- ``noise``: four of the matrix's calibration runs with 10 µrad encoders, or 0.5 N m torque
  noise: the torque channel's bounds and the smallest actuator offset found on joint 5.
- ``gains``: the momentum gain K_O from 10 to 200 1/s: bounds, healthy spread, and the delay
  to detect a 4 N m offset on joint 5.
- ``real``: the Panda log (fixtures/real/panda, split into two halves) and the seven Kinova Gen3
  recordings: leave-one-out calibration (thresholds from the others; alarms and peak |ν| on
  the held-out one) and the torque channel's largest healthy value in N m.

    python benchmarks/compare_observers.py [--workers 2]
        [--only matrix-1ms,smallest,matrix-5ms,noise,gains,real]

Methods: ``td`` (the paper's, tdofdi's defaults), ``momentum`` (``--observer momentum``,
K_O = 50 1/s) and ``momentum+friction`` (with ``--friction urdf``: the URDF's joint friction
in n̂, as the simulator's plant has). Sections run in ``--workers`` processes side by side.
"""

from __future__ import annotations

import argparse
import glob
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tdofdi_cli.channels import statistics  # noqa: E402
from tdofdi_cli.logs.types import JointLog  # noqa: E402
from tdofdi_cli.model import NominalModel  # noqa: E402
from tdofdi_cli.pipeline import Analysis  # noqa: E402
from tdofdi_cli.settings import Settings  # noqa: E402
from tdofdi_cli.simulate import SimConfig, simulate  # noqa: E402
from tdofdi_cli.thresholds import Thresholds  # noqa: E402
from tests.acceptance import matrix  # noqa: E402
from tests.helpers import random_trajectory  # noqa: E402

SECTIONS = ("matrix-1ms", "smallest", "matrix-5ms", "noise", "gains", "real")
PERIODS = (1e-3, 5e-3)

METHODS: dict[str, Settings] = {
    "td": Settings(),
    "momentum": Settings(observer="momentum"),
    "momentum+friction": Settings(observer="momentum", friction="urdf"),
}
# the vendored copies (fixtures/real: the Panda's GPL-3.0 data in its own folder, Kinova MIT)
REAL = ROOT / "fixtures" / "real"


@lru_cache(maxsize=1)
def puma() -> NominalModel:
    return NominalModel.load()


def sim_log(T: float, seed: int, faults: tuple[str, ...] = (), **kw: Any) -> tuple[Any, JointLog]:
    sim = simulate(SimConfig(sample_time=T, seed=seed, faults=faults, **kw), puma())
    return sim, sim.to_joint_log(f"sim-{seed}")


@lru_cache(maxsize=8)
def calibration_logs(T: float, noise: tuple[tuple[str, float], ...] = ()) -> tuple[JointLog, ...]:
    """The acceptance tests' eight fault-free calibration runs (same seeds and trajectories),
    with optional sensor/actuator noise overrides."""
    rng = np.random.default_rng(1000)
    return tuple(sim_log(T, 1000 + i, **random_trajectory(rng), **dict(noise))[1] for i in range(8))


@lru_cache(maxsize=8)
def healthy_logs(T: float) -> tuple[JointLog, ...]:
    rng = np.random.default_rng(7000)
    return tuple(sim_log(T, 7000 + i, **random_trajectory(rng))[1] for i in range(4))


def thresholds_for(
    logs: tuple[JointLog, ...] | list[JointLog], model: NominalModel, settings: Settings
) -> Thresholds:
    return Analysis(settings, model=model).calibrate(list(logs))


@dataclass
class Outcome:
    report: dict
    seconds: float
    samples: int
    peaks: np.ndarray  # peak |ν| per channel group (r_pos, torque), max over joints


def judge(log: JointLog, model: NominalModel, settings: Settings, th: Thresholds) -> Outcome:
    """Detection on one log: residuals, detection, the peak |ν| per channel group."""
    analysis = Analysis(settings, thresholds=th, model=model)
    t0 = time.perf_counter()
    result = analysis.detect(log, raise_errors=True)
    dt = time.perf_counter() - t0
    n = model.n
    res = result.residuals
    assert res is not None
    stats = statistics(res)
    nu = np.abs(np.nan_to_num(th.normalised(stats), nan=0.0)).max(axis=0)
    peaks = np.array([nu[:n].max(), nu[n:].max()])
    return Outcome(result.report, dt, log.samples, peaks)


def found(rep: dict, joint: str, kind: str) -> dict | None:
    """The primary fault if it is on ``joint`` with type ``kind``."""
    if rep["faults"] and rep["faults"][0]["joint"] == joint and rep["faults"][0]["type"] == kind:
        return rep["faults"][0]
    return None


def detection_time(fault: dict) -> float:
    return float(fault.get("detection_offset", fault["onset_offset"]))


def table(head: list[str], rows: list[list[Any]]) -> None:
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        print("| " + " | ".join(str(x) for x in r) + " |")
    print()


# -- sections -----------------------------------------------------------------------------------
def section_matrix(T: float) -> None:
    print(f"## Acceptance matrix at T = {T * 1e3:g} ms: 36 faulty runs, 4 fault-free runs\n")
    rows = []
    cases = matrix(T, 3000)
    sims = [sim_log(T, c.seed, (c.spec,)) for c in cases]
    base_time = None
    for name, cfg in METHODS.items():
        th = thresholds_for(calibration_logs(T), puma(), cfg)
        healthy = [judge(log, puma(), cfg, th) for log in healthy_logs(T)]
        false = sum(o.report["status"] != "healthy" for o in healthy)
        spread = np.max([o.peaks for o in healthy], axis=0)
        right, delays, secs, samples = 0, [], 0.0, 0
        by_kind = {"sensor": [0, 0], "actuator": [0, 0]}
        for case, (_, log) in zip(cases, sims):
            o = judge(log, puma(), cfg, th)
            secs += o.seconds
            samples += o.samples
            f = found(o.report, f"joint{case.joint + 1}", case.kind)
            by_kind[case.kind][1] += 1
            if f is not None:
                right += 1
                by_kind[case.kind][0] += 1
                delays.append(detection_time(f) - case.onset)
        us = 1e6 * secs / samples
        base_time = base_time or us
        d = np.array(delays) * 1e3
        rows.append(
            [
                f"{T * 1e3:g} ms",
                name,
                f"{spread[0]:.2f} / {spread[1]:.2f}",
                f"{false}/{len(healthy)}",
                f"{right}/{len(cases)}",
                f"{by_kind['sensor'][0]}/{by_kind['sensor'][1]}",
                f"{by_kind['actuator'][0]}/{by_kind['actuator'][1]}",
                f"{np.median(d):.1f} / {np.percentile(d, 90):.1f}" if d.size else "-",
                f"{us:.1f} ({us / base_time:.2f}x)",
            ]
        )
    table(
        [
            "T",
            "method",
            "healthy peak |ν| r_pos / torque",
            "false alarms",
            "found (joint+type)",
            "sensor",
            "actuator",
            "delay median / p90 [ms]",
            "µs/sample (vs td)",
        ],
        rows,
    )


LADDERS: dict[str, tuple[str, list[float], str]] = {
    "bias": ("sensor", [4e-6 * 4**i for i in range(5)], "rad"),
    "drift": ("sensor", [1e-4 * 4**i for i in range(6)], "rad/s"),
    "offset": ("actuator", [0.25 * 4**i for i in range(5)], "N m"),
    "scale": ("actuator", [0.9, 0.6, 0.2, 0.0], "factor"),
}


def smallest_faults(
    T: float, joint: int, mode: str, ths: dict[str, Thresholds], methods: dict[str, Settings]
) -> dict[str, float | None]:
    """Per method, the first size of the mode's ladder (ascending severity) that is found."""
    kind, ladder, _ = LADDERS[mode]
    best: dict[str, float | None] = {m: None for m in methods}
    rng = np.random.default_rng(500 + joint)
    traj = random_trajectory(rng, duration=(2.0, 2.0))
    for size in ladder:
        todo = [m for m in methods if best[m] is None]
        if not todo:
            break
        spec = f"{kind}:{joint}:{mode}={size:g}@1.0"
        _, log = sim_log(T, 600 + joint, (spec,), **traj)
        for m in todo:
            o = judge(log, puma(), methods[m], ths[m])
            if found(o.report, f"joint{joint}", kind):
                best[m] = size
    return best


def section_smallest() -> None:
    print("## Smallest fault found (right joint and type), ladders in x4 steps, onset 1 s\n")
    rows = []
    for T in PERIODS:
        ths = {m: thresholds_for(calibration_logs(T), puma(), c) for m, c in METHODS.items()}
        for joint in (2, 5):
            for mode, (_, _, unit) in LADDERS.items():
                best = smallest_faults(T, joint, mode, ths, METHODS)
                shown = ["not found" if best[m] is None else f"{best[m]:.3g}" for m in METHODS]
                rows.append([f"{T * 1e3:g} ms", f"joint{joint}", f"{mode} [{unit}]", *shown])
    table(["T", "joint", "mode", *METHODS], rows)
    print("(scale: the factor on the delivered torque, the largest found; 0 is a null torque)\n")


def section_noise() -> None:
    print("## Noise: torque-channel bounds (N m, joints 2 / 5) and smallest offset on joint 5\n")
    T = 1e-3
    variants: dict[str, tuple[tuple[str, float], ...]] = {
        "as the matrix (1 µrad, 0.05 N m)": (),
        "10 µrad encoders": (("encoder_resolution", 1e-5),),
        "0.5 N m torque noise": (("torque_noise", 0.5),),
    }
    rows = []
    for label, noise in variants.items():
        logs = calibration_logs(T, noise)[:4]
        ths = {m: thresholds_for(logs, puma(), c) for m, c in METHODS.items()}
        # the offset ladder on runs with the same noise
        kind, ladder, _ = LADDERS["offset"]
        best: dict[str, float | None] = {m: None for m in METHODS}
        traj = random_trajectory(np.random.default_rng(505), duration=(2.0, 2.0))
        for size in ladder:
            todo = [m for m in METHODS if best[m] is None]
            if not todo:
                break
            _, log = sim_log(T, 605, (f"actuator:5:offset={size:g}@1.0",), **traj, **dict(noise))
            for m in todo:
                if found(judge(log, puma(), METHODS[m], ths[m]).report, "joint5", kind):
                    best[m] = size
        for m in METHODS:
            th = ths[m]
            n = 6
            col = 2 * n if len(th.upper) == 3 * n else n  # td: the filtered channel
            b = th.upper[col : col + n]
            rows.append(
                [
                    label,
                    m,
                    f"{b[1]:.3g} / {b[4]:.3g}",
                    "not found" if best[m] is None else f"{best[m]:.3g}",
                ]
            )
    table(["noise", "method", "torque bound j2 / j5 [N m]", "smallest offset j5 [N m]"], rows)


def section_gains() -> None:
    print("## Momentum gain K_O (friction modelled): bounds, spread, delay of a 4 N m offset\n")
    rows = []
    for T in PERIODS:
        traj = random_trajectory(np.random.default_rng(505), duration=(2.0, 2.0))
        _, log = sim_log(T, 605, ("actuator:5:offset=4@1.0",), **traj)
        for K in (10.0, 25.0, 50.0, 100.0, 200.0):
            if K * T > 1:
                continue
            cfg = Settings(observer="momentum", friction="urdf", momentum_gain=(K,))
            th = thresholds_for(calibration_logs(T), puma(), cfg)
            healthy = [judge(h, puma(), cfg, th) for h in healthy_logs(T)]
            spread = max(o.peaks[1] for o in healthy)
            o = judge(log, puma(), cfg, th)
            f = found(o.report, "joint5", "actuator")
            delay = "not found" if f is None else f"{(detection_time(f) - 1.0) * 1e3:.1f}"
            b = th.upper[6:12]
            rows.append(
                [
                    f"{T * 1e3:g} ms",
                    f"{K:g}",
                    f"{1e3 / K:.0f}",
                    " / ".join(f"{x:.2f}" for x in b[[0, 1, 4]]),
                    f"{spread:.2f}",
                    delay,
                ]
            )
    table(
        [
            "T",
            "K_O [1/s]",
            "1/K_O [ms]",
            "bound j1 / j2 / j5 [N m]",
            "healthy peak |ν|",
            "delay, 4 N m on j5 [ms]",
        ],
        rows,
    )


def _halves(log: JointLog) -> tuple[JointLog, JointLog]:
    from dataclasses import replace

    k = log.samples // 2
    out = []
    for sl, tag in ((slice(0, k), "first half"), (slice(k, None), "second half")):
        out.append(
            replace(
                log,
                path=f"{Path(log.path).name} ({tag})",
                time=log.time[sl],
                position=log.position[sl],
                torque=log.torque[sl],
                grid=log.grid[sl],
                velocity=None if log.velocity is None else log.velocity[sl],
            )
        )
    return out[0], out[1]


def real_sets() -> dict[str, tuple[NominalModel, list[JointLog]]]:
    from tdofdi_cli.logs import read_log

    sets: dict[str, tuple[NominalModel, list[JointLog]]] = {}
    panda = REAL / "panda" / "panda_excitation.csv.gz"
    if panda.exists():
        joints = tuple(f"panda_joint{i}" for i in range(1, 8))
        model = NominalModel.load(urdf=str(REAL / "panda" / "panda.urdf"), joints=joints)
        sets["Panda (2 halves)"] = (model, list(_halves(read_log(str(panda), joints))))
    kinova = sorted(glob.glob(str(REAL / "kinova_gen3" / "*.csv.gz")))
    if kinova:
        joints = tuple(f"joint_{i}" for i in range(1, 8))
        model = NominalModel.load(urdf=str(REAL / "kinova_gen3" / "gen3.urdf"), joints=joints)
        # the logged velocities place repeated and skipped samples (the observer uses q only)
        cols = "time=Time,time_unit=ms,pos=Position{n},vel=Velocity{n},tau=TorqueCur{n}"
        logs = [read_log(f, joints, columns=cols, want_velocity=True) for f in kinova]
        sets["Kinova Gen3 (7 logs)"] = (model, logs)
    return sets


def section_real() -> None:
    print("## Real logs (fault-free): each held out, thresholds from the others\n")
    rows = []
    for label, (model, logs) in real_sets().items():
        for m, settings in METHODS.items():
            analysis = Analysis(settings, model=model)
            t0 = time.perf_counter()
            runs = [analysis.calibration_run(log) for log in logs]
            dt = time.perf_counter() - t0
            samples = sum(log.samples for log in logs)
            alarms, peaks = 0, []
            for i, log in enumerate(logs):
                th = thresholds_for([x for j, x in enumerate(logs) if j != i], model, settings)
                o = judge(log, model, settings, th)
                alarms += len(o.report["faults"]) + len(o.report["alarms"])
                peaks.append(o.peaks)
            th = thresholds_for(logs, model, settings)
            n = model.n
            torque = np.concatenate([np.abs(r.residuals.torque) for r in runs])
            big = np.nanmax(torque, axis=0)
            col = 2 * n if len(th.upper) == 3 * n else n
            worst = np.max(peaks, axis=0)
            rows.append(
                [
                    label,
                    m,
                    f"{alarms}",
                    f"{worst[0]:.2f} / {worst[1]:.2f}",
                    f"{big.max():.3g} (j{int(np.argmax(big)) + 1})",
                    f"{np.median(th.upper[col : col + n]):.3g}",
                    f"{1e6 * dt / samples:.1f}",
                ]
            )
    table(
        [
            "logs",
            "method",
            "held-out faults+alarms",
            "held-out peak |ν| r_pos / torque",
            "max |r_tau| [N m]",
            "median torque bound [N m]",
            "residuals µs/sample",
        ],
        rows,
    )
    print("(td's torque channel is r_tau and its filtered f_tau, bound shown: f_tau's; momentum's")
    print("is r. Torques: Panda as logged, Kinova the current times the motor constant.)\n")


RUNNERS: dict[str, Callable[[], None]] = {
    "matrix-1ms": lambda: section_matrix(1e-3),
    "matrix-5ms": lambda: section_matrix(5e-3),
    "smallest": section_smallest,
    "noise": section_noise,
    "gains": section_gains,
    "real": section_real,
}


def _section(name: str) -> tuple[str, float]:
    """One section's printed output and its wall time, in a worker process."""
    import contextlib
    import io

    t = time.perf_counter()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        RUNNERS[name]()
    return buf.getvalue(), time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=",".join(SECTIONS))
    ap.add_argument("--workers", type=int, default=2, help="sections run side by side")
    args = ap.parse_args()
    t0 = time.perf_counter()
    names = args.only.split(",")
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max(1, args.workers)) as ex:
        for name, (text, dt) in zip(names, ex.map(_section, names)):
            print(text, end="", flush=True)
            print(f"({name}: {dt:.0f} s)", file=sys.stderr)
    print(f"(total {time.perf_counter() - t0:.0f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
