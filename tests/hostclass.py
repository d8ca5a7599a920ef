"""The class of real logs as host recorders write them, drawn at random: shared by
``tests/test_host_logs.py`` and ``benchmarks/host_logs.py``.

A draw (:func:`draw`) is one robot and its recorder(s): fault-free calibration logs and test
logs (unseen healthy runs, collisions, pushes at rest, a payload the model lacks), each a CSV
file on disk as a host recorder wrote it (:mod:`tdofdi_cli.simulate.recorder`), with the truth
in log time. Sources:

- ``sim``: the closed-loop simulator, a built-in robot (PUMA 560, UR5e, UR10e, Panda) whose
  true plant has a payload and Coulomb friction the model may lack, its controller at 0.5-2
  kHz, random quintic moves with a rest at the end; collisions and pushes are the
  simulator's external torque (``push``), a payload its ``payload_mass``;
- ``panda``, ``kinova``: the real recordings in ``fixtures/real/`` (1 kHz), cut into
  calibration and test pieces; an external torque is written into the torque column (the log
  shows what the joint delivered: a torque the model does not see), a payload as the torque
  its mass needs along the recorded motion (Pinocchio's inverse dynamics with and without it).

A simulated robot calibrates on ``cal_logs`` runs (5), the Panda on three pieces of its log,
the Kinova on four of its seven recordings. Collisions last 0.3-0.8 s, 5-100 N m, rising and
falling over 50-200 ms, on one of the big joints while the arm moves; pushes 5-60 N m on an
arm at rest; payloads 0.5-5 kg. Each log's
recorder is the draw's own with probability 0.5, else one drawn afresh (so calibration logs
differ in rate and step pattern).
"""

from __future__ import annotations

import gzip
import io
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from tdofdi_cli.simulate.recorder import Recorded, Recorder, record

from .conftest import KINOVA, PANDA_LOG, PANDA_URDF

KINOVA_FILES = (
    "joint_1_trapez",
    "joint_2_trapez",
    "joint_4_trapez",
    "joint_6_trapez",
    "Trajectory1",
    "RunTrajectory1",
    "opti_traj_testing2",
)
SIM_ROBOTS = ("puma560", "ur5e", "ur10e", "panda")
# Coulomb friction of the true plant, N m per joint, for robots whose URDF has none (times
# a factor drawn per draw): a geared drive's, as motor-current torques carry it (small on
# the wrists: their light links make the smoothed Coulomb law stiff to integrate).
COULOMB = {
    "ur5e": (12.0, 12.0, 8.0, 0.2, 0.2, 0.2),
    "ur10e": (18.0, 18.0, 10.0, 0.3, 0.3, 0.3),
}
# The big joints a collision or push is put on (0-based), per robot.
BIG = {"puma560": (0, 1, 2), "ur5e": (0, 1, 2), "ur10e": (0, 1, 2), "panda": (0, 1, 2, 3)}


@dataclass
class Truth:
    """What a test log holds: ``kind`` healthy | collision | push | payload; for an external
    torque its joint name, start and end (s after the log's first sample) and size (N m)."""

    kind: str
    joint: str | None = None
    onset: float | None = None
    end: float | None = None
    size: float | None = None
    recorder: str = ""


@dataclass
class Case:
    """One test log and its truth."""

    path: Path
    truth: Truth


@dataclass
class Draw:
    """One robot: its calibration logs, its test logs, the model options of ``calibrate``."""

    name: str
    source: str
    calibration: list[Path]
    cases: list[Case]
    model: list[str]
    load: dict[str, Any]
    joints: tuple[str, ...]
    recorders: list[str] = field(default_factory=list)


# -- writing -----------------------------------------------------------------------------------
def write_csv(path: Path, joints: tuple[str, ...], rec: Recorded) -> Path:
    """The rows as the recorder wrote them, in tdofdi's CSV convention."""
    cols = [rec.stamps[:, None], rec.position, rec.torque]
    header = ["time", *(f"pos.{j}" for j in joints), *(f"tau.{j}" for j in joints)]
    table = np.hstack(cols)
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    for row in table.tolist():
        buf.write(repr(row[0]) + "," + ",".join(f"{x:.10g}" for x in row[1:]) + "\n")
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def _recorder(rng: np.random.Generator, base: Recorder) -> Recorder:
    return base if rng.random() < 0.5 else Recorder.draw(rng)


