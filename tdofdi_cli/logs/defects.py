"""From raw samples to a :class:`JointLog`: log defects found, reported and kept out of residuals.

Every reader (CSV, MCAP, bags) produces :class:`RawSamples` (one row per position sample, in
file order, times relative to ``t0``) and hands it to :func:`condition`, which

1. drops rows with NaN or empty fields (the rows around them keep their stamps: a step
   across them that is longer than the log's own is a gap);
2. sorts out-of-order timestamps (stable sort; warned);
3. drops repeated samples: a row with the same timestamp as the row before, or a short run
   (at most ``MAX_REPEAT_RUN`` rows) of positions identical to the row before while the arm
   moves (a logger that read the same robot state twice). Longer runs of identical positions
   are kept as real samples: an arm at rest, or a frozen sensor, which is a fault to detect;
4. estimates the controller period and places every sample on the controller grid from the
   timestamps (:mod:`tdofdi_cli.logs.timebase`): grid index ``round((t - φ) / T)`` on the
   absolute time, with T and φ fitted over the whole log and the largest period on whose
   grid every stamp fits (a sub-sampled logger's 10 and 12 ms steps sit on a 2 ms grid).
   This holds under timestamp jitter up to a quarter period and more (uniform or Gaussian;
   a step carries the jitter of two stamps, so rounding steps would invent skips), and
   ``clean_clock`` only reports whether the steps are whole periods. A given sample time
   (``--sample-time``, or the thresholds' controller period at detection) is kept: the
   stamps are only checked to sit on its grid (or on a multiple of it) and a log whose
   clock plainly disagrees is read by its own time base (warned). A clean grid whose
   motion reads at least twice as rough as on the steps the readings tell is a logger
   polling the controller at another rate (:func:`_polled`), and is read as in 5;
5. where the stamps fit no grid (a PC-side logger whose stamps lag by whole periods in
   bursts, the real Panda log), the number of periods between rows comes from the logged
   velocities, ``Δq_j / (T v̄_j)`` per moving joint, taken only where a strict majority of
   the moving joints (and at least two) agree, so that one or two joints with faulty
   readings (a drifting or frozen sensor) never move a sample; elsewhere ``round(Δt / T)``.
   Repeated rows are found the same way (identical on all joints but one or two);
6. tells a sub-sampled logger from a fixed-rate log that misses samples
   (:func:`logging_pattern`): when at least half of the steps are one period the log is
   fixed-rate, and every longer step is a skip or a gap that restarts the observer; when
   fewer are, the steps that make up at least 5 % of the log are the logger's pattern (5
   and 6 periods for a 500 Hz controller logged at about 94 Hz), every step up to the
   largest of them is a regular step of the variable-step observer (``JointLog.max_step``,
   :mod:`tdofdi_cli.observer`), and only longer steps are data loss, counted as gaps;
7. reports jitter statistics, the logging pattern, repeats, skips (increments of 2 to
   ``MAX_SKIP`` periods of a fixed-rate log), gaps (longer jumps, NaN rows, samples without
   a command) and out-of-order stamps as plain sentences in ``JointLog.warnings`` and as
   counts in ``JointLog.defects``.

Every skip, gap or other data loss restarts the observer (:meth:`JointLog.segments`), so no
residual window crosses a defect.
"""

from __future__ import annotations

import warnings as _warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs.instants import (
    SMOOTH_HALF,
    anchored,
    gap_step,
    motion,
    roughness,
    segments,
    smoothed,
)
from tdofdi_cli.logs.pieces import (
    Values,
    breaks,
    count,
    diffs,
    extremes,
    median,
    percentile,
    repeats,
    spans,
    without,
)
from tdofdi_cli.logs.spill import log_zeros
from tdofdi_cli.logs.timebase import (
    GridFit,
    all_equal,
    fit_phase_grid,
    grid_period,
    median_step,
    never_increase,
    step_counts,
)
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.wallclock import plural

# A logger that reads the same robot state twice repeats it once or a few times in a row.
MAX_REPEAT_RUN = 4
# Rows before a row that tell whether a joint is moving into it (:func:`same_as_before`):
# beyond a run of repeats.
REPEAT_CONTEXT = MAX_REPEAT_RUN + 2
# Jumps of up to this many periods are "skipped samples"; longer ones are "gaps".
MAX_SKIP = 5
# Clean clock: this quantile of |Δt/T - round(Δt/T)| stays below CLEAN_CLOCK periods.
CLEAN_CLOCK = 0.2
_CLEAN_QUANTILE = 99.0
# A joint "moves" over a step when T |v̄| exceeds this many position resolutions.
_MOVING_RESOLUTIONS = 20.0
_MIN_SAMPLES = 4
# Joints agree on a step when their Δq/(T v̄) are this close (periods, or relative).
_VOTE_TOLERANCE = 0.3
_VOTE_RELATIVE = 0.05
# Of the readings of a log's time base, the most literal one whose motion is at most this
# much rougher than the smoothest is taken (_place).
ROUGHER = 0.25
# A clean grid is a poller's stamps when the readings' steps make the motion this many times
# smoother, on this many first samples (_polled).
POLLED = 2.0
POLL_PROBE = 20000
# A sub-sampled logger's pattern: the steps that make up at least this share of the log.
_PATTERN_SHARE = 0.05


class NeedsValues(Exception):
    """:func:`condition` given stand-ins for the values (``stand_in``) reached a decision
    that needs them (:mod:`.stream`)."""


@dataclass
class RawSamples:
    """Position samples as read, before any defect handling.

    ``time`` is seconds after ``t0`` (any origin), in file order. ``position``, ``torque``,
    ``velocity`` are (N, n) in model joint order; NaN where a field is empty or missing.
    ``gap_after`` (optional, (N,) bool) marks samples after which the reader knows samples
    are missing (e.g. a sample without its command was dropped).
    """

    time: np.ndarray
    t0: float
    position: np.ndarray
    torque: np.ndarray
    velocity: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    defects: dict[str, Any] = field(default_factory=dict)
    signals: dict[str, Any] = field(default_factory=dict)


