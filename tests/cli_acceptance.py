"""Acceptance the user's way: logs written to disk as separate files, ``tdofdi calibrate`` and
``tdofdi detect`` run through the command line with their defaults.

Three families, shared by ``tests/test_acceptance_cli.py`` and ``benchmarks/detection.py``:

- the simulated matrix (:func:`sim_matrix`): eight fault-free calibration runs on random
  trajectories, then one run per joint x fault mode on another trajectory and seed, at a
  sample time T; every run a CSV file;
- the real Panda log split in two files (:func:`panda_files`): the first half calibrates, the
  second is detected as recorded and with faults injected into its rows;
- the real Kinova Gen3 recordings (:func:`kinova_files`): some calibrate, the others are
  detected as recorded and with faults injected.

Injecting a fault into a recorded log: a sensor fault changes the position column from the
onset (bias: + b; drift: + r (t - t_on)); an actuator fault δu means the joint received the
logged torque + δu, so the log, which shows what the robot did, is rewritten with the logged
torque - δu from the onset (the motion stays the recorded one; the command no longer explains
it by δu).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .conftest import KINOVA, PANDA_LOG, PANDA_URDF
from .helpers import random_trajectory, run

PUMA = tuple(f"joint{i}" for i in range(1, 7))
PANDA = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_MODEL = ["--urdf", str(PANDA_URDF), "--joints", ",".join(PANDA)]
KINOVA_JOINTS = tuple(f"joint_{i}" for i in range(1, 8))
# Time is a sample index at 1 kHz; TorqueCur = motor current x motor constant stands in for
# the commanded torque (the torque sensors are all zero in one recording).
KINOVA_COLUMNS = "time=Time,time_unit=ms,pos=Position{n},tau=TorqueCur{n},vel=Velocity{n}"
KINOVA_READ = ["--columns", KINOVA_COLUMNS]
KINOVA_MODEL = ["--urdf", str(KINOVA / "gen3.urdf"), *KINOVA_READ]
KINOVA_CALIBRATION = ("joint_1_trapez", "joint_4_trapez", "opti_traj_testing2", "Trajectory1")
KINOVA_DETECTION = ("joint_2_trapez", "joint_6_trapez", "RunTrajectory1")


def calibrate(paths: list[Path], out: Path, *options: str) -> tuple[dict[str, Any], str]:
    """``tdofdi calibrate PATHS -o OUT OPTIONS``: the thresholds file and calibrate's stderr."""
    result = run("calibrate", *map(str, paths), "-o", str(out), *options)
    assert result.exit_code == 0, result.stderr
    return json.loads(out.read_text()), result.stderr


def detect(thresholds: Path, paths: list[Path], *options: str) -> list[dict[str, Any]]:
    """``tdofdi detect --thresholds TH --format jsonl PATHS OPTIONS``: one report per log."""
    result = run(
        "detect", "--thresholds", str(thresholds), "--format", "jsonl", *map(str, paths), *options
    )
    assert result.exit_code in (0, 1), result.stderr
    return [json.loads(line) for line in result.stdout.splitlines()]


# -- outcomes --------------------------------------------------------------------------------
@dataclass
class Truth:
    """What was injected: joint name, type (sensor | actuator), onset offset (s), label."""

    joint: str | None
    type: str | None
    onset: float | None
    label: str
    size: float | None = None


# A reported onset this much before the injected one still counts as that fault: the reader
# places a recorded log's samples on the controller's grid, not on the logger's timestamps.
EARLY = 0.005
# ... and this much for a fault that rises from zero (a ramp, a push): its first tenths are
# below any bound, and its start is placed within tens of ms either way.
EARLY_RISING = 0.05


def _early(truth: Truth) -> float:
    rising = any(m in truth.label for m in ("ramp", "push"))
    return EARLY_RISING if rising else EARLY


def envelope_joints(report: dict[str, Any]) -> set[str]:
    """Joints the report warns left the calibrated envelope (an alarm there "may be the
    motion rather than a fault": the report says the thresholds may not hold)."""
    return {
        w.split(" leaves the calibrated envelope")[0]
        for w in report.get("warnings", [])
        if " leaves the calibrated envelope" in w
    }


