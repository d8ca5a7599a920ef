"""Shared test helpers: small logs written from arrays."""

from __future__ import annotations

import functools
import os
from pathlib import Path

# Pinocchio's batch dynamics run on an OpenMP thread per core, and the suite runs worker
# processes (tests/workers.py) and shares its cores: an idle OpenMP thread that spins waiting
# for work takes a core from the others. Waiting passively changes no result, only the time.
# Set before the first import of Pinocchio (the OpenMP runtime reads it when it loads); the
# workers and the commands run as subprocesses inherit it.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np
import pytest

from tdofdi_cli.logs.types import JointLog

from .helpers import run

PUMA_JOINTS = tuple(f"joint{i}" for i in range(1, 7))
# Real recordings vendored in the repository (fixtures/real/*/README.md: provenance, licences).
REAL = Path(__file__).resolve().parents[1] / "fixtures" / "real"
PANDA_LOG = REAL / "panda" / "panda_excitation.csv.gz"  # GPL-3.0 data, see its README
PANDA_URDF = REAL / "panda" / "panda.urdf"
KINOVA = REAL / "kinova_gen3"  # MIT


def assert_one_line_error(result, *fragments):
    """A CliRunner result that failed the way users are promised: exit 2, nothing on stdout,
    one line on stderr naming ``fragments``, no traceback."""
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for frag in fragments:
        assert frag in lines[0]


def make_log(q, u, T, v=None, joints=PUMA_JOINTS, start_time=0.0) -> JointLog:
    """A JointLog on a uniform grid from arrays (N, n)."""
    N = len(q)
    grid = np.arange(N)
    return JointLog(
        path="<test>",
        format="memory",
        joints=tuple(joints),
        time=grid * T,
        start_time=start_time,
        position=np.asarray(q, float),
        torque=np.asarray(u, float),
        sample_time=T,
        grid=grid,
        velocity=None if v is None else np.asarray(v, float),
    )


def write_csv(path: Path, log: JointLog, velocity: bool = False) -> Path:
    import pandas as pd

    cols = {"time": log.start_time + log.time}
    for i, j in enumerate(log.joints):
        cols[f"pos.{j}"] = log.position[:, i]
    for i, j in enumerate(log.joints):
        cols[f"tau.{j}"] = log.torque[:, i]
    if velocity and log.velocity is not None:
        for i, j in enumerate(log.joints):
            cols[f"vel.{j}"] = log.velocity[:, i]
    pd.DataFrame(cols).to_csv(path, index=False, float_format="%.17g")
    return path


def closed_loop_log(
    duration=1.0, T=1e-3, payload=1.5, seed=0, substeps=10, sensor=None, actuator=None, scale=0.3
) -> JointLog:
    """A 6-DOF PUMA log with model mismatch, made here independently of the simulator
    (:func:`_closed_loop`). Each distinct log is simulated once per session (several test
    modules use the same ones); every call gets its own copy of the arrays."""
    qs, us = _closed_loop(duration, T, payload, seed, substeps, sensor, actuator, scale)
    return make_log(qs.copy(), us.copy(), T)


