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
near 1 is an actuator fault, near 0 a sensor fault. The level is a trimmed mean of those
samples (:func:`_level`): e is quantised by the encoder, and a median of a few samples is one
of its levels. The transient is read from the first
sample where e has moved by half its peak change: an onset placed a sample or two before the
change (or the sample before the onset, which the window keeps for the size) would otherwise
count the step itself as a transient, and a step would score 0.5, a coin toss (on a stiff
loop at T = 5 ms the controller's reaction then tips actuator faults to sensor ones).

Size: for an actuator fault the persistent step of e, decoupled through the full inertia
matrix (δu = M̂ diag(M̂)⁻¹ Δe when the observer keeps only the diagonal), in N m; for a
sensor fault the position error rebuilt from e, δq = T² ΣΣ Δe / M̂_jj, in rad at the end of
the analysis window, with its rate in rad/s. ``tests/test_acceptance_cli.py`` checks the
rule through the command line on closed-loop simulated logs across joints, fault modes and
sample times, and on the real Panda and Kinova logs.

The monitored statistics (the residual (31), the filtered torque channel f_tau and the slow
one s_tau), the crossing rule and the grouping of crossings into events are
:mod:`tdofdi_cli.channels`'. Each fault says which statistic fired first (``channel``). An
event first seen on f_tau has its onset placed at the change point of e (the split of the
last 2m samples that best separates two levels), which is when the step happened rather
than when the average caught up with it. An event first seen on s_tau is a change of the
torque balance that lasted a tenth of a second (an impulse pair of a sensor fault averages
out of it): an actuator fault or an external torque, on the joint whose s_tau is furthest
past its bound, its onset at the start of the change (:func:`channels.change_start`: a
ramp's start, not when the mean caught up), its size the change of e decoupled through M̂.

The primary fault's joint is always one whose components crossed in the event. A log that
leaves the envelope the calibration logs covered (speeds, accelerations, torques) gets a
warning per joint (:mod:`tdofdi_cli.envelope`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tdofdi_cli.channels import (
    HELD_SECONDS,
    SIGNATURE_SAMPLES,
    SLOW_SECONDS,
    abs_normalised,
    change_point,
    change_start,
    crossings,
    filter_length,
    find_events,
    group_slice,
    held_lengths,
    layout,
    monitored_groups,
    monitored_values,
    prediction_error,
    quiet_seconds,
    slow_lengths,
    statistic_names,
    windowed,
    with_channels,
)
from tdofdi_cli.envelope import log_envelope, outside
from tdofdi_cli.logs.pieces import spans
from tdofdi_cli.logs.types import JointLog, segment_start
from tdofdi_cli.model import NominalModel
from tdofdi_cli.momentum import MomentumConfig
from tdofdi_cli.observer import ObserverConfig, Residuals
from tdofdi_cli.thresholds import Thresholds, in_step_range, step_span
from tdofdi_cli.wallclock import plural

# Samples after the onset over which the signature is read, and before it for the baseline.
WINDOW = SIGNATURE_SAMPLES
PRE = 12
# e's level over its peak above which a signature is an actuator fault.
PERSISTENCE = 0.5
# The channels that step through e's window means: the slow one, and the same where the
# joint is held still.
SLOW_CHANNELS = ("s_tau", "h_tau")


@dataclass
class Signature:
    joint: int
    type: str  # "sensor" | "actuator"
    size: float
    unit: str
    rate: float | None
    persistence: float
    mode: str | None = None  # "freeze" when the reading stopped


def _near(e: np.ndarray, grid: np.ndarray, k0: int) -> tuple[np.ndarray, np.ndarray]:
    """Samples with a defined e before the onset (the baseline: up to PRE of them within
    3 PRE periods) and from one sample before it to WINDOW periods after (the signature)."""
    g0 = grid[k0]
    lo = np.searchsorted(grid, g0 - 3 * PRE)
    hi = np.searchsorted(grid, g0 + WINDOW, side="right")
    cand = np.arange(lo, hi)
    # work bounded by the window: nothing here reads the rest of the log
    cand = cand[np.isfinite(e[cand]).all(axis=1)]
    pre = cand[grid[cand] < g0 - 1][-PRE:]
    post = cand[grid[cand] >= g0 - 1]
    return pre, post


def isolate(
    log: JointLog,
    res: Residuals,
    th: Thresholds,
    model: NominalModel,
    config: ObserverConfig | MomentumConfig,
    k0: int,
    stats: np.ndarray | None = None,
    crossed: np.ndarray | None = None,
    reach: int | None = None,
) -> Signature:
    """Classify the event whose onset is sample k0 (see the module docstring).

    ``stats``: the statistics the thresholds cover (default: the residuals themselves);
    ``crossed`` (n,) bool: the joints whose components crossed in the event, among which the
    fault's joint is chosen (default: all).
    ``reach``: for a lagging residual (the momentum observer's r), the last sample over which
    the faulty joint is read from the statistics (by default the signature's window only):
    r crosses up to 3/K_O after the onset. The actuator's joint is then the one whose r
    stands highest over its bound (r is decoupled through the full M̂)."""
    n = len(res.joints)
    e = prediction_error(res)
    pre, post = _near(e, res.grid, k0)
    if post.size == 0:
        post = np.array([k0])
    values = res.values if stats is None else stats
    lo, hi = max(0, int(post[0]) - 1), int(post[-1]) + 1
    allowed = np.ones(n, dtype=bool) if crossed is None or not crossed.any() else crossed
    top = hi if reach is None else max(hi, reach + 1)
    nu = abs_normalised(values[lo:top], th.lower, th.upper)
    peak_joint = np.max(nu.max(axis=0).reshape(-1, n), axis=0)
    j = int(np.argmax(np.where(allowed, peak_joint, -1.0)))

    base = e[pre].mean(axis=0) if pre.size else np.zeros(n)
    noise = 3 * e[pre].std(axis=0) if pre.size > 3 else np.zeros(n)
    E = np.nan_to_num(e[post] - base)  # torque prediction error change, N m
    late = E[res.grid[post] >= res.grid[k0] + 3]
    P = _level(late) if len(late) else E[-1]
    # The transient beyond the persistent level, less what noise alone reaches before onset,
    # read from where e has moved by half its peak (not the samples before the change).
    Ej = E[:, j]
    moved = np.flatnonzero(np.abs(Ej) >= 0.5 * np.abs(Ej).max()) if np.any(Ej) else [0]
    start = int(moved[0]) if len(moved) else 0
    impulse = np.maximum(np.abs(E[start:] - P).max(axis=0) - noise, 0.0)
    denom = abs(P[j]) + impulse[j]
    persistence = float(abs(P[j]) / denom) if denom > 0 else 0.0

    Mfull = model.inertia(log.position[k0])
    Mdiag = np.diag(Mfull)
    q_j = log.position[max(0, k0 - 1) : hi, j]
    frozen = len(q_j) > 3 and bool(np.all(q_j == q_j[0])) and _was_moving(log, res, pre, hi, j)
    if frozen or persistence <= PERSISTENCE:
        size, rate = _reading_error(log, res, config, E[:, j], Mdiag[j], post, k0, j)
        return Signature(
            joint=j,
            type="sensor",
            size=size,
            unit="rad",
            rate=rate,
            persistence=persistence,
            mode="freeze" if frozen else None,
        )
    return _actuator_signature(res, th, config, P, Mfull, allowed, nu, reach, persistence)


def _reading_error(
    log: JointLog,
    res: Residuals,
    config: ObserverConfig | MomentumConfig,
    error: np.ndarray,
    inertia: float,
    post: np.ndarray,
    k0: int,
    j: int,
) -> tuple[float, float | None]:
    """A sensor fault's size (rad) and rate (rad/s, None where it cannot be read) from the
    change ``error`` of joint j's e over the signature's rows ``post`` and its inertia M̂_jj:
    Δ²δq = T² E / M̂_jj per period, summed twice, which sees through the controller's
    reaction (the model predicts it); with samples missing around the onset, or a residual
    not quiet just before it, the jump of the reading away from a quadratic fitted to the
    readings before it (on the controller grid)."""
    T = res.step  # per logged sample (a sub-sampled log: its typical step)
    seg_start = segment_start(res.grid, k0)
    clean_start = k0 > seg_start + config.warmup  # a quiet residual just before onset
    if clean_start and bool(np.all(np.diff(res.grid[post]) == 1)):
        V = np.cumsum(error * T**2 / inertia)
        return float(V.cumsum()[-1]), float(V[-1] / T)
    return _position_jump(log, seg_start, k0, j), None


def _actuator_signature(
    res: Residuals,
    th: Thresholds,
    config: ObserverConfig | MomentumConfig,
    P: np.ndarray,
    Mfull: np.ndarray,
    allowed: np.ndarray,
    nu: np.ndarray,
    reach: int | None,
    persistence: float,
) -> Signature:
    """An actuator fault's joint and size: the persistent torque step ``P`` (n,) decoupled
    through the full inertia ``Mfull``, on the allowed joint where it stands highest over
    its scale (for a lagging residual, ``reach`` given: the joint whose r in ``nu`` does)."""
    n = len(res.joints)
    Mdiag = np.diag(Mfull)
    dtau = P if config.inertia == "full" else Mfull @ (P / Mdiag)
    # The step's scale: the filtered channel's bound when there is one (it sees steps); for
    # the momentum observer, whose e is decoupled through the full M̂ already, the
    # residual's (the unmodelled torque a joint carries: a light wrist's tiny window bound
    # would make the shoulder's fault its own through the smallest leak).
    fs = group_slice(res.observer, "f_tau", n)
    if res.observer == "momentum" or fs is None or len(th.upper) < fs.stop:
        scale = th.upper[n : 2 * n]
    else:
        scale = th.upper[fs]
    if reach is None:
        ja = int(np.argmax(np.where(allowed, np.abs(dtau) / scale, -1.0)))
    else:
        ja = int(np.argmax(np.where(allowed, nu[:, n : 2 * n].max(axis=0), -1.0)))
    return Signature(
        joint=ja,
        type="actuator",
        size=float(dtau[ja]),
        unit="N m",
        rate=None,
        persistence=persistence,
    )


def _was_moving(log: JointLog, res: Residuals, pre: np.ndarray, hi: int, j: int) -> bool:
    """Whether joint j's reading, at the pace it kept over the rows ``pre`` before an onset,
    would have moved by more than two of its steps by row ``hi``: a reading identical from
    the onset on has then stopped (a frozen reading). A joint at rest reads the same too,
    and one that crept a count or two before (a coarse encoder's flicker, a joint coming to
    rest) is no frozen reading: its sameness says nothing."""
    if pre.size < 2:
        return False
    q = log.position[pre, j]
    steps = np.abs(np.diff(q))
    steps = steps[steps > 0]
    if not steps.size:
        return False
    span = float(res.time[pre[-1]] - res.time[pre[0]])
    if span <= 0:
        return False
    pace = abs(float(q[-1] - q[0])) / span
    return pace * float(res.time[hi - 1] - res.time[pre[-1]]) > 2 * float(steps.min())


# Samples read at a time going back through r for its rise (:func:`rise_start`).
RISE_PIECE = 256


def rise_start(r: np.ndarray, k: int, floor: int = 0, fraction: float = 0.1) -> int:
    """The sample where the rise of r (1-D) that crosses at k began: back from k while r
    stays on its side of r(k)'s sign and its change from there is over ``fraction`` of
    r(k)'s (a first-order lag rising to a step: its first samples, which any window of the
    onset must reach back to for a small fault that crosses late); no further back than
    ``floor``. Read back from k a piece at a time: the rows before the rise are never read
    (an event's cost does not grow with the rows before it)."""
    top = float(np.nan_to_num(r[k], nan=0.0))
    if top == 0:
        return k
    sign, least = np.sign(top), fraction * abs(top)
    i = k
    while i > floor:
        lo = max(floor, i - RISE_PIECE)
        x = np.nan_to_num(r[lo:i], nan=0.0)
        stops = np.flatnonzero((np.sign(x) != sign) | (np.abs(x) <= least))
        if stops.size:
            return lo + int(stops[-1]) + 1
        i = lo
    return i


# Either side of the onset r's rise places, the samples of e its change is looked for in.
ONSET_SAMPLES = 6
# Either side of a position-channel crossing, the readings a step of the reading is looked
# for in: at least this many samples, and this long.
MOVED_SAMPLES = 6
MOVED_SECONDS = 0.03
# How much better (F statistic) a step or a kink at the crossing must explain the readings.
MOVED_F = 30.0


def reading_moved(log: JointLog, j: int, k: int) -> bool:
    """Whether joint j's reading changed course at sample k, as a sensor fault makes it
    (a bias steps it, a drift bends it, a freeze stops it) and a sample off its instant
    or a stale read does not (one sample off, the rest on course): the readings either
    side (:data:`MOVED_SAMPLES`, :data:`MOVED_SECONDS`, within k's segment), fitted by a
    cubic in time with and without a step and a kink at t_k, the F statistic of the step
    and kink over :data:`MOVED_F`. False where there are too few readings to tell (no
    evidence of a sensor fault: the log's first samples, a short segment)."""
    t = log.time
    g = log.grid
    lo = segment_start(g, k)
    a = max(lo, min(k - MOVED_SAMPLES, int(np.searchsorted(t, t[k] - MOVED_SECONDS))))
    b = min(log.samples, max(k + MOVED_SAMPLES, int(np.searchsorted(t, t[k] + MOVED_SECONDS))))
    rows = np.arange(a, b)
    if k - a < 4 or b - k < 4:
        return False
    x = (t[rows] - t[k]) / max(float(t[b - 1] - t[a]), 1e-12)
    y = np.asarray(log.position[rows, j], dtype=float)
    y = y - y.mean()
    after = (rows >= k).astype(float)
    base = np.vander(x, 4)
    full = np.column_stack([base, after, after * x])
    sse = []
    for X in (base, full):
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        sse.append(float(np.sum((y - X @ coef) ** 2)))
    dof = len(rows) - full.shape[1]
    if dof <= 0 or sse[1] <= 0:
        return sse[0] > 0
    return (sse[0] - sse[1]) / 2 / (sse[1] / dof) > MOVED_F


def _external(sig: Signature, stats: np.ndarray, th: Thresholds, rows: slice, n: int) -> Signature:
    """An event that a torque channel saw first (the momentum residual or a window step of
    e) and the position channel did not: an actuator fault or an external torque (a
    collision, a push, a payload), on the joint whose momentum residual stands highest over
    its bound, sized by it; a frozen reading stays a sensor fault."""
    if sig.type == "actuator" or sig.mode == "freeze":
        return sig
    tau = slice(n, 2 * n)
    best = np.full(n, -np.inf)
    for p in _pieces(rows):
        x = stats[p, tau]
        nu = abs_normalised(x, th.lower[tau], th.upper[tau])
        np.maximum(best, np.where(np.isfinite(x), nu, -np.inf).max(axis=0), out=best)
    if not np.isfinite(best).any():  # no momentum residual in the event's rows
        return sig
    j = int(np.argmax(best))
    size = _largest(stats, rows, n + j, nan=0.0)
    return Signature(j, "actuator", size, "N m", None, sig.persistence)


def _level(late: np.ndarray) -> np.ndarray:
    """e's persistent level (per joint) over the samples ``late`` after the onset: the mean
    less the lowest and the highest sample (the median for fewer than 4). e is quantised (an
    encoder count moves it by M̂_jj × resolution / T², several N m on a heavy joint at 1 kHz)
    and a median of a few samples is then one of its levels, not the level: a 5 N m step on
    a 4.7 N m quantum read as 2.4, a step that looked half gone, a sensor fault."""
    if len(late) < 4:
        return np.median(late, axis=0)
    return np.sort(late, axis=0)[1:-1].mean(axis=0)


def slow_signature(
    log: JointLog,
    res: Residuals,
    model: NominalModel,
    config: ObserverConfig | MomentumConfig,
    stats: np.ndarray,
    ratio: np.ndarray,
    k_peak: int,
    k0: int,
) -> Signature:
    """An event first seen on the slow channel: an actuator fault (or an external torque) on
    the joint whose s_tau is furthest past its bound (``ratio`` (n,): |ν| of s_tau over the
    event, 0 for joints that did not cross), its size the s_tau step at ``k_peak`` decoupled
    through M̂ at the onset ``k0``."""
    n = len(res.joints)
    ja = int(np.argmax(ratio))
    slow = group_slice(res.observer, "s_tau", n)
    assert slow is not None
    step = np.nan_to_num(stats[k_peak, slow])
    Mfull = model.inertia(log.position[k0])
    dtau = step if config.inertia == "full" else Mfull @ (step / np.diag(Mfull))
    return Signature(ja, "actuator", float(dtau[ja]), "N m", None, 1.0)


def _position_jump(log: JointLog, seg_start: int, k0: int, j: int) -> float:
    """q_j(k0) minus the quadratic through the readings of the 3 PRE periods before the
    segment that holds k0 (the fault began somewhere in that segment), rad."""
    g = log.grid
    lo = int(np.searchsorted(g, g[seg_start] - 3 * PRE))
    x = (g[lo:seg_start] - g[k0]).astype(float)
    if x.size < 3:
        return float("nan")
    coef = np.polyfit(x, log.position[lo:seg_start, j], 2)
    return float(log.position[k0, j] - np.polyval(coef, 0.0))


def _crossed(crossed: np.ndarray, names: list[str], joint: int, n: int) -> list[str]:
    """Names of the joint's components (r_pos, r_tau, f_tau) that crossed (``crossed``: per
    column, :func:`_any` of the event's rows)."""
    cols = [joint + g * n for g in range(monitored_groups(len(crossed), n))]
    return [names[c] for c in cols if crossed[c]]


# An event's rows are read a piece at a time (an alarm may last the whole log, and its rows
# of the statistics would be arrays of the log's size): the same figures as from all at once.
def _pieces(rows: slice) -> Iterator[slice]:
    """``rows`` a piece (:data:`~tdofdi_cli.logs.pieces.PIECE` rows) at a time, the pages of
    the file-backed arrays let go between two (:func:`~tdofdi_cli.logs.spill.tidy`): an
    event as long as the log is read over all of its statistics' columns, a row of them
    several hundred bytes, in the memory of one piece."""
    for s in spans(rows.stop - rows.start, tidy_every=1):
        yield slice(rows.start + s.start, rows.start + s.stop)


def _any(a: np.ndarray, rows: slice) -> np.ndarray:
    """Per column, whether the boolean ``a`` is set in any of ``rows``."""
    out = np.zeros(a.shape[1], dtype=bool)
    for p in _pieces(rows):
        out |= a[p].any(axis=0)
    return out


def _first(a: np.ndarray, rows: slice, cols: Any) -> int:
    """The first of ``rows`` where the boolean ``a`` is set in one of ``cols`` (one is)."""
    for p in _pieces(rows):
        hit = np.flatnonzero(a[p, cols].any(axis=1))
        if hit.size:
            return p.start + int(hit[0])
    raise ValueError("no row set")


def _peaks(stats: np.ndarray, rows: slice, cols: Any, th: Thresholds) -> np.ndarray:
    """Per column of ``cols``, the largest |ν| over ``rows`` (NaN as 0)."""
    lo, hi = th.lower[cols], th.upper[cols]
    out = np.zeros(len(lo))
    for p in _pieces(rows):
        np.maximum(out, abs_normalised(stats[p][:, cols], lo, hi).max(axis=0), out=out)
    return out


def _peak_row(stats: np.ndarray, rows: slice, c: int, th: Thresholds) -> int:
    """The first of ``rows`` where column ``c``'s |ν| is largest."""
    best, at = -1.0, rows.start
    for p in _pieces(rows):
        nu = abs_normalised(stats[p, c : c + 1], th.lower[c : c + 1], th.upper[c : c + 1])[:, 0]
        i = int(np.argmax(nu))
        if nu[i] > best:
            best, at = float(nu[i]), p.start + i
    return at


def _largest(x: np.ndarray, rows: slice, c: int, nan: float | None = None) -> float:
    """Column ``c``'s value of largest magnitude over ``rows`` (the first such): NaN taken
    as ``nan``, or passed over when None (ValueError when every value is NaN)."""
    best, value = -1.0, float("nan")
    for p in _pieces(rows):
        col = x[p, c]
        mag = np.abs(col) if nan is None else np.abs(np.where(np.isfinite(col), col, nan))
        mag = np.where(np.isnan(mag), -1.0, mag)
        i = int(np.argmax(mag))
        if mag[i] > best:
            best = float(mag[i])
            value = float(col[i]) if nan is None or np.isfinite(col[i]) else nan
    if best < 0:
        raise ValueError("All-NaN slice encountered")
    return value


def detect(
    log: JointLog,
    res: Residuals,
    th: Thresholds,
    model: NominalModel,
    config: ObserverConfig | MomentumConfig,
) -> dict[str, Any]:
    """The detection report of one log (INTERFACE.md, "Detection report")."""
    n = len(res.joints)
    groups = monitored_groups(len(th.components), n)
    stats = monitored_values(res, groups, share=True)
    th, changed = th.for_log(stats, log.log_step)
    over, peak = crossings(stats, th.lower, th.upper)
    events = find_events(np.asarray(over.any(axis=1)), res.time, quiet_seconds(res.step))
    report = report_events(log, res, th, model, config, stats, over, peak, events)
    report["warnings"].extend(changed)
    return report


@dataclass
class _Log:
    """What every event of one log's report reads: the log, its residuals and statistics,
    where they cross, and the windows and lengths the onset rules use."""

    log: JointLog
    res: Residuals
    th: Thresholds
    model: NominalModel
    config: ObserverConfig | MomentumConfig
    stats: np.ndarray
    over: np.ndarray
    n: int
    groups: int
    names: list[str]
    channels: list[str]
    m: int  # the filtered channel's window, samples
    momentum: bool
    e: np.ndarray | None  # the torque prediction error, where a rule reads it
    m_onset: int  # the momentum onset's window, samples
    quiet: float  # s

    @classmethod
    def of(
        cls,
        log: JointLog,
        res: Residuals,
        th: Thresholds,
        model: NominalModel,
        config: ObserverConfig | MomentumConfig,
        stats: np.ndarray,
        over: np.ndarray,
    ) -> _Log:
        n = len(res.joints)
        groups = monitored_groups(stats.shape[1], n)
        m = filter_length(res.step)
        momentum = isinstance(config, MomentumConfig)
        return cls(
            log=log,
            res=res,
            th=th,
            model=model,
            config=config,
            stats=stats,
            over=over,
            n=n,
            groups=groups,
            names=statistic_names(res.joints, groups, res.observer),
            channels=list(layout(res.observer, groups)),
            m=m,
            momentum=momentum,
            e=prediction_error(res) if with_channels(groups) or momentum else None,
            m_onset=config.onset_window(res.step) if isinstance(config, MomentumConfig) else m,
            quiet=quiet_seconds(res.step),
        )

    def when(self, k: int) -> dict[str, float]:
        return {
            "onset_time": _seconds(self.res.start_time + self.res.time[k]),
            "onset_offset": _seconds(self.res.time[k]),
        }

    def first_residual(self, onset: int, stop: int | None = None) -> int:
        """``onset`` moved on until the row before it has every residual (never before the
        run's first residual: a change needs a row before it to change from), but not past
        ``stop``."""
        values = self.res.values
        while onset > 0 and not np.isfinite(values[onset - 1]).all():
            if stop is not None and onset >= stop:
                break
            onset += 1
        return onset


@dataclass
class _Before:
    """What the events before tell the next one: the last fault's end and joint (None
    before the first) and the sign of its size, the previous event's last row, the (joint,
    class) pairs already reported as faults, and the position-channel crossings ignored."""

    last_fault: tuple[float, str] | None = None
    last_sign: float = 0.0
    previous_end: int = -1
    seen: set[tuple[int, str]] = field(default_factory=set)
    ignored: int = 0


def report_events(
    log: JointLog,
    res: Residuals,
    th: Thresholds,
    model: NominalModel,
    config: ObserverConfig | MomentumConfig,
    stats: np.ndarray,
    over: np.ndarray,
    peak: np.ndarray,
    events: list[tuple[int, int]],
    envelope: list[str] | None = None,
    between: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """The report from the crossings: ``stats`` the monitored statistics (N, groups n),
    ``over`` where they cross, ``peak`` the peak of |ν| per column, ``events`` the [first,
    last] rows of each event (:func:`channels.find_events`); ``envelope``: the envelope
    warnings when computed already; ``between``: called after each event and each fault's
    mode (the block path lets the pages it read go, :func:`tdofdi_cli.logs.spill.release`).

    Per event: the channel that fired (:func:`_fired`), its onset and signature by that
    channel's rule (:func:`_on_r`, :func:`_on_slow`, :func:`_on_other`), then whether it is
    a fault or an alarm (:func:`_attribute`) and the alarms it caused on other joints
    (:func:`_consequences`). Every read of the arrays is within an event's own window (its
    rows, the signature and mode windows around its onset:
    :func:`tdofdi_cli.blocks.event_margins`), so the block-wise path (:mod:`tdofdi_cli.blocks`)
    passes arrays whose other rows were never computed."""
    cx = _Log.of(log, res, th, model, config, stats, over)
    before = _Before()
    faults: list[dict[str, Any]] = []
    alarms: list[dict[str, Any]] = []
    for first, last in events:
        fired = _fired(cx, first, last)
        if fired is None:
            before.ignored += 1
            continue
        group, k_fire = fired
        rows = slice(first, last + 1)
        gc = slice(group * cx.n, (group + 1) * cx.n)
        nu_fire = abs_normalised(stats[k_fire : k_fire + 1, gc], th.lower[gc], th.upper[gc])
        column = group * cx.n + int(np.argmax(np.where(over[k_fire, gc], nu_fire[0], -1.0)))
        channel = cx.channels[group]
        crossed_cols = _any(over, rows)
        fresh = False  # a change of e that began after the previous event (the slow channel)
        if cx.momentum and channel == "r_tau":
            placed = _on_r(cx, before, first, last, k_fire, column % cx.n, crossed_cols)
            if placed is None:  # the lagging r of the fault the event before found
                before.previous_end = last
                continue
            onset, sig = placed
        elif cx.e is not None and channel in SLOW_CHANNELS:
            onset, sig, fresh = _on_slow(cx, before, first, last, channel, crossed_cols)
        else:
            onset, sig = _on_other(cx, first, last, k_fire, column % cx.n, channel, crossed_cols)
        primary = {
            "joint": res.joints[sig.joint],
            "type": sig.type,
            **cx.when(onset),
            "size": sig.size,
            "unit": sig.unit,
            "components": _crossed(crossed_cols, cx.names, sig.joint, cx.n),
            "channel": channel,
        }
        if onset != first:
            primary["detection_offset"] = _seconds(res.time[first])
        if sig.rate is not None:
            primary["rate"] = sig.rate
        if sig.mode is not None:
            primary["mode"] = sig.mode
        _attribute(cx, before, primary, sig, channel, fresh, first, last, faults, alarms)
        alarms += _consequences(cx, sig, rows, crossed_cols)
        if between is not None:
            between()
    faults.sort(key=lambda f: f["onset_offset"])
    alarms.sort(key=lambda f: f["onset_offset"])
    report = _report(cx, peak, faults, alarms, before.ignored, envelope)
    from tdofdi_cli.events import annotate

    return annotate(report, log, res, model, config.inertia, between)


def _fired(cx: _Log, first: int, last: int) -> tuple[int, int] | None:
    """The statistic group that fired and the row where it did: the fastest one crossing
    within the signature window of the event's first crossing (a sensor fault's impulse
    crosses the slow channel at once too, by its size, but it is the per-sample residual's
    event). A position-channel crossing whose reading is where it was (one sample off its
    instant or stale, on a host recorder) is no sensor fault: the event is a torque
    channel's if one crossed in it, else nothing (None)."""
    n, groups, over = cx.n, cx.groups, cx.over
    head = over[first : min(last, first + WINDOW) + 1].reshape(-1, groups, n)
    group = int(np.flatnonzero(head.any(axis=(0, 2)))[0])
    k_fire = first + int(np.flatnonzero(head[:, group].any(axis=1))[0])
    if group == 0:
        j0 = int(np.flatnonzero(head[k_fire - first, 0])[0])
        if not reading_moved(cx.log, j0, k_fire):
            rows = slice(first, last + 1)
            torque = _any(over, rows).reshape(groups, n)[1:]
            if not torque.any():
                return None
            group = 1 + int(np.flatnonzero(torque.any(axis=1))[0])
            k_fire = _first(over, rows, slice(group * n, (group + 1) * n))
    return group, k_fire


def _crossed_joints(cx: _Log, crossed_cols: np.ndarray) -> np.ndarray:
    return np.asarray(crossed_cols.reshape(cx.groups, cx.n).any(axis=0))


def _on_r(
    cx: _Log,
    before: _Before,
    first: int,
    last: int,
    k_fire: int,
    j: int,
    crossed_cols: np.ndarray,
) -> tuple[int, Signature] | None:
    """Onset and signature of an event first seen on the momentum observer's lagging r
    (joint ``j``): where r's rise began (a level, then a step and a ramp: a first-order lag's
    response to a step or a ramp of torque), looked for back to where r was a tenth of its
    crossing value (a small fault crosses late); on a controller grid, e's change around it.
    None when it is the lagging r of the fault the event before found (a window channel saw
    its step first): that fault, not a new one."""
    res, e = cx.res, cx.e
    r_j = windowed(res, slow=True)[:, j]
    # (no further back than twice r's lag: its level may never fall to a tenth)
    back = rise_start(r_j, k_fire, floor=max(0, k_fire - int(2 * res.lag / res.step)))
    onset = change_start(r_j, k_fire, max(4 * cx.m_onset, 2 * (k_fire - back)))
    held = 0  # samples between a torque's change and e's (below)
    if res.on_grid and e is not None:  # e changes where the torque did: to the sample
        # (a level, then a step and a ramp, as r: a null or scale fault's error follows the
        # command, which the controller raises as the arm falls behind), looked for on both
        # sides of r's onset (past the crossing where that is near: a step needs a few
        # samples after it to be told from noise)
        around = max(cx.m, ONSET_SAMPLES)
        end = min(len(e) - 1, onset + 2 * around)
        onset = change_start(e[:, j], end, 4 * around)
        # e(k) holds the reading q(k) and the command u(k-1) (tdofdi_cli.momentum): a
        # reading that changed at row k changes e at row k, a torque from row k + 1, so an
        # actuator fault's onset is a row before e's change
        held = 1
    onset = cx.first_residual(onset)
    if (
        before.last_fault is not None
        and before.last_fault[1] == res.joints[j]
        and res.time[onset] <= before.last_fault[0] + res.lag
        and np.sign(r_j[k_fire]) == before.last_sign
    ):
        return None
    reach = min(last, first + 2 * cx.m_onset)
    crossed = _crossed_joints(cx, crossed_cols)
    sig = isolate(cx.log, res, cx.th, cx.model, cx.config, onset, cx.stats, crossed, reach)
    sig = _external(sig, cx.stats, cx.th, slice(first, last + 1), cx.n)
    if sig.type == "actuator" and onset - held > 0:
        if np.isfinite(res.values[onset - held]).all():
            onset -= held
    return onset, sig


def _on_slow(
    cx: _Log, before: _Before, first: int, last: int, channel: str, crossed_cols: np.ndarray
) -> tuple[int, Signature, bool]:
    """Onset and signature of an event first seen on the slow channel (or the held one):
    the start of the change of e (of r, off a controller grid) on the joint that crossed it
    most; never before the previous event ended, unless the change undoes the last fault
    (its end is a step back that the event before held). Also whether the change began
    after the previous event (``fresh``: a fault that recurs, not an echo)."""
    res, stats, th, e = cx.res, cx.stats, cx.th, cx.e
    assert e is not None
    rows = slice(first, last + 1)
    slow = group_slice(res.observer, channel, cx.n)
    assert slow is not None
    ratio = np.where(crossed_cols[slow], _peaks(stats, rows, slow, th), 0.0)
    j = int(np.argmax(ratio))
    k_peak = _peak_row(stats, rows, slow.start + j, th)
    changes = e if res.on_grid else windowed(res, slow=True)
    a_w, b_w = slow_lengths(res.step) if channel == "s_tau" else held_lengths(res.step)
    onset = change_start(changes[:, j], first, a_w + 2 * b_w)
    onset = cx.first_residual(onset, stop=first)
    fresh = onset > before.previous_end + 1
    undoing = (
        before.last_fault is not None
        and before.last_fault[1] == res.joints[j]
        and np.sign(stats[k_peak, slow][j]) == -before.last_sign
    )
    if not undoing:
        onset = max(onset, before.previous_end + 1)
    sig = slow_signature(cx.log, res, cx.model, cx.config, stats, ratio, k_peak, onset)
    return onset, sig, fresh


def _on_other(
    cx: _Log, first: int, last: int, k_fire: int, j: int, channel: str, crossed_cols: np.ndarray
) -> tuple[int, Signature]:
    """Onset and signature of an event first seen on the per-sample residual (the row it
    fired) or the filtered channel (e's change point on joint ``j``)."""
    onset = k_fire
    if cx.e is not None and channel == "f_tau":
        onset = cx.first_residual(change_point(cx.e[:, j], k_fire, cx.m))
    crossed = _crossed_joints(cx, crossed_cols)
    sig = isolate(cx.log, cx.res, cx.th, cx.model, cx.config, onset, cx.stats, crossed)
    if cx.momentum and channel == "f_tau":
        sig = _external(sig, cx.stats, cx.th, slice(first, last + 1), cx.n)
    return onset, sig


def _attribute(
    cx: _Log,
    before: _Before,
    primary: dict[str, Any],
    sig: Signature,
    channel: str,
    fresh: bool,
    first: int,
    last: int,
    faults: list[dict[str, Any]],
    alarms: list[dict[str, Any]],
) -> None:
    """``primary`` into ``faults``, into ``alarms`` (the same fault again: its end, a
    recurrence, an echo), or nowhere (an echo on the fault's own joint); ``before`` moved on.

    The slow channel remembers e over its windows: an event it starts within that memory of
    an earlier fault is that fault's echo (a sensor fault's impulse pair crossing a window
    edge), not a new fault; unless e changed anew after the earlier event ended (a fault
    that recurs: a new step, not the old one leaving a window)."""
    res, last_fault = cx.res, before.last_fault
    memory = sum(SLOW_SECONDS if channel == "s_tau" else HELD_SECONDS) + 2 * cx.quiet
    echo = (
        channel in SLOW_CHANNELS
        and not fresh
        and last_fault is not None
        and res.time[first] - last_fault[0] <= memory
    )
    key = (sig.joint, sig.type)
    if echo and last_fault is not None and last_fault[1] == res.joints[sig.joint]:
        pass  # the echo on the fault's own joint is that fault: not listed again
    elif key in before.seen or echo:
        primary["caused_by"] = last_fault[1] if echo and last_fault else res.joints[sig.joint]
        if echo:  # a consequence whatever its own class (events._ends keeps it one)
            primary["echo"] = True
        alarms.append(primary)
    else:
        before.seen.add(key)
        faults.append(primary)
    if not echo:
        before.last_fault = (
            float(res.time[last]),
            str(primary.get("caused_by", primary["joint"])),
        )
        before.last_sign = float(np.sign(sig.size))
    before.previous_end = last


def _consequences(
    cx: _Log, sig: Signature, rows: slice, crossed_cols: np.ndarray
) -> list[dict[str, Any]]:
    """The alarms an event's fault (on ``sig.joint``) caused on the other joints that
    crossed in it: each at its first crossing, sized by its largest statistic."""
    n, res = cx.n, cx.res
    out = []
    for i in range(n):
        if i == sig.joint:
            continue
        cols = [i + g * n for g in range(cx.groups)]
        if not crossed_cols[cols].any():
            continue
        k_i = _first(cx.over, rows, cols)
        c = cols[int(np.argmax(_peaks(cx.stats, rows, cols, cx.th)))]
        out.append(
            {
                "joint": res.joints[i],
                "type": sig.type,
                **cx.when(k_i),
                "size": _largest(cx.stats, rows, c),
                "unit": "rad" if c < n else "N m",
                "components": _crossed(crossed_cols, cx.names, i, n),
                "caused_by": res.joints[sig.joint],
            }
        )
    return out


def _report(
    cx: _Log,
    peak: np.ndarray,
    faults: list[dict[str, Any]],
    alarms: list[dict[str, Any]],
    ignored: int,
    envelope: list[str] | None,
) -> dict[str, Any]:
    """The log's report of ``faults`` and ``alarms``: status, timing, per-joint status and
    peaks, warnings."""
    log, res, n, groups = cx.log, cx.res, cx.n, cx.groups
    faulty = {f["joint"] for f in faults}
    alarmed = {a["joint"] for a in alarms}
    joints = [
        {
            "joint": jn,
            "status": "fault" if jn in faulty else "alarm" if jn in alarmed else "ok",
            "peak_over_threshold": float(max(peak[i + g * n] for g in range(groups))),
            "peaks": {cx.channels[g]: float(peak[i + g * n]) for g in range(groups)},
        }
        for i, jn in enumerate(res.joints)
    ]
    notes = []
    if ignored:
        notes.append(
            f"{plural(ignored, 'crossing')} of the position channel with the reading back on "
            "its course right after (a sample off its instant or stale, as host recorders "
            "write them): not sensor faults"
        )
    return {
        "log": log.path,
        "status": "fault" if faults else "healthy",
        "sample_time": round(float(res.sample_time), 12),
        **_step_fields(log),
        "samples": int(log.samples),
        "start_time": _seconds(res.start_time),
        "duration": _seconds(res.time[-1] - res.time[0]) if log.samples else 0.0,
        "faults": faults,
        "alarms": alarms,
        "joints": joints,
        "warnings": list(log.warnings)
        + step_warnings(log, cx.th)
        + (envelope_warnings(log, cx.th) if envelope is None else envelope)
        + notes,
    }


def step_warnings(log: JointLog, th: Thresholds) -> list[str]:
    """A warning when the log's typical step lies outside the calibration logs' range (the
    bounds hold for the steps they were calibrated on; another step's noise is met by
    scaling each bound to the log's own spread, :meth:`Thresholds.for_log`)."""
    span = th.step_range()
    if span is None or log.samples < 2:
        return []
    mine = log.log_step
    if in_step_range(mine, *span):
        return []
    return [
        f"steps of {mine * 1e3:.4g} ms (median), outside the {step_span(*span)} of the calibration "
        "logs: each bound is held to at least the log's own spread; calibrate on logs at "
        "this rate for bounds made for it"
    ]


def envelope_warnings(
    log: JointLog, th: Thresholds, envelope: dict[str, list[float]] | None = None
) -> list[str]:
    """Per joint, where the log goes beyond the speeds, accelerations and torques the
    calibration logs covered (none when the thresholds record no envelope); ``envelope``:
    the log's, when gathered already (:mod:`tdofdi_cli.blocks`)."""
    calibrated = th.statistics.get("envelope") if isinstance(th.statistics, dict) else None
    if not calibrated or log.samples < 3:
        return []
    return outside(log_envelope(log) if envelope is None else envelope, calibrated, log.joints)


def _step_fields(log: JointLog) -> dict[str, float]:
    """The report's ``step_median`` and ``step_spread`` (s): the log's step as a statistic
    (the quartiles' distance), from its time base."""
    st = log.defects.get("steps")
    if not st:
        return {}
    return {
        "step_median": round(st["median_ms"] * 1e-3, 12),
        "step_spread": round(st["spread_ms"] * 1e-3, 12),
    }


def _seconds(t: float) -> float:
    """Times in reports: to the nanosecond, without the float noise of k T sums."""
    return round(float(t), 9)


# Rows read at a time when a log's readings are scanned whole (a long log's are file-backed).
_SCAN_ROWS = 1 << 16


class Readings:
    """What a log's readings showed, piece by piece (:meth:`add`): each joint's smallest
    and largest position, and whether its commanded torque was ever other than zero."""

    def __init__(self, n: int) -> None:
        self.lo = np.full(n, np.inf)
        self.hi = np.full(n, -np.inf)
        self.torqued = np.zeros(n, dtype=bool)
        self.rows = 0

    def add(self, q: np.ndarray, u: np.ndarray) -> None:
        if not len(q):
            return
        np.minimum(self.lo, q.min(axis=0), out=self.lo)
        np.maximum(self.hi, q.max(axis=0), out=self.hi)
        self.torqued |= np.any(u != 0, axis=0)
        self.rows += len(q)

    def unobservable(self, joints: tuple[str, ...]) -> list[dict[str, str]]:
        """The joints whose readings cannot show a fault, one entry per joint and reading
        (the report's ``unobservable``): a position that never changes over the whole log
        (a joint held still, or a frozen reading), a commanded torque that is zero
        throughout (no command logged)."""
        if not self.rows:
            return []
        out = [
            {"joint": j, "reading": "position", "why": "never changes over the log"}
            for j, still in zip(joints, self.lo == self.hi)
            if still
        ]
        out += [
            {"joint": j, "reading": "torque", "why": "zero throughout the log"}
            for j, t in zip(joints, self.torqued)
            if not t
        ]
        return out


def unobservable(log: JointLog) -> list[dict[str, str]]:
    """:meth:`Readings.unobservable` of a log whose readings are all in memory, scanned a
    piece at a time (memory stays bounded for any length of log). A streamed log's are
    gathered as its blocks pass (:attr:`tdofdi_cli.blocks.BlockPath.readings`)."""
    seen = Readings(log.position.shape[1])
    for a in range(0, log.samples, _SCAN_ROWS):
        seen.add(
            np.asarray(log.position[a : a + _SCAN_ROWS]),
            np.asarray(log.torque[a : a + _SCAN_ROWS]),
        )
    return seen.unobservable(log.joints)


def unobservable_warnings(entries: list[dict[str, str]]) -> list[str]:
    """The warnings that say :func:`unobservable`'s entries, one per reading."""
    out = []
    still = [e["joint"] for e in entries if e["reading"] == "position"]
    if still:
        out.append(
            f"the position of {', '.join(still)} never changes over the whole log (a joint "
            "held still, or a frozen reading): a fault there may not show; the verdict "
            "holds for the joints that move"
        )
    zero = [e["joint"] for e in entries if e["reading"] == "torque"]
    if zero:
        out.append(
            f"the commanded torque of {', '.join(zero)} is zero throughout the log (no "
            "command logged, or the wrong column?): the observer compares the motion with "
            "no torque, so its residuals are the joint's whole dynamics, not a fault's"
        )
    return out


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
