"""The sample instants of a log whose stamps sit on no controller grid: host receive times.

A recorder on a PC stamps each sample when it receives it: the instant the controller
sampled the joints plus a receive delay that jitters, and now and then a late delivery
after which the samples queued behind it arrive at once, microseconds apart. The observers
step on each sample's own interval (eq. 12: v(k) = (q(k) − q(k−1)) / T_k), so an error of the
instants is an error of the velocity, and of every residual built on it: a sample received
20 µs after the one before, when they were sampled 10 ms apart, reads a velocity 500 times
too large. Three readings of the stamps, in :func:`instants`:

- ``stamps``: the stamps, except where a late delivery bunched samples (:func:`anchored`):
  the samples that a minimum step of :data:`LATE_STEP` of the median step moves back
  (:func:`regularised`) lie between two that it leaves where they are (anchors, received
  on time); when the anchors' interval holds as many median steps as it has samples (no
  sample lost in it), the samples are spread evenly over it, else they keep the
  regularised instants and the observers restart there;
- ``smoothed``: the instants of a logger that polls at a steady rate (:func:`smoothed`):
  each sample's poll count from those steps, and its offset from the poll grid the median
  over :data:`SMOOTH_HALF` polls either side (within a segment), which takes the receive
  jitter out of the instants;
- ``motion``: the steps the readings themselves tell (:func:`motion`). A logger that polls
  a controller at another rate takes each time the latest controller sample, so its steps
  are an irregular number of controller periods (4 or 5 ms at 233 Hz from 1 kHz) that no
  stamp shows: the stamps' 4.3 ms against the true 4 and 5 make a velocity error of 12 %
  every few samples. Each moving joint's increment over the local chord velocity around it
  (through two samples either side) is the step its reading took; the weighted median over
  the moving joints (at least :data:`MOTION_JOINTS`, so that one joint's faulty reading
  never moves a sample), summed, gives the instants' fine structure, and the median over
  :data:`SMOOTH_HALF` samples either side of their offset from the stamps their place.

The time base (:func:`tdofdi_cli.logs.defects.condition`) takes, among these and the
controller grid or the logged velocities' placement where they apply, the reading whose
motion is smoothest (:func:`roughness`): the healthy residual's noise is the velocity's, so
a reading is kept only where it lowers it. Steps longer than :func:`gap_step` are gaps: the
observers restart after them.
"""

from __future__ import annotations

import numpy as np

# A step longer than GAP_SECONDS and than GAP_STEPS median steps is a gap (data loss, a
# stall of the logger): the observers restart after it.
GAP_SECONDS = 0.05
GAP_STEPS = 4.0
# No step of the regularised stamps is shorter than this share of the median step.
LATE_STEP = 0.9
# A run of late samples is spread between its anchors when their interval holds its count
# of median steps within half a step plus this share of them (a logger's pattern of 10 and
# 11 ms steps has a median 5 % off its mean).
ANCHOR_TOLERANCE = 0.05
# Polls either side over which the smoothed clock's offset is a median.
SMOOTH_HALF = 8
# Joints that must move over a step for its reading-implied length to count (the weighted
# median of theirs, :func:`motion`), and the chord's reach either side of the step, samples.
MOTION_JOINTS = 2
MOTION_CHORD = 2
# A run whose readings' instants have a step shorter than this share of the step they tell
# (or of the stamps' where they tell none), or that overlap the runs beside it, keeps the
# instants it was given: the instants always increase.
MOTION_MIN_STEP = 0.2
# The roughness caps each sample's term at this percentile of them: one fault's spike (a
# sensor bias is a jump of the reading) must not decide how the stamps are read.
ROUGH_CAP = 99.5


def gap_step(step: float) -> float:
    """The longest step that is not a gap, s, for a log whose median step is ``step``."""
    return max(GAP_SECONDS, GAP_STEPS * step)


def regularised(t: np.ndarray, step: float) -> np.ndarray:
    """Times ``t`` (sorted) with no step under ``LATE_STEP * step``: t̂(i) = min(t(i),
    t̂(i + 1) − LATE_STEP step), a reverse cumulative minimum of t(j) − j LATE_STEP step."""
    P = LATE_STEP * step
    j = np.arange(len(t), dtype=float)
    x = np.asarray(t, dtype=float) - j * P
    out = np.minimum.accumulate(x[::-1])[::-1]
    out += j * P
    return out