@dataclass
class Outcome:
    truth: Truth
    report: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def first(self) -> dict[str, Any] | None:
        faults = self.report.get("faults") or []
        return faults[0] if faults else None

    @property
    def false_alarm(self) -> bool:
        """A fault reported on a healthy log, or before the injected fault's onset."""
        faults = self.report.get("faults") or []
        if self.truth.joint is None:
            return bool(faults)
        assert self.truth.onset is not None
        return any(f["onset_offset"] < self.truth.onset - _early(self.truth) for f in faults)

    @property
    def unwarned_false_alarm(self) -> bool:
        """:attr:`false_alarm` on a joint the report does not warn left the calibrated
        envelope."""
        faults = self.report.get("faults") or []
        warned = envelope_joints(self.report)
        if self.truth.joint is not None:
            assert self.truth.onset is not None
            faults = [
                f for f in faults if f["onset_offset"] < self.truth.onset - _early(self.truth)
            ]
        return any(f["joint"] not in warned for f in faults)

    @property
    def correct(self) -> bool:
        """Healthy when healthy; else the first fault at or after the onset names the joint
        and type."""
        if self.truth.joint is None:
            return self.report["status"] == "healthy"
        after = [
            f
            for f in self.report.get("faults") or []
            if f["onset_offset"] >= self.truth.onset - _early(self.truth)  # type: ignore[operator]
        ]
        return bool(after) and (after[0]["joint"], after[0]["type"]) == (
            self.truth.joint,
            self.truth.type,
        )

    @property
    def delay(self) -> float | None:
        """Onset reported minus onset injected, s (the first fault at or after it)."""
        if self.truth.joint is None:
            return None
        after = [
            f
            for f in self.report.get("faults") or []
            if f["onset_offset"] >= self.truth.onset - _early(self.truth)  # type: ignore[operator]
        ]
        return after[0]["onset_offset"] - self.truth.onset if after else None  # type: ignore[operator]


def summary(outcomes: list[Outcome]) -> str:
    """One line per outcome: label, truth, what was reported."""
    lines = []
    for o in outcomes:
        f = o.first
        got = "healthy" if f is None else f"{f['joint']} {f['type']} @{f['onset_offset']:.3f}"
        mark = "ok " if o.correct and not o.false_alarm else "BAD"
        lines.append(f"{mark} {o.truth.label:40s} -> {got}")
    return "\n".join(lines)


# -- CSV rows of recorded logs ---------------------------------------------------------------
def _read_rows(path: Path) -> tuple[list[str], np.ndarray]:
    import pandas as pd

    frame = pd.read_csv(path)
    return list(frame.columns), frame.to_numpy(dtype=float)


def _write_rows(path: Path, header: list[str], rows: np.ndarray) -> Path:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(header) + "\n")
        fh.writelines(",".join(map(repr, r)) + "\n" for r in rows.tolist())
    return path


@dataclass(frozen=True)
class Injection:
    """A fault written into recorded rows: ``kind`` sensor (bias | drift) or actuator
    (offset), ``joint`` 0-based, ``value`` (rad, rad/s or N m), from ``onset`` (s after the
    file's first sample)."""

    kind: str
    mode: str
    joint: int
    value: float
    onset: float

    def apply(
        self, header: list[str], rows: np.ndarray, time: np.ndarray, pos: str, tau: str, vel: str
    ) -> np.ndarray:
        """The rows with the fault; a drifting reading drifts the drive's velocity, computed
        from the same encoder, by the drift rate too."""
        out = rows.copy()
        on = time >= self.onset
        n = self.joint + 1
        if self.kind == "sensor":
            c = header.index(pos.format(n=n))
            if self.mode == "bias":
                out[on, c] += self.value
            else:
                # a row that repeats the one before (the logger read the same state twice)
                # repeats its drift too: the drift follows the robot's clock, not the logger's
                cols = [i for i, h in enumerate(header) if h.startswith(pos.split("{")[0])]
                same = np.r_[False, (np.diff(rows[:, cols], axis=0) == 0).all(axis=1)]
                drift = np.where(on, self.value * (time - self.onset), 0.0)
                for k in np.flatnonzero(same):
                    drift[k] = drift[k - 1]
                out[:, c] += drift
            if self.mode == "drift" and vel.format(n=n) in header:
                out[on, header.index(vel.format(n=n))] += self.value
        else:
            c = header.index(tau.format(n=n))
            out[on, c] -= self.value  # the joint got logged + δu: the log shows delivered - δu
        return out


