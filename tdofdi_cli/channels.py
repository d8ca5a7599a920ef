"""The monitored channels: what detection compares with thresholds, the crossing rule, events.

Four statistics per joint, in this order (their names prefix the component names):

- ``r_pos``: the position residual, the first n components of eq. (31), rad;
- ``r_tau``: the torque residual, the last n components of eq. (31), N m;
- ``f_tau``: the filtered torque channel, the step of the torque prediction error
  e(k) = T⁻¹ M̂ η̂_d,v(k) between two adjacent windows of m samples
  (:func:`filtered_torque`), N m;
- ``s_tau``: the slow torque channel, the step of e between its mean over the last
  :data:`SLOW_SECONDS` [0] (0.1 s) and its mean over the :data:`SLOW_SECONDS` [1] (0.3 s)
  before (:func:`slow_torque`), N m;
- ``h_tau``: the held torque channel, where the joint is held still (:func:`held`): the
  step of the slow channel's e between its means over the two :data:`HELD_SECONDS` windows
  (0.3 s each), N m; NaN where the joint moves.

Why the held channel: the slow channel's bound is set by the model's error over the
calibration motion (inertia, friction, a payload the model lacks), up to 14 times its
spread on an arm at rest on the host-recorded class (``tests/hostclass.py``). On a joint
held still, with the other joints' motion coupling little into it, that error is a constant
(gravity, stiction) that the slow channel's step cancels: what is left is the readings'
noise, and a person pushing the arm moves it by the push's size. Its own bound, calibrated
on the calibration logs' held samples, sees pushes that the motion's bound hides. Its
windows are longer than the slow channel's: a push lasts, while the stick-slip of a joint
that hunts about its set point (a position loop against Coulomb friction) comes and goes
within a tenth of a second and averages out of a 0.3 s mean.

Why the slow channel: f_tau sees steps, a change of e within 10 ms. A torque that ramps up
over a few tenths of a second (a person pushing the arm, a wearing actuator, a brake that
starts to drag) moves e by a few percent of its size per f_tau window, under the bounds; the
same ramp moves the 0.1 s mean away from the 0.3 s mean before it by most of its size, while
the noise of e (quantisation, friction reversals) averages down over 0.1 s. Its memory is
bounded (0.4 s), like every statistic here: a window statistic, not an unbounded CUSUM, so
that a log processed block by block gives the same numbers as the whole log. An event first
seen on it has its onset at the start of the change (:func:`change_start`).

With the momentum observer (``--observer momentum``, :mod:`tdofdi_cli.momentum`) the four
are: ``r_pos`` the position-consistency channel (Δ³q on a constant step), ``r_tau`` the
momentum residual r (N m), a low-pass of the unmodelled torque that keeps its level (a
payload the model lacks, a push that lasts), and ``f_tau`` and ``s_tau`` the same window
steps of its per-interval momentum balance e, which see a change of the unmodelled torque
through a model error that varies slowly (the time-delayed compensation at window scale).

Why the filtered channel: with backward-difference velocities the torque residual carries
encoder quantisation amplified by M̂/T² (up to 4 Δ M̂/T²: 20 N m on the PUMA's shoulder at
1 kHz with 1 µrad encoders), while an actuator step δu shows in it as two samples of δu/2.
f_tau(k) = mean(e[k-m+1..k]) - mean(e[k-2m+1..k-m]) is a triangular filter of r_tau (e is its
running sum): a step δu gives f_tau = δu, while quantisation averages down to at most
4 Δ M̂/(m T²). Its thresholds are calibrated like the others'.

The crossing rule (:func:`crossings`), used by detection and by calibration's leave-one-out
alike: a statistic crosses where |ν| > 1, ν the value over its bound on its own side (the
upper bound for values ≥ 0, the lower one for values < 0). Events (:func:`find_events`):
crossings closer in time than :func:`quiet_seconds` to the previous one belong to the same
event.

Everything here is a function of arrays with a bounded history (the observer's warm-up and
the windows below), so a block of a log can be computed from its rows plus that history.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tdofdi_cli.anchor import ANCHOR as ANCHOR  # window sums restart at its rows
from tdofdi_cli.observer import Residuals

# The statistics, in column order; their units.
GROUPS: dict[str, tuple[str, str]] = {
    "r_pos": ("position residual", "rad"),
    "r_tau": ("torque residual", "N m"),
    "f_tau": ("filtered torque residual", "N m"),
    "s_tau": ("slow torque residual", "N m"),
    "h_tau": ("held torque residual", "N m"),
}
# Window of the filtered torque channel (s); at least two samples.
FILTER_SECONDS = 0.01
# Windows of the slow torque channel (s): the recent mean and the reference mean before it.
SLOW_SECONDS = (0.1, 0.3)
# Crossings closer than this (s) to the previous one belong to the same event (at least the
# analysis window of the isolation and two filter windows, see quiet_seconds).
QUIET = 0.05
# Samples after an onset over which isolation reads the signature (detect.py).
SIGNATURE_SAMPLES = 8
# A joint is held still (:func:`held`) where its reading stayed within HELD_RANGE (rad) over
# the slow channel's windows and the residual's lag before, and the other joints' motion
# over that time, weighted by their inertial coupling into it (|M̂_ji|), stayed within what
# its own HELD_RANGE would be (M̂_jj HELD_RANGE).
HELD_RANGE = 0.01
# Windows of the held channel (s): the recent mean and the reference mean before it.
HELD_SECONDS = (0.3, 0.3)


def filter_length(sample_time: float) -> int:
    """m, the samples per window of the filtered torque channel."""
    return max(2, int(round(FILTER_SECONDS / sample_time)))


def slow_lengths(sample_time: float) -> tuple[int, int]:
    """(a, b): the samples of the slow channel's recent and reference windows."""
    a, b = (max(2, int(round(w / sample_time))) for w in SLOW_SECONDS)
    return a, b