# -- sources: the simulator --------------------------------------------------------------------
def _sim_model(robot: str) -> Any:
    from tdofdi_cli.model import NominalModel

    if robot not in _MODELS:
        _MODELS[robot] = NominalModel.load(robot=robot)
    return _MODELS[robot]


_MODELS: dict[str, Any] = {}


def _sim_move(
    rng: np.random.Generator, model: Any, robot: str
) -> tuple[tuple[float, ...], tuple[float, ...], float, float]:
    """A random quintic move (q0, dq, duration, hold) inside the joints' ranges."""
    from tdofdi_cli.simulate.run import default_trajectory, joint_limits

    q_mid, _ = default_trajectory(model)
    lo, hi = joint_limits(model)
    span = np.where(np.isfinite(hi - lo), hi - lo, 2 * np.pi)
    q0 = q_mid + rng.uniform(-0.15, 0.15, model.n) * np.minimum(span, 2.0)
    dq = rng.uniform(0.2, 0.9, model.n) * rng.choice([-1.0, 1.0], model.n)
    q0 = np.clip(q0, lo + 0.1 + np.maximum(-dq, 0), hi - 0.1 - np.maximum(dq, 0))
    return tuple(q0), tuple(dq), float(rng.uniform(2.0, 5.0)), float(rng.uniform(1.5, 3.0))


def _simulate(config: Any, model: Any) -> Any:
    from tdofdi_cli.simulate import simulate

    return simulate(config, model)


def _sim_draw(rng: np.random.Generator, folder: Path, cal_logs: int) -> Draw:
    from tdofdi_cli.simulate import SimConfig

    robot = str(rng.choice(SIM_ROBOTS))
    model = _sim_model(robot)
    joints = tuple(model.joints)
    T = float(rng.choice([1e-3, 1e-3, 2e-3]))
    base_rec = Recorder.draw(rng)
    factor = float(rng.uniform(0.5, 1.5))
    coulomb = COULOMB.get(robot)
    common: dict[str, Any] = dict(
        robot=robot,
        sample_time=T,
        payload_mass=float(rng.uniform(0.0, 1.0)),
        encoder_resolution=float(rng.choice([1e-6, 1e-5])),
        torque_noise=float(rng.uniform(0.02, 0.3)),
        coulomb_friction=None if coulomb is None else tuple(factor * c for c in coulomb),
        friction_velocity=0.03,
    )

    def run(path: Path, seed: int, **extra: Any) -> tuple[Path, Recorded, Any]:
        q0, dq, duration, hold = _sim_move(rng, model, robot)
        cfg = SimConfig(
            **{**common, **extra.pop("common", {})},
            q0=q0,
            dq=dq,
            duration=duration,
            hold=hold,
            seed=seed,
            **extra,
        )
        sim = _simulate(cfg, model)
        rec = record(
            sim.time, sim.q_measured, sim.torque_command, None, _recorder(rng, base_rec), rng
        )
        return write_csv(path, joints, rec), rec, sim

    cal = [run(folder / f"cal-{i}.csv", int(rng.integers(1 << 30)))[0] for i in range(cal_logs)]
    cases = []
    path, rec, _ = run(folder / "healthy.csv", int(rng.integers(1 << 30)))
    cases.append(Case(path, Truth("healthy")))
    # A collision while moving: on a big joint, 0.3-0.8 s long, rising over 50-200 ms.
    j = int(rng.choice(BIG[robot]))
    size = float(rng.uniform(5.0, 100.0)) * float(rng.choice([-1.0, 1.0]))
    rise = float(rng.uniform(0.05, 0.2))
    length = float(rng.uniform(0.3, 0.8))
    q0, dq, duration, hold = _sim_move(rng, model, robot)
    start = float(rng.uniform(0.5, max(0.6, duration - length)))
    cases.append(
        _sim_fault_case(
            folder / "collision.csv",
            "collision",
            rng,
            model,
            common,
            base_rec,
            joints,
            (q0, dq, duration, hold),
            j,
            size,
            rise,
            start,
            start + length,
        )
    )
    # A push on the arm at rest (during the hold).
    j = int(rng.choice(BIG[robot]))
    size = float(rng.uniform(5.0, 60.0)) * float(rng.choice([-1.0, 1.0]))
    rise = float(rng.uniform(0.1, 0.3))
    length = float(rng.uniform(0.6, 1.2))
    q0, dq, duration, hold = _sim_move(rng, model, robot)
    start = duration + float(rng.uniform(0.2, max(0.3, hold - length - 0.1)))
    cases.append(
        _sim_fault_case(
            folder / "push.csv",
            "push",
            rng,
            model,
            common,
            base_rec,
            joints,
            (q0, dq, duration, hold),
            j,
            size,
            rise,
            start,
            start + length,
        )
    )
    # A payload the model lacks.
    mass = float(rng.uniform(0.5, 5.0))
    path, rec, _ = run(
        folder / "payload.csv",
        int(rng.integers(1 << 30)),
        common={"payload_mass": common["payload_mass"] + mass},
    )
    cases.append(Case(path, Truth("payload", size=mass, recorder=rec.recorder)))
    return Draw(
        name=f"sim {robot} T={T * 1e3:g}ms",
        source="sim",
        calibration=cal,
        cases=cases,
        model=["--robot", robot],
        load={"robot": robot},
        joints=joints,
    )