# -- the Panda log in two files ----------------------------------------------------------------
PANDA_CASES = {
    "healthy": None,
    "sensor bias 5 mrad joint 3": Injection("sensor", "bias", 2, 0.005, 5.0),
    "sensor drift 0.02 rad/s joint 2": Injection("sensor", "drift", 1, 0.02, 5.0),
    "actuator offset -5 N m joint 5": Injection("actuator", "offset", 4, -5.0, 5.0),
}


def panda_files(folder: Path) -> tuple[Path, dict[str, tuple[Path, Truth]]]:
    """The first half of the Panda log as one CSV, the second as others: as recorded and with
    :data:`PANDA_CASES` injected at 5 s into it. Returns the first and {label: (path, truth)}."""
    header, rows = _read_rows(PANDA_LOG)
    half = len(rows) // 2
    first = _write_rows(folder / "panda-first-half.csv", header, rows[:half])
    second = rows[half:]
    time = second[:, header.index("time")] - second[0, header.index("time")]
    out = {}
    for label, inj in PANDA_CASES.items():
        name = "panda-second-half-" + label.replace(" ", "-").replace("/", "") + ".csv"
        if inj is None:
            healthy = _write_rows(folder / name, header, second)
            out[label] = (healthy, Truth(None, None, None, label))
            continue
        faulty = inj.apply(
            header, second, time, "pos.panda_joint{n}", "tau.panda_joint{n}", "vel.panda_joint{n}"
        )
        truth = Truth(PANDA[inj.joint], inj.kind, inj.onset, label, inj.value)
        out[label] = (_write_rows(folder / name, header, faulty), truth)
    return first, out


# -- the Kinova Gen3 recordings ----------------------------------------------------------------
def kinova_injections(name: str, duration: float) -> dict[str, Injection]:
    """Faults for a detection recording: at 40 % of it, on the shoulder (joint 2, the most
    load) and a wrist joint (6)."""
    t = round(0.4 * duration, 3)
    return {
        "sensor bias 5 mrad joint 2": Injection("sensor", "bias", 1, 0.005, t),
        "sensor bias 20 mrad joint 2": Injection("sensor", "bias", 1, 0.02, t),
        "sensor drift 0.02 rad/s joint 4": Injection("sensor", "drift", 3, 0.02, t),
        "actuator offset +10 N m joint 2": Injection("actuator", "offset", 1, 10.0, t),
        "actuator offset +100 N m joint 2": Injection("actuator", "offset", 1, 100.0, t),
        "actuator offset -5 N m joint 6": Injection("actuator", "offset", 5, -5.0, t),
        "actuator offset +20 N m joint 6": Injection("actuator", "offset", 5, 20.0, t),
    }


def kinova_files(folder: Path) -> tuple[list[Path], dict[str, tuple[Path, Truth]]]:
    """The calibration recordings (copied as they are) and the detection ones, as recorded and
    with :func:`kinova_injections`. Returns the calibration paths and {label: (path, truth)}."""
    cal = []
    for name in KINOVA_CALIBRATION:
        header, rows = _read_rows(KINOVA / f"{name}.csv.gz")
        cal.append(_write_rows(folder / f"cal-{name}.csv", header, rows))
    out = {}
    for name in KINOVA_DETECTION:
        header, rows = _read_rows(KINOVA / f"{name}.csv.gz")
        time = (rows[:, header.index("Time")] - rows[0, header.index("Time")]) * 1e-3
        label = f"{name} healthy"
        out[label] = (
            _write_rows(folder / f"{name}-healthy.csv", header, rows),
            Truth(None, None, None, label),
        )
        for what, inj in kinova_injections(name, float(time[-1])).items():
            faulty = inj.apply(header, rows, time, "Position{n}", "TorqueCur{n}", "Velocity{n}")
            label = f"{name} {what}"
            path = folder / f"{name}-{what.replace(' ', '-').replace('/', '')}.csv"
            out[label] = (
                _write_rows(path, header, faulty),
                Truth(KINOVA_JOINTS[inj.joint], inj.kind, inj.onset, label, inj.value),
            )
    return cal, out