def _position_resolution(q: np.ndarray) -> float:
    """Median over joints of the smallest non-zero position increment (rad): the logged
    precision (a 6-digit CSV: about 1e-6 rad)."""
    q = q[:20001]  # the logged precision shows in any stretch; keeps long logs cheap
    d = np.abs(np.diff(q, axis=0))
    d = np.where(d > 0, d, np.inf)
    if d.size == 0:
        return 0.0
    m = d.min(axis=0)
    m = m[np.isfinite(m)]
    return float(np.median(m)) if m.size else 0.0


def clean_clock(t: np.ndarray, T: float) -> bool:
    """Whether the timestamp steps are whole numbers of periods (see CLEAN_CLOCK)."""
    steps = diffs(t, positive=True, scale=T)

    def fractions() -> Iterator[np.ndarray]:
        for x in steps():
            yield np.abs(x - np.rint(x))

    n = count(steps)
    return n == 0 or percentile(fractions, _CLEAN_QUANTILE, n) < CLEAN_CLOCK


def _repeat_rows(
    q: np.ndarray,
    u: np.ndarray,
    v: np.ndarray | None,
    T: float,
    moving_step: float,
    clean: bool,
) -> np.ndarray:
    """Rows (indices) that repeat the row before: short runs of identical positions while
    moving.

    Moving: the logged velocity moves a joint by more than ``moving_step`` in a period; without
    velocities, the positions change before and after the run, and either the clock is
    jittery or every torque repeats too. On a clean clock identical positions with their own
    stamps are real samples of a slow joint seen through a coarse encoder, whose torques
    still change; a row whose positions and torques all repeat while the arm moves is the
    same state read twice, however it is stamped (one host stamp late among regular ones).

    Which rows read the same as the one before: :func:`same_as_before`."""
    n = len(q)
    none = np.zeros(0, dtype=np.int64)
    if n < 2:
        return none
    # Runs of identical rows, [start, stop), from where "the same as the row before"
    # changes, piece by piece (no log-sized mask).
    starts: list[np.ndarray] = []
    stops: list[np.ndarray] = []
    was = False  # row 0 repeats nothing
    for s in spans(n - 1):
        c = min(s.start, REPEAT_CONTEXT)  # the rows before the piece's, for their motion
        piece = slice(s.start - c, s.stop + 1)
        same = same_as_before(q[piece], None if v is not None else u[piece])[c:]
        flips = np.flatnonzero(np.diff(np.r_[was, same])) + s.start + 1
        (starts if not was else stops).append(flips[::2])
        (stops if not was else starts).append(flips[1::2])
        if len(flips) % 2:
            was = not was
    a_all = np.concatenate(starts) if starts else none
    b_all = np.concatenate(stops) if stops else none
    if was:
        b_all = np.r_[b_all, n]
    out = []
    for a, b in zip(a_all.tolist(), b_all.tolist()):
        if b - a > MAX_REPEAT_RUN:
            continue  # at rest, or a frozen sensor: real samples
        if v is not None and np.isfinite(v[a - 1 : b]).all():
            # Logged velocity says the state should have changed within one period.
            cols = (q[a - 1 : b] == q[a - 1]).all(axis=0)
            moving = bool(cols.any() and np.max(np.abs(v[a - 1 : b][:, cols])) * T > moving_step)
        else:
            before = a - 1 >= 1 and np.any(q[a - 1] != q[a - 2])
            after = b < n and np.any(q[b] != q[b - 1])
            repeated = not clean or bool((u[a:b] == u[a - 1]).all())
            moving = bool(before and after and repeated)
        if moving:
            out.append(np.arange(a, b))
    return np.concatenate(out) if out else none


