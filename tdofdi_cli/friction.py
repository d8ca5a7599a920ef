"""Joint friction: viscous plus Coulomb with a smooth sign, one definition for the nominal model
(n̂ with ``--friction urdf``) and the simulator's true plant.

    τ_f(v) = B v + F_c tanh(v / v_ε)

B (N m s/rad) and F_c (N m) per joint are the URDF's ``<dynamics damping friction>``
(Pinocchio's ``model.damping`` and ``model.friction``). The Coulomb term's sign is smoothed by
tanh over v_ε = :data:`FRICTION_VELOCITY` so that the plant's vector field is Lipschitz at
zero velocity (a fixed-step integrator stays accurate there) and the model's n̂ is a smooth
function of the measured velocity (a velocity quantum of noise at rest moves it by at most
F_c Δv / v_ε, not 2 F_c).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

# v_ε, rad/s: the velocity over which the Coulomb term changes sign.
FRICTION_VELOCITY = 0.01


def smooth_sign(v: np.ndarray, velocity: float | np.ndarray = FRICTION_VELOCITY) -> np.ndarray:
    """tanh(v / v_ε): the sign of v, smoothed over ``velocity`` rad/s."""
    return np.tanh(np.asarray(v, dtype=float) / velocity)


def joint_friction(
    v: np.ndarray,
    viscous: np.ndarray,
    coulomb: np.ndarray,
    velocity: float | np.ndarray = FRICTION_VELOCITY,
) -> np.ndarray:
    """τ_f(v) = B v + F_c tanh(v / v_ε), N m; ``v`` (n,) or (N, n), coefficients (and v_ε,
    one or one per joint) (n,)."""
    v = np.asarray(v, dtype=float)
    return viscous * v + coulomb * smooth_sign(v, velocity)


# -- identification from fault-free logs (``--friction fit``) ------------------------------------
# Candidate v_ε (rad/s) of the fitted law: the plant's smoothing, and wider ones for logs whose
# velocity quantum (encoder step / log step) makes tanh(v / 0.01) flicker at rest.
FIT_VELOCITIES = (0.01, 0.02, 0.05, 0.1)
# A joint's Coulomb term is identified only where it moved both ways: at least this many
# samples faster than FIT_MOVING rad/s in each direction (else the sign term is a constant,
# which the time-delayed estimate (21) absorbs anyway, and cannot be told from an offset).
FIT_MIN_SAMPLES = 20
FIT_MOVING = 0.05
# Samples the first fit leaves further off than this many robust (MAD) standard deviations
# are left out of the second (a fault or a glitch in a calibration log).
FIT_OUTLIER = 6.0


@dataclass(frozen=True)
class FrictionFit:
    """Joint friction identified from fault-free logs, per joint (log order): viscous B
    (N m s/rad), Coulomb F_c (N m), the smoothing v_ε (rad/s) of τ_f = B v + F_c tanh(v/v_ε);
    ``identified``: whether the logs allowed the fit (else no friction on that joint);
    ``rms_before``/``rms_after``: RMS of the demeaned torque prediction error e over the
    calibration logs without friction in n̂ and with the fitted friction (N m)."""

    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]
    velocity: tuple[float, ...]
    identified: tuple[bool, ...]
    rms_before: tuple[float, ...] = ()
    rms_after: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, list[float] | list[bool]]:
        return {
            "viscous": list(self.viscous),
            "coulomb": list(self.coulomb),
            "velocity": list(self.velocity),
            "identified": list(self.identified),
            "rms_before": list(self.rms_before),
            "rms_after": list(self.rms_after),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FrictionFit:
        n = len(data["viscous"])
        return cls(
            viscous=tuple(float(x) for x in data["viscous"]),
            coulomb=tuple(float(x) for x in data["coulomb"]),
            velocity=tuple(float(x) for x in data.get("velocity", [FRICTION_VELOCITY] * n)),
            identified=tuple(bool(x) for x in data.get("identified", [True] * n)),
            rms_before=tuple(float(x) for x in data.get("rms_before", [])),
            rms_after=tuple(float(x) for x in data.get("rms_after", [])),
        )

    def coefficients(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(B, F_c, v_ε), (n,) each."""
        return (
            np.asarray(self.viscous, dtype=float),
            np.asarray(self.coulomb, dtype=float),
            np.asarray(self.velocity, dtype=float),
        )


def _nonnegative_lstsq(G: np.ndarray, b: np.ndarray, yy: float) -> tuple[np.ndarray, float]:
    """min ||X c - y||² over c >= 0 for two columns, from G = XᵀX, b = Xᵀy and yy = yᵀy:
    the unconstrained solution if it is non-negative, else the best of the one-column fits
    clipped at zero. (c, squared error)."""
    best: tuple[np.ndarray, float] | None = None

    def sse(c: np.ndarray) -> float:
        return yy - 2.0 * float(c @ b) + float(c @ G @ c)

    try:
        c = np.linalg.solve(G, b)
        if np.all(c >= 0):
            return c, sse(c)
    except np.linalg.LinAlgError:
        pass
    for i in range(2):
        c = np.zeros(2)
        if G[i, i] > 0:
            c[i] = max(0.0, b[i] / G[i, i])
        s = sse(c)
        if best is None or s < best[1]:
            best = (c, s)
    assert best is not None
    return best