# -- the simulated matrix ----------------------------------------------------------------------
# mode -> size per joint (None: the mode takes none). Offsets and ramps about a quarter of
# each joint's load; the slow faults: a ramp to that offset over 0.3 s, a drift of 5 mrad/s.
OFFSET = (10.0, 10.0, 5.0, 1.0, 1.0, 1.0)
SIM_MODES: dict[str, tuple[str, str]] = {
    "bias": ("sensor", "bias=0.001"),
    "drift": ("sensor", "drift=0.05"),
    "slow drift": ("sensor", "drift=0.005"),
    "freeze": ("sensor", "freeze"),
    "null": ("actuator", "null"),
    "scale": ("actuator", "scale=0.4"),
    "offset": ("actuator", "offset={o}"),
    "ramp": ("actuator", "ramp={o}/0.3"),
    "push at rest": ("actuator", "push={p}/0.3"),
}


def _sim(path: Path, T: float, seed: int, faults: tuple[str, ...], traj: dict[str, Any]) -> Any:
    from tdofdi_cli.simulate import simulate
    from tdofdi_cli.writers import write_log

    if path.exists():  # benchmarks/detection.py --keep DIR: the same seeds, the same log
        return None
    sim = simulate(_config(T, seed, faults, traj), _puma())
    write_log(sim, path)
    return sim


def _puma() -> Any:
    from tdofdi_cli.model import NominalModel

    global _PUMA_MODEL
    if _PUMA_MODEL is None:
        _PUMA_MODEL = NominalModel.load()
    return _PUMA_MODEL


_PUMA_MODEL = None
_MODELS: dict[str, Any] = {}


def _write_run(path: Path, config: Any, keep: bool) -> Any:
    """Simulate ``config`` and write the run to ``path``; the run itself when ``keep``."""
    from tdofdi_cli.model import NominalModel
    from tdofdi_cli.simulate import simulate
    from tdofdi_cli.writers import write_log

    robot = config.robot or "puma560"
    if robot not in _MODELS:
        _MODELS[robot] = _puma() if config.robot is None else NominalModel.load(robot=robot)
    sim = simulate(config, _MODELS[robot])
    write_log(sim, path)
    return sim if keep else None


def simulate_runs(jobs: list[tuple[Path, Any, bool]]) -> None:
    """Simulate every (path, SimConfig, shared) job and write its log to ``path``: the same
    runs and files as one after the other, made in one worker process per core
    (:func:`tests.workers.in_workers`). A path on disk already is kept (``--keep DIR``); a
    ``shared`` run (one that other test modules simulate too,
    :func:`tests.acceptance.simulated`) is simulated once per session."""
    from tdofdi_cli.writers import write_log

    from .acceptance import known, remember
    from .workers import in_workers

    todo = []
    for path, config, shared in jobs:
        if path.exists():
            continue
        sim = known(config) if shared else None
        if sim is not None:
            write_log(sim, path)
        else:
            todo.append((path, config, shared))
    sims = in_workers(_write_run, todo)
    for (_, config, shared), sim in zip(todo, sims):
        if shared:
            remember(config, sim)


def _config(T: float, seed: int, faults: tuple[str, ...], traj: dict[str, Any]) -> Any:
    from tdofdi_cli.simulate import SimConfig

    return SimConfig(sample_time=T, seed=seed, faults=faults, **traj)


