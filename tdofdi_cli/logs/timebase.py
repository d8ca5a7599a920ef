"""Sample time and controller grid from logged timestamps.

Timestamps are handled relative to the first one (``t - t0`` of two nearby float64 values is
exact), and the sample time is the least-squares slope of time against grid index over the
whole log, not a difference of two raw epoch values: at 1.7e9 s a float64 carries only about
0.2 µs, which is 2e-4 of a 1 ms period per difference, but nothing after the fit.

Grid fit under jitter (:func:`fit_phase_grid`, :func:`grid_period`): a sample's grid index is
``round((t - φ) / T)`` on the *absolute* time, never a sum of rounded steps. A step between
two stamps carries the jitter of both (up to twice the jitter of one), so rounding steps
invents skips as soon as the jitter passes a quarter period; rounding the time itself is
right while every stamp is within half a period of its grid point. T and the phase φ are
fitted by least squares over a span that doubles from a short prefix, so a first guess of T
from the step distribution (off by a few 1e-3 under jitter) never misplaces the far end of a
long log. The fit is accepted when no two samples share a grid point and 99 % of the stamps
lie within ``FIT_QUANTILE_LIMIT`` periods of their grid point (``max`` under half a
period): timestamp noise (uniform or Gaussian, a PC-side stamp) up to a quarter period and
more passes; a logger whose stamps lag by whole periods in bursts does not, and then the
velocities place the samples (:mod:`tdofdi_cli.logs.defects`).

:func:`grid_period` finds the controller period of a log that is not logged every period (a
500 Hz controller logged every 5 or 6 periods: steps of 10 and 12 ms): the largest period
on whose grid every stamp fits, tried from the step distribution down (median, quartiles,
over 1 .. ``MAX_DIVISOR``), unless a finer one among them fits with the stamps at least
twice as close to their points; a finer grid on which at least 95 % of the steps are one
multiple is not taken (:func:`_one_multiple`: only late deliveries ask for it). The
resolution the stamps are written with is no controller grid: a time column printed to 6
significant digits steps by 0.1 ms after 10 s, and every stamp then "fits" a 0.1 ms grid.
So a period below 1.5 times that resolution (:func:`stamp_resolution`, the coarsest power
of ten of which every stamp is a multiple) is never taken for the controller's, unless the
log steps by it itself (a quartile of its steps).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs.pieces import Values, count, diffs, median, percentile, spans
from tdofdi_cli.logs.spill import log_zeros

# Accepted grid fit: 99 % of |t - φ - k T| below this many periods, all below half a period.
FIT_QUANTILE_LIMIT = 0.35
_FIT_MAX = 0.5
# Controller periods per logged step looked for: a logger at up to 1/MAX_DIVISOR of the rate.
MAX_DIVISOR = 16
_MIN_PERIOD = 20e-6  # s: no robot controller runs faster than 50 kHz
_FIRST_SPAN = 256
_SEARCH = 0.02  # relative range of the first period search around the guess
_REFITS = 4  # rounds of rounding to the grid and fitting it, per span
_CHECKED_FROM = 4096  # samples: a span this long that fits no grid rejects the period
_EPOCH_ERROR = 5e-7  # s: what a stamp relative to the first may be off a printed multiple
# A grid finer than the log's steps whose steps are this share one multiple of it is none.
ONE_MULTIPLE = 0.95


@dataclass(frozen=True)
class GridFit:
    """A least-squares fit t ≈ phase + grid * sample_time of the times ``t_rel``; its
    residuals t - that are made piece by piece (:meth:`residual`)."""

    sample_time: float
    phase: float
    grid: np.ndarray
    t_rel: np.ndarray

    def residual(self, s: slice) -> np.ndarray:
        r = self.t_rel[s] - self.phase
        r -= self.grid[s] * self.sample_time
        return r

    def residuals(self, absolute: bool = False) -> Values:
        """The source of the residuals (of their magnitudes when ``absolute``)."""

        def source() -> Iterator[np.ndarray]:
            for s in spans(len(self.grid)):
                r = self.residual(s)
                yield np.abs(r, out=r) if absolute else r

        return source

    @property
    def fits(self) -> bool:
        """No two samples on one grid point, every stamp within half a period of its own, and
        99 % of them within ``FIT_QUANTILE_LIMIT`` periods."""
        if not self.within_half:
            return False
        return (
            percentile(self.residuals(absolute=True), 99.0) < FIT_QUANTILE_LIMIT * self.sample_time
        )

    @property
    def within_half(self) -> bool:
        """No two samples on one grid point, and every stamp within half a period of its own:
        rounding recovers the grid (timestamp noise up to half a period, which :attr:`fits`
        does not accept)."""
        T = self.sample_time
        return _plausible(self.grid, self.t_rel, self.phase, T, self.grid.size)


def all_equal(t: np.ndarray) -> str:
    """What a log whose ``t`` (s) are one and the same stamp is, in words."""
    return (
        f"the timestamps are all equal (in all {len(t)} rows): the log has no time base (a "
        "clock that did not run?)"
    )


def never_increase(t: np.ndarray) -> str:
    """Why no step can be found in the times ``t``, in words: all equal, or never rising."""
    if len(t) and bool(np.all(t == t[0])):
        return all_equal(t)
    return "the timestamps never increase"


def median_step(t_rel: np.ndarray) -> float:
    """Median of the positive timestamp increments, s."""
    steps = diffs(t_rel, positive=True)
    n = count(steps)
    if n == 0:
        raise BadLog(f"cannot estimate the sample time: {never_increase(t_rel)}")
    return median(steps, n)


def _plausible(k: np.ndarray, t: np.ndarray, phase: float, T: float, span: int) -> bool:
    """On the first ``span`` samples: no two on one grid point (``k``), every stamp within
    half a period of its own (t - phase - k T)."""
    if span < 2:
        return False
    for s in spans(span):
        a = max(s.start - 1, 0)
        if not bool(np.all(np.diff(k[a : s.stop]) >= 1)):
            return False
        r = t[s] - phase - k[s] * T
        if not bool(np.abs(r).max() < _FIT_MAX * T):
            return False
    return True


def _circular_phase(t: np.ndarray, T: float) -> float:
    """The phase φ in [-T/2, T/2) around which t mod T concentrates."""
    z = np.exp(2j * np.pi * t / T).mean()
    return float(np.angle(z) / (2 * np.pi) * T) if abs(z) > 0 else 0.0


def _indexes(t: np.ndarray, phase: float, T: float, span: int) -> np.ndarray:
    """round((t - phase) / T) of the first ``span`` times (float), piece by piece."""
    k = log_zeros(span)
    for s in spans(span):
        x = t[s] - phase
        x /= T
        np.rint(x, out=k[s])
    return k


def _least_squares(t: np.ndarray, k: np.ndarray, span: int) -> tuple[float, float] | None:
    """(T, phase) of the least-squares line t ≈ phase + k T over the first ``span`` samples,
    sums taken piece by piece; None when the indexes are all one."""
    k_mean = sum(float(k[s].sum()) for s in spans(span)) / span
    t_mean = sum(float(t[s].sum()) for s in spans(span)) / span
    kk = kt = 0.0
    for s in spans(span):
        kc = k[s] - k_mean
        kk += float(kc @ kc)
        kt += float(kc @ (t[s] - t_mean))
    if kk <= 0:
        return None
    T = kt / kk
    return T, t_mean - T * k_mean


def fit_phase_grid(t_rel: np.ndarray, T0: float, fixed: bool = False) -> GridFit | None:
    """Grid fit of sorted times ``t_rel`` from a first guess ``T0`` (kept when ``fixed``);
    None when the stamps do not fit a grid near ``T0`` (found on a prefix, cheaply). Every
    step piece by piece: a long log's fit holds its grid and a piece's temporaries."""
    n = t_rel.size
    T = float(T0)
    span = min(n, _FIRST_SPAN)
    if not fixed:
        # A periodogram on the first span: the period near T0 around which the stamps
        # concentrate best (a least-squares fit on so few jittered stamps is not yet
        # good enough to extrapolate from).
        seg = t_rel[:span]
        trial = T * (1.0 + np.linspace(-_SEARCH, _SEARCH, 161))
        power = np.abs(np.exp(2j * np.pi * seg[None, :] / trial[:, None]).mean(axis=1))
        T = float(trial[int(np.argmax(power))])
    phase = _circular_phase(t_rel[:span], T)
    while True:
        # Round to the grid, fit the line, round again on the fitted one: stamps jittered
        # by nearly half a period that the extrapolated grid put on a neighbour's point
        # come back to their own (until the line moves by less than a thousandth of T).
        for _ in range(_REFITS):
            k = _indexes(t_rel, phase, T, span)
            before = (T, phase)
            if fixed:
                phase = sum(float((t_rel[s] - k[s] * T).sum()) for s in spans(span)) / span
            else:
                fit = _least_squares(t_rel, k, span)
                if fit is None:
                    return None
                T, phase = fit
            moved = abs(T - before[0]) * float(k[span - 1] - k[0]) + abs(phase - before[1])
            if moved < 1e-3 * T:
                break
        if span == n:
            break
        if span >= _CHECKED_FROM and not _plausible(k, t_rel, phase, T, span):
            return None  # (a shorter span's line may still be off by a sample's jitter)
        # T from s samples is good to about σ √12 / s^1.5: doubling the span keeps the
        # extrapolated grid within a few hundredths of a period; past 4096 samples faster.
        span = min(n, span * (2 if span < 4096 else 16))
        del k
    del k
    grid = log_zeros(n, np.int64)
    shift = 0.0
    for s in spans(n):
        x = t_rel[s] - phase
        x /= T
        np.rint(x, out=x)
        if s.start == 0:
            shift = float(x[0])
        x -= shift
        grid[s] = x
    phase += shift * T
    return GridFit(T, phase, grid, t_rel)


def stamp_resolution(t_rel: np.ndarray, probe: int = 20000) -> float:
    """The coarsest power of ten (1 s .. 1 ns) of which every stamp (relative to the first)
    is a whole multiple: the resolution the times were written with; 0 when finer than 1 ns.
    Read off the first ``probe`` stamps and checked on all, piece by piece."""

    def whole(x: np.ndarray, r: float) -> bool:
        # within the float64 error of epoch stamps (1.7e9 s parsed from text: 1.2e-7 s each,
        # 2.4e-7 s on a difference) or a 20th of r where that is finer
        x = x / r
        return bool(np.all(np.abs(x - np.rint(x)) < min(_EPOCH_ERROR / r, 0.05)))

    head = t_rel[:probe]
    for d in range(0, 10):
        r = 10.0**-d
        if whole(head, r):
            if all(whole(t_rel[s], r) for s in spans(len(t_rel))):
                return r
    return 0.0


def grid_period(t_rel: np.ndarray, loose: bool = False) -> GridFit | None:
    """The controller grid of sorted times: the largest period on which the stamps fit
    (see the module docstring), or None (stamps that lag in bursts, a free-running clock).
    ``loose``: a grid on which every stamp lies within half a period (:attr:`GridFit.within_half`)
    is enough."""
    steps = diffs(t_rel, positive=True)
    n = count(steps)
    if n == 0:
        raise BadLog(f"cannot estimate the sample time: {never_increase(t_rel)}")
    bases = [percentile(steps, q, n) for q in (50.0, 25.0, 75.0)]
    cands = sorted(
        {(float(b / d), d == 1) for b in bases for d in range(1, MAX_DIVISOR + 1)}, reverse=True
    )
    # Only a period coarser than the stamps' own resolution says anything about a grid (every
    # stamp fits the resolution's); a step the log takes itself (a quartile of its steps, d =
    # 1) does: a clean log whose stamps are printed at its period, or one with rows dropped.
    floor = max(_MIN_PERIOD, 1.5 * stamp_resolution(t_rel))
    tried: list[float] = []
    best: GridFit | None = None
    best_rms = 0.0
    for T0, taken in cands:
        if T0 < _MIN_PERIOD:
            break
        if T0 < floor and not taken:
            continue
        if any(abs(T0 - x) < 1e-3 * x for x in tried):
            continue
        tried.append(T0)
        if best is not None and not _closer_on_prefix(t_rel, T0, best):
            continue
        fit = fit_phase_grid(t_rel, T0)
        if fit is None or (not taken and _one_multiple(fit)):
            continue
        if best is None:
            if fit.within_half if loose else fit.fits:
                best, best_rms = fit, _rms(fit)
        elif fit.fits and (rms := _rms(fit)) < 0.5 * best_rms:
            # Steps of 10 and 12 ms fit a 4 ms grid with every stamp a quarter period off
            # its point, and a 2 ms grid exactly: the finer grid where the stamps lie at
            # least twice as close (jitter about the coarse grid is as far from a finer one).
            best, best_rms = fit, rms
        if best is not None and best_rms <= 1e-9 * best.sample_time:
            break
    return best


def _one_multiple(fit: GridFit) -> bool:
    """Whether at least :data:`ONE_MULTIPLE` of the grid's steps are one and the same
    multiple of its period, over 1: a grid finer than the log's own step that only the
    log's exceptions ask for (a late delivery 1 ms after its predecessor in a 17 ms log is
    no sample one period of a 1.6 ms grid later). A sub-sampled logger's grid shows in steps
    of several multiples (10 and 12 ms on a 2 ms grid)."""
    counts = step_counts(fit.grid)
    total = sum(counts.values())
    if not total:
        return False
    top = max(counts, key=lambda v: counts[v])
    return top > 1 and counts[top] >= ONE_MULTIPLE * total


def step_counts(grid: np.ndarray) -> dict[int, int]:
    """How many times the grid steps by each number of periods, piece by piece."""
    out: dict[int, int] = {}
    for s in spans(len(grid) - 1):
        vals, counts = np.unique(np.diff(grid[s.start : s.stop + 1]), return_counts=True)
        for v, c in zip(vals.tolist(), counts.tolist()):
            out[v] = out.get(v, 0) + c
    return out


def _rms(fit: GridFit, rows: int | None = None) -> float:
    """Root mean square of the stamps' distances to their grid points (of the first
    ``rows``), s."""
    n = fit.grid.size if rows is None else min(rows, fit.grid.size)
    total = sum(float(r @ r) for r in (fit.residual(s) for s in spans(n)))
    return float(np.sqrt(total / max(n, 1)))


def _closer_on_prefix(t_rel: np.ndarray, T0: float, best: GridFit) -> bool:
    """Whether a grid near ``T0`` holds the first :data:`_CHECKED_FROM` stamps at least
    twice as close as ``best`` does: only then is it fitted on the whole log (a finer grid
    fits jittered stamps too, as far from its points as the coarse one's)."""
    head = min(t_rel.size, _CHECKED_FROM)
    fit = fit_phase_grid(t_rel[:head], T0)
    return fit is not None and fit.fits and _rms(fit) < 0.5 * _rms(best, head)