def _best_fit(
    vs: list[np.ndarray], ys: list[np.ndarray], constant: bool = True
) -> tuple[float, np.ndarray]:
    """(v_ε, [B, F_c]) of the least squared error over :data:`FIT_VELOCITIES`, a constant per
    log left free when ``constant`` (each log's columns and y less their means)."""

    def centred(x: np.ndarray) -> np.ndarray:
        return x - x.mean() if constant else x

    y = np.concatenate([centred(x) for x in ys])
    v = np.concatenate([centred(x) for x in vs])
    vv, vy, yy = float(v @ v), float(v @ y), float(y @ y)
    best: tuple[float, np.ndarray, float] | None = None
    for ve in FIT_VELOCITIES:
        s = np.concatenate([centred(smooth_sign(x, ve)) for x in vs])
        vs_ = float(v @ s)
        G = np.array([[vv, vs_], [vs_, float(s @ s)]])
        c, err = _nonnegative_lstsq(G, np.array([vy, float(s @ y)]), yy)
        if best is None or err < best[2]:
            best = (ve, c, err)
    assert best is not None
    return best[0], best[1]


def _demeaned_rms(parts: list[np.ndarray]) -> float:
    """RMS of the parts, each less its own mean."""
    return float(np.sqrt(np.mean(np.concatenate([x - x.mean() for x in parts]) ** 2)))


def identify_friction(
    velocities: list[np.ndarray],
    errors: list[np.ndarray],
    viscous: np.ndarray,
    coulomb: np.ndarray,
    constant: bool = True,
) -> FrictionFit:
    """B, F_c and v_ε per joint by least squares, B, F_c >= 0 (:class:`FrictionFit`).

    ``velocities``: per log, (N, n), the velocity n̂ is evaluated at for each row's torque
    prediction error (v(k-1) in eq. 21); ``errors``: per log, (N, n), that prediction error
    e = T⁻¹ M̂ η̂_d,v with no friction in n̂, N m. Friction in n̂ adds τ̂_f(v) to e, so the fit
    minimises Σ (e + B v + F_c tanh(v/v_ε) - c_log)² with a constant c_log per log (the
    time-delayed estimate removes any constant: only the changes of e matter), v_ε from
    :data:`FIT_VELOCITIES` (the least squared error). A joint that did not move both ways
    (:data:`FIT_MIN_SAMPLES` samples beyond :data:`FIT_MOVING` rad/s each way) keeps
    ``viscous`` and ``coulomb`` (``--friction fit`` gives zeros) and v_ε =
    :data:`FRICTION_VELOCITY`. Without ``constant`` (a residual that keeps e's level: the
    momentum observer's) no constant is left free, and a joint that moved one way and
    rested (as many samples under a tenth of :data:`FIT_MOVING`) shows its friction too."""
    n = len(viscous)
    B = np.asarray(viscous, dtype=float).copy()
    Fc = np.asarray(coulomb, dtype=float).copy()
    eps = np.full(n, FRICTION_VELOCITY)
    ok = np.zeros(n, dtype=bool)
    before, after = np.zeros(n), np.zeros(n)
    for j in range(n):
        vs, ys = [], []
        for v, e in zip(velocities, errors):
            rows = np.isfinite(v[:, j]) & np.isfinite(e[:, j])
            if rows.sum() >= 2:
                vs.append(v[rows, j])
                ys.append(-e[rows, j])
        if not vs:
            continue
        before[j] = _demeaned_rms(ys)
        vall = np.concatenate(vs)
        ways = sorted([(vall > FIT_MOVING).sum(), (vall < -FIT_MOVING).sum()])
        if not constant:  # rest tells the level friction adds to: one way is enough
            ways[0] = min(ways[1], (np.abs(vall) < 0.1 * FIT_MOVING).sum())
        moved = ways[0]
        if moved < FIT_MIN_SAMPLES:
            after[j] = _demeaned_rms([y - joint_friction(v, B[j], Fc[j]) for v, y in zip(vs, ys)])
            continue
        best = _best_fit(vs, ys, constant)
        # Robust to a fault or a glitch in a calibration log (a sensor fault's impulse is
        # 100 times the healthy e): refit without the samples the first fit leaves more
        # than FIT_OUTLIER robust standard deviations off.
        r = np.concatenate(
            [y - joint_friction(v, best[1][0], best[1][1], best[0]) for v, y in zip(vs, ys)]
        )
        r = r - np.median(r)
        sigma = 1.4826 * float(np.median(np.abs(r)))
        if sigma > 0:
            keep = np.split(np.abs(r) <= FIT_OUTLIER * sigma, np.cumsum([len(v) for v in vs])[:-1])
            vs = [v[k] for v, k in zip(vs, keep) if k.sum() >= 2]
            ys = [y[k] for y, k in zip(ys, keep) if k.sum() >= 2]
            best = _best_fit(vs, ys, constant)
        eps[j], (B[j], Fc[j]) = best[0], best[1]
        ok[j] = True
        after[j] = _demeaned_rms(
            [y - joint_friction(v, B[j], Fc[j], eps[j]) for v, y in zip(vs, ys)]
        )
    return FrictionFit(
        viscous=tuple(float(x) for x in B),
        coulomb=tuple(float(x) for x in Fc),
        velocity=tuple(float(x) for x in eps),
        identified=tuple(bool(x) for x in ok),
        rms_before=tuple(float(x) for x in before),
        rms_after=tuple(float(x) for x in after),
    )