def sim_calibration(folder: Path, T: float, runs: int = 8) -> list[Path]:
    """``runs`` fault-free runs on random trajectories (seeds 1000+), 1.2-4 s moves, and a
    1 s hold at rest after some of them."""
    rng = np.random.default_rng(1000)
    jobs = []
    for i in range(runs):
        traj = random_trajectory(rng, (1.2, 4.0))
        traj["hold"] = 1.0 if i % 2 else 0.0
        jobs.append((folder / f"cal-{i}.csv", _config(T, 1000 + i, (), traj), True))
    simulate_runs(jobs)
    return [path for path, _, _ in jobs]


def sim_healthy(folder: Path, T: float, runs: int = 5) -> dict[str, tuple[Path, Truth]]:
    rng = np.random.default_rng(11)
    out = {}
    jobs = []
    for i in range(runs):
        traj = random_trajectory(rng, (1.6, 3.0))
        traj["hold"] = 0.5
        path = folder / f"healthy-{i}.csv"
        jobs.append((path, _config(T, 3000 + i, (), traj), False))
        out[f"healthy {i}"] = (path, Truth(None, None, None, f"healthy {i}"))
    simulate_runs(jobs)
    return out


def sim_matrix(
    folder: Path,
    T: float,
    modes: tuple[str, ...] = tuple(SIM_MODES),
    joints: range = range(6),
    only: tuple[int, ...] | None = None,
) -> dict[str, tuple[Path, Truth]]:
    """One run per joint x mode, on random trajectories (1.6-2 s moves) with the onset
    spread over the motion; "push at rest" on an arm holding still after its move.

    ``only`` (0-based joints of ``joints``): simulate and return only these joints' cases,
    each the very run (trajectory, onset, size, seed) it is in the whole matrix."""
    rng = np.random.default_rng(7)
    orng = np.random.default_rng(5000)
    out = {}
    jobs: list[tuple[Path, Any, bool]] = []
    index = 0  # the case's place in the whole matrix, for its seed
    for j in joints:
        for mode in modes:
            kind, text = SIM_MODES[mode]
            sign = float(orng.choice([-1, 1]))
            text = text.format(o=f"{sign * OFFSET[j]:g}", p=f"{sign * 4 * OFFSET[j]:g}")
            traj = random_trajectory(rng, (1.6, 2.0))
            if mode == "push at rest":
                traj["hold"] = 2.0
                onset = float(np.round((traj["duration"] + 0.5) / T) * T)
                spec = f"{kind}:{j + 1}:{text}@{onset:g}-{onset + 1.0:g}"
            else:
                traj["hold"] = 0.5
                onset = float(np.round(orng.uniform(0.5, 1.1) / T) * T)
                spec = f"{kind}:{j + 1}:{text}@{onset:g}"
            label = f"joint{j + 1} {mode} ({spec})"
            path = folder / f"j{j + 1}-{mode.replace(' ', '-')}.csv"
            seed = 5000 + 100 * j + index
            index += 1
            if only is not None and j not in only:
                continue
            jobs.append((path, _config(T, seed, (spec,), traj), False))
            out[label] = (path, Truth(PUMA[j], kind, onset, label))
    simulate_runs(jobs)
    return out


# -- the friction class: no friction in the URDF, Coulomb friction in the robot ---------------
UR5E = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
        "wrist_2_joint", "wrist_3_joint")  # fmt: skip
CLASS_Q0 = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
CLASS_DQ = (0.8, -0.6, 0.7, 0.6, -0.8, 1.0)
# push at rest (peak N m over 0.3 s) and ramp (N m over 0.3 s) per joint: big joints 30-70 N m
CLASS_PUSH = (50.0, 60.0, 40.0, 10.0, 8.0, 8.0)
CLASS_RAMP = (40.0, 40.0, 30.0, 8.0, 6.0, 6.0)


def class_trajectory(rng: np.random.Generator, duration: tuple[float, float]) -> dict[str, Any]:
    q0 = np.array(CLASS_Q0) + rng.uniform(-0.4, 0.4, 6)
    dq = np.array(CLASS_DQ) * rng.uniform(0.4, 1.2, 6) * rng.choice([-1.0, 1.0], 6)
    return {"q0": tuple(q0), "dq": tuple(dq), "duration": float(rng.uniform(*duration))}


