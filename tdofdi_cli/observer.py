"""The time-delayed diagnostic observer and its decoupled residual, eqs. (12)-(32).

Notation (the paper's): z(k) = [q(k); v(k)] is the measured state, v by backward difference
(eq. 12) or logged; u(k) the commanded torque, held over [kT, (k+1)T]. The nominal
discrete-time model (eqs. 9-11, 13) is

    f(z, u) = A_d z + h_d(z) + B_d(z) u = [q + T v;  v + T M̂(q)⁻¹ (u - n̂(q, v))],

with n̂ the terms selected by ``dynamics`` (plus the URDF's joint friction τ_f(v) with
``friction="urdf"``, :meth:`NominalModel.friction`) and M̂ the inertia selected by ``inertia``
(the same M̂ in h_d, B_d and B_d*).

Two implementations:

- :func:`reference_residuals` follows eq. (19) literally, sample by sample: h_d and B_d at
  the observer state x̂, the time-delayed estimate (21), the gain matrix (20), the residual (31).
- :func:`batch_residuals` evaluates h_d and B_d at the measured state z instead (METHOD.md,
  "measured-state evaluation"). Then the error equation (24) holds exactly,
  ε(k+1) = F ε(k) + Δη_d(k), so r(k) = B_d*(z(k-1)) [ε(k) - F ε(k-1)] = B_d*(z(k-1)) Δη_d(k-1)
  for any gains and any initial x̂; without delay compensation r(k) = B_d*(z(k-1)) η_d(k-1).
  Every term is a difference of measured quantities, computed for the whole log at once.

The two differ only by h_d(z) - h_d(x̂) + (B_d(z) - B_d(x̂)) u, second order in the
observation error; ``tests/test_observer.py`` bounds the difference.

Variable step (a sub-sampled logger, :attr:`JointLog.max_step` > 1). When consecutive samples
are an irregular number of controller periods apart (a 500 Hz controller logged every 5 or 6
periods), every sample k carries its own step T_k = t_k - t_(k-1) (a whole number of
controller periods, from the grid) and both implementations use it:

- eq. (12): v(k) = (q(k) - q(k-1)) / T_k, the backward difference over the actual interval;
- eqs. (9)-(11), (20), (32): the prediction from k-1 to k uses A_d, h_d = T_k h, B_d = T_k B,
  the gain K_o with T_k, and B_d* = blockdiag(I, M̂/T_k);
- eq. (21): the delayed estimate compensates the next step, so it is scaled to it:
  η̂_d(k) = (T_(k+1)/T_k) [z(k) - f(z(k-1), u(k-1))], since η_d = T η + ρ (eq. 10) with η the
  slowly varying continuous-time uncertainty. Then r(k) = B_d* [η(k) - (T_k/T_(k-1)) η(k-1)]:
  a constant model error cancels whatever the step pattern, and on a constant step the
  ratio is exactly 1 and everything is the fixed-step formula.

Held torque: the log holds one command per logged sample, the command of the controller
period the sample was logged in; the commands of the periods in between are not in the
log. The observer assumes u(k-1) held over the whole interval [t_(k-1), t_k) (zero-order
hold at the logging rate). What it costs: the torque actually applied over the interval
is the controller's commands of its T_k / T periods, so the torque residual carries their
mean minus u(k-1), about (T_k/2) du/dt on a smooth move, and after the delayed difference
the change of that term from one interval to the next (small while the command is smooth;
a controller reacting hard, e.g. to a fault, shows up larger than on a fixed-rate log).
The backward difference over unequal intervals adds a discretisation error of about
(T_(k-1) - T_k)/2 times the acceleration to the velocity step. Both are in the residuals of
the fault-free calibration logs, so the thresholds cover them for logs with the same pattern.
True data loss (a fixed-rate log missing samples, or a step beyond the logger's pattern)
restarts the observer as before; :func:`tdofdi_cli.logs.defects.logging_pattern` tells the
two apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from tdofdi_cli.errors import BadLog, BadOptions
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.model import Dynamics, Friction, Inertia, NominalModel
from tdofdi_cli.settings import check, default

Velocity = Literal["difference", "logged"]
Method = Literal["batch", "reference"]


@dataclass(frozen=True)
class ObserverConfig:
    """Observer settings; ``k1``/``k2`` hold one gain or one per joint, 0 < k < 2;
    ``friction``: "urdf" adds the URDF's joint friction to n̂, "fit" the friction
    calibration identified (the model's :attr:`NominalModel.friction_fit`; none before
    calibration), "none" (the paper's) leaves it to δ. Defaults and checks are the settings
    table's (``tdofdi_cli.settings``)."""

    dynamics: Dynamics = default("dynamics")
    inertia: Inertia = default("inertia")
    k1: tuple[float, ...] = default("k1")
    k2: tuple[float, ...] = default("k2")
    delay_compensation: bool = default("delay_compensation")
    velocity: Velocity = default("velocity")
    friction: Friction = default("friction")

    observer = "td"  # the method; tdofdi_cli.momentum.MomentumConfig is the other
    lag = 0.0  # s after a change that the residual may still cross (Residuals.lag)

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check(f.name, getattr(self, f.name)))

    def gains(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """K1 and K2 diagonals, (n,) each."""
        out: list[np.ndarray] = []
        for name, gains in (("k1", self.k1), ("k2", self.k2)):
            if len(gains) == 1:
                out.append(np.full(n, gains[0]))
            elif len(gains) == n:
                out.append(np.asarray(gains, dtype=float))
            else:
                raise BadOptions(
                    f"--{name} has {len(gains)} values; give one, or one per joint ({n})"
                )
        return out[0], out[1]

    @property
    def warmup(self) -> int:
        """Samples at the start of each segment without a residual.

        The backward difference needs q(k-1), the prediction error z(k-1), and the delayed
        estimate (21) the prediction error one sample earlier.
        """
        return (1 if self.velocity == "difference" else 0) + (2 if self.delay_compensation else 1)

    def describe(self) -> dict[str, Any]:
        return {
            "dynamics": self.dynamics,
            "inertia": self.inertia,
            "k1": list(self.k1),
            "k2": list(self.k2),
            "delay_compensation": self.delay_compensation,
            "velocity": self.velocity,
            "friction": self.friction,
        }


@dataclass
class Residuals:
    """The residual vector (31) at every sample of a log.

    ``values`` is (N, 2n): columns 0..n-1 are the position residuals (rad), n..2n-1 the torque
    residuals (N m), NaN where a sample has none (warm-up, gaps). ``time`` is seconds after
    ``start_time``.
    """

    joints: tuple[str, ...]
    time: np.ndarray
    start_time: float
    sample_time: float
    values: np.ndarray
    grid: np.ndarray
    warnings: list[str] = field(default_factory=list)
    # T⁻¹ M̂(q(k-1)) η̂_d,v(k), N m (N, n): the torque prediction error, i.e. the torque part of
    # the residual without delay compensation; set by tdofdi_cli.pipeline for detection.
    prediction: np.ndarray | None = None
    # Whether the residual has the delayed estimate (21); the filtered channel follows it.
    delay_compensation: bool = True
    # The method that made them: "td" (this module) or "momentum" (tdofdi_cli.momentum).
    observer: str = "td"
    # The log's typical interval between samples (JointLog.log_step), s; None: sample_time.
    log_step: float | None = None
    # The log row of the first row here: 0 for a whole log, s - history for a block of rows
    # [s, e) of a longer one (tdofdi_cli.blocks); the window statistics' anchors count from it.
    row0: int = 0
    # Whether the log's samples sit on a controller grid (JointLog.on_grid): a window channel
    # that reads steps of a few samples (the momentum observer's filtered one) needs it.
    on_grid: bool = True
    # How long after a change of the unmodelled torque the residual may still be crossing
    # its bound, s (the momentum observer's 3/K_O; none for the time-delayed observer).
    lag: float = 0.0
    # (N, n) bool: where each joint is held still (tdofdi_cli.channels.held), for the held
    # channel; None: nowhere.
    held: np.ndarray | None = None

    @property
    def step(self) -> float:
        """The typical interval between samples, s (see :attr:`JointLog.log_step`)."""
        return self.sample_time if self.log_step is None else self.log_step

    @property
    def names(self) -> list[str]:
        return [f"r_pos.{j}" for j in self.joints] + [f"r_tau.{j}" for j in self.joints]

    @property
    def position(self) -> np.ndarray:
        return self.values[:, : len(self.joints)]

    @property
    def torque(self) -> np.ndarray:
        return self.values[:, len(self.joints) :]

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.values).all(axis=1)


