"""The generalized-momentum observer: a second method beside the paper's time-delayed one.

De Luca and Mattone (ICRA 2003, 2005); Haddadin, De Luca and Albu-Schäffer (IEEE T-RO 33(6),
2017, sec. IV-B). With p = M(q) q̇ the generalized momentum, the dynamics
M q̈ + C q̇ + g + τ_f = τ + τ_ext and the identity Ṁ = C + Cᵀ give

    ṗ = τ + τ_ext − n_p(q, q̇),     n_p = g − Cᵀ q̇ + τ_f,

so the residual r(t) = K_O [p(t) − p(0) − ∫ (u − n̂_p + r) ds] obeys ṙ = K_O (τ_ext − r):
a first-order low-pass of the unmodelled torque (actuator fault, collision, model error),
per joint with gain K_O (1/s), needing no acceleration. Discretised on each sample's own
interval h_k = t_k − t_(k−1) (the log's instants: a controller grid, or host stamps,
:mod:`tdofdi_cli.logs.instants`), with the command u(k−1) held over it and the unmodelled
torque taken constant over it, the momentum balance of the interval

    Δs(k) = p(k) − p(k−1) − h_k (u(k−1) − n̂_p(k−1)),     e(k) = Δs(k) / h_k,

is e's integral over it, and the low-pass is exact for that input (zero-order hold):

    r(k) = a_k r(k−1) + (1 − a_k) e(k),     a_k = exp(−K_O h_k),     r(k0) = 0,

which is stable and monotone (non-oscillating) for any step: a log at 50 Hz and one at
1 kHz filter the same unmodelled torque with the same time constant 1/K_O, so the residual
means the same at any rate. (To first order in K_O h it is the Euler sum
r(k) = K_O [p(k) − p(k0) − Σ h_j (u(j) − n̂_p(j) + r(j))].) v is the backward difference
(eq. 12 of the paper, over h_k) or the logged velocity, as for the time-delayed observer,
and p(k) = M̂(q(k)) v(k), n̂_p with the full model (the identity Ṁ = C + Cᵀ needs the full
M̂ and Christoffel C; the time-delayed observer's ``dynamics``/``inertia`` simplifications
do not apply).

Two implementations, as for the time-delayed observer:

- :func:`reference_segment`: the recursion above literally, sample by sample, with
  ``pin.crba``, ``pin.computeCoriolisMatrix`` and ``pin.computeGeneralizedGravity``;
- :func:`batch_segment`: the whole log at once: two ``rneaInParallel`` passes (below) give
  p and n̂_p, and the recursion is a blocked geometric cumulative sum (:func:`first_order`),
  with no per-sample Python loop.

The passes: the identity itself gives Cᵀ v = Ṁ v − C v, so n̂_p = g + C v − Ṁ v + τ̂_f. With
rnea(q, x, a) = M(q) a + C(q, x) x + g(q) and M(q ± ε v) = M ± ε Ṁ + O(ε²) (Ṁ along q̇ = v),

    rnea(q + ε v, v, −v/ε) + rnea(q − ε v, v, v/ε) = 2 (g + C v − Ṁ v) + O(ε²),
    rnea(q − ε v, v, v/ε) − rnea(q + ε v, v, −v/ε) = (2/ε) M v + O(ε),

so their mean is n̂_p (without τ̂_f) and their difference times ε/2 is p = M̂ v, with
ε |v| ≤ :data:`STEP`: within 1e-9 of p's and n̂_p's magnitudes of Pinocchio's ``crba`` and
Coriolis matrix, sample by sample, on every built-in robot (``tests/test_momentum.py``).

What detection watches (:class:`~tdofdi_cli.observer.Residuals` with the same layout):

- ``r_tau`` is the momentum residual r (N m). A torque fault δ on joint i from t_f shows as
  r_i(t) = δ (1 − exp(−K_O (t − t_f))) (decoupled: the full M̂ is used), a lasting level.
- ``r_pos`` is the position-consistency channel: this method has no position residual, so
  a model-free one is kept. With backward-difference velocities it is the third divided
  difference of the readings scaled to a step, r_pos(k) = 6 h̄³ q[t_(k−3), .., t_k] with
  h̄ = (t_k − t_(k−3)) / 3: on a constant step exactly Δ³q(k), the time-delayed observer's
  r_pos, and on any steps zero for a reading that moves as a quadratic in time (the step
  pattern of a host recorder leaves no trace of the acceleration in it). With logged
  velocities, η_q(k) = q(k) − q(k−1) − h_k v(k−1) differenced. A reading that jumps, drifts
  or freezes breaks it at once (bias b: +b, −2b, +b on a constant step; drift at rate ρ: a
  kink ρh), while an actuator fault moves q only through the plant (δ h² / M per step):
  sensor faults cross r_pos first, actuator faults r_tau.
- ``prediction`` is e(k) = Δs(k) / h_k (N m), the per-interval momentum balance that r filters:
  isolation reads its shape after the onset as for the time-delayed observer (an actuator
  step makes e step and stay; a sensor fault makes it an impulse pair, or one impulse for a
  drift, that returns), which sees through r's lag.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from tdofdi_cli.errors import BadLog, BadOptions
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.observer import Method, Residuals, Velocity, measured_velocity
from tdofdi_cli.settings import check, default

if TYPE_CHECKING:
    from tdofdi_cli.model import Friction, NominalModel

# K_O's default (settings.py, ``momentum_gain``). ``benchmarks/compare_observers.py --only
# gains`` shows the trade-off: the bound is set by the unmodelled torque (payload, friction)
# that r passes through at any gain, and by the velocity's noise (quantisation, up to
# 2 K_O M̂ Δ / h, and on host stamps the instants' error), which grows with K_O, while the
# lag 1/K_O (the detection delay) grows as K_O falls.
# Samples per batch of the rnea passes (both in one call): bounds memory, amortises overhead.
_CHUNK = 16384
# The largest step ε |v| (rad) of the central differences that give p and n̂_p: their
# truncation grows as (ε |v|)², their round-off as 1e-16 / (ε |v|); at this step both are
# near 1e-10 of p and n̂_p on the built-in robots.
STEP = 5e-6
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
    delay_compensation = True  # the window channels of e are steps (tdofdi_cli.channels)

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", check("momentum_gain", self.gain))
        object.__setattr__(self, "velocity", check("velocity", self.velocity))
        object.__setattr__(self, "friction", check("friction", self.friction))

    def gains(self, n: int) -> np.ndarray:
        """K_O per joint, (n,)."""
        if len(self.gain) == 1:
            return np.full(n, float(self.gain[0]))
        if len(self.gain) == n:
            return np.asarray(self.gain, dtype=float)
        raise BadOptions(
            f"--momentum-gain has {len(self.gain)} values; give one, or one per joint ({n})"
        )

    @property
    def warmup(self) -> int:
        """Samples at the start of each segment without a residual: the backward difference
        needs q(k-1), and the position-consistency channel two velocities more."""
        return (1 if self.velocity == "difference" else 0) + 2

    def onset_window(self, step: float) -> int:
        """m such that detection looks back 2m samples from a crossing of r for the fault's
        onset (``detect.change_point``): 3/K_O, the time r takes to cross for a fault 5 %
        above the bound (δ (1 − e^{−3}) = 0.95 δ), for the slowest joint, in samples of the
        log's typical ``step``."""
        K = min(self.gain)
        return max(2, int(np.ceil(1.5 / (K * step))))

    def quantisation_floor(
        self, resolution: np.ndarray, inertia_max: np.ndarray, T: float, m: int, a: int
    ) -> np.ndarray:
        """The smallest honest bound per component [r_pos, r, f_tau, s_tau] from the encoder
        resolution Δ: r_pos is Δ³q (up to 4 Δ, as for the time-delayed observer); in r, a
        reading's error moves v by up to Δ / T, so p by M̂ Δ / T, and r = K_O (p(k) − a
        low-pass of p) by up to 2 K_O M̂ Δ / T, which the slow channel's step of window means
        of r averages over its a samples; e = Δp / T by up to 4 M̂ Δ / T², which the
        filtered channel's step averages over its m. With logged velocities: 2 Δ on
        positions, nothing counted on the torques."""
        K = self.gains(len(resolution))
        if self.velocity == "difference":
            r = 2 * K * inertia_max * resolution / T
            e = 4 * inertia_max * resolution / T**2
            return np.concatenate([4 * resolution, r, e / m, r / a])
        zero = np.zeros_like(resolution)
        return np.concatenate([2 * resolution, zero, zero, zero])

    @property
    def lag(self) -> float:
        """s after a change of the unmodelled torque that r may still cross its bound for
        the first time: 3/K_O of the slowest joint (95 % of the step)."""
        return 3.0 / min(self.gain)

    def episode(self, step: float) -> int:
        """Samples within which r's exceedances are one episode: 3/K_O, its memory (the
        slowest joint's), at the log's typical ``step``."""
        return max(3, int(np.ceil(3.0 / (min(self.gain) * step))))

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
    model: NominalModel, q: np.ndarray, v: np.ndarray, friction: str
) -> tuple[np.ndarray, np.ndarray]:
    """p = M̂(q) v and n̂_p = g(q) − C(q, v)ᵀ v + τ̂_f(v) at every sample, (N, n) each, log
    order; two ``rneaInParallel`` passes (module docstring: Cᵀ v = Ṁ v − C v)."""
    v = np.asarray(v, dtype=float)
    p, n_p = _rigid_terms(model, np.asarray(q, dtype=float), v)
    tf = friction_torque(model, v, friction)
    if tf is not None:
        n_p += tf
    return p, n_p


