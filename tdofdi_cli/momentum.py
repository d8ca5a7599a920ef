"""The generalized-momentum observer: a second method beside the paper's time-delayed one.

De Luca and Mattone (ICRA 2003, 2005); Haddadin, De Luca and Albu-Schäffer (IEEE T-RO 33(6),
2017, sec. IV-B). With p = M(q) q̇ the generalized momentum, the dynamics
M q̈ + C q̇ + g + τ_f = τ + τ_ext and the identity Ṁ = C + Cᵀ give

    ṗ = τ + τ_ext − n_p(q, q̇),     n_p = g − Cᵀ q̇ + τ_f,

so the residual r(t) = K_O [p(t) − p(0) − ∫ (u − n̂_p + r) ds] obeys ṙ = K_O (τ_ext − r):
a first-order low-pass of the unmodelled torque (actuator fault, collision, model error),
per joint with gain K_O (1/s), needing no acceleration. Discretised with the log's period T
and the command u(k) held over [kT, (k+1)T]:

    r(k) = K_O [p(k) − p(k0) − Σ_{j=k0}^{k-1} T (u(j) − n̂_p(j) + r(j))],     r(k0) = 0,

which is the recursion r(k) = (1 − K_O T) r(k−1) + K_O Δs(k) on the momentum balance
Δs(k) = p(k) − p(k−1) − T (u(k−1) − n̂_p(k−1)); 0 < K_O T ≤ 1 keeps it a monotone
(non-oscillating) low-pass. v is the backward difference (eq. 12 of the paper) or the logged
velocity, as for the time-delayed observer, and p(k) = M̂(q(k)) v(k), n̂_p with the full
model (the identity Ṁ = C + Cᵀ needs the full M̂ and Christoffel C; the time-delayed
observer's ``dynamics``/``inertia`` simplifications do not apply).

Two implementations, as for the time-delayed observer:

- :func:`reference_segment`: the sum above literally, sample by sample, with ``pin.crba``,
  ``pin.computeCoriolisMatrix`` and ``pin.computeGeneralizedGravity``;
- :func:`batch_segment`: the whole log at once: p by one ``rneaInParallel`` pass on the
  gravity-free model (rnea(q, 0, v) = M̂ v), g by one pass, Cᵀv from 2n passes by
  polarisation (below), and the recursion as a blocked geometric cumulative sum
  (:func:`first_order`), with no per-sample Python loop.

Cᵀ v by polarisation: Q(x) = rnea_free(q, x, 0) = C(q, x) x is a quadratic form in x whose
symmetric bilinear form B(x, y) = [Q(x + y) − Q(x − y)] / 4 has B(e_i, v)_j = C_ji (the
Christoffel symbols of the first kind are symmetric in their last two indices), so
(Cᵀ v)_i = vᵀ B(e_i, v), exact up to round-off (it equals ∂T/∂q_i, T the kinetic energy).

What detection watches (:class:`~tdofdi_cli.observer.Residuals` with the same layout):

- ``r_tau`` is the momentum residual r (N m). A torque fault δ on joint i from k_f shows as
  r_i(k) = δ (1 − (1 − K_O T)^(k − k_f)) (decoupled: the full M̂ is used), a lasting level.
- ``r_pos`` is the position-consistency channel: this method has no position residual, so
  the paper's r_pos with measured-state evaluation is kept, η_q(k) = q(k) − q(k−1) − T v(k−1)
  differenced, which with backward-difference velocities is Δ³q(k), model-free and the same
  numbers as the time-delayed observer's r_pos. A reading that jumps, drifts or freezes
  breaks it at once (bias b: +b, −2b, +b; drift at rate ρ: a kink ρT), while an actuator
  fault moves q only through the plant (δ T² / M per period): sensor faults cross r_pos
  first, actuator faults r_tau.
- ``prediction`` is e(k) = Δs(k) / T (N m), the per-sample momentum balance that r filters:
  isolation reads its shape after the onset as for the time-delayed observer (an actuator
  step makes e step and stay; a sensor fault makes it an impulse pair, or one impulse for a
  drift, that returns), which sees through r's lag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tdofdi_cli.errors import BadLog, BadOptions
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.observer import Method, Residuals, Velocity, measured_velocity
from tdofdi_cli.settings import check, default

if TYPE_CHECKING:
    from tdofdi_cli.model import Friction, NominalModel

# K_O's default (settings.py, ``momentum_gain``): 50 1/s, a time constant of 20 ms, 20 samples
# at 1 kHz and 4 at 200 Hz (K_O T = 0.25). ``benchmarks/compare_observers.py --only gains``
# shows the trade-off: the bound is set by the unmodelled torque (payload, friction) that r
# passes through at any gain, and by quantisation noise (up to 2 K_O M̂ Δ / T) that grows
# with K_O, while the lag 1/K_O (the detection delay) grows as K_O falls.
# Samples per batch of the rnea passes (2n + 2 of them): bounds memory, amortises overhead.
_CHUNK = 16384
# Largest a^-j a block of the geometric cumulative sum may hold (a^-B times the inputs must
# stay finite): 1e250 leaves 1e58 for the inputs and their sum.
_GEOMETRIC_RANGE = 250.0 * np.log(10.0)
_BLOCK = 4096


@dataclass(frozen=True)
class MomentumConfig:
    """Settings of the momentum observer: ``gain`` holds K_O (1/s), one or one per joint;
    ``velocity`` and ``friction`` as for the time-delayed observer. Defaults and checks are
    the settings table's (``momentum_gain``, ``velocity``, ``friction``)."""

    gain: tuple[float, ...] = default("momentum_gain")
    velocity: Velocity = default("velocity")
    friction: Friction = default("friction")

    # What detection and isolation read from either observer's configuration.
    observer = "momentum"
    inertia = "full"  # r is decoupled through the full M̂ already
    delay_compensation = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", check("momentum_gain", self.gain))
        object.__setattr__(self, "velocity", check("velocity", self.velocity))
        object.__setattr__(self, "friction", check("friction", self.friction))

    def gains(self, n: int, sample_time: float | None = None) -> np.ndarray:
        """K_O per joint, (n,); with ``sample_time``, checks 0 < K_O T <= 1."""
        if len(self.gain) == 1:
            K = np.full(n, float(self.gain[0]))
        elif len(self.gain) == n:
            K = np.asarray(self.gain, dtype=float)
        else:
            raise BadOptions(
                f"--momentum-gain has {len(self.gain)} values; give one, or one per joint ({n})"
            )
        if sample_time is not None and np.any(K * sample_time > 1.0 + 1e-12):
            worst = float(K.max())
            raise BadOptions(
                f"--momentum-gain {worst:g} is too high for T = {sample_time * 1e3:.4g} ms: "
                f"K_O T must be at most 1 (K_O <= {1.0 / sample_time:g} 1/s), or the discrete "
                "residual oscillates"
            )
        return K

    @property
    def warmup(self) -> int:
        """Samples at the start of each segment without a residual: the backward difference
        needs q(k-1), and the position-consistency channel two velocities more."""
        return (1 if self.velocity == "difference" else 0) + 2

    def onset_window(self, sample_time: float) -> int:
        """m such that detection looks back 2m samples from a crossing of r for the fault's
        onset (``detect.change_point``): 3/K_O, the time r takes to cross for a fault 5 %
        above the bound (δ (1 − e^{−3}) = 0.95 δ), for the slowest joint."""
        K = min(self.gain)
        return max(2, int(np.ceil(1.5 / (K * sample_time))))

    def quantisation_floor(
        self, resolution: np.ndarray, inertia_max: np.ndarray, T: float
    ) -> np.ndarray:
        """The smallest honest bound per component [r_pos, r] from the encoder resolution Δ:
        r_pos is Δ³q (up to 4 Δ, as for the time-delayed observer); in r, a reading's error
        moves v by up to Δ / T, so p by M̂ Δ / T, and r = K_O (p(k) − a low-pass of p) by up
        to 2 K_O M̂ Δ / T. With logged velocities: 2 Δ on positions, nothing counted on r."""
        K = self.gains(len(resolution))
        if self.velocity == "difference":
            return np.concatenate([4 * resolution, 2 * K * inertia_max * resolution / T])
        return np.concatenate([2 * resolution, np.zeros_like(resolution)])

    def describe(self) -> dict[str, Any]:
        return {
            "momentum_gain": list(self.gain),
            "velocity": self.velocity,
            "friction": self.friction,
        }