@dataclass
class ClassPlant:
    """The friction class of robot: a nominal URDF with no friction (the built-in UR5e), a
    true robot with Coulomb friction ``coulomb`` (N m; 10-20 on the big joints) and viscous
    ``viscous``, smoothed over ``friction_velocity`` rad/s; a controller at ``T`` logged every
    ``every`` periods (5 or 6 at 2 ms: ~94 Hz), positions quantised to ``quantum`` rad (4
    decimals), torques with ``torque_noise`` N m of noise (motor currents)."""

    T: float = 2e-3
    every: tuple[int, ...] = (5, 6)
    coulomb: tuple[float, ...] = (15.0, 20.0, 12.0, 0.3, 0.3, 0.3)
    viscous: tuple[float, ...] = (2.0, 3.0, 2.0, 0.3, 0.3, 0.3)
    quantum: float = 1e-4
    torque_noise: float = 0.5
    friction_velocity: float = 0.03
    model: Any = None

    def sim(self, path: Path, seed: int, faults: tuple[str, ...], traj: dict[str, Any]) -> Path:
        from tdofdi_cli.model import NominalModel
        from tdofdi_cli.simulate import simulate
        from tdofdi_cli.writers import write_log

        if path.exists():  # --keep DIR: the logs of an earlier run with the same arguments
            return path
        if self.model is None:
            self.model = NominalModel.load(robot="ur5e")
        write_log(simulate(self.config(seed, faults, traj), self.model), path)
        return path

    def config(self, seed: int, faults: tuple[str, ...], traj: dict[str, Any]) -> Any:
        """The SimConfig of one run of this plant."""
        from tdofdi_cli.simulate import SimConfig

        return SimConfig(
            robot="ur5e",
            sample_time=self.T,
            seed=seed,
            faults=faults,
            coulomb_friction=self.coulomb,
            viscous_friction=self.viscous,
            encoder_resolution=self.quantum,
            torque_noise=self.torque_noise,
            log_every=self.every,
            friction_velocity=self.friction_velocity,
            **traj,
        )


def class_cases(
    plant: ClassPlant,
    folder: Path,
    seed: int,
    calibration: int = 8,
    healthy: int = 5,
    joints: range = range(3),
    modes: tuple[str, ...] = ("push at rest", "ramp"),
) -> tuple[list[Path], dict[str, tuple[Path, Truth]]]:
    """``calibration`` fault-free runs with holds at rest, ``healthy`` unseen ones, and per
    joint of ``joints`` a push at rest (:data:`CLASS_PUSH`, 0.3 s rise) and a torque ramp
    (:data:`CLASS_RAMP` over 0.3 s) on other trajectories; every run a CSV file."""
    rng = np.random.default_rng(seed)
    jobs: list[tuple[Path, Any, bool]] = []

    def sim(path: Path, seed: int, faults: tuple[str, ...], traj: dict[str, Any]) -> Path:
        jobs.append((path, plant.config(seed, faults, traj), False))
        return path

    cal = []
    for i in range(calibration):
        traj = class_trajectory(rng, (1.5, 4.0))
        traj["hold"] = 1.0 if i % 2 else 0.3
        cal.append(sim(folder / f"cal-{i}.csv", seed * 100 + i, (), traj))
    out: dict[str, Any] = {}
    for i in range(healthy):
        traj = class_trajectory(rng, (1.6, 3.0))
        traj["hold"] = 1.0
        p = sim(folder / f"healthy-{i}.csv", seed * 100 + 20 + i, (), traj)
        out[f"healthy {i}"] = (p, Truth(None, None, None, f"healthy {i}"))
    for j in joints:
        for mode in modes:
            traj = class_trajectory(rng, (1.6, 2.0))
            sign = float(rng.choice([-1, 1]))
            if mode == "push at rest":
                traj["hold"] = 2.5
                onset = round((traj["duration"] + 0.8) / plant.T) * plant.T
                spec = (
                    f"actuator:{j + 1}:push={sign * CLASS_PUSH[j]:g}/0.3@{onset:g}-{onset + 1.2:g}"
                )
            else:
                traj["hold"] = 1.0
                onset = round(rng.uniform(0.5, 1.1) / plant.T) * plant.T
                spec = f"actuator:{j + 1}:ramp={sign * CLASS_RAMP[j]:g}/0.3@{onset:g}"
            label = f"{UR5E[j]} {mode} ({spec})"
            p = sim(
                folder / f"j{j + 1}-{mode.replace(' ', '-')}.csv",
                seed * 100 + 40 + 10 * j + len(out),
                (spec,),
                traj,
            )
            out[label] = (p, Truth(UR5E[j], "actuator", onset, label))
    simulate_runs(jobs)  # one worker process per core
    return cal, out


