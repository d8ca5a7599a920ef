"""Detection and isolation: from residuals and thresholds to faults, alarms and joint status.

Detection latches: the first sample at which any residual component crosses its bound is the
onset of an event, and crossings that follow within ``quiet`` seconds belong to the same
event. Each event gets one primary fault (joint, type, size); the other joints' crossings in
the event are its consequential alarms.

Isolation. The paper's rule (eqs. 33-35: a sensor fault shows first in the position residual,
an actuator fault in the torque residual at k_f + 1) assumes the idealised discretisation. On
a continuous-time plant sampled every T with backward-difference velocities, both residuals
are differences of the same measured positions, r_pos(k) = Δ³q(k) and
r_tau(k) ≈ Δ[M̂ Δ²q/T² - (u - n̂)](k), so both classes cross both components: an actuator step
δu moves q by δu T²/(2M) within the first period, and a sensor fault moves the numerical
velocity. What separates them is the shape over the first samples after the onset of the
torque prediction error e(k) = T⁻¹ M̂ η̂_d,v(k) (the running sum of r_tau):

- actuator fault (eq. 15-16): the plant's acceleration changes by M⁻¹ δu for as long as the
  fault lasts, so e steps by δu (in two samples, δu/2 each, since the fault acts over part
  of the period) and stays there: e persists;
- sensor fault (eq. 17-18): the measured positions jump or bend; e sees M̂ Δ²δq/T², an
  impulse pair (bias: +b, -b; drift: one kink) that sums to zero: e returns. A frozen reading
  (identical positions while the robot is commanded) is a sensor fault as well.

So :func:`isolate` takes the ratio of e's level a few samples after the onset to its peak:
near 1 is an actuator fault, near 0 a sensor fault. Size: for an actuator fault the persistent
step of e, decoupled through the full inertia matrix (δu = M̂ diag(M̂)⁻¹ Δe when the observer
keeps only the diagonal), in N m; for a sensor fault the position error rebuilt from e,
δq = T² ΣΣ Δe / M̂_jj, in rad at the end of the analysis window, with its rate in rad/s.
``tests/test_detect_acceptance.py`` checks the rule on closed-loop simulated logs across
joints, fault kinds, onsets and sample times.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import ObserverConfig, Residuals
from tdofdi_cli.thresholds import Thresholds

# Samples after the onset over which the signature is read, and before it for the baseline.
WINDOW = 8
PRE = 12
# e's level over its peak above which a signature is an actuator fault.
PERSISTENCE = 0.5
# Crossings closer than this (s) to the previous one belong to the same event.
QUIET = 0.05


def find_events(over: np.ndarray, quiet: int = 50) -> list[tuple[int, int]]:
    """Clusters of True in ``over`` separated by at least ``quiet`` False samples;
    [first, last] sample index of each."""
    idx = np.flatnonzero(over)
    if idx.size == 0:
        return []
    splits = np.flatnonzero(np.diff(idx) > quiet) + 1
    groups = np.split(idx, splits)
    return [(int(g[0]), int(g[-1])) for g in groups]


@dataclass
class Signature:
    joint: int
    type: str  # "sensor" | "actuator"
    size: float
    unit: str
    rate: float | None
    persistence: float
    mode: str | None = None  # "freeze" when the reading stopped


def _window(res: Residuals, k0: int) -> tuple[int, int, int]:
    """[a, k0-1 .. b) limits of the analysis, clipped to the segment of k0."""
    valid = res.valid
    a = k0
    while a - 1 >= 0 and valid[a - 1] and k0 - (a - 1) <= PRE + 1:
        a -= 1
    b = k0
    while b < len(valid) and valid[b] and b - k0 <= WINDOW:
        b += 1
    return a, max(a, k0 - 1), b


def isolate(
    log: JointLog,
    res: Residuals,
    th: Thresholds,
    model: NominalModel,
    config: ObserverConfig,
    k0: int,
) -> Signature:
    """Classify the event whose first crossing is at sample k0 (see the module docstring)."""
    n = len(res.joints)
    T = res.sample_time
    a, s, b = _window(res, k0)
    r_tau = res.torque
    nu = th.normalised(res.values[s:b])
    peak = np.nanmax(np.abs(np.nan_to_num(nu, nan=0.0)), axis=0)
    peak_joint = np.maximum(peak[:n], peak[n:])
    j = int(np.argmax(peak_joint))

    # e(k) - e(s-1) for k in [s, b): running sum of r_tau; baseline from the samples before.
    run = np.cumsum(r_tau[s:b], axis=0)
    if s > a:
        back = -np.cumsum(r_tau[a + 1 : s][::-1], axis=0)[::-1]  # e(k) - e(s-1), k in [a, s-1)
        base = np.vstack([back, np.zeros((1, n))]).mean(axis=0)
    else:
        base = np.zeros(n)
    E = run - base  # torque prediction error relative to its pre-onset level, N m
    late = E[min(len(E) - 1, k0 + 3 - s) :]
    P = late.mean(axis=0)
    Q = np.abs(E).max(axis=0)
    persistence = float(abs(P[j]) / Q[j]) if Q[j] > 0 else 0.0

    Mfull = model.inertia(log.position[k0])
    Mdiag = np.diag(Mfull)
    q_j = log.position[s - 1 : b, j]
    frozen = len(q_j) > 3 and np.all(q_j == q_j[0])
    if frozen or persistence <= PERSISTENCE:
        A = E[:, j] * T**2 / Mdiag[j]  # Δ²δq per sample
        V = np.cumsum(A)  # Δδq
        D = np.cumsum(V)  # δq
        return Signature(
            joint=j,
            type="sensor",
            size=float(D[-1]),
            unit="rad",
            rate=float(V[-1] / T),
            persistence=persistence,
            mode="freeze" if frozen else None,
        )
    # Actuator: decouple the persistent torque step through the full inertia.
    dtau = P if config.inertia == "full" else Mfull @ (P / Mdiag)
    scale = th.upper[n:]
    ja = int(np.argmax(np.abs(dtau) / scale))
    return Signature(
        joint=ja,
        type="actuator",
        size=float(dtau[ja]),
        unit="N m",
        rate=None,
        persistence=persistence,
    )


def _crossed(nu_rows: np.ndarray, names: list[str], joint: int, n: int) -> list[str]:
    over = np.nan_to_num(np.abs(nu_rows), nan=0.0) > 1.0
    cols = [joint, n + joint]
    return [names[c] for c in cols if over[:, c].any()]


def detect(
    log: JointLog,
    res: Residuals,
    th: Thresholds,
    model: NominalModel,
    config: ObserverConfig,
) -> dict[str, Any]:
    """The detection report of one log (INTERFACE.md, "Detection report")."""
    n = len(res.joints)
    names = res.names
    nu = th.normalised(res.values)
    absnu = np.nan_to_num(np.abs(nu), nan=0.0)
    over = absnu > 1.0
    quiet = max(WINDOW + 2, int(round(QUIET / res.sample_time)))
    events = find_events(over.any(axis=1), quiet=quiet)
    faults: list[dict[str, Any]] = []
    alarms: list[dict[str, Any]] = []
    seen: set[tuple[int, str]] = set()

    def when(k: int) -> dict[str, float]:
        return {
            "onset_time": float(res.start_time + res.time[k]),
            "onset_offset": float(res.time[k]),
        }

    for first, last in events:
        sig = isolate(log, res, th, model, config, first)
        rows = slice(first, last + 1)
        primary = {
            "joint": res.joints[sig.joint],
            "type": sig.type,
            **when(first),
            "size": sig.size,
            "unit": sig.unit,
            "components": _crossed(nu[rows], names, sig.joint, n),
        }
        if sig.rate is not None:
            primary["rate"] = sig.rate
        if sig.mode is not None:
            primary["mode"] = sig.mode
        key = (sig.joint, sig.type)
        if key in seen:  # the same fault again (its end, or a recurrence): not a new fault
            primary["caused_by"] = res.joints[sig.joint]
            alarms.append(primary)
        else:
            seen.add(key)
            faults.append(primary)
        for i in range(n):
            if i == sig.joint:
                continue
            cols = over[rows][:, [i, n + i]]
            if not cols.any():
                continue
            k_i = first + int(np.flatnonzero(cols.any(axis=1))[0])
            c = int(np.argmax(absnu[rows][:, [i, n + i]].max(axis=0)))
            col = i if c == 0 else n + i
            seg = res.values[rows, col]
            alarms.append(
                {
                    "joint": res.joints[i],
                    "type": sig.type,
                    **when(k_i),
                    "size": float(seg[np.nanargmax(np.abs(seg))]),
                    "unit": "rad" if c == 0 else "N m",
                    "components": _crossed(nu[rows], names, i, n),
                    "caused_by": res.joints[sig.joint],
                }
            )
    faults.sort(key=lambda f: f["onset_offset"])
    alarms.sort(key=lambda f: f["onset_offset"])
    faulty = {f["joint"] for f in faults}
    alarmed = {a["joint"] for a in alarms}
    peak = absnu.max(axis=0) if len(absnu) else np.zeros(2 * n)
    joints = [
        {
            "joint": jn,
            "status": "fault" if jn in faulty else "alarm" if jn in alarmed else "ok",
            "peak_over_threshold": float(max(peak[i], peak[n + i])),
        }
        for i, jn in enumerate(res.joints)
    ]
    return {
        "log": log.path,
        "status": "fault" if faults else "healthy",
        "sample_time": float(res.sample_time),
        "samples": int(log.samples),
        "start_time": float(res.start_time),
        "duration": float(res.time[-1] - res.time[0]) if log.samples else 0.0,
        "faults": faults,
        "alarms": alarms,
        "joints": joints,
        "warnings": list(log.warnings),
    }


def error_report(path: str, message: str) -> dict[str, Any]:
    """The report of a log that could not be processed."""
    return {
        "log": path,
        "status": "error",
        "sample_time": None,
        "samples": 0,
        "start_time": None,
        "faults": [],
        "alarms": [],
        "joints": [],
        "warnings": [],
        "error": message,
    }