def held_lengths(sample_time: float) -> tuple[int, int]:
    """(a, b): the samples of the held channel's recent and reference windows."""
    a, b = (max(2, int(round(w / sample_time))) for w in HELD_SECONDS)
    return a, b


def history(sample_time: float) -> int:
    """Samples of e before a row that the statistics of that row read (the longest window):
    a block of a log extended back by this many rows gives the whole log's values."""
    a, b = slow_lengths(sample_time)
    c, d = held_lengths(sample_time)
    return max(2 * filter_length(sample_time), a + b, c + d)


def held_rows(step: float, lag: float) -> int:
    """Rows of the window over which :func:`held` looks back: the held channel's windows and
    the residual's lag (``lag`` s), in rows of the log's typical ``step``."""
    return max(2, int(np.ceil((sum(HELD_SECONDS) + lag) / step)))


def running_range(x: np.ndarray, rows: int) -> np.ndarray:
    """max - min of each column of x over its last ``rows`` rows (fewer at the start), by
    doubling windows: log2(rows) passes; NaN makes the range of every window holding it NaN."""
    hi, lo = x.copy(), x.copy()
    w = 1
    while 2 * w <= rows:
        np.maximum(hi[w:], hi[:-w], out=hi[w:])
        np.minimum(lo[w:], lo[:-w], out=lo[w:])
        w *= 2
    if w < rows:  # the last w rows, and the w rows that end rows - w before
        s = rows - w
        top, bottom = hi.copy(), lo.copy()
        np.maximum(hi[s:], hi[:-s], out=top[s:])
        np.minimum(lo[s:], lo[:-s], out=bottom[s:])
        hi, lo = top, bottom
    hi -= lo
    return hi


def held(
    position: np.ndarray, inertia: np.ndarray, step: float, lag: float, row0: int = 0
) -> np.ndarray:
    """(N, n) bool: where each joint is held still (see :data:`HELD_RANGE`): its reading's
    range over the last :func:`held_rows` rows within HELD_RANGE, and the others' ranges
    weighted by |M̂_ji| (``inertia``: M̂ at one pose of the log, (n, n)) within
    M̂_jj HELD_RANGE. A function of those rows only: ``row0`` is the log row of the first
    row, and a row with fewer rows before it in the log is not held."""
    rows = held_rows(step, lag)
    span = running_range(position, rows)
    M = np.abs(inertia)
    own = np.diag(M).copy()
    coupled = span @ (M - np.diag(own)).T
    out = (span <= HELD_RANGE) & (coupled <= own * HELD_RANGE)
    out[: max(0, rows - 1 - row0)] = False
    return out


def quiet_seconds(sample_time: float) -> float:
    """The quiet time that separates two events: :data:`QUIET`, and never less than the
    isolation's analysis window or two filter windows."""
    m = filter_length(sample_time)
    return max(QUIET, (SIGNATURE_SAMPLES + 2) * sample_time, 2 * m * sample_time)


