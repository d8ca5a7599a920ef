"""A log's condition figures per joint: what a history of logs trends (``detect --history``).

Wear of a gearbox or a reducer shows first as rising joint friction and a rising torque
prediction error, weeks before a residual crosses its bound. Detection computes both on every
log and throws them away; :class:`ConditionMeter` keeps, as the rows pass (the whole log at
once, or block after block: the same figures, with memory bounded by the block), per joint:

- the RMS and the 95th and 99th percentiles of the torque prediction error e (N m) over the
  rows where the joint moves (|v| > :data:`friction.FIT_MOVING`): e(k) = n̂ + M̂ v̇ − u, the
  nominal model's torque less the commanded one (eq. 21's T⁻¹ M̂ η̂_d,v for the time-delayed
  observer, the momentum balance for the momentum observer);
- the friction of this log, Coulomb F_c and viscous B: e regressed on tanh(v / v_ε), v and a
  constant over the moving rows, where the joint moved both ways. A joint whose real friction
  exceeds the model's by ΔF_c and ΔB has e = −ΔF_c tanh(v / v_ε) − ΔB v + ..., so the log's
  friction is the model's (``--friction``: fit, urdf or none) less the coefficients;
- the distance it travelled (rad) and the time it moved (s).

v is the backward difference of the positions over the stamps, as the observer's (eq. 12).
The percentiles come from a histogram of |e| on log-spaced bins (:data:`BINS` per decade),
exact to a bin's width (1.2 %). The content digest (SHA-256 of the time, position and torque
values) names the log whatever its file: the same log twice is one entry of a history.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tdofdi_cli.events import significant
from tdofdi_cli.friction import FIT_MIN_SAMPLES, FIT_MOVING, FRICTION_VELOCITY, smooth_sign
from tdofdi_cli.model import Friction, NominalModel

# The histogram of |e|: log-spaced bins from LOW to HIGH N m (below LOW: the first bin).
BINS = 200  # per decade
LOW, HIGH = 1e-6, 1e6
_EDGES = np.logspace(math.log10(LOW), math.log10(HIGH), int(BINS * math.log10(HIGH / LOW)) + 1)


@dataclass(frozen=True)
class JointCondition:
    """One joint's figures on one log; None where the log cannot give one (a joint that never
    moved has no error figures; one that did not move both ways no friction)."""

    joint: str
    error_rms: float | None
    error_p95: float | None
    error_p99: float | None
    friction_coulomb: float | None
    friction_viscous: float | None
    travel: float
    moving_seconds: float


@dataclass(frozen=True)
class LogCondition:
    """A log's condition figures, per joint in log order, and its content digest."""

    digest: str
    model: str
    observer: str
    joints: tuple[JointCondition, ...]

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "joints": [asdict(j) for j in self.joints]}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LogCondition:
        joints = tuple(JointCondition(**j) for j in data["joints"])
        return cls(str(data["digest"]), str(data["model"]), str(data["observer"]), joints)


# Significant digits of the figures (a figure's run-to-run spread is a percent or more).
DIGITS = 6


def _finite(x: float) -> float | None:
    return significant(float(x), DIGITS) if math.isfinite(x) else None