@functools.cache
def _closed_loop(duration, T, payload, seed, substeps, sensor, actuator, scale):
    """The measured positions and commanded torques (N, 6) of :func:`closed_loop_log`.

    True robot: the nominal PUMA plus a payload on link 6 and viscous friction; RK4 with
    ``substeps`` per period; computed-torque control on the nominal model; positions
    quantised to 1 µrad. Small and self-contained so that the observer tests do not depend
    on tdofdi's simulator. ``sensor=(joint, bias, k_f)`` adds a bias to the measured position
    from sample k_f; ``actuator=(joint, δu, k_f)`` adds δu to the applied torque from k_f.
    """
    import pinocchio as pin

    from tdofdi_cli.model import NominalModel

    nom = NominalModel.load()
    true = nom.model.copy()
    inert = true.inertias[6]
    true.inertias[6] = inert + pin.Inertia.FromSphere(payload, 0.05).se3Action(
        pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1]))
    )
    data = true.createData()
    damping = np.array([5.8, 9.5, 4.0, 0.41, 0.43, 0.22])
    rng = np.random.default_rng(seed)
    q0 = np.array([np.pi / 2, -2 * np.pi / 3, np.pi / 6, -np.pi / 2, np.pi / 2, 0.0])
    dq = np.array([np.pi / 4, np.pi / 4, -np.pi / 4, 0.0, -np.pi / 2, np.pi / 2]) * scale
    N = int(round(duration / T))

    def ref(t):
        s = min(max(t / duration, 0.0), 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
        ddp = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
        return q0 + dq * p, dq * dp, dq * ddp

    def accel(q, v, tau):
        return pin.aba(true, data, q, v, tau - damping * v)

    q, v = q0.copy(), np.zeros(6)
    qs, us = np.empty((N, 6)), np.empty((N, 6))
    qm_prev = None
    kp, kd = 400.0, 40.0
    for k in range(N):
        qm = np.round(q / 1e-6) * 1e-6
        if sensor is not None and k >= sensor[2]:
            qm[sensor[0]] += sensor[1]
        vm = np.zeros(6) if qm_prev is None else (qm - qm_prev) / T
        qd, vd, ad = ref(k * T)
        a_cmd = ad + kd * (vd - vm) + kp * (qd - qm)
        u = nom.inertia(qm) @ a_cmd + nom.nonlinear(qm, vm)
        qs[k], us[k] = qm, u
        tau = u + rng.normal(0.0, 0.05, 6)
        if actuator is not None and k >= actuator[2]:
            tau[actuator[0]] += actuator[1]
        h = T / substeps
        for _ in range(substeps):  # RK4, torque held over the period
            k1q, k1v = v, accel(q, v, tau)
            k2q, k2v = v + h / 2 * k1v, accel(q + h / 2 * k1q, v + h / 2 * k1v, tau)
            k3q, k3v = v + h / 2 * k2v, accel(q + h / 2 * k2q, v + h / 2 * k2v, tau)
            k4q, k4v = v + h * k3v, accel(q + h * k3q, v + h * k3v, tau)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        qm_prev = qm
    qs.flags.writeable = us.flags.writeable = False  # the cached arrays: copied, never changed
    return qs, us


@pytest.fixture(scope="session")
def mismatch_log() -> JointLog:
    return closed_loop_log()


# -- the command-line tests' logs and thresholds: made once per session --------------------------
CLI_ONSET = 600  # sample of the injected faults in ``logs``


@pytest.fixture(scope="session")
def logs(tmp_path_factory):
    """Closed-loop logs (1 s at 1 kHz) written as CSV: three fault-free runs on different
    trajectories, a validation run on another, and that run with a 0.2 mrad sensor bias on
    joint5 and with a 20 N m actuator offset on joint3 from sample :data:`CLI_ONSET`. Used by
    test_calibrate_detect_cli, test_momentum_cli, test_plot, test_report_cli, test_settings and
    test_architecture (each module made its own copy before)."""
    d = tmp_path_factory.mktemp("logs")
    out = {}
    for seed, scale in [(0, 0.3), (1, 0.25), (2, -0.3)]:
        out[f"healthy{seed}"] = write_csv(
            d / f"healthy{seed}.csv", closed_loop_log(seed=seed, scale=scale)
        )
    out["validation"] = write_csv(d / "validation.csv", closed_loop_log(seed=5, scale=0.28))
    out["sensor"] = write_csv(
        d / "sensor.csv", closed_loop_log(seed=5, scale=0.28, sensor=(4, 2e-4, CLI_ONSET))
    )
    out["actuator"] = write_csv(
        d / "actuator.csv", closed_loop_log(seed=5, scale=0.28, actuator=(2, 20.0, CLI_ONSET))
    )
    return {k: str(v) for k, v in out.items()}


@pytest.fixture(scope="session")
def thresholds(logs, tmp_path_factory):
    """``tdofdi calibrate`` with its defaults on the three fault-free ``logs``."""
    path = tmp_path_factory.mktemp("th") / "thresholds.json"
    healthy = [logs[f"healthy{i}"] for i in range(3)]
    result = run("calibrate", *healthy, "-o", str(path))
    assert result.exit_code == 0, result.stderr
    return str(path)