def paper_rule(thresholds: Path, path: Path, *options: str) -> tuple[str, str, float] | None:
    """The paper's detector and isolation (eqs. 33-34) on ``tdofdi residuals``' output with the
    thresholds file's bounds: the first sample where a per-sample component r_pos or r_tau
    crosses its bound is the onset; a position component there means a sensor fault, else an
    actuator fault, on the joint furthest past its bound. (joint, type, onset offset) or None.
    """
    import io

    import pandas as pd

    th = json.loads(thresholds.read_text())
    opts = [o for o in options]
    # the thresholds' observer (and, with --friction fit, the friction they identified)
    result = run("residuals", str(path), "--thresholds", str(thresholds), *opts)
    assert result.exit_code == 0, result.stderr
    frame = pd.read_csv(io.StringIO(result.stdout))
    names = [c for c in frame.columns if c.startswith(("r_pos.", "r_tau."))]
    comps = th["components"]
    lo = np.array([th["lower"][comps.index(c)] for c in names])
    hi = np.array([th["upper"][comps.index(c)] for c in names])
    r = frame[names].to_numpy(dtype=float)
    with np.errstate(invalid="ignore"):
        nu = np.nan_to_num(np.where(r < 0, r / -lo, r / hi), nan=0.0)
    over = nu > 1
    if not over.any():
        return None
    k = int(np.argmax(over.any(axis=1)))
    n = len(names) // 2
    t = frame["time"].to_numpy(dtype=float)
    onset = float(t[k] - t[0])
    if over[k, :n].any():
        return names[int(np.argmax(nu[k, :n]))][6:], "sensor", onset
    return names[n + int(np.argmax(nu[k, n:]))][6:], "actuator", onset


def sim_paper(folder: Path, T: float) -> dict[str, tuple[Path, Truth]]:
    """The paper's experiments (METHOD.md) on its trajectory (q0, Δq, 5 s), seed 1: fault-free,
    the joint-5 reading drifting at 0.1 rad/s from 2 s, the joint-5 and joint-2 actuators
    failing (null) from 2 s."""
    out = {"paper fault-free": ((), Truth(None, None, None, "paper fault-free"))}
    out["paper drift joint5"] = (
        ("sensor:joint5:drift=0.1@2.0",),
        Truth("joint5", "sensor", 2.0, "paper drift joint5", 0.1),
    )
    for j in ("joint5", "joint2"):
        out[f"paper null {j}"] = ((f"actuator:{j}:null@2.0",), Truth(j, "actuator", 2.0, j))
    cases = {}
    jobs = []
    for label, (faults, truth) in out.items():
        path = folder / f"{label.replace(' ', '-')}.csv"
        jobs.append((path, _config(T, 1, faults, {}), True))
        truth.label = label
        cases[label] = (path, truth)
    simulate_runs(jobs)
    return cases


def outcomes(
    thresholds: Path, cases: dict[str, tuple[Path, Truth]], *options: str
) -> list[Outcome]:
    """Detect every case in one ``tdofdi detect`` call; reports matched to truths by path."""
    paths = [p for p, _ in cases.values()]
    reports = {r["log"]: r for r in detect(thresholds, paths, *options)}
    return [Outcome(truth, reports[str(path)]) for path, truth in cases.values()]