class ConditionMeter:
    """Accumulates a log's condition figures over its rows, in order (:meth:`add`)."""

    def __init__(self, model: NominalModel, observer: str, friction: Friction) -> None:
        n = model.n
        self.joints = model.joints
        self.model, self.observer = model.name, observer
        law = model.friction_law(friction)
        viscous, coulomb, eps = (
            (np.zeros(n), np.zeros(n), FRICTION_VELOCITY) if law is None else law
        )
        self.viscous, self.coulomb, self.eps = viscous, coulomb, np.full(n, eps)
        self.xtx = np.zeros((n, 3, 3))
        self.xty = np.zeros((n, 3))
        self.square = np.zeros(n)
        self.moving = np.zeros(n, dtype=np.int64)
        self.both = np.zeros((n, 2), dtype=np.int64)  # moving rows with v > 0, v < 0
        self.travel = np.zeros(n)
        self.seconds = np.zeros(n)
        self.histogram = np.zeros((n, len(_EDGES) + 1), dtype=np.int64)
        self._last: tuple[float, np.ndarray] | None = None  # the row before the next piece
        self._hash = [hashlib.sha256() for _ in range(3)]

    def add(
        self, time: np.ndarray, position: np.ndarray, torque: np.ndarray, error: np.ndarray
    ) -> None:
        """The next rows of the log: their stamps (s), positions, torques and the torque
        prediction error e (N, n), NaN where there is none."""
        for h, a in zip(self._hash, (time, position, torque)):
            h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
        if len(time) == 0:
            return
        t = np.asarray(time, dtype=float)
        q = np.asarray(position, dtype=float)
        if self._last is None:
            t_prev = np.concatenate([[np.nan], t[:-1]])
            q_prev = np.vstack([np.full((1, q.shape[1]), np.nan), q[:-1]])
        else:
            t_prev = np.concatenate([[self._last[0]], t[:-1]])
            q_prev = np.vstack([self._last[1][None, :], q[:-1]])
        self._last = (float(t[-1]), q[-1].copy())
        dt = t - t_prev
        dq = q - q_prev
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.where((dt > 0)[:, None], dq / dt[:, None], np.nan)
        e = np.asarray(error, dtype=float)
        for j in range(q.shape[1]):
            vj, ej = v[:, j], e[:, j]
            move = np.isfinite(vj) & np.isfinite(ej) & (np.abs(vj) > FIT_MOVING)
            if not move.any():
                continue
            vm, em = vj[move], ej[move]
            self.moving[j] += vm.size
            self.both[j] += (int((vm > 0).sum()), int((vm < 0).sum()))
            self.travel[j] += float(np.abs(dq[move, j]).sum())
            self.seconds[j] += float(dt[move].sum())
            self.square[j] += float(em @ em)
            X = np.column_stack([smooth_sign(vm, self.eps[j]), vm, np.ones_like(vm)])
            self.xtx[j] += X.T @ X
            self.xty[j] += X.T @ em
            self.histogram[j] += np.bincount(
                np.searchsorted(_EDGES, np.abs(em)), minlength=len(_EDGES) + 1
            )

    def result(self) -> LogCondition:
        """The figures of the rows added."""
        digest = hashlib.sha256(b"".join(h.digest() for h in self._hash)).hexdigest()
        out = []
        for j, name in enumerate(self.joints):
            count = int(self.moving[j])
            rms = p95 = p99 = coulomb = viscous = None
            if count:
                rms = _finite(math.sqrt(self.square[j] / count))
                p95, p99 = (self._percentile(j, p) for p in (0.95, 0.99))
            if min(self.both[j]) >= FIT_MIN_SAMPLES:
                try:
                    coef = np.linalg.solve(self.xtx[j], self.xty[j])
                except np.linalg.LinAlgError:
                    coef = np.full(3, np.nan)
                coulomb = _finite(float(self.coulomb[j] - coef[0]))
                viscous = _finite(float(self.viscous[j] - coef[1]))
            out.append(
                JointCondition(
                    joint=name,
                    error_rms=rms,
                    error_p95=p95,
                    error_p99=p99,
                    friction_coulomb=coulomb,
                    friction_viscous=viscous,
                    travel=significant(float(self.travel[j]), DIGITS),
                    moving_seconds=significant(float(self.seconds[j]), DIGITS),
                )
            )
        return LogCondition(digest, self.model, self.observer, tuple(out))

    def _percentile(self, j: int, p: float) -> float:
        """The ``p`` quantile of |e| over joint ``j``'s moving rows: the geometric middle of
        its histogram bin."""
        counts = np.cumsum(self.histogram[j])
        b = int(np.searchsorted(counts, p * counts[-1]))
        if b == 0:
            return LOW
        if b >= len(_EDGES):
            return HIGH
        return significant(float(math.sqrt(_EDGES[b - 1] * _EDGES[b])), DIGITS)
