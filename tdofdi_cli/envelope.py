"""The operating envelope a set of calibration logs covered, and where a log leaves it.

Thresholds calibrated on some motions hold for motions like them: faster moves, harder
accelerations or larger torques raise the model error (and so the residuals) beyond anything
the calibration saw, and a fault reported there may be the motion. So calibration records,
per joint, the largest speed |q̇|, acceleration |q̈| and commanded torque |u| of its logs
(:func:`envelope`, merged by :func:`merge`), and detection names the joints of a log that go
beyond them by more than :data:`TOLERANCE` (:func:`outside`).

Speeds and accelerations are differences of the readings smoothed over ``window`` samples
(the filtered channel's window), so that encoder quantisation and single-sample glitches do
not stand for motion: q̇ from the mean position step over the window, q̈ from the change of
that mean between two adjacent windows. Runs are cut at gaps (skipped samples, restarts).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tdofdi_cli.channels import ANCHOR, filter_length
from tdofdi_cli.logs.types import JointLog

# A log may exceed the calibrated envelope by this fraction before detect warns.
TOLERANCE = 0.1
QUANTITIES = (("speed", "rad/s"), ("acceleration", "rad/s^2"), ("torque", "N m"))


def _runs(grid: np.ndarray) -> list[tuple[int, int]]:
    """[a, b) index ranges without a gap: steps up to 1.5 times the typical one (a log
    sub-sampled from the controller's grid steps by several periods)."""
    d = np.diff(grid)
    typical = float(np.median(d)) if d.size else 1.0
    breaks = np.flatnonzero((d > 1.5 * typical) | (d <= 0)) + 1
    edges = np.r_[0, breaks, len(grid)]
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _window_mean(x: np.ndarray, m: int) -> np.ndarray:
    """Means of x over windows of m rows ending at rows m-1 .. N-1."""
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    return (c[m:] - c[:-m]) / m


def envelope(
    position: np.ndarray,
    torque: np.ndarray,
    grid: np.ndarray,
    sample_time: float,
    window: int,
) -> dict[str, list[float]]:
    """Per joint, the largest smoothed |q̇| (rad/s), |q̈| (rad/s²) and |u| (N m) of one log.

    Piece by piece (pieces of :data:`channels.ANCHOR` rows of the log, each read with the
    2m + 1 rows before it): the temporaries stay bounded for any length of log, and the
    numbers are those of the rows, however the log is held (:mod:`tdofdi_cli.blocks`)."""
    n = position.shape[1]
    speed, accel = np.zeros(n), np.zeros(n)
    m = max(1, int(window))
    for a, b in _runs(np.asarray(grid)):
        if b - a < 2 * m + 1:
            continue
        dt = float(np.median(np.diff(grid[a:b]))) * sample_time  # a window: m typical steps
        for p in range(a - a % ANCHOR, b, ANCHOR):
            lo, hi = max(a, p - 2 * m - 1), min(b, p + ANCHOR)
            if hi - lo < 2 * m + 1:
                continue
            q = position[lo:hi]
            steps = np.diff(grid[lo:hi]).astype(float)[:, None] * sample_time
            v = np.diff(q, axis=0) / steps  # rows lo+1 .. hi-1
            vm = _window_mean(v, m)  # windows ending at rows lo+m .. hi-1
            acc = (vm[m:] - vm[:-m]) / (m * dt)  # ending at rows lo+2m .. hi-1
            # only the windows ending in this piece (the first piece of a run: all)
            own = max(p, a) - lo
            vm_own = vm[max(0, own - m) :] if lo > a else vm
            acc_own = acc[max(0, own - 2 * m) :] if lo > a else acc
            if len(vm_own):
                speed = np.maximum(speed, np.abs(vm_own).max(axis=0))
            if len(acc_own):
                accel = np.maximum(accel, np.abs(acc_own).max(axis=0))
    tau = np.zeros(n)
    seen = False
    for p in range(0, len(torque), ANCHOR):
        part = torque[p : p + ANCHOR]
        ok = np.isfinite(part).all(axis=1)
        if ok.any():
            tau = np.maximum(tau, np.abs(part[ok]).max(axis=0))
            seen = True
    if not seen:
        tau = np.zeros(n)
    return {
        "speed": [float(x) for x in speed],
        "acceleration": [float(x) for x in accel],
        "torque": [float(x) for x in tau],
    }


def log_envelope(log: JointLog) -> dict[str, list[float]]:
    """:func:`envelope` of a log, smoothed over the filtered channel's window."""
    return envelope(
        log.position, log.torque, log.grid, log.sample_time, filter_length(log.log_step)
    )


def merge(envelopes: list[dict[str, list[float]]]) -> dict[str, list[float]]:
    """The envelope of several logs: the largest of each quantity per joint."""
    have = [e for e in envelopes if e]
    if not have:
        return {}
    return {
        name: [float(x) for x in np.max([e[name] for e in have], axis=0)] for name, _ in QUANTITIES
    }


def outside(
    log_envelope: dict[str, list[float]],
    calibrated: dict[str, Any],
    joints: tuple[str, ...] | list[str],
) -> list[str]:
    """One warning per joint of a log beyond the calibrated envelope (by more than
    :data:`TOLERANCE`), naming what and by how much; [] when inside or nothing recorded."""
    out = []
    for i, joint in enumerate(joints):
        beyond = []
        for name, unit in QUANTITIES:
            cal = calibrated.get(name)
            if not cal or i >= len(cal):
                continue
            got, had = float(log_envelope[name][i]), float(cal[i])
            if got > (1 + TOLERANCE) * had and got > 0:
                beyond.append(f"{name} {got:.3g} {unit} (calibrated up to {had:.3g})")
        if beyond:
            out.append(
                f"{joint} leaves the calibrated envelope: {', '.join(beyond)}; the thresholds "
                "may not hold there, and an alarm may be the motion rather than a fault"
            )
    return out