def measured_velocity(q: np.ndarray, T: float | np.ndarray) -> np.ndarray:
    """Eq. (12): x_2n(k) = (x_1(k) - x_1(k-1)) / T; row 0 is NaN. ``T`` may be the (L,)
    steps of a variable-step segment (T[k] = t_k - t_(k-1); T[0] unused)."""
    v = np.empty_like(q)
    v[0] = np.nan
    if np.ndim(T) == 0:
        v[1:] = np.diff(q, axis=0) / T
    else:
        v[1:] = np.diff(q, axis=0) / np.asarray(T)[1:, None]
    return v


def _segment_state(
    log: JointLog, a: int, b: int, config: ObserverConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = log.position[a:b]
    u = log.torque[a:b]
    if config.velocity == "logged":
        if log.velocity is None:
            raise BadLog(f"{log.path}: --velocity logged, but the log has no velocities")
        v = log.velocity[a:b]
    else:
        v = measured_velocity(q, log.sample_time)
    return q, v, u


# Output rows per window of the batch path: every temporary of a window stays in cache, and
# windows of the composite-rigid-body path run side by side on the model's threads.
_WINDOW = 8192


def batch_segment(
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    T: float,
    model: NominalModel,
    config: ObserverConfig,
) -> np.ndarray:
    """Residuals (31) of one segment with measured-state evaluation; (L, 2n), NaN in warm-up.

    Prediction error, the delayed estimate (21) read at k: η̂(k) = z(k) - f(z(k-1), u(k-1)).
    Residual: r(k) = B_d*(z(k-1)) [η̂(k) - η̂(k-1)] (with delay compensation) or
    B_d*(z(k-1)) η̂(k) (without), B_d* = blockdiag(I, M̂/T), eq. (32).
    """
    out = np.empty((q.shape[0], 2 * q.shape[1]))
    _batch_into(out, q, v, u, T, model, config)
    return out


def _batch_into(
    out: np.ndarray,
    q: np.ndarray,
    v: np.ndarray | None,
    u: np.ndarray,
    T: float,
    model: NominalModel,
    config: ObserverConfig,
    pred: np.ndarray | None = None,
) -> None:
    """:func:`batch_segment` written into ``out`` (L, 2n), window by window; ``v`` None means
    backward-difference velocities (eq. 12), computed per window. With delay compensation,
    ``pred`` (L, n) receives the torque prediction error T⁻¹ M̂(q(k-1)) η̂_d,v(k) of the same
    pass (the torque residual without delay compensation), NaN where it is undefined.

    r(k) depends on samples k - warmup .. k only, so a window of output rows [s, e) is
    computed from input rows [s - warmup, e): the same operations on the same numbers as one
    pass over the segment.
    """
    L = q.shape[0]
    first = config.warmup
    out[: min(first, L)] = np.nan
    if pred is not None:
        pred[: min(first - 1, L)] = np.nan
    if L <= first:
        if pred is not None and L == first:  # the prediction error has one sample more
            plain = _batch_into_plain(q, v, u, T, model, config)
            pred[first - 1 :] = plain[first - 1 :, q.shape[1] :]
        return
    starts = range(first, L, _WINDOW)

    def window(s: int) -> None:
        e = min(L, s + _WINDOW)
        rows = slice(s - first, e)
        vw = measured_velocity(q[rows], T) if v is None else v[rows]
        # the first window also gives the prediction error at first - 1
        pw = None if pred is None else pred[s - 1 : e] if s == first else pred[s:e]
        _window_residuals(q[rows], vw, u[rows], T, model, config, out[s:e], pw)

    # Only the numpy path runs windows in threads: Pinocchio's parallel calls share one pool.
    numpy_only = (
        config.inertia == "diagonal" and config.dynamics != "full" and model.composite is not None
    )
    if numpy_only and model.threads > 1 and len(starts) > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(model.threads) as ex:
            list(ex.map(window, starts))
    else:
        for s in starts:
            window(s)


def _window_residuals(
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    T: float,
    model: NominalModel,
    config: ObserverConfig,
    out: np.ndarray,
    pred: np.ndarray | None = None,
) -> None:
    """Residuals of rows warmup .. L-1 of a window (L, n), into ``out`` (L - warmup, 2n);
    with delay compensation, the prediction error of rows warmup - 1 .. L-1 (``pred`` of
    L - warmup + 1 rows) or warmup .. L-1 into ``pred``."""
    L, n = q.shape
    z0 = 1 if config.velocity == "difference" else 0  # first sample with a state z
    # Terms at z(j) for j = z0 .. L-2 (the states predictions start from).
    qz, uz = q[z0 : L - 1], u[z0 : L - 1]
    vz = np.where(np.isfinite(v[z0 : L - 1]), v[z0 : L - 1], 0.0)
    if config.inertia == "diagonal":
        terms = model.batch_terms(qz, vz, config.dynamics, config.inertia, config.friction)
        M = terms.inertia
        acc = uz - terms.bias
        acc /= M
    else:
        # Full M̂: M̂⁻¹ (u - n̂) is Pinocchio's aba, and M̂ x one rnea pass without gravity;
        # M̂ itself is never formed.
        acc = model.batch_acceleration(qz, vz, uz, config.dynamics, config.friction)
    # η̂(k) for k = z0+1 .. L-1, eq. (21)
    eta_q = q[z0 + 1 :] - q[z0:-1]
    eta_q -= T * v[z0:-1]
    eta_v = v[z0 + 1 :] - v[z0:-1]
    eta_v -= T * acc
    rows = slice(1, None) if config.delay_compensation else slice(None)
    if config.delay_compensation:
        # B_d*(z(k-1)) for k = z0+2 .. applied to Δη̂(k)
        np.subtract(eta_q[1:], eta_q[:-1], out=out[:, :n])
        dv = eta_v[1:] - eta_v[:-1]
    else:
        out[:, :n] = eta_q
        dv = eta_v
    rt = out[:, n:]
    if config.inertia == "diagonal":
        np.multiply(M[rows], dv, out=rt)
    else:
        rt[:] = model.batch_inertia_product(qz[rows], dv)
    rt /= T
    if pred is not None and config.delay_compensation:
        # T⁻¹ M̂(z(k-1)) η̂_v(k): the torque residual of the pass without delay compensation
        p = slice(len(eta_v) - len(pred), None)
        if config.inertia == "diagonal":
            np.multiply(M[p], eta_v[p], out=pred)
        else:
            pred[:] = model.batch_inertia_product(qz[p], eta_v[p])
        pred /= T


def _batch_into_plain(
    q: np.ndarray,
    v: np.ndarray | None,
    u: np.ndarray,
    T: float,
    model: NominalModel,
    config: ObserverConfig,
) -> np.ndarray:
    """The batch residuals of a segment without delay compensation."""
    from dataclasses import replace

    out = np.empty((q.shape[0], 2 * q.shape[1]))
    _batch_into(out, q, v, u, T, model, replace(config, delay_compensation=False))
    return out


def reference_segment(
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    T: float | np.ndarray,
    model: NominalModel,
    config: ObserverConfig,
) -> np.ndarray:
    """Residuals of one segment by eqs. (19)-(21) and (31) literally, one sample at a time.

    With ``friction="urdf"`` n̂(x̂) holds the viscous term B x̂_v at the observer's state, as
    the paper's n(q, q̇) holds F q̇, but the Coulomb term F_c tanh(v/v_ε) reads its sign from
    the measured velocity v(k), as a known input like u(k): its slope F_c/v_ε near rest
    (2600 N m s/rad on the PUMA's base joint) would otherwise enter the error dynamics (24)
    as a gain T F_c/(v_ε M̂) beyond 1 at T = 5 ms, and the estimate would not converge.

    ``T`` is the sample time, or the (L,) steps of a variable-step segment (``T[k]`` =
    t_k - t_(k-1)): then the step from k to k+1 is h = T[k+1] in A_d, h_d, B_d (eqs. 9-11),
    K_o (20) and B_d* (32), and the delayed estimate (21) is scaled to the step it
    compensates, η̂_d(k) = (T[k+1] / T[k]) [z(k) - f_T[k](z(k-1), u(k-1))] (η_d = T η, eq. 10;
    see the module docstring).
    """
    L, n = q.shape
    out = np.full((L, 2 * n), np.nan)
    if L <= config.warmup:
        return out
    steps = np.full(L, float(T)) if np.ndim(T) == 0 else np.asarray(T, dtype=float)
    k1, k2 = config.gains(n)
    F = np.concatenate([1.0 - k1, 1.0 - k2])  # eq. (24), diagonal
    diag = config.inertia == "diagonal"
    friction = model.has_friction(config.friction)

    def inertia(qk: np.ndarray) -> np.ndarray:
        M = model.inertia(qk)
        return np.diag(np.diag(M)) if diag else M

    def f(xq: np.ndarray, xv: np.ndarray, uk: np.ndarray, vk: np.ndarray, h: float) -> np.ndarray:
        """A_d x + h_d(x) + B_d(x) u, eqs. (9)-(11), over a step h; the Coulomb term's sign
        read from the measured velocity vk (see :func:`reference_segment`)."""
        n_hat = model.bias(xq, xv, config.dynamics, "none")  # its friction: below, sign of vk
        if friction:
            n_hat += model.friction(xv, sign_velocity=vk, source=config.friction)
        acc = np.linalg.solve(inertia(xq), uk - n_hat)
        return np.concatenate([xq + h * xv, xv + h * acc])

    z = np.concatenate([q, v], axis=1)
    z0 = 1 if config.velocity == "difference" else 0
    start = z0 + 1 if config.delay_compensation else z0  # first k with x̂(k) and η̂(k)
    xhat = z[start].copy()  # initial estimate: the measurement, so ε(start) = 0
    eps_prev = z[start] - xhat
    for k in range(start, L - 1):
        h = steps[k + 1]
        eps = z[k] - xhat
        if config.delay_compensation:
            eta_hat = z[k] - f(q[k - 1], v[k - 1], u[k - 1], v[k - 1], steps[k])  # eq. (21)
            if h != steps[k]:
                eta_hat = eta_hat * (h / steps[k])
        else:
            eta_hat = np.zeros(2 * n)
        Ko_eps = np.concatenate([k1 * eps[:n] + h * eps[n:], k2 * eps[n:]])  # eq. (20)
        xhat = f(xhat[:n], xhat[n:], u[k], v[k], h) + Ko_eps + eta_hat  # eq. (19)
        eps_prev = eps
        eps = z[k + 1] - xhat
        dr = eps - F * eps_prev
        Mstar = inertia(q[k]) / h  # B_d*(z(k)) lower block, eq. (32)
        out[k + 1, :n] = dr[:n]
        out[k + 1, n:] = Mstar @ dr[n:]  # eq. (31)
    return out


def variable_step_segment(
    q: np.ndarray,
    v: np.ndarray | None,
    u: np.ndarray,
    steps: np.ndarray,
    model: NominalModel,
    config: ObserverConfig,
    out: np.ndarray,
    pred: np.ndarray | None = None,
) -> None:
    """The batch residuals (measured-state evaluation) of a variable-step segment into
    ``out`` (L, 2n); ``steps[k]`` = t_k - t_(k-1) (s, ``steps[0]`` unused), ``v`` None for
    backward differences over each sample's own interval (eq. 12 with T_k).

    With h = T_(k) the step into sample k and ρ_k = T_k / T_(k-1):
    η(k) = z(k) - f_h(z(k-1), u(k-1)); r(k) = B_d*(z(k-1)) [η(k) - ρ_k η(k-1)] (with delay
    compensation, B_d* = blockdiag(I, M̂/T_k)) or B_d*(z(k-1)) η(k). On a constant step
    ρ_k = 1 and this is :func:`batch_segment`'s formula; ``tests/test_observer.py`` checks
    both that and the agreement with :func:`reference_segment` on the same steps."""
    L, n = q.shape
    first = config.warmup
    out[:] = np.nan
    if pred is not None:
        pred[:] = np.nan
    if L <= first - 1:
        return
    steps = np.asarray(steps, dtype=float)
    if v is None:
        v = measured_velocity(q, steps)
    z0 = 1 if config.velocity == "difference" else 0
    qz, uz = q[z0 : L - 1], u[z0 : L - 1]
    vz = np.where(np.isfinite(v[z0 : L - 1]), v[z0 : L - 1], 0.0)
    if qz.shape[0] == 0:
        return
    if config.inertia == "diagonal":
        terms = model.batch_terms(qz, vz, config.dynamics, config.inertia, config.friction)
        M = terms.inertia
        acc = (uz - terms.bias) / M
    else:
        M = None
        acc = model.batch_acceleration(qz, vz, uz, config.dynamics, config.friction)
    h = steps[z0 + 1 :, None]  # step of the prediction into k = z0+1 .. L-1
    eta_q = q[z0 + 1 :] - q[z0:-1] - h * v[z0:-1]
    eta_v = v[z0 + 1 :] - v[z0:-1] - h * acc

    def times_m(rows: slice, x: np.ndarray) -> np.ndarray:
        if M is not None:
            return M[rows] * x
        return model.batch_inertia_product(qz[rows], x)

    # η index i is sample k = z0 + 1 + i, from the state at k - 1 = z0 + i (qz row i)
    if pred is not None:
        pred[z0 + 1 :] = times_m(slice(None), eta_v) / h
    if config.delay_compensation:
        if L <= first:
            return
        ratio = steps[z0 + 2 :, None] / steps[z0 + 1 : -1, None]
        out[first:, :n] = eta_q[1:] - ratio * eta_q[:-1]
        out[first:, n:] = times_m(slice(1, None), eta_v[1:] - ratio * eta_v[:-1]) / h[1:]
    else:
        out[first:, :n] = eta_q
        out[first:, n:] = times_m(slice(None), eta_v) / h


def compute_residuals(
    log: JointLog,
    model: NominalModel,
    config: ObserverConfig,
    method: Method = "batch",
    prediction: bool = False,
    spare_columns: int = 0,
) -> Residuals:
    """Residuals (31) of a whole log, segment by segment (the observer restarts at gaps).

    ``prediction``: also the torque prediction error T⁻¹ M̂(q(k-1)) η̂_d,v(k) (N m, (N, n),
    NaN where undefined: the torque residual without delay compensation) in
    ``Residuals.prediction``; the batch path gets it from the same pass.

    ``spare_columns``: ``values`` is then the left part of an (N, 2n + spare_columns) array
    whose other columns (NaN) a caller may fill, so that residuals and what is derived from
    them are held in one log-sized array (detection's statistics, ``channels.statistics``).
    """
    if tuple(log.joints) != tuple(model.joints):
        raise BadLog(
            f"{log.path}: log joints {', '.join(log.joints)} differ from the model's "
            f"{', '.join(model.joints)}"
        )
    config.gains(model.n)  # validate the gain vector lengths early
    values = np.full((log.samples, 2 * model.n + spare_columns), np.nan)[:, : 2 * model.n]
    same_pass = prediction and method == "batch" and config.delay_compensation
    pred = np.full((log.samples, model.n), np.nan) if same_pass else None
    variable = log.variable_step
    for a, b in log.segments():
        if variable:
            v = _segment_state(log, a, b, config)[1] if config.velocity == "logged" else None
            q, u, steps = log.position[a:b], log.torque[a:b], log.steps[a:b]
            if method == "batch":
                pa = None if pred is None else pred[a:b]
                variable_step_segment(q, v, u, steps, model, config, values[a:b], pa)
            else:
                v = measured_velocity(q, steps) if v is None else v
                values[a:b] = reference_segment(q, v, u, steps, model, config)
        elif method == "batch":  # written in place, velocities per window
            v = _segment_state(log, a, b, config)[1] if config.velocity == "logged" else None
            pa = None if pred is None else pred[a:b]
            q, u, T = log.position[a:b], log.torque[a:b], log.sample_time
            _batch_into(values[a:b], q, v, u, T, model, config, pa)
        else:
            q, v, u = _segment_state(log, a, b, config)
            values[a:b] = reference_segment(q, v, u, log.sample_time, model, config)
    res = Residuals(
        joints=model.joints,
        time=log.time,
        start_time=log.start_time,
        sample_time=log.sample_time,
        values=values,
        grid=log.grid,
        warnings=list(log.warnings),
        delay_compensation=config.delay_compensation,
        log_step=log.log_step,
        on_grid=log.on_grid,
    )
    if prediction:
        if pred is None:
            if config.delay_compensation:  # the reference path: one more batch pass
                from dataclasses import replace

                plain = replace(config, delay_compensation=False)
                pred = compute_residuals(log, model, plain, method="batch").torque
            else:
                pred = res.torque
        res.prediction = pred
    return res
