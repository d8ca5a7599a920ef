"""What kind of fault, and how bad: the mode of an isolated fault and the figures it needs.

:func:`tdofdi_cli.detect.isolate` says which joint and which class (sensor or actuator) an
event is; this module reads the same torque prediction error e(k) (N m, the running sum of
r_tau, see :mod:`tdofdi_cli.detect`) over a longer stretch to say *how* the joint failed.

Sensor faults (the reading q_m = q + δq is wrong; eq. 17-18). The model's prediction sees
M̂ Δ²δq / T², so the reading's error rebuilt from e is, per period,
Δδq(k) = T² Σ (e - e_0) / M̂_jj (the velocity error times T) and δq = Σ Δδq:

- ``bias`` (δq steps by b and stays): Δδq is one impulse and returns to 0. Figure: ``size``,
  the step b (rad).
- ``drift`` (δq = R (t - t_f)): Δδq steps to R T and stays. Figures: ``rate`` R (rad/s), the
  median of Δδq / T over :data:`DRIFT_SECONDS` after the kink, and ``size``, the error it reaches at
  the end (of the log, or of the fault when it ends within the log): R (t_end - t_f), rad.
- ``freeze`` (the reading repeats while the robot is driven): the reading stays exactly
  constant from the onset on (:data:`FREEZE_SAMPLES` at least). Figures: ``frozen_at``, the
  reading it stuck at (rad), and ``size``, the reading's error: when the reading moves again
  (its end), the jump it makes; when it never does, the error rebuilt from e
  :data:`PRE_SECONDS` after the onset (it grows as long as the robot moves).

The two are told apart by how much of the window-end error the final velocity error
explains, ρ = W Δδq(end) / δq(end): about 0 for a bias (one impulse, then nothing), about 1
for a drift (the same increment every period). An onset less than :data:`CLEAN_START`
samples after a gap (the observer restarts there, and e has no level before the onset) is
called a bias, with isolation's estimate of the reading's jump as its size.

Actuator faults (the delivered torque τ differs from the commanded u; eq. 15-16). Through
the diagonal M̂ of the observer a torque error δu on one joint reaches e of the others; it
is decoupled as δu = M̂ diag(M̂)⁻¹ e (the full M̂ observer needs no decoupling). Over a
stretch before the onset and one after it (until the fault ends), δu_j(k) is fitted by least
squares with a level and a slope (the healthy model error, slowly varying) plus, after the
onset, either

- a constant o (``offset``: τ = u + o), or
- (r - 1) u_j(k) (``scale``: τ = r u, and ``null``, τ = 0, when r is below
  :data:`NULL_RATIO`).

- a ramp o clip((t - t_f) / D, 0, 1) (``ramp``: the error rises to o over D s and stays; a
  push, a dragging brake), fitted over a longer stretch (:func:`_ramp`).

The model with the smaller residual sum of squares wins when the difference is significant
(an F-like statistic above :data:`EVIDENCE`); when the commanded torque hardly varied after
the onset the two cannot be told apart, and the fault is called an ``offset`` (the torque's
error is then constant either way) with ``alternative: "scale"`` and its ``ratio`` also
given. Figures: ``size`` (N m) the torque error (the fitted offset; for scale and null the
step at the onset that isolation measured, since the error then follows the command) and for
scale and null ``ratio`` r, delivered over commanded torque.

A fault ends within the log when a later event on the same joint and of the same class
undoes it: its size has the opposite sign (a bias removed, an offset gone, a drift's error
jumping back). :func:`undoes` is that test; the fault then gets ``end_offset``/``end_time``
and no alarm of its own. An actuator fault shorter than its event (a torque pulse that
ends while the slow channel is still over its bound: no later event) ends where δu steps
back (:func:`_pulse_end`, over the ramp's stretch); its figures are then fitted on its own
rows, and an event of its joint that starts at that end is its end, not a fault
(:func:`tdofdi_cli.events.annotate`). ``tests/test_modes.py`` checks every mode, its
figures and its end on simulated runs, through the command line.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tdofdi_cli.channels import SIGNATURE_SAMPLES
from tdofdi_cli.logs.types import JointLog, segment_end, segment_start
from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import Residuals

# Drift: the rate is read over this long after the kink (s; at least SIGNATURE_SAMPLES, the
# samples after the onset over which a sensor signature is read).
DRIFT_SECONDS = 0.04
# ρ above which a sensor fault is a drift.
DRIFT_SHARE = 0.5
# Seconds of e before the onset (baseline) and after it (the actuator fit).
PRE_SECONDS = 0.1
POST_SECONDS = 0.3
# Samples after the onset skipped by the actuator fit (the step takes two periods).
SETTLE = 3
# Delivered over commanded torque below which a scale fault is a null one.
NULL_RATIO = 0.2
# Evidence (F-like statistic) needed to prefer one actuator model over the other.
EVIDENCE = 10.0
# Ramp: seconds after the onset fitted, the rise times tried (s), and the shortest rise
# that is a ramp rather than a step.
RAMP_SECONDS = 1.0
RAMP_TIMES = np.geomspace(0.01, RAMP_SECONDS, 40)
RAMP_MIN_SECONDS = 0.05
# Rows between evaluations of M̂ when a torque error is decoupled.
DECOUPLE_STRIDE = 10
# Frozen: the reading identical over at least this many samples from the onset.
FREEZE_SAMPLES = 5
# Samples of the onset's run before it that the reading's error rebuilt from e needs
# (a baseline); closer to a gap, a sensor fault's size is isolation's jump of the reading.
CLEAN_START = 12


@dataclass
class Mode:
    """A fault's mode and its figures (report fields: ``size`` and the mode's own)."""

    mode: str
    size: float
    figures: dict[str, float] = field(default_factory=dict)
    end: int | None = None  # sample index at which it ended, when the mode shows it (freeze)
    alternative: str | None = None  # a mode that fits the data as well (offset: "scale")
    from_start: bool = False  # already there at its run's first residuals (:func:`_from_start`)

    def fields(self) -> dict[str, Any]:
        out: dict[str, Any] = {"mode": self.mode, "size": self.size, **self.figures}
        if self.alternative:
            out["alternative"] = self.alternative
        if self.from_start:
            out["from_start"] = True
        return out


def classify(
    log: JointLog,
    res: Residuals,
    model: NominalModel,
    inertia: str,
    joint: int,
    kind: str,
    onset: int,
    stop: int | None = None,
    fallback: float = float("nan"),
) -> Mode:
    """The mode of the fault of class ``kind`` on joint index ``joint`` whose onset is sample
    ``onset``; ``stop``: the sample at which it ended (None: it lasts to the end of the log).
    ``res`` needs the prediction error (``res.prediction``, or r_tau to rebuild it).
    ``fallback``: the size to report when too few samples around the onset have a residual
    (isolation's own estimate)."""
    from tdofdi_cli.channels import prediction_error

    e = prediction_error(res)
    stop = len(res.time) if stop is None else stop
    if kind == "sensor":
        return _sensor(log, res, e, model, joint, onset, stop, fallback)
    return _actuator(log, res, e, model, inertia, joint, onset, stop, fallback)


def undoes(fault: dict[str, Any], later: dict[str, Any]) -> bool:
    """Whether ``later`` (an event's fields, same joint and class) ends ``fault``: the reading
    or the torque steps back (opposite sign), or a frozen reading moves again."""
    if fault.get("mode") == "freeze":
        return True
    ref = fault["size"]
    return bool(np.sign(later["size"]) == -np.sign(ref) != 0)


def _run_bounds(grid: np.ndarray, k: int) -> tuple[int, int]:
    """[first, last] index of the run of consecutive periods holding sample k (binary
    searches: the event's cost does not grow with the log)."""
    return segment_start(grid, k), segment_end(grid, k)


def _sensor(
    log: JointLog,
    res: Residuals,
    e: np.ndarray,
    model: NominalModel,
    j: int,
    k0: int,
    stop: int,
    fallback: float,
) -> Mode:
    T = res.sample_time
    q = log.position[:, j]
    first, last = _run_bounds(res.grid, k0)
    if k0 + FREEZE_SAMPLES < len(q) and np.all(q[k0 : k0 + FREEZE_SAMPLES] == q[k0]):
        end_at = log.first_change(j, k0, stop)
        if end_at is not None:  # the reading moves again: its jump is the error it had reached
            end = int(end_at)
            return Mode("freeze", float(q[k0] - q[end]), {"frozen_at": float(q[k0])}, end=end)
        if k0 - first < CLEAN_START:
            return Mode("freeze", fallback, {"frozen_at": float(q[k0])})
        hi = min(last + 1, stop, k0 + int(round(PRE_SECONDS / T)))
        size = _rebuilt_error(log, res, e, model, j, k0, first, hi)[-1]
        return Mode("freeze", float(size), {"frozen_at": float(q[k0])})
    if k0 - first < CLEAN_START:
        # Right after a gap: e has no level before the onset to refer to. The size is the
        # reading's jump that isolation measured; a drift cannot be told from a bias here.
        return Mode("bias", fallback)
    span = max(SIGNATURE_SAMPLES, int(round(DRIFT_SECONDS / T)))
    hi = min(last + 1, stop, k0 + span + 1)
    dq_step = np.diff(_rebuilt_error(log, res, e, model, j, k0, first, hi), prepend=0.0)
    if dq_step.size < 3:
        return Mode("bias", fallback)
    w = min(len(dq_step), SIGNATURE_SAMPLES + 1)
    dq = float(dq_step[:w].sum())
    share = w * dq_step[w - 1] / dq if dq != 0 else 0.0
    if share > DRIFT_SHARE:
        rate = float(np.median(dq_step[2:]) / T)
        t_end = res.time[min(stop, len(res.time)) - 1]
        return Mode("drift", rate * float(t_end - res.time[k0]), {"rate": rate})
    return Mode("bias", dq)


def _rebuilt_error(
    log: JointLog,
    res: Residuals,
    e: np.ndarray,
    model: NominalModel,
    j: int,
    k0: int,
    first: int,
    hi: int,
) -> np.ndarray:
    """δq_j(k), k = k0 - 1 .. hi - 1 (defined samples only), rebuilt from e: T² ΣΣ (e - e_0) /
    M̂_jj, e_0 the median of e over PRE_SECONDS before the onset, rad."""
    T = res.sample_time
    pre = np.arange(max(first, k0 - int(round(PRE_SECONDS / T))), max(first, k0 - 1))
    pre = pre[np.isfinite(e[pre, j])]  # (the rows read only: the event's window)
    base = float(np.median(e[pre, j])) if pre.size else 0.0
    post = np.arange(max(first, k0 - 1), max(hi, k0))
    post = post[np.isfinite(e[post, j])]
    Mjj = model.inertia(log.position[k0])[j, j]
    return np.cumsum(np.cumsum((e[post, j] - base) * T**2 / Mjj))


def _actuator(
    log: JointLog,
    res: Residuals,
    e: np.ndarray,
    model: NominalModel,
    inertia: str,
    j: int,
    k0: int,
    stop: int,
    fallback: float,
) -> Mode:
    rows, after = _fit_rows(res, e, k0, stop, POST_SECONDS)
    if after.sum() < 3:
        return Mode("offset", fallback)
    if _run_bounds(res.grid, k0)[0] > k0 - int(round(PRE_SECONDS / res.sample_time)):
        du = _decoupled(log, e, model, inertia, j, rows)
        there = _from_start(du, after, log.torque[rows, j])
        if there is not None:
            return there
    if (~after).sum() < 3:
        return Mode("offset", fallback)
    # δu once, on the ramp fit's longer stretch, whose first rows are the step's
    reach, after_reach = _fit_rows(res, e, k0, stop, max(POST_SECONDS, RAMP_SECONDS))
    du_reach = _decoupled(log, e, model, inertia, j, reach)
    end = _pulse_end(res, reach, after_reach, du_reach, log.torque[reach, j], k0)
    if end is not None:  # the fits read the fault's rows only, up to its end
        inside = reach < end
        reach, after_reach, du_reach = reach[inside], after_reach[inside], du_reach[inside]
        inside = rows < end
        rows, after = rows[inside], after[inside]
        if after.sum() < 3:
            return Mode("offset", fallback, end=end)
    ramp = _ramp(res, reach, after_reach, du_reach, log.torque[reach, j], k0)
    if ramp is not None:
        ramp.end = end
        return ramp
    du = du_reach[: len(rows)]
    u = log.torque[rows, j]
    t = res.time[rows] - res.time[k0]
    H = after.astype(float)
    base = np.c_[np.ones_like(t), t]
    off, rss_off = _fit(np.c_[base, H], du)
    sca, rss_sca = _fit(np.c_[base, H * u], du)
    dof = max(len(du) - 3, 1)
    ratio = 1.0 + float(sca[2])
    if rss_off - rss_sca > EVIDENCE * rss_sca / dof:
        # size: the torque error at the onset (isolation's step), as for every actuator fault
        mode = "null" if abs(ratio) < NULL_RATIO else "scale"
        return Mode(mode, fallback, {"ratio": ratio}, end=end)
    if rss_sca - rss_off > EVIDENCE * rss_off / dof:
        return Mode("offset", float(off[2]), end=end)
    # The command hardly varied: a scale fault of this ratio would look the same.
    return Mode("offset", float(off[2]), {"ratio": ratio}, end=end, alternative="scale")


def _from_start(du: np.ndarray, after: np.ndarray, u: np.ndarray) -> Mode | None:
    """The mode of an actuator fault whose onset lies within :data:`PRE_SECONDS` of its run's
    start (the log's, or a gap's end) when it was already there before: δu after the onset
    stands at a level that the rows before it (if any) share, instead of stepping to it. Its
    size is that level against the nominal model (there is no healthy stretch to step from),
    an offset o or, when it follows the command, a level and (r − 1) u_j; ``from_start``
    says so. None
    when δu steps at the onset (by more than half its level after it)."""
    level = float(np.median(du[after]))
    if (~after).sum() >= 3:
        step = _fit(np.c_[np.ones(len(du)), after.astype(float)], du)[0][1]
        if abs(step) > 0.5 * abs(level):
            return None
    y, x = du[after], u[after]
    rss_off = float(np.sum((y - level) ** 2))
    sca, rss_sca = _fit(np.c_[np.ones_like(x), x], y)  # the model's error a level beside it
    ratio = 1.0 + float(sca[1])
    dof = max(len(y) - 2, 1)
    if rss_off - rss_sca > EVIDENCE * rss_sca / dof:
        mode = "null" if abs(ratio) < NULL_RATIO else "scale"
        return Mode(mode, level, {"ratio": ratio}, from_start=True)
    return Mode("offset", level, from_start=True)


def _pulse_end(
    res: Residuals, rows: np.ndarray, after: np.ndarray, du: np.ndarray, u: np.ndarray, k0: int
) -> int | None:
    """The sample at which a torque error that stepped at the onset steps back, within the
    stretch fitted (a fault shorter than the slow channel's window and the quiet time after
    it: one event, its end inside), or None.

    The pulse o on [onset, k1) is fitted with the level and slope (as the other actuator
    fits), for every end k1 at once (with them projected out, the pulse's column is a prefix
    of the rows after the onset: its sums are cumulative sums). It must fit δu better than
    the step (the pulse that lasts the whole stretch) and than the scale model by
    :data:`EVIDENCE`, with :data:`SETTLE` rows at least on either side of its end. A scale
    fault's error, which falls with the command, is no pulse: the test against the scale
    model keeps it."""
    a = np.flatnonzero(after)
    if len(a) < 4 * SETTLE or (~after).sum() < 3:
        return None
    t = res.time[rows] - res.time[k0]
    base = np.c_[np.ones_like(t), t]
    Q, _ = np.linalg.qr(base)
    r = du - Q @ (Q.T @ du)
    sr = np.cumsum(r[a])  # c·r for a pulse over the first m rows after the onset
    sq = np.cumsum(Q[a], axis=0)
    cc = np.arange(1, len(a) + 1) - np.einsum("ij,ij->i", sq, sq)  # |c|² (c: projected)
    gain = np.divide(sr**2, cc, out=np.zeros_like(cc), where=cc > 1e-12)
    lo, hi = SETTLE, len(a) - 2 * SETTLE  # pulses of SETTLE rows or more, ending before the last
    if hi <= lo:
        return None
    m = lo + int(np.argmax(gain[lo:hi]))
    rss = max(float(r @ r - gain[m]), 0.0)
    rss_step = max(float(r @ r - gain[-1]), 0.0)  # the pulse over every row after the onset
    _, rss_sca = _fit(np.c_[base, after * u], du)
    dof = max(len(du) - 4, 1)  # level, slope, o and the end
    if min(rss_step, rss_sca) - rss > EVIDENCE * rss / dof:
        return int(rows[a[m]])
    return None


def _fit_rows(
    res: Residuals, e: np.ndarray, k0: int, stop: int, post: float
) -> tuple[np.ndarray, np.ndarray]:
    """The samples an actuator fit reads: :data:`PRE_SECONDS` before the onset ``k0`` and
    ``post`` s after it, within its run of consecutive periods and before ``stop``, with a
    prediction error on every joint, less the :data:`SETTLE` samples after the onset; and
    which of them are after the onset."""
    T = res.sample_time
    first, last = _run_bounds(res.grid, k0)
    lo = max(first, k0 - int(round(PRE_SECONDS / T)))
    hi = min(last + 1, stop, k0 + int(round(post / T)) + 1)
    rows = np.arange(lo, hi)
    rows = rows[np.isfinite(e[rows]).all(axis=1)]
    after = rows >= k0 + SETTLE
    keep = (rows < k0) | after
    return rows[keep], after[keep]


def _ramp(
    res: Residuals, rows: np.ndarray, after: np.ndarray, du: np.ndarray, u: np.ndarray, k0: int
) -> Mode | None:
    """A ``ramp``: the torque error grows linearly from the onset to its level o over D s and
    then stays (a hand pushing the arm, a brake starting to drag, a drive losing torque
    gradually). Fitted on :data:`RAMP_SECONDS` after the onset (a ramp's level is seen once
    it is reached), with the healthy level and slope as the other actuator fits: a ramp of
    some rise time D of :data:`RAMP_TIMES` must fit the decoupled δu better than the step
    (offset) and the scale model, by :data:`EVIDENCE`, and D be at least
    :data:`RAMP_MIN_SECONDS` (a step takes a few periods to show in e, and that is no ramp).
    Figures: ``size`` the level o (N m), ``rise_time`` D (s). ``rows``, ``after``: the rows
    fitted (:func:`_fit_rows`) and which are after the onset; ``du`` and ``u``: the decoupled
    torque error and the joint's commanded torque on them."""
    if after.sum() < 3 or (~after).sum() < 3:
        return None
    t = res.time[rows] - res.time[k0]
    rises = RAMP_TIMES[(RAMP_TIMES >= RAMP_MIN_SECONDS) & (RAMP_TIMES <= t.max())]
    if rises.size == 0:
        return None
    base = np.c_[np.ones_like(t), t]
    H = after.astype(float)
    _, rss_off = _fit(np.c_[base, H], du)
    _, rss_sca = _fit(np.c_[base, H * u], du)
    # Every rise time at once: with the level and slope projected out (Q), the least-squares
    # fit of one more column c leaves rss = |r|² - (c·r)² / |c|² and has the coefficient c·r / |c|².
    Q, _ = np.linalg.qr(base)
    r = du - Q @ (Q.T @ du)
    C = np.clip(t[:, None] / rises[None, :], 0.0, 1.0) * H[:, None]
    C -= Q @ (Q.T @ C)
    cc = np.einsum("ij,ij->j", C, C)
    cr = C.T @ r
    gain = np.divide(cr**2, cc, out=np.zeros_like(cc), where=cc > 0)
    best = int(np.argmax(gain))
    rss = max(float(r @ r - gain[best]), 0.0)
    dof = max(len(du) - 4, 1)  # level, slope, o and D
    if cc[best] > 0 and min(rss_off, rss_sca) - rss > EVIDENCE * rss / dof:
        return Mode("ramp", float(cr[best] / cc[best]), {"rise_time": float(rises[best])})
    return None


def _fit(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ coef
    return coef, float(r @ r)


def _decoupled(
    log: JointLog, e: np.ndarray, model: NominalModel, inertia: str, j: int, rows: np.ndarray
) -> np.ndarray:
    """δu_j = [M̂ diag(M̂)⁻¹ e]_j on ``rows`` (e itself with the full-inertia observer). The
    weights M̂_ji / M̂_ii are taken every :data:`DECOUPLE_STRIDE` rows (M̂ varies smoothly with
    the configuration), from Pinocchio's batch passes: diag(M̂), and M̂'s column j (= row j,
    M̂ is symmetric) as the product M̂ e_j."""
    if inertia == "full":
        return e[rows, j].astype(float)
    q = log.position[rows[::DECOUPLE_STRIDE]]
    diag = model.batch_terms(q, None, "none", "diagonal", "none").inertia
    unit = np.zeros_like(q)
    unit[:, j] = 1.0
    weights = model.batch_inertia_product(q, unit) / diag
    weights = np.repeat(weights, DECOUPLE_STRIDE, axis=0)[: len(rows)]
    return np.einsum("ij,ij->i", e[rows], weights)
