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
over 1 .. ``MAX_DIVISOR``). The resolution the stamps are written with is no controller
grid: a time column printed to 6 significant digits steps by 0.1 ms after 10 s, and every
stamp then "fits" a 0.1 ms grid. So a period below 1.5 times that resolution
(:func:`stamp_resolution`, the coarsest power of ten of which every stamp is a multiple)
is never taken for the controller's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tdofdi_cli.errors import BadLog

# Accepted grid fit: 99 % of |t - φ - k T| below this many periods, all below half a period.
FIT_QUANTILE_LIMIT = 0.35
_FIT_MAX = 0.5
# Controller periods per logged step looked for: a logger at up to 1/MAX_DIVISOR of the rate.
MAX_DIVISOR = 16
_MIN_PERIOD = 20e-6  # s: no robot controller runs faster than 50 kHz
_FIRST_SPAN = 256
_SEARCH = 0.02  # relative range of the first period search around the guess


@dataclass(frozen=True)
class GridFit:
    """A least-squares fit t ≈ phase + grid * sample_time; ``residual`` = t - that."""

    sample_time: float
    phase: float
    grid: np.ndarray
    residual: np.ndarray

    @property
    def fits(self) -> bool:
        return _accept(self.grid, self.residual, self.sample_time)


def median_step(t_rel: np.ndarray) -> float:
    """Median of the positive timestamp increments, s."""
    steps = np.diff(t_rel)
    steps = steps[steps > 0]
    if steps.size == 0:
        raise BadLog("cannot estimate the sample time: the timestamps never increase")
    return float(np.median(steps))


def _plausible(k: np.ndarray, r: np.ndarray, T: float) -> bool:
    """No two samples on one grid point, every stamp within half a period of its own."""
    return bool(k.size >= 2 and np.all(np.diff(k) >= 1) and np.abs(r).max() < _FIT_MAX * T)


def _accept(k: np.ndarray, r: np.ndarray, T: float) -> bool:
    if not _plausible(k, r, T):
        return False
    return bool(np.percentile(np.abs(r), 99.0) < FIT_QUANTILE_LIMIT * T)


def _circular_phase(t: np.ndarray, T: float) -> float:
    """The phase φ in [-T/2, T/2) around which t mod T concentrates."""
    z = np.exp(2j * np.pi * t / T).mean()
    return float(np.angle(z) / (2 * np.pi) * T) if abs(z) > 0 else 0.0


def fit_phase_grid(t_rel: np.ndarray, T0: float, fixed: bool = False) -> GridFit | None:
    """Grid fit of sorted times ``t_rel`` from a first guess ``T0`` (kept when ``fixed``);
    None when the stamps do not fit a grid near ``T0`` (found on a prefix, cheaply)."""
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
        seg = t_rel[:span]
        k = np.rint((seg - phase) / T)
        if fixed:
            phase = float(np.mean(seg - k * T))
        else:
            kc = k - k.mean()
            denom = float(kc @ kc)
            if denom <= 0:
                return None
            T = float(kc @ (seg - seg.mean()) / denom)
            phase = float(seg.mean() - T * k.mean())
        if span == n:
            break
        if not _plausible(k, seg - phase - k * T, T):
            return None
        # T from s samples is good to about σ √12 / s^1.5: doubling the span keeps the
        # extrapolated grid within a few hundredths of a period; past 4096 samples faster.
        span = min(n, span * (2 if span < 4096 else 16))
    # in place, the same numbers: a long log's fit holds few log-sized arrays at once
    k = t_rel - phase
    k /= T
    np.rint(k, out=k)
    shift = k[0]
    k -= shift
    grid = k.astype(np.int64)
    del k
    phase += shift * T
    residual = t_rel - phase
    residual -= grid * T
    return GridFit(T, phase, grid, residual)


def stamp_resolution(t_rel: np.ndarray, probe: int = 20000) -> float:
    """The coarsest power of ten (1 s .. 1 ns) of which every stamp (relative to the first)
    is a whole multiple: the resolution the times were written with; 0 when finer than 1 ns.
    Read off the first ``probe`` stamps and checked on all."""
    head = t_rel[:probe]
    for d in range(0, 10):
        r = 10.0**-d
        x = head / r
        if np.all(np.abs(x - np.rint(x)) < 1e-6):
            full = t_rel / r
            if np.all(np.abs(full - np.rint(full)) < 1e-6):
                return r
    return 0.0


def grid_period(t_rel: np.ndarray) -> GridFit | None:
    """The controller grid of sorted times: the largest period on which the stamps fit
    (see the module docstring), or None (stamps that lag in bursts, a free-running clock)."""
    steps = np.diff(t_rel)
    steps = steps[steps > 0]
    if steps.size == 0:
        raise BadLog("cannot estimate the sample time: the timestamps never increase")
    bases = np.percentile(steps, [50.0, 25.0, 75.0])
    cands = sorted({float(b / d) for b in bases for d in range(1, MAX_DIVISOR + 1)}, reverse=True)
    # Only a period coarser than the stamps' own resolution says anything about a grid; a
    # clean log whose stamps are printed at its period fits at the median step (d = 1).
    floor = max(_MIN_PERIOD, 1.5 * stamp_resolution(t_rel))
    tried: list[float] = []
    for i, T0 in enumerate(cands):
        if T0 < _MIN_PERIOD or (i > 0 and T0 < floor):
            break
        if any(abs(T0 - x) < 1e-3 * x for x in tried):
            continue
        tried.append(T0)
        fit = fit_phase_grid(t_rel, T0)
        if fit is not None and fit.fits:
            return fit
    return None