# -- the model terms: one place ----------------------------------------------------------------
def friction_torque(model: NominalModel, v: np.ndarray, friction: str) -> np.ndarray | None:
    """τ̂_f(v), N m, like ``v``, or None for ``friction`` "none": the URDF's viscous plus
    Coulomb friction with a smooth sign (``NominalModel.friction``, the simulator's plant's
    definition)."""
    if not model.has_friction(friction):  # type: ignore[arg-type]
        return None
    return model.friction(v, source=friction)  # type: ignore[arg-type]


def momentum_terms(
    model: NominalModel, q: np.ndarray, v: np.ndarray, friction: str = "none"
) -> tuple[np.ndarray, np.ndarray]:
    """p = M̂(q) v and n̂_p = g(q) − C(q, v)ᵀ v + τ̂_f(v) at every sample, (N, n) each, log
    order; 2n + 2 ``rneaInParallel`` passes (module docstring: Cᵀ v by polarisation)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    N, n = q.shape
    p = np.empty((N, n))
    n_p = np.empty((N, n))
    free = model.free_pool
    for s in range(0, N, _CHUNK):
        e = min(N, s + _CHUNK)
        B = e - s
        qc = np.asfortranarray(model.configuration(q[s:e]))
        vc = model.columns(v[s:e])  # (n, B), model order
        zero = np.zeros((n, B), order="F")
        g = model.rnea(qc, zero, zero)
        mv = model.rnea(qc, zero, vc, free)
        ctv = np.empty((n, B))
        # scale of the probe direction: |v| keeps Q(v ± s e_i) well balanced
        scale = 1.0 + np.abs(vc).max(axis=0)
        for i in range(n):
            plus = vc.copy(order="F")
            plus[i] += scale
            minus = vc.copy(order="F")
            minus[i] -= scale
            b = model.rnea(qc, plus, zero, free) - model.rnea(qc, minus, zero, free)
            ctv[i] = np.einsum("jb,jb->b", vc, b) / (4.0 * scale)
        p[s:e] = model.to_log(mv.T)
        n_p[s:e] = model.to_log((g - ctv).T)
    tf = friction_torque(model, v, friction)
    if tf is not None:
        n_p += tf
    return p, n_p


def momentum_terms_reference(
    model: NominalModel, q: np.ndarray, v: np.ndarray, friction: str = "none"
) -> tuple[np.ndarray, np.ndarray]:
    """p and n̂_p of one sample (n,) by ``crba``, ``computeCoriolisMatrix`` and
    ``computeGeneralizedGravity``: independent of the polarisation of :func:`momentum_terms`."""
    import pinocchio as pin

    qc = model.configuration(q)
    vm = model.to_model(v)
    M = pin.crba(model.model, model.data, qc)
    M = np.triu(M) + np.triu(M, 1).T
    C = pin.computeCoriolisMatrix(model.model, model.data, qc, vm)
    g = pin.computeGeneralizedGravity(model.model, model.data, qc)
    p = model.to_log(M @ vm)
    n_p = model.to_log(np.asarray(g) - np.asarray(C).T @ vm)
    tf = friction_torque(model, np.asarray(v, dtype=float), friction)
    if tf is not None:
        n_p = n_p + tf
    return p, n_p


# -- the first-order recursion, batch ----------------------------------------------------------
def first_order(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """y(k) = a y(k−1) + x(k), y(−1) = 0, per column: x (L, n), a (n,) in [0, 1).

    Blocked geometric cumulative sum: within a block starting at s with carry c = y(s−1),
    y(s+i) = a^i [a c + Σ_{j<=i} a^-j x(s+j)]; a block is short enough that a^-j stays finite
    (``_GEOMETRIC_RANGE``). Rounding: about B eps max|x| / (1 − a), B the block length.
    """
    x = np.asarray(x, dtype=float)
    L, n = x.shape
    a = np.asarray(a, dtype=float)
    y = np.empty_like(x)
    if L == 0:
        return y
    if np.all(a == 0.0):
        y[:] = x
        return y
    la = np.log(np.where(a > 0, a, 1.0))  # a = 0 columns: y = x, handled below
    B = int(min(_BLOCK, L, max(1, np.floor(_GEOMETRIC_RANGE / max(float(-la.min()), 1e-300)))))
    i = np.arange(B)[:, None]
    up = np.exp(i * la)  # a^i
    down = np.exp(-i * la)  # a^-i
    carry = np.zeros(n)
    for s in range(0, L, B):
        e = min(L, s + B)
        m = e - s
        blk = np.cumsum(x[s:e] * down[:m], axis=0)
        blk += a * carry
        blk *= up[:m]
        y[s:e] = blk
        carry = blk[-1]
    zero = a == 0.0
    if zero.any():
        y[:, zero] = x[:, zero]
    return y


# -- one segment ----------------------------------------------------------------------------------
def _position_channel(q: np.ndarray, v: np.ndarray, T: float, z0: int) -> np.ndarray:
    """r_pos(k) = η_q(k) − η_q(k−1), η_q(k) = q(k) − q(k−1) − T v(k−1), (L, n), NaN before
    sample z0 + 2 (Δ³q with backward-difference velocities)."""
    L, n = q.shape
    out = np.full((L, n), np.nan)
    if L > z0 + 2:
        eta = q[z0 + 1 :] - q[z0:-1] - T * v[z0:-1]  # η_q(k), k = z0+1 .. L-1
        out[z0 + 2 :] = eta[1:] - eta[:-1]
    return out


def batch_segment(
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    T: float,
    model: NominalModel,
    config: MomentumConfig,
    terms: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """[r_pos, r] (L, 2n) and the momentum balance e (L, n) of one segment, NaN in warm-up
    (e is defined from z0 + 1, one sample after the first state). ``terms``: p and n̂_p of
    the segment's rows (:func:`momentum_terms`; rows before the first state are not read),
    computed here when not given."""
    L, n = q.shape
    out = np.full((L, 2 * n), np.nan)
    e = np.full((L, n), np.nan)
    z0 = 1 if config.velocity == "difference" else 0
    if L <= config.warmup:
        return out, e
    K = config.gains(n, T)
    if terms is None:
        p, n_p = momentum_terms(model, q[z0:], v[z0:], config.friction)
    else:
        p, n_p = terms[0][z0:], terms[1][z0:]
    ds = p[1:] - p[:-1]  # Δs(k), k = z0+1 .. L-1
    ds -= T * (u[z0:-1] - n_p[:-1])
    e[z0 + 1 :] = ds / T
    r = first_order(K * ds, 1.0 - K * T)
    first = config.warmup
    out[first:, :n] = _position_channel(q, v, T, z0)[first:]
    out[first:, n:] = r[first - z0 - 1 :]
    return out, e


def reference_segment(
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    T: float,
    model: NominalModel,
    config: MomentumConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`batch_segment` by the definition, sample by sample: r(k) = K_O [p(k) − p(k0)
    − Σ_{j<k} T (u(j) − n̂_p(j) + r(j))] with the running sum, Pinocchio's Coriolis matrix."""
    L, n = q.shape
    out = np.full((L, 2 * n), np.nan)
    e = np.full((L, n), np.nan)
    z0 = 1 if config.velocity == "difference" else 0
    if L <= config.warmup:
        return out, e
    K = config.gains(n, T)
    p0, np0 = momentum_terms_reference(model, q[z0], v[z0], config.friction)
    integral = np.zeros(n)
    r = np.zeros(n)  # r(z0)
    p_prev, np_prev = p0, np0
    for k in range(z0 + 1, L):
        integral += T * (u[k - 1] - np_prev + r)  # the sum up to j = k-1
        pk, npk = momentum_terms_reference(model, q[k], v[k], config.friction)
        r = K * (pk - p0 - integral)
        e[k] = (pk - p_prev - T * (u[k - 1] - np_prev)) / T
        if k >= config.warmup:
            eta_k = q[k] - q[k - 1] - T * v[k - 1]
            eta_prev = q[k - 1] - q[k - 2] - T * v[k - 2]
            out[k, :n] = eta_k - eta_prev
            out[k, n:] = r
        p_prev, np_prev = pk, npk
    return out, e