def _sim_fault_case(
    path: Path,
    kind: str,
    rng: np.random.Generator,
    model: Any,
    common: dict[str, Any],
    base_rec: Recorder,
    joints: tuple[str, ...],
    move: tuple[Any, Any, float, float],
    j: int,
    size: float,
    rise: float,
    start: float,
    end: float,
) -> Case:
    from tdofdi_cli.simulate import SimConfig

    q0, dq, duration, hold = move
    rise = min(rise, (end - start) / 2)
    fault = f"actuator:{j + 1}:push={size:.6g}/{rise:.6g}@{start:.6g}-{end:.6g}"
    cfg = SimConfig(
        **common,
        q0=q0,
        dq=dq,
        duration=duration,
        hold=hold,
        seed=int(rng.integers(1 << 30)),
        faults=(fault,),
    )
    sim = _simulate(cfg, model)
    rec = record(sim.time, sim.q_measured, sim.torque_command, None, _recorder(rng, base_rec), rng)
    write_csv(path, joints, rec)
    return Case(
        path,
        Truth(kind, joints[j], rec.log_offset(start), rec.log_offset(end), abs(size)),
    )


# -- sources: the real recordings --------------------------------------------------------------
def _read_real(name: str, torque: str = "TorqueCur") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time s, positions, torques) of a vendored real recording, at 1 kHz; a Kinova
    recording's torque columns ``torque``: TorqueCur (motor current times its constant) or
    Torque (the joint torque sensors)."""
    import pandas as pd

    if name == "panda":
        from tdofdi_cli.logs import read_log

        joints = tuple(f"panda_joint{i}" for i in range(1, 8))
        log = read_log(str(PANDA_LOG), joints, want_velocity=False)
        return log.time.copy(), log.position.copy(), log.torque.copy()
    with gzip.open(KINOVA / f"{name}.csv.gz", "rt") as fh:
        frame = pd.read_csv(fh)
    t = frame["Time"].to_numpy(float) * 1e-3
    q = frame[[f"Position{i}" for i in range(1, 8)]].to_numpy(float)
    u = frame[[f"{torque}{i}" for i in range(1, 8)]].to_numpy(float)
    return t - t[0], q, u


def _pulse(t: np.ndarray, start: float, end: float, rise: float) -> np.ndarray:
    """0 to 1 over [start, start + rise], 1, back to 0 over [end - rise, end]: a smooth
    (raised-cosine) trapezoid."""
    up = np.clip((t - start) / rise, 0.0, 1.0)
    down = np.clip((end - t) / rise, 0.0, 1.0)
    x = np.minimum(up, down)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _rest_windows(t: np.ndarray, q: np.ndarray, length: float) -> list[tuple[float, float]]:
    """Stretches of at least ``length`` s over which no joint moves more than 2 mrad."""
    out = []
    a = 0
    for b in range(1, len(t)):
        if np.abs(q[a : b + 1] - q[a]).max() > 2e-3:
            if t[b - 1] - t[a] >= length:
                out.append((float(t[a]), float(t[b - 1])))
            a = b
    if t[-1] - t[a] >= length:
        out.append((float(t[a]), float(t[-1])))
    return out


def payload_torque(
    urdf: str, joints: tuple[str, ...], q: np.ndarray, T: float, mass: float
) -> np.ndarray:
    """The torque (N, n) that a point-ish payload of ``mass`` kg 5 cm past the last joint's
    frame needs along the motion q (every T s): inverse dynamics with it less without it,
    velocities and accelerations by central differences of the readings smoothed over
    40 ms (a recorded log's readings repeat and skip: their raw second difference is no
    acceleration)."""
    import pinocchio as pin

    from tdofdi_cli.model import NominalModel

    m = NominalModel.load(urdf=urdf, joints=joints)
    model = m.model.copy()
    frame = model.njoints - 1
    inertia = pin.Inertia.FromSphere(mass, 0.03)
    inertia = pin.Inertia(mass, np.array([0.0, 0.0, 0.05]), inertia.inertia)
    model.appendBodyToJoint(frame, inertia, pin.SE3.Identity())
    data = model.createData()
    width = max(3, int(round(0.04 / T)) | 1)
    kernel = np.hanning(width + 2)[1:-1]
    kernel /= kernel.sum()
    padded = np.pad(q, ((width // 2, width // 2), (0, 0)), mode="edge")
    smooth = np.stack(
        [np.convolve(padded[:, j], kernel, mode="valid") for j in range(q.shape[1])], 1
    )
    v = np.gradient(smooth, T, axis=0)
    a = np.gradient(v, T, axis=0)
    out = np.empty_like(q)
    for k in range(len(q)):
        qc = m.configuration(q[k])
        vm, am = m.to_model(v[k]), m.to_model(a[k])
        tau_with = pin.rnea(model, data, qc, vm, am)
        tau_without = pin.rnea(m.model, m.data, qc, vm, am)
        out[k] = m.to_log(np.asarray(tau_with) - np.asarray(tau_without))
    return out


def _real_draw(rng: np.random.Generator, folder: Path, source: str) -> Draw:
    if source == "panda":
        joints = tuple(f"panda_joint{i}" for i in range(1, 8))
        urdf = str(PANDA_URDF)
        t, q, u = _read_real("panda")
        # Cut into pieces of 5-8 s at a random place: three calibrate, the rest test.
        cut = float(rng.uniform(0.0, 2.0))
        edges = [cut]
        while edges[-1] + 5.0 < t[-1]:
            edges.append(edges[-1] + float(rng.uniform(3.5, 4.5)))
        pieces = [(a, b) for a, b in zip(edges[:-1], edges[1:])]
        rng.shuffle(pieces)
        cal_pieces, test_pieces = pieces[:3], pieces[3:]

        def piece(a: float, b: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            k = (t >= a) & (t < b)
            return t[k] - t[k][0], q[k], u[k]

        cal_src = [piece(a, b) for a, b in cal_pieces]
        test_src = [piece(a, b) for a, b in test_pieces]
        model = ["--urdf", urdf, "--joints", ",".join(joints)]
    else:
        joints = tuple(f"joint_{i}" for i in range(1, 8))
        urdf = str(KINOVA / "gen3.urdf")
        # Torques from the motor currents, or from the joint torque sensors (all zero in
        # Trajectory1, which is then left out).
        torque = str(rng.choice(["TorqueCur", "Torque"]))
        names = [n for n in KINOVA_FILES if torque == "TorqueCur" or n != "Trajectory1"]
        rng.shuffle(names)
        cal_src = [_read_real(n, torque) for n in names[:4]]
        test_src = [_read_real(n, torque) for n in names[4:]]
        source = f"kinova {torque}"
        model = ["--urdf", urdf]
    base_rec = Recorder.draw(rng)

    def write(path: Path, src: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[Path, Recorded]:
        ts, qs, us = src
        rec = record(ts, qs, us, None, _recorder(rng, base_rec), rng)
        return write_csv(path, joints, rec), rec

    cal = [write(folder / f"cal-{i}.csv", s)[0] for i, s in enumerate(cal_src)]
    cases: list[Case] = []
    big = (0, 1, 2, 3)
    for i, (ts, qs, us) in enumerate(test_src):
        path, _ = write(folder / f"healthy-{i}.csv", (ts, qs, us))
        cases.append(Case(path, Truth("healthy")))
        # A collision at a random time with the arm moving.
        length = float(rng.uniform(0.3, 0.8))
        if ts[-1] > length + 1.0:
            j = int(rng.choice(big))
            size = float(rng.uniform(5.0, 100.0)) * float(rng.choice([-1.0, 1.0]))
            start = float(rng.uniform(0.5, ts[-1] - length - 0.3))
            rise = min(float(rng.uniform(0.05, 0.2)), length / 2)
            ext = np.zeros_like(us)
            ext[:, j] = size * _pulse(ts, start, start + length, rise)
            path, rec = write(folder / f"collision-{i}.csv", (ts, qs, us - ext))
            truth = Truth(
                "collision",
                joints[j],
                rec.log_offset(start),
                rec.log_offset(start + length),
                abs(size),
            )
            cases.append(Case(path, truth))
        # A push on a joint at rest, where the recording holds one still long enough.
        still = [(j, w) for j in big for w in _rest_windows(ts, qs[:, j : j + 1], 1.2)]
        if still:
            j, (a, b) = still[int(rng.integers(len(still)))]
            length = float(rng.uniform(0.5, min(1.0, b - a - 0.2)))
            start = float(rng.uniform(a + 0.1, b - length - 0.05))
            size = float(rng.uniform(5.0, 60.0)) * float(rng.choice([-1.0, 1.0]))
            rise = min(float(rng.uniform(0.1, 0.3)), length / 2)
            ext = np.zeros_like(us)
            ext[:, j] = size * _pulse(ts, start, start + length, rise)
            path, rec = write(folder / f"push-{i}.csv", (ts, qs, us - ext))
            truth = Truth(
                "push", joints[j], rec.log_offset(start), rec.log_offset(start + length), abs(size)
            )
            cases.append(Case(path, truth))
        # A payload the model lacks.
        mass = float(rng.uniform(0.5, 5.0))
        extra = payload_torque(urdf, joints, qs, float(np.median(np.diff(ts))), mass)
        path, _ = write(folder / f"payload-{i}.csv", (ts, qs, us + extra))
        cases.append(Case(path, Truth("payload", size=mass)))
    return Draw(
        name=f"{source}",
        source=source.split()[0],
        calibration=cal,
        cases=cases,
        model=model,
        load={"urdf": urdf, "joints": joints},
        joints=joints,
    )


def draw(seed: int, folder: Path, source: str | None = None, cal_logs: int = 5) -> Draw:
    """Draw ``seed`` of the class into ``folder`` (made if missing): a random source (or
    ``source``: sim, panda, kinova) and its logs. A folder that holds the draw already
    (its ``draw.json``) is read, not drawn again."""
    manifest = folder / "draw.json"
    if manifest.exists():
        data = json.loads(manifest.read_text())
        if (data.get("seed"), data.get("asked"), data.get("cal_logs")) == (seed, source, cal_logs):
            return _loaded(data)
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    asked = source
    if source is None:
        source = str(rng.choice(["sim", "sim", "panda", "kinova"]))
    if source == "sim":
        d = _sim_draw(rng, folder, cal_logs)
    else:
        d = _real_draw(rng, folder, source)
    d = replace(d, name=f"#{seed} {d.name}")
    manifest.write_text(
        json.dumps({"seed": seed, "asked": asked, "cal_logs": cal_logs, **_saved(d)})
    )
    return d


def _saved(d: Draw) -> dict[str, Any]:
    out = {k: v for k, v in vars(d).items() if k not in ("calibration", "cases")}
    out["calibration"] = [str(p) for p in d.calibration]
    out["cases"] = [{"path": str(c.path), "truth": vars(c.truth)} for c in d.cases]
    return out


def _loaded(data: dict[str, Any]) -> Draw:
    cases = [Case(Path(c["path"]), Truth(**c["truth"])) for c in data["cases"]]
    return Draw(
        name=data["name"],
        source=data["source"],
        calibration=[Path(p) for p in data["calibration"]],
        cases=cases,
        model=list(data["model"]),
        load=dict(data["load"]),
        joints=tuple(data["joints"]),
        recorders=list(data.get("recorders", [])),
    )