def _rigid_terms(
    model: NominalModel, q: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`momentum_terms` without τ̂_f. Each row's numbers are its own row's alone (the
    same operations on it wherever it lies in the batch): rows computed in another call, at
    another offset, are the very same (:func:`_block_terms` reuses them)."""
    N, n = q.shape
    p = np.empty((N, n))
    n_p = np.empty((N, n))
    for s in range(0, N, _CHUNK):
        e = min(N, s + _CHUNK)
        B = e - s
        vc = model.columns(v[s:e])  # (n, B), model order
        # rnea(q ± ε v, v, ∓ v / ε), ε |v| at most STEP rad (module docstring): their mean
        # is n̂_p, their difference times ε / 2 is p.
        eps = STEP / np.sqrt(1.0 + (v[s:e] ** 2).sum(axis=1))  # smooth in v: so is the error
        step = eps[:, None] * v[s:e]
        # Both in one batch, columns [0, B) at q + ε v and [B, 2B) at q − ε v: one parallel
        # region a chunk, each thread a pass (the threads' barriers cost where the cores are
        # shared: 200 ms against 270 at 131 000 samples, two threads, the other core busy).
        qs = np.empty((2 * B, n))
        np.add(q[s:e], step, out=qs[:B])
        np.subtract(q[s:e], step, out=qs[B:])
        vv = np.empty((n, 2 * B), order="F")
        vv[:, :B] = vc
        vv[:, B:] = vc
        aa = np.empty((n, 2 * B), order="F")
        np.divide(vc, eps, out=aa[:, B:])  # v / ε
        np.negative(aa[:, B:], out=aa[:, :B])
        both = model.rnea(np.asfortranarray(model.configuration(qs)), vv, aa)
        plus, minus = both[:, :B], both[:, B:]
        p[s:e] = model.to_log(((minus - plus) * (eps / 2.0)).T)
        n_p[s:e] = model.to_log(((plus + minus) / 2.0).T)
    return p, n_p


@dataclass
class _Kept:
    """The last rows of a block's rigid terms and of the q and v they were computed from."""

    model: Any  # the Pinocchio model they are of
    row0: int  # log row of the first kept row
    q: np.ndarray
    v: np.ndarray
    p: np.ndarray
    n_p: np.ndarray


# Per thread: the tail of the last block's terms (block-wise detection, tdofdi_cli.blocks,
# computes each block from rows of the block before, its history).
_KEPT = threading.local()


def _bits(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float).view(np.int64)


def _block_terms(
    model: NominalModel, q: np.ndarray, v: np.ndarray, row0: int, keep: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_rigid_terms` of rows ``row0`` .. of a log, with the rows the call before (in
    this thread) computed from bit for bit the same q and v (and the same model object)
    taken from it, not computed again: a block's history rows are the block before's last
    rows. Only a call from a row past the first reuses (a block after the first: a whole
    log, row 0, is computed whole, whatever came before). The last ``keep`` rows are kept
    for the next call (bounded memory: a block's history)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    N = len(q)
    kept: _Kept | None = getattr(_KEPT, "last", None)
    _KEPT.last = None
    same = np.zeros(N, dtype=bool)
    if (
        row0 > 0
        and kept is not None
        and kept.model is model.model
        and q.shape[1:] == kept.q.shape[1:]
    ):
        lo = max(row0, kept.row0)
        hi = min(row0 + N, kept.row0 + len(kept.q))
        if hi > lo:
            a, b = lo - row0, hi - row0  # rows here
            c, d = lo - kept.row0, hi - kept.row0  # rows kept
            same[a:b] = np.all(_bits(q[a:b]) == _bits(kept.q[c:d]), axis=1) & np.all(
                _bits(v[a:b]) == _bits(kept.v[c:d]), axis=1
            )
    if not same.any():
        p, n_p = _rigid_terms(model, q, v)
    else:
        assert kept is not None
        p = np.empty(q.shape)
        n_p = np.empty(q.shape)
        rows = np.flatnonzero(same)
        p[rows] = kept.p[rows + (row0 - kept.row0)]
        n_p[rows] = kept.n_p[rows + (row0 - kept.row0)]
        # The rows to compute, run by run (a block: its first row, whose velocity the block
        # before had from the row before it, and the rows after the history).
        edges = np.flatnonzero(np.diff(np.concatenate([[1], same.view(np.int8), [1]])))
        runs = edges.reshape(-1, 2)  # [start, stop) of each run of rows not kept
        if len(runs) <= 8:
            for s, e in runs:
                p[s:e], n_p[s:e] = _rigid_terms(model, q[s:e], v[s:e])
        else:
            rest = np.flatnonzero(~same)
            p[rest], n_p[rest] = _rigid_terms(model, q[rest], v[rest])
    k = min(N, max(0, keep))
    if k:
        _KEPT.last = _Kept(
            model.model, row0 + N - k, q[N - k :].copy(), v[N - k :].copy(),
            p[N - k :].copy(), n_p[N - k :].copy(),
        )  # fmt: skip
    return p, n_p


def momentum_terms_reference(
    model: NominalModel, q: np.ndarray, v: np.ndarray, friction: str
) -> tuple[np.ndarray, np.ndarray]:
    """p and n̂_p of one sample (n,) by ``crba``, ``computeCoriolisMatrix`` and
    ``computeGeneralizedGravity``: independent of the differences of :func:`momentum_terms`."""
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
def first_order(
    x: np.ndarray, a: np.ndarray, powers: dict[Any, tuple[np.ndarray, np.ndarray]] | None = None
) -> np.ndarray:
    """y(k) = a(k) y(k−1) + x(k), y(−1) = 0, per column: x (L, n), a (L, n) or (n,) in (0, 1).

    Blocked geometric cumulative sum: with A(i) = a(s+1) .. a(s+i) the product over a block
    starting at s with carry c = y(s−1), y(s+i) = A(i) [a(s) c + Σ_{j<=i} x(s+j) / A(j)]; a
    block is short enough that 1/A stays finite (``_GEOMETRIC_RANGE``). Rounding: about
    B eps max|x| / (1 − a), B the block length.

    With one a for every row (a (n,)), A and 1/A of a block depend on its length alone:
    they are computed once per length, and kept in ``powers`` for the next call with the
    same a (the same numbers as computed again).
    """
    x = np.asarray(x, dtype=float)
    L, n = x.shape
    if np.ndim(a) == 1:
        return _first_order_constant(
            x, np.asarray(a, dtype=float), {} if powers is None else powers
        )
    a = np.broadcast_to(np.asarray(a, dtype=float), (L, n))
    y = np.empty_like(x)
    if L == 0:
        return y
    zero = np.all(a == 0.0, axis=0)  # y = x
    la, B = _log_and_block(a, zero, L)
    carry = np.zeros(n)
    for s in range(0, L, B):
        e = min(L, s + B)
        cum = np.cumsum(la[s:e], axis=0)  # log of a(s) .. a(s+i)
        cum -= la[s]  # log A(i), A(0) = 1
        blk = np.cumsum(x[s:e] * np.exp(-cum), axis=0)
        blk += a[s] * carry
        blk *= np.exp(cum)
        y[s:e] = blk
        carry = blk[-1]
    if zero.any():
        y[:, zero] = x[:, zero]
    return y


def _log_and_block(a: np.ndarray, zero: np.ndarray, L: int) -> tuple[np.ndarray, int]:
    """log a (< 0; 0 where a is 0, those columns being y = x) and the rows of a block of
    :func:`first_order`, short enough that 1/A stays finite (``_GEOMETRIC_RANGE``)."""
    la = np.log(np.where(zero, 1.0, np.maximum(a, 1e-300)))
    worst = float(-la.min()) if la.size else 0.0
    return la, int(min(_BLOCK, L, max(1, np.floor(_GEOMETRIC_RANGE / max(worst, 1e-300)))))


def _first_order_constant(
    x: np.ndarray, a: np.ndarray, powers: dict[Any, tuple[np.ndarray, np.ndarray]]
) -> np.ndarray:
    """:func:`first_order` with one a (n,) for every row: the same operations on the same
    numbers, A(i) and 1/A(i) of a block of length l once for each l (``powers``)."""
    L, n = x.shape
    y = np.empty_like(x)
    if L == 0:
        return y
    zero = a == 0.0  # y = x
    la, B = _log_and_block(a, zero, L)
    carry = np.zeros(n)
    for s in range(0, L, B):
        e = min(L, s + B)
        key = (e - s, la.tobytes())
        if key not in powers:
            cum = np.cumsum(np.broadcast_to(la, (e - s, n)), axis=0)  # log of a(s) .. a(s+i)
            cum -= la  # log A(i), A(0) = 1
            powers[key] = (np.exp(-cum), np.exp(cum))
        inverse, forward = powers[key]
        blk = np.cumsum(x[s:e] * inverse, axis=0)
        blk += a * carry
        blk *= forward
        y[s:e] = blk
        carry = blk[-1]
    if zero.any():
        y[:, zero] = x[:, zero]
    return y


# -- one segment ----------------------------------------------------------------------------------
def _position_channel(
    q: np.ndarray,
    v: np.ndarray,
    h: np.ndarray,
    z0: int,
    logged: bool,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """r_pos (L, n), NaN before sample z0 + 2 (module docstring): with backward-difference
    velocities 6 h̄³ q[t_(k−3), .., t_k] (h[k] = t_k − t_(k−1)); with logged velocities
    η_q(k) − η_q(k−1), η_q(k) = q(k) − q(k−1) − h_k v(k−1). Written into ``out`` (L, n),
    NaN, when given (its rows before z0 + 2 left so, and before 3 with differences)."""
    L, n = q.shape
    if out is None:
        out = np.full((L, n), np.nan)
    if L <= z0 + 2:
        return out
    if logged:
        eta = q[z0 + 1 :] - q[z0:-1] - h[z0 + 1 :, None] * v[z0:-1]  # k = z0+1 .. L-1
        np.subtract(eta[1:], eta[:-1], out=out[z0 + 2 :])
        return out
    d1 = np.diff(q, axis=0) / h[1:, None]  # q[t_(k-1), t_k], k = 1 .. L-1
    span2 = (h[1:-1] + h[2:])[:, None]
    d2 = (d1[1:] - d1[:-1]) / span2  # q[t_(k-2), t_(k-1), t_k], k = 2 ..
    span3 = (h[1:-2] + h[2:-1] + h[3:])[:, None]
    d3 = (d2[1:] - d2[:-1]) / span3  # k = 3 ..
    np.multiply(6.0 * (span3 / 3.0) ** 3, d3, out=out[3:])
    return out


def _steps(h: float | np.ndarray, L: int) -> np.ndarray:
    """(L,) steps h[k] = t_k − t_(k−1) from one step or an array (h[0] unused)."""
    if np.ndim(h) == 0:
        return np.full(L, float(h))
    return np.asarray(h, dtype=float)


def batch_segment(
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    h: float | np.ndarray,
    model: NominalModel,
    config: MomentumConfig,
    terms: tuple[np.ndarray, np.ndarray] | None = None,
    filtered: bool = True,
    into: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """[r_pos, r] (L, 2n) and the momentum balance e (L, n) of one segment, NaN in warm-up
    (e is defined from z0 + 1, one sample after the first state). ``h``: the sample time, or
    the (L,) steps (``h[k]`` = t_k − t_(k−1)). ``terms``: p and n̂_p of the segment's rows
    (:func:`momentum_terms`; rows before the first state are not read), computed here when
    not given. Without ``filtered`` r is left NaN (the caller low-passes e itself).
    ``into``: the two arrays to write them into, NaN (the caller's rows, no copies)."""
    L, n = q.shape
    if into is None:
        out = np.full((L, 2 * n), np.nan)
        e = np.full((L, n), np.nan)
    else:
        out, e = into
    z0 = 1 if config.velocity == "difference" else 0
    if L < z0 + 2:  # e needs two states
        return out, e
    K = config.gains(n)
    hs = _steps(h, L)
    if terms is None:
        p, n_p = momentum_terms(model, q[z0:], v[z0:], config.friction)
    else:
        p, n_p = terms[0][z0:], terms[1][z0:]
    hk = hs[z0 + 1 :, None]  # the step into k = z0+1 .. L-1
    ds = p[1:] - p[:-1]  # Δs(k)
    ds -= hk * (u[z0:-1] - n_p[:-1])
    ek = np.divide(ds, hk, out=e[z0 + 1 :])
    if L <= config.warmup:  # e only: the residuals need more history
        return out, e
    first = config.warmup
    logged = config.velocity == "logged"
    _position_channel(q, v, hs, z0, logged, out[:, :n])  # NaN before first
    if filtered:
        a = np.exp(-K * hk)
        out[first:, n:] = first_order((1.0 - a) * ek, a)[first - z0 - 1 :]
    return out, e


def reference_segment(
    q: np.ndarray,
    v: np.ndarray,
    u: np.ndarray,
    h: float | np.ndarray,
    model: NominalModel,
    config: MomentumConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`batch_segment` by the definition, sample by sample: r(k) = a_k r(k−1) +
    (1 − a_k) Δs(k)/h_k with Pinocchio's Coriolis matrix, and the position channel from its
    divided differences (or η_q with logged velocities) written out."""
    L, n = q.shape
    out = np.full((L, 2 * n), np.nan)
    e = np.full((L, n), np.nan)
    z0 = 1 if config.velocity == "difference" else 0
    if L < z0 + 2:  # e needs two states
        return out, e
    K = config.gains(n)
    hs = _steps(h, L)
    t = np.concatenate([[0.0], np.cumsum(hs[1:])])
    r = np.zeros(n)  # r(z0)
    p_prev, np_prev = momentum_terms_reference(model, q[z0], v[z0], config.friction)
    for k in range(z0 + 1, L):
        hk = hs[k]
        pk, npk = momentum_terms_reference(model, q[k], v[k], config.friction)
        e[k] = (pk - p_prev - hk * (u[k - 1] - np_prev)) / hk
        a = np.exp(-K * hk)
        r = a * r + (1.0 - a) * e[k]
        if k >= config.warmup:
            if config.velocity == "logged":
                eta_k = q[k] - q[k - 1] - hk * v[k - 1]
                eta_prev = q[k - 1] - q[k - 2] - hs[k - 1] * v[k - 2]
                out[k, :n] = eta_k - eta_prev
            else:
                c = np.zeros(n)  # the divided difference q[t_(k-3), .., t_k], by its sum
                for i in range(k - 3, k + 1):
                    w = np.prod([t[i] - t[j] for j in range(k - 3, k + 1) if j != i])
                    c += q[i] / w
                out[k, :n] = 6.0 * ((t[k] - t[k - 3]) / 3.0) ** 3 * c
            out[k, n:] = r
        p_prev, np_prev = pk, npk
    return out, e


# r's memory: its filter restarted this many time constants back gives its value to
# e^-MEMORY of its level (below float64 rounding).
MEMORY = 40.0


def memory_rows(config: MomentumConfig, step: float) -> int:
    """Rows back that r is computed from (:data:`MEMORY` time constants of the slowest
    joint at the log's typical ``step``)."""
    return int(np.ceil(MEMORY / (min(config.gain) * step)))


def anchored_low_pass(
    e: np.ndarray,
    h: np.ndarray,
    K: np.ndarray,
    runs: list[tuple[int, int]],
    row0: int,
    memory: int,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """r(k) = a_k r(k−1) + (1 − a_k) e(k), a_k = exp(−K h_k), over the rows ``runs`` of e
    ([first row with e, stop) of each segment), computed anchor chunk by anchor chunk: the
    rows of each chunk [A, A + ANCHOR) (A a multiple of :data:`tdofdi_cli.channels.ANCHOR`
    in log rows, ``row0`` the log row of the first row here) are the filter started from
    rest ``memory`` rows before A (or at its run's first row). The same numbers as one pass,
    to e^-MEMORY, and for a block of rows computed from ``memory`` rows before it the very
    same numbers: the block-wise path (:mod:`tdofdi_cli.blocks`) gives the whole log's.
    Written into ``out`` (NaN outside the runs) when given."""
    from tdofdi_cli.channels import ANCHOR

    if out is None:
        out = np.full(e.shape, np.nan)
    powers: dict[Any, tuple[np.ndarray, np.ndarray]] = {}  # of a constant a_k (first_order)
    for a, b in runs:
        if b <= a:
            continue
        first = (row0 + a) // ANCHOR * ANCHOR - row0  # the chunk of row a, local rows
        for A in range(first, b, ANCHOR):
            lo, keep, hi = max(a, A - memory), max(a, A), min(b, A + ANCHOR)
            if hi <= keep:
                continue
            hc = h[lo:hi]
            if hc[0] == hc[-1] and hc.min() == hc.max():  # one step: a_k the same every row
                ak = np.exp(-K * hc[0])
                y = first_order((1.0 - ak) * e[lo:hi], ak, powers)
            else:
                ak = np.exp(-K * hc[:, None])
                y = first_order((1.0 - ak) * e[lo:hi], ak)
            out[keep:hi] = y[keep - lo :]
    return out


def observer_velocity(log: JointLog, config: MomentumConfig) -> np.ndarray:
    """The velocity the observer reads at every row (N, n): the backward difference of the
    positions within each segment (NaN at a segment's first row), or the logged one."""
    if config.velocity == "logged":
        if log.velocity is None:
            raise BadLog(f"{log.path}: --velocity logged, but the log has no velocities")
        return log.velocity
    steps = log.steps if log.variable_step else None
    v = np.empty_like(log.position)
    for a, b in log.segments():
        v[a:b] = measured_velocity(
            log.position[a:b], log.sample_time if steps is None else steps[a:b]
        )
    return v


def _low_passed(
    pred: np.ndarray,
    log: JointLog,
    config: MomentumConfig,
    row0: int,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """r from the momentum balance e of every row (:func:`anchored_low_pass` over the log's
    segments), NaN in each segment's warm-up; written into ``out`` (NaN) when given."""
    z0 = 1 if config.velocity == "difference" else 0
    h = log.steps if log.variable_step else np.full(log.samples, log.sample_time)
    segments = log.segments()
    runs = [(a + z0 + 1, b) for a, b in segments]
    memory = memory_rows(config, log.log_step)
    r = anchored_low_pass(pred, h, config.gains(pred.shape[1]), runs, row0, memory, out)
    for a, b in segments:  # the warm-up rows have no residual
        r[a : min(b, a + config.warmup)] = np.nan
    return r


def friction_velocity(log: JointLog, res: Residuals, config: MomentumConfig) -> np.ndarray:
    """The velocity τ̂_f is evaluated at in each row's momentum balance e(k): v(k−1), the
    observer's (:func:`observer_velocity`), where e is defined (NaN elsewhere). e is
    linear in τ̂_f: with friction B v + F_c tanh(v / v_ε) it is e without plus that law at
    this velocity, row by row."""
    v = np.nan_to_num(observer_velocity(log, config), nan=0.0)
    out = np.full(v.shape, np.nan)
    out[1:] = v[:-1]
    assert res.prediction is not None
    out[np.isnan(res.prediction)] = np.nan
    return out


def add_friction(
    res: Residuals, log: JointLog, model: NominalModel, config: MomentumConfig
) -> None:
    """Residuals computed without friction in n̂_p made, in place, those of ``model``'s
    friction (``config.friction``): its τ̂_f added to e (:func:`friction_velocity`) and r
    low-passed again; the position channel does not read the model. The same numbers as a
    pass with the friction, to rounding."""
    tf = friction_torque(model, np.nan_to_num(friction_velocity(log, res, config)), config.friction)
    if tf is None or res.prediction is None:
        return
    n = model.n
    res.prediction += tf  # NaN rows stay NaN
    res.values[:, n:] = _low_passed(res.prediction, log, config, res.row0)


def compute_residuals(
    log: JointLog,
    model: NominalModel,
    config: MomentumConfig,
    method: Method = "batch",
    spare_columns: int = 0,
    row0: int = 0,
) -> Residuals:
    """The momentum residuals of a whole log, segment by segment (r restarts at 0 at gaps),
    with the momentum balance e in ``Residuals.prediction`` (see the module docstring).

    ``spare_columns``: as :func:`tdofdi_cli.observer.compute_residuals`. ``row0``: the log
    row of this log's first row (a block's rows, :mod:`tdofdi_cli.blocks`): the batch path's
    r is computed by anchor chunks (:func:`anchored_low_pass`)."""
    if tuple(log.joints) != tuple(model.joints):
        raise BadLog(
            f"{log.path}: log joints {', '.join(log.joints)} differ from the model's "
            f"{', '.join(model.joints)}"
        )
    config.gains(model.n)  # bad gains before any work
    n = model.n
    values = np.full((log.samples, 2 * n + spare_columns), np.nan)[:, : 2 * n]
    pred = np.full((log.samples, n), np.nan)
    T = log.sample_time
    steps = log.steps if log.variable_step else None
    segments = log.segments()

    def step(a: int, b: int) -> float | np.ndarray:
        return T if steps is None else steps[a:b]

    v_all = observer_velocity(log, config)
    if method == "batch":
        # The terms are per sample: one pass over the whole log, however many segments
        # (a real log with skipped samples has thousands); a block's history rows come from
        # the block before (_block_terms). Kept for the next block: its history
        # (tdofdi_cli.blocks.history), an anchor chunk, r's memory and the channels' windows
        # (within a chunk at the usual rates; a shorter tail is only reused less).
        from tdofdi_cli.channels import ANCHOR

        v0 = np.nan_to_num(v_all, nan=0.0)
        keep = 2 * ANCHOR + memory_rows(config, log.log_step)
        terms = _block_terms(model, log.position, v0, row0, keep)
        tf = friction_torque(model, v0, config.friction)
        if tf is not None:
            terms[1][...] += tf
    for a, b in segments:
        q, u, v = log.position[a:b], log.torque[a:b], v_all[a:b]
        if method == "batch":
            seg = (terms[0][a:b], terms[1][a:b])
            into = (values[a:b], pred[a:b])
            batch_segment(q, v, u, step(a, b), model, config, seg, filtered=False, into=into)
        else:
            values[a:b], pred[a:b] = reference_segment(q, v, u, step(a, b), model, config)
    if method == "batch" and log.samples:
        _low_passed(pred, log, config, row0, out=values[:, n:])  # r's columns, NaN
    return Residuals(
        joints=model.joints,
        time=log.time,
        start_time=log.start_time,
        sample_time=T,
        values=values,
        grid=log.grid,
        warnings=list(log.warnings),
        prediction=pred,
        delay_compensation=True,  # the window channels of e are steps (channels.py)
        observer="momentum",
        log_step=log.log_step,
        on_grid=log.on_grid,
        lag=config.lag,
    )