def anchored(t: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(instants, rows where the observers restart) of sorted stamps ``t`` with median step
    ``step``: :func:`regularised`, then every run of moved samples spread evenly between the
    unmoved samples (anchors) around it when their interval D holds as many steps as it has
    samples, |D / step − (k + 1)| < 0.5 + ANCHOR_TOLERANCE (k + 1) for k samples between
    them; a run that does not is kept regularised and the observers restart at its start."""
    t = np.asarray(t, dtype=float)
    out = regularised(t, step)
    moved = out < t
    anchors = np.flatnonzero(~moved)
    rows = np.flatnonzero(moved)
    none = np.zeros(0, dtype=np.int64)
    if rows.size == 0 or anchors.size < 2:
        return out, none
    nxt = np.searchsorted(anchors, rows)
    inside = (nxt > 0) & (nxt < len(anchors))
    i, a, b = rows[inside], anchors[nxt[inside] - 1], anchors[nxt[inside]]
    k = b - a - 1
    span = t[b] - t[a]
    ok = np.abs(span / step - (k + 1)) < 0.5 + ANCHOR_TOLERANCE * (k + 1)
    out[i[ok]] = t[a[ok]] + span[ok] * (i[ok] - a[ok]) / (k[ok] + 1)
    return out, np.unique(a[~ok] + 1).astype(np.int64)


def segments(t: np.ndarray, step: float, cuts: np.ndarray | None = None) -> list[tuple[int, int]]:
    """[start, stop) of the runs of ``t`` without a gap (:func:`gap_step`), also cut before
    the rows ``cuts`` (known breaks)."""
    edges = np.flatnonzero(np.diff(t) > gap_step(step)) + 1
    if cuts is not None and len(cuts):
        edges = np.union1d(edges, cuts)
    bounds = np.concatenate([[0], edges, [len(t)]]).astype(int)
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def smoothed(t: np.ndarray, step: float, runs: list[tuple[int, int]]) -> np.ndarray:
    """The instants of a steady poller: per run, n(i) the poll count (steps of
    max(1, round(Δt/step)) polls) and t̂(i) = n(i) step + the median of t − n step over the
    polls i − SMOOTH_HALF .. i + SMOOTH_HALF of the run (the edge values repeated at its
    ends)."""
    out = np.array(t, dtype=float)
    w = SMOOTH_HALF
    for a, b in runs:
        if b - a < 3:
            continue
        seg = out[a:b]
        n = np.concatenate([[0.0], np.cumsum(np.maximum(1.0, np.rint(np.diff(seg) / step)))])
        off = seg - n * step
        padded = np.pad(off, w, mode="edge")
        windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1)
        out[a:b] = n * step + np.median(windows, axis=1)
    return out


def roughness(t: np.ndarray, q: np.ndarray, runs: list[tuple[int, int]]) -> float:
    """How rough the motion reads on instants ``t``: the mean over samples of Σ_j (Δ²v_j)²,
    v the backward-difference velocity (eq. 12) over each sample's interval, within runs,
    each sample's term capped at the :data:`ROUGH_CAP` percentile; rad²/s². Timing errors
    show in it as velocity noise; a smooth motion adds little."""
    terms = []
    for a, b in runs:
        if b - a < 4:
            continue
        h = np.diff(t[a:b])
        v = np.diff(q[a:b], axis=0) / h[:, None]
        d2 = v[2:] - 2 * v[1:-1] + v[:-2]
        terms.append(np.einsum("ij,ij->i", d2, d2))
    if not terms:
        return 0.0
    x = np.concatenate(terms)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return 0.0
    cap = float(np.percentile(x, ROUGH_CAP))
    return float(np.minimum(x, cap).mean())


def implied_steps(t: np.ndarray, q: np.ndarray, moving_step: float) -> np.ndarray:
    """(N − 1,) the step into each sample k that the readings tell: per joint Δq_k over the
    chord velocity (q(k + c) − q(k − 1 − c)) / (t(k + c) − t(k − 1 − c)), c =
    :data:`MOTION_CHORD`, for the joints whose chord moves them over ``moving_step`` in the
    step; their median weighted by speed where at least :data:`MOTION_JOINTS` move, NaN
    elsewhere."""
    N = len(t)
    out = np.full(N - 1, np.nan)
    if N < 2:
        return out
    k = np.arange(1, N)
    lo = np.clip(k - 1 - MOTION_CHORD, 0, N - 1)
    hi = np.clip(k + MOTION_CHORD, 0, N - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        chord = (q[hi] - q[lo]) / (t[hi] - t[lo])[:, None]
        ratio = (q[1:] - q[:-1]) / chord
    h = np.diff(t)
    moving = np.isfinite(ratio) & (np.abs(chord) * h[:, None] > moving_step)
    weight = np.where(moving, np.abs(chord), 0.0)
    order = np.argsort(np.where(moving, ratio, np.inf), axis=1)
    r = np.take_along_axis(ratio, order, 1)
    cw = np.cumsum(np.take_along_axis(weight, order, 1), axis=1)
    total = cw[:, -1]
    pick = np.argmax(cw >= 0.5 * total[:, None], axis=1)
    enough = moving.sum(axis=1) >= MOTION_JOINTS
    out[enough] = r[np.arange(N - 1), pick][enough]
    return out


def motion(
    t: np.ndarray, q: np.ndarray, runs: list[tuple[int, int]], moving_step: float, passes: int = 2
) -> np.ndarray:
    """Instants from the steps the readings tell (module docstring): per run, the
    cumulative sum C of :func:`implied_steps` (the step of ``t`` where the readings tell
    none, or an implausible one: under a fifth or over five times it), plus the median of
    t − C over :data:`SMOOTH_HALF` samples either side, where they increase
    (:data:`MOTION_MIN_STEP`; else the run keeps its instants); twice, the chords taken on
    the instants of the pass before."""
    w = SMOOTH_HALF
    at = np.array(t, dtype=float)
    for _ in range(passes):
        out = at.copy()
        for a, b in runs:
            if b - a < 2 * MOTION_CHORD + 2:
                continue
            ht = np.diff(at[a:b])
            hq = implied_steps(at[a:b], q[a:b], moving_step)
            ok = np.isfinite(hq) & (hq > 0.2 * ht) & (hq < 5.0 * ht)
            C = np.concatenate([[0.0], np.cumsum(np.where(ok, hq, ht))])
            off = np.asarray(t[a:b], dtype=float) - C
            windows = np.lib.stride_tricks.sliding_window_view(
                np.pad(off, w, mode="edge"), 2 * w + 1
            )
            placed = C + np.median(windows, axis=1)
            # a run whose readings' steps drift from the stamps faster than the offsets'
            # median follows reads out of order there: it keeps the instants it was given
            after = out[a - 1] if a > 0 else -np.inf
            before = at[b] if b < len(at) else np.inf
            if (
                np.all(np.diff(placed) >= MOTION_MIN_STEP * np.diff(C))
                and after < placed[0]
                and placed[-1] < before
            ):
                out[a:b] = placed
        at = out
    return at
