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
from tdofdi_cli.logs.pieces import breaks, count, diffs, median
from tdofdi_cli.logs.types import JointLog

# A log may exceed the calibrated envelope by this fraction before detect warns.
TOLERANCE = 0.1
QUANTITIES = (("speed", "rad/s"), ("acceleration", "rad/s^2"), ("torque", "N m"))


def _runs(grid: np.ndarray) -> list[tuple[int, int]]:
    """[a, b) index ranges without a gap: steps up to 1.5 times the typical one (a log
    sub-sampled from the controller's grid steps by several periods)."""
    steps = diffs(grid)
    n = count(steps)
    typical = median(steps, n) if n else 1.0
    cut = breaks(grid, lambda d: (d <= 1.5 * typical) & (d > 0))
    edges = np.concatenate([[0], cut, [len(grid)]])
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

    Piece by piece (:class:`Envelope`): the temporaries stay bounded for any length of log,
    and the numbers are those of the rows, however the log is held (:mod:`tdofdi_cli.blocks`
    computes the same pieces block by block)."""
    env = Envelope(grid, sample_time, window, position.shape[1])
    for p in range(0, len(grid), ANCHOR):
        env.piece(p, position, torque, 0)
    return env.result()


class Envelope:
    """The envelope of a log gathered piece by piece: pieces of :data:`channels.ANCHOR` rows
    of the log, each read with the 2m + 1 rows before it (the speeds of a piece are means
    over windows that end in it)."""

    def __init__(self, grid: np.ndarray, sample_time: float, window: int, n: int) -> None:
        self.grid, self.sample_time = np.asarray(grid), sample_time
        self.m = max(1, int(window))
        self.runs = [(a, b) for a, b in _runs(self.grid) if b - a >= 2 * self.m + 1]
        self.starts = np.array([a for a, _ in self.runs], dtype=np.int64)
        self.dt: dict[int, float] = {}
        self.speed, self.accel, self.tau = np.zeros(n), np.zeros(n), np.zeros(n)

    def piece(self, p: int, position: np.ndarray, torque: np.ndarray, row0: int) -> None:
        """Rows [p, p + ANCHOR) of the log (p a multiple of ANCHOR), from ``position`` and
        ``torque`` holding the log's rows from ``row0`` on (at least from p - 2m - 1)."""
        m, grid, T = self.m, self.grid, self.sample_time
        end = min(len(grid), p + ANCHOR)
        first = max(0, int(np.searchsorted(self.starts, p, side="right")) - 1)
        for a, b in self.runs[first:]:
            if a >= end:
                break
            if b <= p:
                continue
            if a not in self.dt:  # a window: m typical steps of the run
                self.dt[a] = median(diffs(grid[a:b])) * T
            dt = self.dt[a]
            lo, hi = max(a, p - 2 * m - 1), min(b, end)
            if hi - lo < 2 * m + 1:
                continue
            q = position[lo - row0 : hi - row0]
            steps = np.diff(grid[lo:hi]).astype(float)[:, None] * T
            v = np.diff(q, axis=0) / steps  # rows lo+1 .. hi-1
            vm = _window_mean(v, m)  # windows ending at rows lo+m .. hi-1
            acc = (vm[m:] - vm[:-m]) / (m * dt)  # ending at rows lo+2m .. hi-1
            # only the windows ending in this piece (a run's first piece: all of them)
            own = max(p, a) - lo
            vm_own = vm[max(0, own - m) :] if lo > a else vm
            acc_own = acc[max(0, own - 2 * m) :] if lo > a else acc
            if len(vm_own):
                self.speed = np.maximum(self.speed, np.abs(vm_own).max(axis=0))
            if len(acc_own):
                self.accel = np.maximum(self.accel, np.abs(acc_own).max(axis=0))
        part = torque[p - row0 : end - row0]
        ok = np.isfinite(part).all(axis=1)
        if ok.any():
            self.tau = np.maximum(self.tau, np.abs(part[ok]).max(axis=0))

    def result(self) -> dict[str, list[float]]:
        return {
            "speed": [float(x) for x in self.speed],
            "acceleration": [float(x) for x in self.accel],
            "torque": [float(x) for x in self.tau],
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
