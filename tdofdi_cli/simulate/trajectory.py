"""The reference trajectory: one fifth-order polynomial per joint (the paper's experiment).

q_d(t) = q0 + Δq p(s), s = t / t_f clipped to [0, 1], p(s) = 10 s³ − 15 s⁴ + 6 s⁵, the quintic
with zero velocity and acceleration at both ends (METHOD.md, "The paper's experiment").
Before t = 0 and after t_f the reference holds still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The paper's experiment (METHOD.md): q0, Δq (rad) and the motion time t_f (s) for its 6-DOF arm.
PAPER_Q0 = (math.pi / 2, -2 * math.pi / 3, math.pi / 6, -math.pi / 2, math.pi / 2, 0.0)
PAPER_DQ = (math.pi / 4, math.pi / 4, -math.pi / 4, 0.0, -math.pi / 2, math.pi / 2)
PAPER_DURATION = 5.0


@dataclass(frozen=True)
class QuinticTrajectory:
    """From ``q0`` by ``dq`` (rad, or m for prismatic joints, one per joint) in ``duration`` s;
    with ``back_after`` (s), back to ``q0`` along the same quintic from that time on (a cycle
    of a production program: every joint moves both ways)."""

    q0: np.ndarray
    dq: np.ndarray
    duration: float
    back_after: float | None = None

    def __post_init__(self) -> None:
        if not self.duration > 0:
            raise ValueError(f"trajectory duration must be positive, not {self.duration!r}")
        if np.shape(self.q0) != np.shape(self.dq) or np.ndim(self.q0) != 1:
            raise ValueError("q0 and dq must be vectors of the same length")

    def evaluate(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d, q̇_d, q̈_d at times ``t`` (s): arrays (N, n) for a vector of N times, else (n,)."""
        q, v, a = self._quintic(t)
        if self.back_after is None:
            return q, v, a
        qb, vb, ab = self._quintic(np.asarray(t, dtype=float) - self.back_after)
        q0 = np.asarray(self.q0, dtype=float)
        return q - (qb - q0), v - vb, a - ab

    def _quintic(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tf = self.duration
        t_arr = np.asarray(t, dtype=float)
        s = np.clip(t_arr / tf, 0.0, 1.0)[..., None]
        inside = ((t_arr > 0.0) & (t_arr < tf))[..., None]
        p = s**3 * (10.0 + s * (-15.0 + 6.0 * s))
        dp = np.where(inside, s**2 * (30.0 + s * (-60.0 + 30.0 * s)) / tf, 0.0)
        ddp = np.where(inside, s * (60.0 + s * (-180.0 + 120.0 * s)) / tf**2, 0.0)
        q0 = np.asarray(self.q0, dtype=float)
        dq = np.asarray(self.dq, dtype=float)
        return q0 + dq * p, dq * dp, dq * ddp