def same_as_before(q: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
    """Whether each row from the second on reads as the row before it, (L − 1,), from its
    positions ``q`` (L, n) and, given, its torques ``u`` (L, n).

    Positions: every joint the same, or all but ``faulty_joints(n)`` the same with one of
    those moving (its reading in the row before differs from :data:`REPEAT_CONTEXT` − 1 rows
    earlier, before any run of repeats; a drifting sensor changes its joint's reading in a
    repeated row too; joints at rest read the same in every sample, and a row where only
    the moving ones changed is a sample of its own, as when one joint moves alone).
    Torques: all but ``faulty_joints(n)`` the same, the evidence a log without velocities
    has that the same state was read twice (a new sample's torques change with their noise,
    where positions rounded to a few decimals may not; a logger may read positions and
    torques at different instants, so that with logged velocities, the stronger evidence,
    they are not asked for)."""
    eq = q[1:] == q[:-1]
    moved = np.zeros_like(eq)
    w = REPEAT_CONTEXT - 1
    moved[w:] = q[w:-1] != q[: -1 - w]
    need = q.shape[1] - faulty_joints(q.shape[1])
    same = eq.all(axis=1) | ((eq.sum(axis=1) >= need) & (eq & moved).any(axis=1))
    if u is None:
        return same
    return same & ((u[1:] == u[:-1]).sum(axis=1) >= need)


def _unusable(t: np.ndarray, q: np.ndarray, u: np.ndarray, v: np.ndarray | None) -> np.ndarray:
    """The rows (indices) with a time, position, torque (or, given, velocity) that is not
    finite, piece by piece."""
    parts = [np.zeros(0, dtype=np.int64)]
    for s in spans(len(t)):
        ok = np.isfinite(t[s]) & np.isfinite(q[s]).all(axis=1) & np.isfinite(u[s]).all(axis=1)
        if v is not None:
            ok &= np.isfinite(v[s]).all(axis=1)
        parts.append(np.flatnonzero(~ok) + s.start)
    return np.concatenate(parts)


def _before_stretch(rows: np.ndarray, at: np.ndarray) -> np.ndarray:
    """For each of ``at`` (some of the sorted ``rows``), the row before the stretch of
    consecutive ``rows`` it lies in (-1 for a stretch from row 0)."""
    if not len(at):
        return np.zeros(0, dtype=np.int64)
    first = np.r_[True, np.diff(rows) != 1]
    start = rows[np.maximum.accumulate(np.where(first, np.arange(len(rows)), 0))]
    return start[np.searchsorted(rows, at)] - 1


def faulty_joints(n: int) -> int:
    """Joints whose readings may be faulty without changing the time base: 0 below 4 joints,
    1 below 7, else 2."""
    return 0 if n < 4 else 1 if n < 7 else 2


def _fit_period(t: np.ndarray, g: np.ndarray) -> float:
    gc = g - g.mean()
    denom = float(gc @ gc)
    if denom == 0:
        raise BadLog(f"cannot estimate the sample time: {never_increase(t)}")
    return float(gc @ (t - t.mean()) / denom)


def _velocity_steps(
    q: np.ndarray, v: np.ndarray, T: float, moving_step: float
) -> tuple[np.ndarray, float]:
    """Periods between consecutive rows voted by the joints that move; 0 where no majority.

    Each moving joint estimates Δq / (T v̄) (v̄ the mean logged velocity of the two rows).
    A row's step is the rounded median of the largest group of joints whose estimates agree
    (within ``_VOTE_TOLERANCE`` periods, or ``_VOTE_RELATIVE`` of a long step), when that
    group is a strict majority of the moving joints and at least two: one or two joints
    whose readings are faulty (a drifting or frozen sensor) never place a sample. Also
    returns the typical ratio (median over rows of the joints' median), which is near 1 when
    the velocities are those of the positions."""
    dq = np.diff(q, axis=0)
    vb = 0.5 * (v[1:] + v[:-1])
    moving = np.isfinite(vb) & (np.abs(vb) * T > moving_step)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(moving, dq / np.where(moving, vb * T, 1.0), np.nan)
    has = moving.any(axis=1)
    typical = float(np.median(np.nanmedian(ratio[has], axis=1))) if has.any() else float("nan")
    n_moving = moving.sum(axis=1)
    out = np.zeros(len(dq), dtype=np.int64)
    rows = 65536  # (rows, n, n) comparisons, in chunks
    for a in range(0, len(dq), rows):
        r = ratio[a : a + rows]
        tol = np.maximum(_VOTE_TOLERANCE, _VOTE_RELATIVE * np.abs(r))
        agree = np.abs(r[:, :, None] - r[:, None, :]) <= tol[:, :, None]  # False with NaN
        count = agree.sum(axis=2)
        best = count.argmax(axis=1)
        idx = np.arange(len(r))
        cluster = agree[idx, best]
        c = count[idx, best]
        win = (c >= 2) & (2 * c > n_moving[a : a + rows])
        with np.errstate(all="ignore"), warnings_off():
            step = np.rint(np.nanmedian(np.where(cluster, r, np.nan), axis=1))
        win &= np.isfinite(step) & (step >= 1)
        out[a : a + rows] = np.where(win, step, 0).astype(np.int64)
    return out, typical


def logging_pattern(steps: dict[int, int]) -> tuple[list[int], int]:
    """The logger's pattern of grid steps (:func:`step_counts`) and the largest step that is
    not data loss.

    A fixed-rate log (at least half of its steps are one period) has pattern [1] and the
    skips of up to ``MAX_SKIP`` periods that make up at least ``_PATTERN_SHARE`` of the log
    each (rows dropped all along it: the stamps give the step, as a sub-sampled logger's);
    every longer step is a skip or a gap. Otherwise the log comes from a sub-sampled logger: its
    pattern is the steps that make up at least ``_PATTERN_SHARE`` of the log (5 and 6 for a
    500 Hz controller logged at about 94 Hz), every step up to the largest of them is a
    regular step of the variable-step observer, and only longer steps are data loss."""
    if not steps:
        return [1], 1
    vals = np.array(sorted(steps), dtype=np.int64)
    counts = np.array([steps[v] for v in vals.tolist()], dtype=np.int64)
    share = counts / counts.sum()
    if share[vals == 1].sum() >= 0.5:
        common = [
            1,
            *(int(x) for x in vals[(share >= _PATTERN_SHARE) & (vals > 1)] if x <= MAX_SKIP),
        ]
        return common, max(common)
    main = [int(x) for x in vals[share >= _PATTERN_SHARE] if x >= 1]
    if not main:
        main = [int(vals[np.argmax(counts)])]
    return main, max(main)


@dataclass
class _Placement:
    """Where the samples sit in time: ``how`` is "timestamps" (on the controller grid the
    stamps fit, ``fit``), "velocities" (grid steps counted from the logged velocities),
    "stamps" or "smoothed" (no grid: the instants ``instants`` of :mod:`.instants`, runs
    ``runs`` between gaps). ``T``: the controller period, or the median step without a grid;
    ``grid``: grid indices, or without one a count of samples that steps by 2 at each gap."""

    T: float
    grid: np.ndarray
    how: str
    fit: GridFit | None = None
    instants: np.ndarray | None = None
    runs: list[tuple[int, int]] = field(default_factory=list)
    v_unusable: bool = False
    roughness: dict[str, float] = field(default_factory=dict)


def _grid_fit(
    t: np.ndarray, sample_time: float | None, warnings: list[str]
) -> tuple[float, np.ndarray, GridFit] | None:
    """(T, grid, fit) of a controller grid the stamps fit (:mod:`.timebase`): the largest
    period on which they fit, or on which every stamp lies within half a period; with a
    given ``sample_time``, its grid (the stamps fit it as :attr:`GridFit.fits` asks) or one of
    its multiples', else (warned) the log's own; None without one."""
    own = grid_period(t) or grid_period(t, loose=True)
    if sample_time is None:
        return None if own is None else (own.sample_time, own.grid, own)
    T = float(sample_time)
    fit = fit_phase_grid(t, T, fixed=True)
    if fit is not None and fit.fits:
        return T, fit.grid, fit
    if own is not None:
        m = own.sample_time / T
        if m > 0.99 and abs(m - round(m)) < 0.01 * m:  # the log's grid is on T's grid
            grid = log_zeros(len(own.grid), np.int64)
            for s in spans(len(grid)):
                np.multiply(own.grid[s], int(round(m)), out=grid[s])
            return T, grid, own  # (its residuals: the stamps')
    where = f"a {own.sample_time * 1e3:.6g} ms grid" if own is not None else "no grid"
    warnings.append(
        f"the timestamps sit on {where}, not on the given sample time's "
        f"{T * 1e3:.6g} ms nor a multiple of it: read by their own time base"
    )
    return None if own is None else (own.sample_time, own.grid, own)


def _grid_runs(g: np.ndarray) -> list[tuple[int, int]]:
    """The runs of a grid between its gaps (steps beyond its logging pattern)."""
    max_step = logging_pattern(step_counts(g))[1]
    cut = breaks(g, lambda d: (d >= 1) & (d <= max_step))
    edges = np.concatenate([[0], cut, [len(g)]]).astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _polled(g: np.ndarray, T: float, q: np.ndarray, moving_step: float) -> bool:
    """Whether the motion on a clean grid ``g`` (period ``T``) reads at most half as rough
    when the readings tell the steps (:func:`.instants.motion`), on the first
    :data:`POLL_PROBE` samples: the stamps of a logger that polls a controller at another
    rate are regular, its samples are not (a 435 Hz poller of a 1 kHz controller takes
    samples 2 or 3 ms apart at stamps 2.3 ms apart: the velocity is off by a third every
    other step). A controller's own log reads alike both ways (ratios 1.0-1.55 on the real
    Panda and Kinova logs and the simulator's, 3-37 on pollers)."""
    n = min(len(g), POLL_PROBE)
    at = g[:n] * T
    runs = _grid_runs(g[:n])
    told = motion(at, q[:n], runs, moving_step)
    return roughness(at, q[:n], runs) > POLLED * roughness(told, q[:n], runs)


def _probed(g: np.ndarray, T: float, stand_in: np.ndarray, probe: np.ndarray | None) -> bool:
    """:func:`_polled` on a streamed log's first rows: ``stand_in`` the kept rows' stand-ins
    (their raw row numbers, or zeros where every raw row is kept: :func:`.stream.stand_ins`),
    ``probe`` the positions of its first raw rows."""
    if probe is None:
        return False
    n = min(len(g), POLL_PROBE)
    col = stand_in[:n, 0]
    rows = np.arange(n) if n > 1 and col[1] == 0 else col.astype(np.int64)
    m = int(np.searchsorted(rows, len(probe)))  # the kept rows the probe holds
    if m < min(n, POLL_PROBE // 20):
        return False
    q = probe[rows[:m]]
    return _polled(g[:m], T, q, _MOVING_RESOLUTIONS * _position_resolution(q))


def _place(
    t: np.ndarray,
    q: np.ndarray,
    v: np.ndarray | None,
    sample_time: float | None,
    moving_step: float,
    warnings: list[str],
    gap_after: np.ndarray,
    stand_in: bool = False,
    probe: np.ndarray | None = None,
) -> _Placement:
    """Sample time and place of every row (see the module docstring, steps 4-5).

    A fixed-rate controller grid that the stamps fit is taken as it is. Otherwise every
    reading that applies (that grid, however the stamps fit it; the logged velocities'
    placement; the stamps; the smoothed stamps) is tried, and the one on which the motion
    is smoothest is taken (:func:`.instants.roughness`: the healthy residual's noise)."""
    grid_fit = _grid_fit(t, sample_time, warnings)
    if grid_fit is not None:
        T, g, fit = grid_fit
        if fit.fits and (logging_pattern(step_counts(g))[1] == 1 or clean_clock(t, T)):
            polled = _probed(g, T, q, probe) if stand_in else _polled(g, T, q, moving_step)
            if not polled:
                return _Placement(T, g, "timestamps", fit)
    if stand_in:  # the readings are compared on the log's values: they are not here
        raise NeedsValues
    options: list[_Placement] = []
    if grid_fit is not None:
        T, g, fit = grid_fit
        options.append(_Placement(T, _with_breaks(g, None), "timestamps", fit))
    step = median_step(t)
    T_v = float(sample_time) if sample_time is not None else step
    if v is not None:
        voted, typical = _velocity_steps(q, v, T_v, moving_step)
        # Most rows are one period apart: velocities in other units, or of another signal,
        # show as a typical ratio far from 1 and are not used.
        if 0.8 < typical < 1.25:
            rounded = np.maximum(np.rint(np.diff(t) / T_v), 1).astype(np.int64)
            steps = np.where(voted > 0, voted, rounded).astype(np.int64)
            g = np.concatenate([[0], np.cumsum(steps)])
            T = _fit_period(t, g.astype(float)) if sample_time is None else T_v
            options.append(_Placement(T, _with_breaks(g, gap_after), "velocities"))
        else:
            warnings.append(
                "the logged velocities do not match the position increments (typical "
                f"Δq/(T v) = {typical:.3g}, not 1): not used to place samples"
            )
    regular, late = anchored(t, step)
    runs = segments(regular, step, late)
    options.append(_Placement(step, _counts(len(t), runs), "stamps", instants=regular, runs=runs))
    smooth = smoothed(regular, step, runs)
    options.append(_Placement(step, _counts(len(t), runs), "smoothed", instants=smooth, runs=runs))
    told = motion(smooth, q, runs, moving_step)
    options.append(_Placement(step, _counts(len(t), runs), "motion", instants=told, runs=runs))
    scores: dict[str, float] = {}
    for o in options:
        at = o.instants if o.instants is not None else o.grid * o.T
        scores[o.how] = roughness(at, q, o.runs or _grid_runs(o.grid))
    # the most literal reading (in the order above) within ROUGHER of the smoothest: a
    # reading that smooths the motion further only by a little fits the readings' noise
    smoothest = min(scores.values())
    best = next(o for o in options if scores[o.how] <= (1 + ROUGHER) * smoothest)
    best.roughness = scores
    best.v_unusable = v is not None and not any(o.how == "velocities" for o in options)
    if best.instants is not None:  # the median step of the instants taken
        best.T = median_step(best.instants)
    return best


def _step_statistics(median: float, p25: float, p75: float) -> dict[str, float]:
    """The log's step as a statistic (ms): its median, quartiles and their spread."""
    return {
        "median_ms": _ms(median),
        "spread_ms": _ms(p75 - p25),
        "p25_ms": _ms(p25),
        "p75_ms": _ms(p75),
    }


def _grid_step_statistics(steps: dict[int, int], max_step: int, T: float) -> dict[str, float]:
    """:func:`_step_statistics` of a grid's regular steps (counts per number of periods)."""
    regular = sorted((v, c) for v, c in steps.items() if 1 <= v <= max_step)
    if not regular:
        return _step_statistics(T, T, T)
    values = np.array([v for v, _ in regular], dtype=float) * T
    cum = np.cumsum([c for _, c in regular])

    def quantile(q: float) -> float:
        return float(values[int(np.searchsorted(cum, q * cum[-1]))])

    return _step_statistics(quantile(0.5), quantile(0.25), quantile(0.75))


def _counts(n: int, runs: list[tuple[int, int]]) -> np.ndarray:
    """A sample count that steps by 1 within a run and by 2 from one run to the next."""
    g = np.ones(n, dtype=np.int64)
    g[0] = 0
    for a, _ in runs[1:]:
        g[a] = 2
    return np.cumsum(g)


@contextmanager
def warnings_off() -> Iterator[None]:
    """nanmedian of all-NaN rows warns; those rows are handled by the caller."""
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore", RuntimeWarning)
        yield


def _ms(x: float) -> float:
    return round(float(x) * 1e3, 6)


def _too_few(path: str, usable: int, warnings: list[str]) -> BadLog:
    """The error of a log with fewer than :data:`_MIN_SAMPLES` usable samples, with what the
    reading already said of it (the rows dropped, the lines skipped), its likely cause."""
    why = f" ({'; '.join(warnings)})" if warnings else ""
    return BadLog(
        f"{path}: {plural(usable, 'usable sample')}{why}; the observer needs at least "
        f"{_MIN_SAMPLES}"
    )


@dataclass
class _Rows:
    """A log's rows as :func:`condition` takes them through its steps: stamps, readings
    (velocities or None), and where a gap follows each row."""

    t: np.ndarray
    q: np.ndarray
    u: np.ndarray
    v: np.ndarray | None
    gap_after: np.ndarray

    def drop(self, idx: np.ndarray) -> None:
        """Without the rows ``idx`` (sorted)."""
        self.t, self.q, self.u, self.gap_after = (
            without(x, idx) for x in (self.t, self.q, self.u, self.gap_after)
        )
        self.v = without(self.v, idx) if self.v is not None else None

    def gap_before(self, drop: np.ndarray, flagged: np.ndarray) -> None:
        """A gap after the last row kept before each stretch of the rows ``drop`` that holds
        one of ``flagged`` (the first row when none is kept before it)."""
        self.gap_after[np.maximum(_before_stretch(drop, flagged), 0)] = True


def condition(
    raw: RawSamples,
    path: str,
    fmt: str,
    joints: tuple[str, ...],
    sample_time: float | None = None,
    want_velocity: bool = False,
    stand_in: bool = False,
    consume: bool = False,
    probe: np.ndarray | None = None,
) -> JointLog:
    """Handle the defects of ``raw`` (see the module docstring) and build the JointLog.

    ``stand_in``: ``raw`` holds stand-ins for the values of a log that has velocities
    (:mod:`.stream`); NeedsValues where they would place the samples. ``probe``: with
    stand-ins, the positions of the log's first raw rows, on which a clean grid is checked
    for a poller's (:func:`_polled`; NeedsValues for one). ``consume``: ``raw``
    gives its arrays up (left empty), so that its times are let go before the grid's times
    are made (a streamed log's time base: one log-sized array less at its peak)."""
    warnings = list(raw.warnings)
    defects: dict[str, Any] = dict(raw.defects)
    t = np.asarray(raw.time, dtype=float)
    rows = _Rows(
        t=t,
        q=np.asarray(raw.position, dtype=float),
        u=np.asarray(raw.torque, dtype=float),
        v=None if raw.velocity is None else np.asarray(raw.velocity, dtype=float),
        # (a long log's masks are the indices of its few defective rows, and its arrays are
        # compacted piece by piece into file-backed arrays: spill.log_zeros)
        gap_after=log_zeros(len(t), bool),
    )
    del t
    if consume:
        raw.time = raw.position = raw.torque = np.zeros(0)
        raw.velocity = None
    defects["rows"] = len(rows.t)
    if "gap_after" in raw.signals:
        rows.gap_after[:] = np.asarray(raw.signals.pop("gap_after"), dtype=bool)
    _drop_unusable(rows, want_velocity, path, defects, warnings)
    _sort(rows, path, defects, warnings)
    moving_step = _drop_repeats(rows, sample_time, stand_in, path, defects, warnings)

    # 4-5. Sample time and placement (see the module docstring).
    placed = _place(
        rows.t, rows.q, rows.v, sample_time, moving_step, warnings, rows.gap_after, stand_in, probe
    )
    if placed.instants is not None:
        return _stamped(
            raw,
            placed,
            path,
            fmt,
            joints,
            rows.t,
            rows.q,
            rows.u,
            rows.v,
            want_velocity,
            warnings,
            defects,
        )
    return _on_grid(raw, placed, path, fmt, joints, rows, want_velocity, warnings, defects)


def _drop_unusable(
    rows: _Rows, want_velocity: bool, path: str, defects: dict[str, Any], warnings: list[str]
) -> None:
    """Step 1: NaN or empty rows dropped; the sample after them starts a new segment."""
    bad = _unusable(rows.t, rows.q, rows.u, rows.v if want_velocity else None)
    nan_rows = len(bad)
    defects["nan_rows"] = nan_rows
    if nan_rows:
        warnings.append(
            f"{plural(nan_rows, 'row')} with empty, NaN or implausible fields dropped (the "
            "rows around them keep their stamps; where the step across them is longer than the "
            "log's own, the observer restarts)"
        )
        # A gap after the last good row before each dropped stretch.
        before = _before_stretch(bad, bad)
        rows.gap_after[before[before >= 0]] = True
        rows.drop(bad)
    if len(rows.t) < _MIN_SAMPLES:
        raise _too_few(path, len(rows.t), warnings)


def _sort(rows: _Rows, path: str, defects: dict[str, Any], warnings: list[str]) -> None:
    """Step 2: out-of-order stamps sorted (stable), counted as rows earlier than the row
    before."""
    back = sum(int(np.count_nonzero(d < 0)) for d in diffs(rows.t)())
    defects["out_of_order"] = int(defects.get("out_of_order", 0)) + back  # + a reader's count
    if defects["out_of_order"]:
        warnings.append(
            f"{defects['out_of_order']} timestamps earlier than the sample before them: "
            "samples sorted by time"
        )
    if back:
        order = np.argsort(rows.t, kind="stable")
        rows.t, rows.q, rows.u = rows.t[order], rows.q[order], rows.u[order]
        rows.gap_after = rows.gap_after[order]
        rows.v = rows.v[order] if rows.v is not None else None
    if rows.t[0] == rows.t[-1]:  # sorted: every stamp the same, whatever the readings do
        raise BadLog(f"{path}: {all_equal(rows.t)}")


def _drop_repeats(
    rows: _Rows,
    sample_time: float | None,
    stand_in: bool,
    path: str,
    defects: dict[str, Any],
    warnings: list[str],
) -> float:
    """Step 3: repeated samples dropped. A row stamped as the row before is a repeat when it
    reads the same positions too; one that moved on is a sample of its own that shares the
    stamp (a coarse or queued host clock), and the placement gives it its own instant.
    Returns the reading change of a moving joint (:data:`_MOVING_RESOLUTIONS`
    resolutions)."""
    t, q = rows.t, rows.q
    same = repeats(t)
    if stand_in and len(same):  # whether a row moved on needs its readings
        raise NeedsValues
    moved_on = np.zeros(len(same), dtype=bool)
    for piece in spans(len(same)):
        at = same[piece]
        moved_on[piece] = np.any(q[at] != q[at - 1], axis=1)
    dup_stamp = same[~moved_on]
    defects["shared_stamps"] = int(moved_on.sum())
    resolution = _position_resolution(q)
    moving_step = _MOVING_RESOLUTIONS * resolution
    T_guess = float(sample_time) if sample_time is not None else median_step(t)
    clean_guess = clean_clock(t, T_guess)
    dup_pos = np.setdiff1d(
        _repeat_rows(q, rows.u, rows.v, T_guess, moving_step, clean_guess), dup_stamp
    )
    del t, q
    defects["repeated_stamps"] = int(defects.get("repeated_stamps", 0)) + len(dup_stamp)
    defects["repeated_positions"] = len(dup_pos)
    if defects["repeated_stamps"]:
        warnings.append(
            f"{_repeat(defects['repeated_stamps'])} the timestamp of the sample before: dropped"
        )
    if len(dup_pos):
        warnings.append(
            f"{_repeat(len(dup_pos))} the positions of the sample before while the arm "
            "moves (the logger read the same state twice): dropped"
        )
    drop = np.union1d(dup_stamp, dup_pos)
    if len(drop):
        # A gap flag on a dropped row moves to the last kept row before it (the first row
        # when none is).
        rows.gap_before(drop, drop[rows.gap_after[drop]])
        rows.drop(drop)
    if len(rows.t) < _MIN_SAMPLES:
        raise _too_few(path, len(rows.t), warnings)
    return moving_step


def _on_grid(
    raw: RawSamples,
    placed: _Placement,
    path: str,
    fmt: str,
    joints: tuple[str, ...],
    rows: _Rows,
    want_velocity: bool,
    warnings: list[str],
    defects: dict[str, Any],
) -> JointLog:
    """The JointLog of a log placed on a controller grid: its time the grid's, its defects'
    figures and warnings (step 7 of the module docstring)."""
    T, g, placement, fit = placed.T, placed.grid, placed.how, placed.fit
    t = rows.t
    rows.t = np.zeros(0)  # (``t`` its last holder, let go before the grid's times are made)
    clean = clean_clock(t, T)
    g = _with_breaks(g, rows.gap_after if placement == "velocities" else None)
    # (piece by piece: a long log's time base holds its times and grid, not temporaries of
    # their size)
    residuals = (fit if fit is not None else GridFit(T, 0.0, g, t)).residuals()
    fitted = fit is not None
    del fit
    jitter = _spread(residuals, median(residuals))
    dt = diffs(t)
    step_min, step_max = extremes(dt)
    jit = {
        "step_min_ms": _ms(step_min),
        "step_median_ms": _ms(median(dt)),
        "step_max_ms": _ms(step_max),
        "std_ms": _ms(jitter[0]),
        "max_abs_ms": _ms(jitter[1]),
        "clean_clock": clean,
    }
    defects["jitter"] = jit
    defects["placement"] = placement
    if placed.roughness:
        defects["roughness"] = {k: float(f"{x:.4g}") for k, x in placed.roughness.items()}
    max_step = _grid_defects(g, T, len(t), defects, warnings)
    if fitted and not clean:
        warnings.append(
            f"timestamp jitter: steps from {jit['step_min_ms']:.3g} ms to "
            f"{jit['step_max_ms']:.3g} ms, every stamp within {jit['max_abs_ms']:.3g} ms of a "
            f"{T * 1e3:.4g} ms grid (std {jit['std_ms']:.3g} ms): samples placed on that grid"
        )
    elif not fitted:
        warnings.append(_unfitted_jitter(jit, T, placement, placed.v_unusable))
    _gap_warnings(defects, warnings)
    signals = dict(raw.signals)
    start_time = float(raw.t0 + t[0])
    del t, residuals, dt  # (the stamps' last holders: the times on the grid replace them)
    g0 = int(g[0])
    time = log_zeros(len(g))
    for s in spans(len(g)):
        if g0:
            g[s] -= g0
        np.multiply(g[s], T, out=time[s])
    return JointLog(
        path=path,
        format=fmt,
        joints=tuple(joints),
        time=time,
        start_time=start_time,
        position=rows.q,
        torque=rows.u,
        sample_time=T,
        grid=g,
        max_step=max_step,
        velocity=rows.v if want_velocity else None,
        warnings=warnings,
        defects=defects,
        signals=signals,
    )


def _unfitted_jitter(jit: dict[str, Any], T: float, placement: str, v_unusable: bool) -> str:
    """The warning of a log on a grid that no fit of its stamps gave: how its samples were
    placed (by logged velocities, or by their stamps)."""
    how = (
        "samples placed on the controller grid from the logged velocities"
        if placement == "velocities"
        else ("no usable" if v_unusable else "no")
        + " logged velocities, so samples placed by their timestamps (skips the "
        "timestamps do not show cannot be found)"
    )
    return (
        f"timestamp jitter: steps from {jit['step_min_ms']:.3g} ms to {jit['step_max_ms']:.3g}"
        f" ms around {T * 1e3:.4g} ms (std {jit['std_ms']:.3g} ms); {how}"
    )


def _grid_defects(
    g: np.ndarray, T: float, samples: int, defects: dict[str, Any], warnings: list[str]
) -> int:
    """The grid's figures among ``defects``: the logger's pattern of periods between
    samples, the step statistics, skips and gaps (jumps beyond the pattern: of 2 periods or
    more in a fixed-rate log) and the segments; a sub-sampled logger's warning. Returns the
    longest step of the pattern."""
    steps = step_counts(g)
    pattern, max_step = logging_pattern(steps)
    total = sum(steps.values())
    mean_step = float(g[-1] - g[0]) / total if total else 1.0
    defects["logging"] = {
        "steps": pattern,
        "mean_step": round(mean_step, 6),
        "max_step": max_step,
    }
    defects["steps"] = _grid_step_statistics(steps, max_step, T)
    jumps = {v: c for v, c in steps.items() if v > max_step}
    skip_jumps = {v: c for v, c in jumps.items() if max_step == 1 and v <= MAX_SKIP}
    gap_jumps = {v: c for v, c in jumps.items() if v not in skip_jumps}
    n_skips, n_gaps = sum(skip_jumps.values()), sum(gap_jumps.values())
    defects["skips"] = n_skips
    defects["skipped_samples"] = sum((v - 1) * c for v, c in skip_jumps.items())
    defects["gaps"] = n_gaps
    if max_step == 1:
        defects["gap_samples"] = sum((v - 1) * c for v, c in gap_jumps.items())
    else:  # logged samples lost: at the logger's mean step
        regular = {v: c for v, c in steps.items() if v <= max_step}
        mean = sum(v * c for v, c in regular.items()) / sum(regular.values()) if regular else 1.0
        defects["gap_samples"] = sum(
            max(int(np.rint(v / mean)) - 1, 1) * c for v, c in gap_jumps.items()
        )
    defects["samples"] = samples
    defects["segments"] = n_skips + n_gaps + 1
    if max_step > 1:
        warnings.append(
            f"logged every {'-or-'.join(map(str, pattern))} controller periods of "
            f"{T * 1e3:.4g} ms ("
            + (
                "a logger that misses samples all along"
                if pattern[0] == 1
                else "a sub-sampled logger"
            )
            + f", mean step {mean_step:.3g} periods): "
            "the observer steps by each sample's own interval"
        )
    return max_step


def _gap_warnings(defects: dict[str, Any], warnings: list[str]) -> None:
    """The warnings of a grid's skips and gaps (:func:`_grid_defects`' figures)."""
    n_skips, n_gaps = defects["skips"], defects["gaps"]
    if n_skips:
        warnings.append(
            f"{defects['skipped_samples']} skipped samples in {n_skips} places (increments"
            f" of 2 to {MAX_SKIP} periods); the observer restarts after each"
        )
    if n_gaps:
        warnings.append(
            f"{plural(n_gaps, 'gap')} "
            f"({plural(defects['gap_samples'], 'missing sample')}); the observer restarts "
            "after each"
        )


def _stamped(
    raw: RawSamples,
    placed: _Placement,
    path: str,
    fmt: str,
    joints: tuple[str, ...],
    t: np.ndarray,
    q: np.ndarray,
    u: np.ndarray,
    v: np.ndarray | None,
    want_velocity: bool,
    warnings: list[str],
    defects: dict[str, Any],
) -> JointLog:
    """The JointLog of a log whose instants are its (regularised or smoothed) stamps: its
    time the instants, its sample time their median step (a statistic), a gap wherever a
    step is longer than :func:`.instants.gap_step` (step 7 of the module docstring)."""
    assert placed.instants is not None
    at = placed.instants
    step = placed.T
    runs = placed.runs
    h = np.concatenate([np.diff(at[a:b]) for a, b in runs]) if runs else np.zeros(0)
    steps = np.diff(t)
    moved = np.abs(at - t)
    p25, p75 = (float(np.percentile(h, x)) for x in (25, 75)) if h.size else (step, step)
    jit = {
        "step_min_ms": _ms(steps.min()) if steps.size else 0.0,
        "step_median_ms": _ms(np.median(steps)) if steps.size else 0.0,
        "step_max_ms": _ms(steps.max()) if steps.size else 0.0,
        "std_ms": _ms(np.std(at - t - np.median(at - t))),
        "max_abs_ms": _ms(moved.max()),
        "clean_clock": False,
    }
    defects["jitter"] = jit
    defects["placement"] = placed.how
    defects["roughness"] = {k: float(f"{x:.4g}") for k, x in placed.roughness.items()}
    defects["steps"] = _step_statistics(float(np.median(h)) if h.size else step, p25, p75)
    defects["logging"] = {"steps": [1], "mean_step": 1.0, "max_step": 1}
    gaps = len(runs) - 1
    lost = [float(at[a] - at[a - 1]) for a, _ in runs[1:]]
    defects["skips"] = 0
    defects["skipped_samples"] = 0
    defects["gaps"] = gaps
    defects["gap_samples"] = int(sum(max(int(np.rint(x / step)) - 1, 1) for x in lost))
    defects["samples"] = int(len(t))
    defects["segments"] = gaps + 1
    what = (
        "instants from the steps the readings tell (a logger that polls the controller at "
        "another rate)"
        if placed.how == "motion"
        else f"instants smoothed over {2 * SMOOTH_HALF + 1} samples (a steady logger's "
        "receive jitter taken out)"
        if placed.how == "smoothed"
        else "late deliveries spread back over the time their samples were taken"
        if bool(np.any(moved > 0))
        else "the stamps taken as the sample instants"
    )
    warnings.append(
        f"timestamps on no controller grid (host stamps): steps from {jit['step_min_ms']:.3g} "
        f"ms to {jit['step_max_ms']:.3g} ms, median {step * 1e3:.4g} ms (quartiles "
        f"{p25 * 1e3:.4g}-{p75 * 1e3:.4g} ms); {what}; the observers step by each sample's "
        "own interval"
    )
    long = sum(1 for x in lost if x > gap_step(step))
    if long:
        warnings.append(
            f"{plural(long, 'gap')} over {gap_step(step) * 1e3:.4g} ms "
            f"({plural(defects['gap_samples'], 'missing sample')}); the observers restart "
            "after each"
        )
    if gaps - long:
        warnings.append(
            f"{plural(gaps - long, 'run')} of samples delivered late and too bunched to tell "
            "their instants, or after a lost sample: the observers restart after each"
        )
    time = at - at[0]
    return JointLog(
        path=path,
        format=fmt,
        joints=tuple(joints),
        time=time,
        start_time=float(raw.t0 + at[0]),
        position=q,
        torque=u,
        sample_time=step,
        grid=placed.grid,
        max_step=1,
        velocity=v if want_velocity else None,
        warnings=warnings,
        defects=defects,
        signals=dict(raw.signals),
        clock=placed.how,
    )


def on_grid(log: JointLog, sample_time: float) -> JointLog:
    """``log`` on a finer controller grid of period ``sample_time``, when its own period is a
    whole multiple m of it (a log of every 5th period of a 2 ms controller reads as a 10 ms
    log: one controller period per robot puts it on the 2 ms grid, steps of m periods).
    The log itself when the periods agree (within 1e-6) or are not multiples."""
    m = log.sample_time / sample_time
    k = round(m)
    if k <= 1 or abs(m - k) > 1e-3 * m:
        return log
    from dataclasses import replace

    grid = log.grid * k
    steps = step_counts(grid)
    pattern, max_step = logging_pattern(steps)
    defects = dict(log.defects)
    total = sum(steps.values())
    defects["logging"] = {
        "steps": pattern,
        "mean_step": round(float(grid[-1] - grid[0]) / total, 6) if total else 1.0,
        "max_step": max_step,
    }
    return replace(
        log, grid=grid, sample_time=float(sample_time), max_step=max_step, defects=defects
    )


def _with_breaks(g: np.ndarray, gap_after: np.ndarray | None) -> np.ndarray:
    """The grid with every step at least 1 (two samples never on one grid point) and at
    least 2 after a known break (``gap_after``: NaN rows, a sample without its command);
    ``g`` itself when no step needs it. A grid placed by its stamps takes no breaks
    (``gap_after`` None): the stamps tell the step across a dropped row, and a grid made
    longer there would move every later sample off its stamp."""

    def need(s: slice) -> np.ndarray:
        return (
            np.ones(s.stop - s.start, np.int64)
            if gap_after is None
            else np.where(gap_after[s], 2, 1)
        )

    def steps(s: slice) -> np.ndarray:
        return np.diff(g[s.start : s.stop + 1])

    last = len(g) - 1
    if all(bool(np.all(steps(s) >= need(s))) for s in spans(last)):
        return g
    out = log_zeros(len(g), np.int64)
    out[0] = 0
    at = 0
    for s in spans(last):
        c = np.cumsum(np.maximum(steps(s), need(s)))
        c += at
        out[s.start + 1 : s.stop + 1] = c
        at = int(c[-1])
    return out


def _spread(residuals: Values, centre: float) -> tuple[float, float]:
    """(std, max |r - centre|) of the residuals r about ``centre`` (``np.std`` of r - centre,
    sums piece by piece)."""
    n = total = 0.0
    top = 0.0
    for r in residuals():
        r = r - centre
        n += r.size
        total += float(r.sum())
        if r.size:
            top = max(top, float(np.abs(r).max()))
    mean = total / n if n else 0.0
    square = sum(float(np.square(r - centre - mean).sum()) for r in residuals())
    return (float(np.sqrt(square / n)) if n else 0.0), top


def _repeat(n: int) -> str:
    """``1 sample repeats``, ``3 samples repeat``."""
    return f"{plural(n, 'sample')} {'repeats' if n == 1 else 'repeat'}"