def compute_residuals(
    log: JointLog,
    model: NominalModel,
    config: MomentumConfig,
    method: Method = "batch",
    spare_columns: int = 0,
) -> Residuals:
    """The momentum residuals of a whole log, segment by segment (r restarts at 0 at gaps),
    with the momentum balance e in ``Residuals.prediction`` (see the module docstring).

    ``spare_columns``: as :func:`tdofdi_cli.observer.compute_residuals`."""
    if tuple(log.joints) != tuple(model.joints):
        raise BadLog(
            f"{log.path}: log joints {', '.join(log.joints)} differ from the model's "
            f"{', '.join(model.joints)}"
        )
    if log.variable_step:
        # The discretisation above assumes one sample per controller period (the held command
        # u(k) over [kT, (k+1)T]); the time-delayed observer handles variable steps.
        raise BadLog(
            f"{log.path}: --observer momentum needs one logged sample per controller period; "
            "this log's samples are sub-sampled or of variable step (use --observer td)"
        )
    config.gains(model.n, log.sample_time)  # bad gains before any work
    if config.velocity == "logged" and log.velocity is None:
        raise BadLog(f"{log.path}: --velocity logged, but the log has no velocities")
    n = model.n
    values = np.full((log.samples, 2 * n + spare_columns), np.nan)[:, : 2 * n]
    pred = np.full((log.samples, n), np.nan)
    T = log.sample_time
    segments = log.segments()
    if config.velocity == "difference":
        v_all = np.empty_like(log.position)
        for a, b in segments:
            v_all[a:b] = measured_velocity(log.position[a:b], T)
    else:
        v_all = log.velocity  # type: ignore[assignment]
    if method == "batch":
        # The terms are per sample: one pass over the whole log, however many segments
        # (a real log with skipped samples has thousands).
        terms = momentum_terms(model, log.position, np.nan_to_num(v_all, nan=0.0), config.friction)
    for a, b in segments:
        q, u, v = log.position[a:b], log.torque[a:b], v_all[a:b]
        if method == "batch":
            seg = (terms[0][a:b], terms[1][a:b])
            values[a:b], pred[a:b] = batch_segment(q, v, u, T, model, config, seg)
        else:
            values[a:b], pred[a:b] = reference_segment(q, v, u, T, model, config)
    return Residuals(
        joints=model.joints,
        time=log.time,
        start_time=log.start_time,
        sample_time=T,
        values=values,
        grid=log.grid,
        warnings=list(log.warnings),
        prediction=pred,
        delay_compensation=False,
        observer="momentum",
    )