# The statistics each method monitors, in column order.
LAYOUTS: dict[str, tuple[str, ...]] = {
    "td": ("r_pos", "r_tau", "f_tau", "s_tau", "h_tau"),
    "momentum": ("r_pos", "r_tau", "f_tau", "s_tau", "h_tau"),
}


def layout(observer: str, groups: int | None = None) -> tuple[str, ...]:
    """The first ``groups`` (default: all) statistics of the method ``observer``."""
    names = LAYOUTS.get(observer, LAYOUTS["td"])
    return names if groups is None else names[:groups]


def group_slice(observer: str, name: str, n: int) -> slice | None:
    """The columns of statistic ``name`` in the method's layout (n joints), or None."""
    names = layout(observer)
    if name not in names:
        return None
    g = names.index(name)
    return slice(g * n, (g + 1) * n)


def statistic_names(
    joints: tuple[str, ...] | list[str], groups: int = 4, observer: str = "td"
) -> list[str]:
    """Component names of the first ``groups`` statistics, joint by joint within each."""
    return [f"{g}.{j}" for g in layout(observer, groups) for j in joints]


def channel_groups(res: Residuals) -> int:
    """How many statistics the residuals' method monitors (:data:`LAYOUTS`)."""
    return len(layout(res.observer))


def monitored_groups(components: int, n: int) -> int:
    """How many statistics per joint ``components`` bounds (or columns) of n joints cover,
    in :func:`layout` order: the residual (31)'s two (r_pos, r_tau) at least."""
    return max(2, components // n)


def with_channels(groups: int) -> bool:
    """Whether the first ``groups`` statistics reach past the residual (31) to the window
    channels (f_tau, ...), which read the prediction error."""
    return groups > 2


def prediction_error(res: Residuals) -> np.ndarray:
    """The residuals' torque prediction error e(k) = T⁻¹ M̂(q(k-1)) η̂_d,v(k), N m:
    ``res.prediction`` (``compute_residuals(..., prediction=True)``: defined right after a gap,
    unlike r), else rebuilt as the running sum of r_tau within each run (up to a constant per
    run)."""
    if res.prediction is not None:
        return res.prediction
    out = np.full(res.torque.shape, np.nan)
    valid = np.concatenate([[False], res.valid, [False]]).astype(np.int8)
    d = np.diff(valid)
    for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        out[a:b] = np.cumsum(res.torque[a:b], axis=0)
    return out


def windowed(res: Residuals, slow: bool = False) -> np.ndarray:
    """What a window channel steps through: the torque prediction error e, except for the
    momentum observer's slow channel, which steps through its residual r itself (e
    low-passed: one sample whose instant is off, a host stamp's, is an impulse pair of e
    that r averages away). The momentum observer's filtered channel has values on a log
    whose samples sit on a controller grid only (:func:`statistics`): on host stamps a
    10 ms step of e is the noise of the instants (up to 90 times its calibrated bound on
    unseen healthy logs of the class, ``tests/hostclass.py``)."""
    if res.observer == "momentum" and slow:
        return res.torque
    return prediction_error(res)


def filtered_torque(
    res: Residuals, m: int | None = None, out: np.ndarray | None = None
) -> np.ndarray:
    """f_tau (N, n), N m: mean of e over its last m defined samples minus the mean over the m
    before, where those 2m samples span at most 3m periods (so short gaps, such as skipped
    samples, do not blind the channel); NaN elsewhere.

    This is the time-delayed compensation of eq. (21) at the scale of a window: the level of
    e m samples ago stands for the disturbance. Without delay compensation (the paper's
    baseline, ``res.delay_compensation`` False) it is the mean of e over the last m samples,
    which drifts with the model error as the baseline's residual does. ``out``: an (N, n)
    array to write it into."""
    m = m or filter_length(res.step)
    per_sample = res.step / res.sample_time  # controller periods per logged sample
    e = windowed(res)
    compensated = res.delay_compensation
    width = 2 * m if compensated else m

    def step(S: np.ndarray, lo: int, hi: int, f: np.ndarray) -> None:
        if compensated:
            np.multiply(S[lo - m : hi - m], 2, out=f)
            np.subtract(S[lo:hi], f, out=f)
            f += S[lo - 2 * m : hi - 2 * m]
        else:
            np.subtract(S[lo:hi], S[lo - m : hi - m], out=f)
        f /= m

    return _window_statistic(e, res.grid, width, per_sample, res.row0, step, out)


def reach(width: int, per_sample: float) -> int:
    """Rows a window of ``width`` defined samples may span and still count (1.5 width
    samples of ``per_sample`` periods each, rows being at least a period apart), plus one."""
    return int(np.ceil(1.5 * width * per_sample)) + 1


def _window_statistic(
    e: np.ndarray,
    grid: np.ndarray,
    width: int,
    per_sample: float,
    row0: int,
    combine: Callable[[np.ndarray, int, int, np.ndarray], None],
    out: np.ndarray | None = None,
) -> np.ndarray:
    """A statistic of the last ``width`` defined rows of e at every row where those rows span
    at most 1.5 ``width`` samples (``per_sample`` grid periods each), NaN elsewhere.

    ``combine(S, lo, hi, f)`` writes into f the values at the windows that end just before
    S[lo:hi], S the running sum of e over the defined rows (S[0] = 0). ``row0``: the log row
    of e's first row (anchors, see :data:`ANCHOR`)."""
    N, n = e.shape
    if out is None:
        out = np.empty(e.shape)
    out[:] = np.nan
    idx = np.flatnonzero(np.isfinite(e).all(axis=1))
    if idx.size < width:
        return out
    back = reach(width, per_sample)
    limit = 1.5 * width * per_sample
    for c in range(row0 // ANCHOR, (row0 + N - 1) // ANCHOR + 1):
        lo, hi = max(0, c * ANCHOR - row0), min(N, (c + 1) * ANCHOR - row0)
        i0 = int(np.searchsorted(idx, max(0, lo - back)))
        j0 = max(int(np.searchsorted(idx, lo)), i0 + width - 1)
        i1 = int(np.searchsorted(idx, hi))
        if i1 <= j0:
            continue
        S = np.empty((i1 - i0 + 1, n))
        S[0] = 0.0
        rows = idx[i0:i1]
        # e's rows without a copy when they are consecutive (no gap in the chunk)
        run = rows[-1] - rows[0] + 1 == rows.size
        np.cumsum(e[rows[0] : rows[-1] + 1] if run else e[rows], axis=0, out=S[1:])
        ends = idx[j0:i1]
        f = np.empty((i1 - j0, n))
        combine(S, j0 - i0 + 1, i1 - i0 + 1, f)
        span = grid[ends] - grid[idx[j0 - width + 1 : i1 - width + 1]]
        ok = span <= limit
        out[ends[ok]] = f[ok]
    return out


def slow_torque(res: Residuals, out: np.ndarray | None = None) -> np.ndarray:
    """s_tau (N, n), N m: mean of e over its last a defined samples minus the mean over the b
    before (:func:`slow_lengths`), where those a + b samples span at most 1.5 (a + b) periods;
    NaN elsewhere. Without delay compensation, the mean over the last a samples (as
    :func:`filtered_torque`). ``out``: an (N, n) array to write it into."""
    a, b = slow_lengths(res.step)
    per_sample = res.step / res.sample_time  # controller periods per logged sample
    e = windowed(res, slow=True)
    return window_step(e, res.grid, a, b, res.delay_compensation, out, per_sample, res.row0)


def held_torque(res: Residuals, out: np.ndarray | None = None) -> np.ndarray:
    """h_tau (N, n), N m: the step of the slow channel's e between its means over the two
    :func:`held_lengths` windows (or the recent mean alone, without delay compensation),
    where the joint is held still (``res.held``); NaN elsewhere."""
    a, b = held_lengths(res.step)
    per_sample = res.step / res.sample_time
    e = windowed(res, slow=True)
    out = window_step(e, res.grid, a, b, res.delay_compensation, out, per_sample, res.row0)
    if res.held is None:
        out[:] = np.nan
    else:
        out[~res.held] = np.nan
    return out


def window_step(
    e: np.ndarray,
    grid: np.ndarray,
    a: int,
    b: int,
    compensated: bool = True,
    out: np.ndarray | None = None,
    per_sample: float = 1.0,
    row0: int = 0,
) -> np.ndarray:
    """mean(e over the last a defined samples) - mean(e over the b before), (N, n), at every
    row where those a + b samples span at most 1.5 (a + b) samples of ``per_sample`` grid
    periods each, NaN elsewhere;
    without ``compensated`` the first mean alone (a samples). A function of the last a + b
    rows only (``row0``: the log row of e's first row, see :data:`ANCHOR`)."""
    width = a + b if compensated else a

    def step(S: np.ndarray, lo: int, hi: int, f: np.ndarray) -> None:
        np.subtract(S[lo:hi], S[lo - a : hi - a], out=f)
        f /= a
        if compensated:
            f -= (S[lo - a : hi - a] - S[lo - width : hi - width]) / b

    return _window_statistic(e, grid, width, per_sample, row0, step, out)


def statistics(res: Residuals, share: bool = False, groups: int = len(GROUPS)) -> np.ndarray:
    """What detection compares with thresholds: the first ``groups`` (3 or more; a
    thresholds file's own count) statistics of the residuals' method (:data:`LAYOUTS`),
    (N, groups n).

    ``share``: afterwards ``res.values`` is a view of the first 2n columns (the same numbers),
    so that the log-sized residuals are held once, not twice, while detection runs; when the
    residuals were computed with room for the channels (``compute_residuals(...,
    spare_columns=(groups - 2) n)``), that array is used and nothing is copied."""
    N, n2 = res.values.shape
    n = n2 // 2
    groups = min(groups, channel_groups(res))
    width = n2 + (groups - 2) * n
    base = res.values.base
    if (
        share
        and isinstance(base, np.ndarray)
        and base.shape == (N, width)
        and base.strides == res.values.strides
        and base.ctypes.data == res.values.ctypes.data
    ):
        stats = base  # res.values is stats[:, :n2] already
    else:
        stats = np.empty((N, width))
        stats[:, :n2] = res.values
        if share:
            res.values = stats[:, :n2]
    for g, name in enumerate(layout(res.observer, groups)[2:], start=2):
        out = stats[:, g * n : (g + 1) * n]
        if name == "f_tau" and res.observer == "momentum" and not res.on_grid:
            out[:] = np.nan  # steps of a few samples of e: the instants' noise (windowed)
        elif name == "f_tau":
            filtered_torque(res, out=out)
        elif name == "s_tau":
            slow_torque(res, out=out)
        else:
            held_torque(res, out=out)
    return stats


def monitored(res: Residuals, groups: int) -> tuple[list[str], np.ndarray]:
    """Names and values (N, groups n) of the first ``groups`` statistics (2: the residual
    (31) alone; 3: with the filtered channel; 4: with the slow one too, where the method has
    them)."""
    groups = max(2, min(groups, channel_groups(res)))
    return statistic_names(res.joints, groups, res.observer), monitored_values(res, groups)


def monitored_values(res: Residuals, groups: int, share: bool = False) -> np.ndarray:
    """Values (N, groups n) of the first ``groups`` statistics: the residuals' own values
    for 2, else :func:`statistics` (``share`` as there)."""
    if not with_channels(min(groups, channel_groups(res))):
        return res.values
    return statistics(res, share=share, groups=groups)


def normalised(values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """ν: each value over its bound on its own side, sign kept (> 1 or < -1 is a crossing;
    NaN stays NaN)."""
    # One result array and a mask: np.where of two quotients held three log-sized arrays.
    # values / (-lower) is bit for bit -values / lower.
    with np.errstate(invalid="ignore"):
        out = values / upper
        np.divide(values, -lower, out=out, where=values < 0)
    return out


def abs_normalised(values: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """|ν| of some rows of the statistics, NaN as 0."""
    nu = normalised(values, lower, upper)
    np.abs(nu, out=nu)
    return np.nan_to_num(nu, copy=False, nan=0.0)


def crossings(
    stats: np.ndarray, lower: np.ndarray, upper: np.ndarray, block: int = 65536
) -> tuple[np.ndarray, np.ndarray]:
    """The crossing rule: where |ν| > 1, (N, C) bool, and the peak of |ν| per column.

    Block by block: |ν| of the whole log would be another log-sized float array."""
    over = np.empty(stats.shape, dtype=bool)
    peak = np.zeros(stats.shape[1])
    for s in range(0, len(stats), block):
        a = abs_normalised(stats[s : s + block], lower, upper)
        np.greater(a, 1.0, out=over[s : s + block])
        if len(a):
            np.maximum(peak, a.max(axis=0), out=peak)
    return over, peak


def find_events(over: np.ndarray, time: np.ndarray, quiet: float) -> list[tuple[int, int]]:
    """Clusters of True in ``over`` (N,) whose crossings are less than ``quiet`` seconds of
    ``time`` (N,) apart; [first, last] sample index of each."""
    return events_of(np.flatnonzero(over), time, quiet)


def events_of(idx: np.ndarray, time: np.ndarray, quiet: float) -> list[tuple[int, int]]:
    """:func:`find_events` of the rows ``idx`` (sorted) that cross."""
    if idx.size == 0:
        return []
    splits = np.flatnonzero(np.diff(time[idx]) > quiet_limit(quiet)) + 1
    groups = np.split(idx, splits)
    return [(int(g[0]), int(g[-1])) for g in groups]


def add_events(
    events: list[tuple[int, int]], idx: np.ndarray, time: np.ndarray, quiet: float
) -> None:
    """:func:`events_of` as the rows that cross come, a block at a time: the events of
    ``idx`` (sorted, after every row of ``events``) appended to ``events``, the first joined
    to the last one when they are within ``quiet`` (the same events as of all the rows at
    once, held as two indices each: an alarm as long as the log costs no row of it)."""
    new = events_of(idx, time, quiet)
    if events and new and time[new[0][0]] - time[events[-1][1]] <= quiet_limit(quiet):
        events[-1] = (events[-1][0], new.pop(0)[1])
    events.extend(new)


def quiet_limit(quiet: float) -> float:
    """The largest time between two crossings of one event, s: ``quiet`` with a small
    tolerance (quiet is a multiple of the period, and k T sums carry float noise)."""
    return quiet * (1 + 1e-9)


def change_point(e: np.ndarray, k_end: int, m: int) -> int:
    """The sample where e (1-D) most likely changed level within (k_end - 2m, k_end]:
    the split maximising the two-sample t-like statistic of the levels on either side."""
    a = max(0, k_end - 2 * m + 1)
    seg = e[a : k_end + 1]
    best, where = -1.0, k_end
    for s in range(1, len(seg)):
        left, right = seg[:s], seg[s:]
        score = abs(right.mean() - left.mean()) * np.sqrt(len(left) * len(right) / len(seg))
        if score > best:
            best, where = score, a + s
    return where


def change_start(e: np.ndarray, k_end: int, width: int) -> int:
    """The sample where a change of e (1-D) that is seen at k_end began, within the last
    ``width`` samples: the split s of the least-squares fit of e by a level, then a step and
    a ramp from s on (e = c + d [k >= s] + g (k - s)+, each s tried), so that a step is placed
    at the step and a ramp at its start, not where the windows' means caught up; the whole
    shape decides, so a noise excursion before the change does not (as a running CUSUM
    would be) take the onset back."""
    a = max(0, k_end - width + 1)
    seg = np.asarray(e[a : k_end + 1], dtype=float)
    ok = np.isfinite(seg)
    if ok.sum() < 8:
        return k_end
    k = np.arange(len(seg), dtype=float)
    y = np.where(ok, seg, 0.0)
    w = ok.astype(float)

    def suffix(x: np.ndarray) -> np.ndarray:
        return np.cumsum(x[::-1])[::-1]

    # per split s: sums over k >= s of 1, k, k², y, k y (the rows with a value)
    n1, nk, nkk = suffix(w), suffix(w * k), suffix(w * k * k)
    sy, sky = suffix(y), suffix(k * y)
    S = k  # candidate splits
    cnt = n1  # Σ u
    sh = nk - S * n1  # Σ (k - s)+
    shh = nkk - 2 * S * nk + S * S * n1  # Σ ((k - s)+)²
    shy = sky - S * sy  # Σ (k - s)+ y
    total, ty = float(w.sum()), float(y.sum())
    G = np.empty((len(seg), 3, 3))
    G[:, 0, 0], G[:, 0, 1], G[:, 0, 2] = total, cnt, sh
    G[:, 1, 0], G[:, 1, 1], G[:, 1, 2] = cnt, cnt, sh
    G[:, 2, 0], G[:, 2, 1], G[:, 2, 2] = sh, sh, shh
    b = np.stack([np.full(len(seg), ty), sy, shy], axis=1)
    # splits with at least 3 values on each side (a step and a ramp need them)
    before = total - cnt
    cand = np.flatnonzero((before >= 3) & (cnt >= 3) & ok)
    if cand.size == 0:
        return k_end
    Gc = G[cand] + np.eye(3) * 1e-9 * (1.0 + np.abs(G[cand]).max(axis=(1, 2)))[:, None, None]
    coef = np.linalg.solve(Gc, b[cand][..., None])[..., 0]
    explained = np.einsum("ij,ij->i", coef, b[cand])  # SSE = Σy² - bᵀ G⁻¹ b
    return a + int(cand[int(np.argmax(explained))])
