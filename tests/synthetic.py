"""Logs made from arrays, for any length: a smooth motion whose torques follow the nominal
model (no simulation, no controller: fast), and a recurring actuator fault on it. Shared by
the tests and ``benchmarks/`` (``benchmarks/_logs.py``)."""

from __future__ import annotations

import numpy as np

from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.model import NominalModel


def synthetic_log(
    model: NominalModel, N: int, T: float = 1e-3, seed: int = 0, start_time: float = 1.7e9
) -> JointLog:
    """Sum-of-sines joint motion, encoder-quantised to 1 µrad, torque u = diag(M̂) q̈ + g(q)
    plus 0.05 N m noise: healthy for tdofdi's default observer. N samples every T."""
    return kinematic_log(model, np.arange(N), T, seed, start_time)


def kinematic_log(
    model: NominalModel,
    grid: np.ndarray,
    T: float = 1e-3,
    seed: int = 0,
    start: float = 0.0,
    full: bool = False,
) -> JointLog:
    """:func:`synthetic_log`'s motion sampled at grid points ``grid`` of period T. Its torque
    is the time-delayed observer's default model (gravity and the diagonal of M̂), or with
    ``full`` the full inverse dynamics M̂ q̈ + C q̇ + g (the momentum observer's model)."""
    rng = np.random.default_rng(seed)
    n = model.n
    t = grid * T
    freqs = rng.uniform(0.05, 0.4, (2, n))
    amps = rng.uniform(0.2, 0.5, (2, n))
    phase = rng.uniform(0, 2 * np.pi, (2, n))
    q = np.zeros((len(t), n))
    qd = np.zeros((len(t), n))
    qdd = np.zeros((len(t), n))
    for a, f, p in zip(amps, freqs, phase):
        w = 2 * np.pi * f
        q += a * np.sin(np.outer(t, w) + p)
        qd += a * w * np.cos(np.outer(t, w) + p)
        qdd -= a * w**2 * np.sin(np.outer(t, w) + p)
    q = np.round(q / 1e-6) * 1e-6
    if full:
        qc = np.asfortranarray(model.configuration(q))
        tau = model.rnea(qc, model.columns(qd), model.columns(qdd))
        u = model.to_log(tau.T) + rng.normal(0.0, 0.05, q.shape)
    else:
        terms = model.batch_terms(q, None, "gravity", "diagonal", "none")
        u = terms.inertia * qdd + terms.bias + rng.normal(0.0, 0.05, q.shape)
    joints = tuple(model.joints)
    return JointLog("<synthetic>", "memory", joints, t, start, q, u, T, grid.astype(np.int64))


def with_torque_pulses(
    log: JointLog, every: float = 10.0, width: float = 0.2, size: float = 5.0, joint: int = 1
) -> JointLog:
    """The log with a recurring actuator fault: every ``every`` s from ``every / 2``, the
    commanded torque of ``joint`` logged ``size`` N m off what the plant got for ``width`` s
    (a log whose motion is the healthy one: each pulse is an onset and an end, two events)."""
    from dataclasses import replace

    u = log.torque.copy()
    t = log.time
    phase = np.mod(t - every / 2, every)
    u[(t >= every / 2) & (phase < width), joint] -= size
    return replace(log, torque=u)
