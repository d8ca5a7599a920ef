"""Trends of a history's figures: which joint is wearing out, and when it reaches its limit.

Each series (one figure of one joint of one cell, over the logs of one thresholds file,
:func:`tdofdi_cli.history.series`) is judged on two windows of ``days`` days (the setting
``trend_days``): the *baseline*, its first window, and the *recent* window, its last.

- **Baseline**: the median of the first window's values.
- **Spread** σ of one log's value: from the differences of consecutive logs over the whole
  series, 1.4826 times their median absolute deviation over √2 (a slow trend shifts every
  difference alike, so it moves their median, not their spread), at least
  :data:`SPREAD_FLOOR` of the baseline.
- **Slope**: the Theil-Sen estimator over the recent window (the median of the slopes of
  every pair of logs: one odd log, a fault or a different motion, does not move it), per day;
  its standard error σ / sqrt(Σ (t − t̄)²), the least-squares form.
- **Rising** when the slope is above :data:`Z_SLOPE` standard errors, and the fitted line's
  latest value is above the baseline by :data:`Z_LEVEL` standard errors of that difference
  (the baseline's median, π/2 the variance of a mean, and the line's end) and by
  :data:`MIN_RISE` of the baseline. A figure whose baseline is under :data:`MEASURED` σ (the
  friction of a joint that has almost none, or a negative estimate: the model's error, not
  a friction) is its own noise and never rises. Falling figures never warn.
- **Trending** when it is rising on the history up to its last log and up to each of the
  :data:`CONFIRM` logs before: a chance run of high values rarely lasts three logs, wear
  does. No series is judged before it has :data:`MIN_LOGS` logs over :data:`SPAN` windows.
  On the simulated class (``benchmarks/trend.py``, ``tests/test_trend.py``) these levels flag
  no healthy series on any day.
- **Limit**: the baseline times ``factor`` (the setting ``trend_limit``); for
  ``peak_over_bound`` 1, the bound itself. A trending figure's ``reaches_limit`` is when the
  fitted line reaches it (the latest log's time when it is there already).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tdofdi_cli.history import Series
from tdofdi_cli.wallclock import iso_or_none

DAY = 86400.0
# The figures a trend follows, in the order they are reported.
TRENDED = ("friction_coulomb", "friction_viscous", "error_rms", "error_p99", "peak_over_bound")
UNITS = {
    "friction_coulomb": "N m",
    "friction_viscous": "N m s/rad",
    "error_rms": "N m",
    "error_p99": "N m",
    "peak_over_bound": "",
}
MIN_LOGS = 8  # fewer logs in a series, or a span under SPAN windows: no trend is judged
SPAN = 1.5
CONFIRM = 2  # a rise is a trend when the logs before the last two said so too
MIN_WINDOW = 5  # logs a window needs (else its first MIN_WINDOW logs)
Z_SLOPE = 2.5
Z_LEVEL = 4.0
MIN_RISE = 0.05
MEASURED = 2.0
SPREAD_FLOOR = 0.01


@dataclass(frozen=True)
class Trend:
    """One series' verdict (times in s since the epoch; None where there is too little)."""

    cell: str
    thresholds: str
    joint: str
    figure: str
    logs: int
    first: float | None
    last: float | None
    value: float | None
    baseline: float | None
    slope_per_day: float | None
    slope_stderr: float | None
    trending: bool
    limit: float | None
    reaches_limit: float | None
    # The fitted line over the recent window: (time, value) at its ends, for a plot.
    fit: tuple[tuple[float, float], tuple[float, float]] | None = None

    def to_dict(self) -> dict[str, object]:
        return {
            "cell": self.cell,
            "joint": self.joint,
            "figure": self.figure,
            "unit": UNITS.get(self.figure, ""),
            "thresholds": self.thresholds[:16],
            "logs": self.logs,
            "first": iso_or_none(self.first, 0),
            "last": iso_or_none(self.last, 0),
            "value": _rounded(self.value),
            "baseline": _rounded(self.baseline),
            "slope_per_day": _rounded(self.slope_per_day),
            "slope_stderr": _rounded(self.slope_stderr),
            "trending": self.trending,
            "limit": _rounded(self.limit),
            "reaches_limit": iso_or_none(self.reaches_limit, 0),
        }


def _rounded(x: float | None, digits: int = 4) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    if x == 0:
        return 0.0
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


def _window(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Indices of the logs in [lo, hi] days, at least the MIN_WINDOW nearest to its side."""
    idx = np.flatnonzero((t >= lo) & (t <= hi))
    if idx.size >= MIN_WINDOW:
        return idx
    n = min(MIN_WINDOW, t.size)
    return np.arange(n) if lo <= t[0] else np.arange(t.size - n, t.size)


def theil_sen(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Slope and intercept of y against t: the median of the slopes of every pair of points
    (at distinct t), and the median of y less the slope's line."""
    i, j = np.triu_indices(t.size, 1)
    dt = t[j] - t[i]
    keep = dt > 0
    if not keep.any():
        return 0.0, float(np.median(y))
    slope = float(np.median((y[j] - y[i])[keep] / dt[keep]))
    return slope, float(np.median(y - slope * t))


def _spread(x: np.ndarray) -> float:
    """1.4826 times the median absolute deviation from zero: σ for normal deviations."""
    return 1.4826 * float(np.median(np.abs(x)))


def _rising(values: np.ndarray, t: np.ndarray, days: float, baseline: float, spread: float) -> bool:
    """Whether the series up to its last log rises (the module docstring's tests)."""
    r = _window(t, t[-1] - days, t[-1])
    tr = t[r]
    slope, intercept = theil_sen(tr, values[r])
    rise = intercept + slope * t[-1] - baseline
    sxx = float(((tr - tr.mean()) ** 2).sum())
    if sxx <= 0:
        return False
    # The rise's standard error: the baseline's median (π/2 the variance of a mean) and the
    # line's value at its end.
    b = _window(t, 0.0, days).size
    end = 1.0 / tr.size + (t[-1] - tr.mean()) ** 2 / sxx
    return bool(
        baseline > MEASURED * spread  # else the figure is its noise (a friction of ~0)
        and slope > Z_SLOPE * spread / math.sqrt(sxx)
        and rise > Z_LEVEL * spread * math.sqrt(math.pi / 2 / b + end)
        and rise > MIN_RISE * abs(baseline)
    )


def judge(s: Series, days: float, factor: float) -> Trend:
    """The trend of one series over recent windows of ``days`` days; the limit is the
    baseline times ``factor`` (see the module docstring)."""
    times = np.array([p.time for p in s.points], dtype=float)
    values = np.array([p.value for p in s.points], dtype=float)
    n = values.size
    first = float(times[0]) if n else None
    last = float(times[-1]) if n else None
    if n < MIN_LOGS or times[-1] - times[0] < SPAN * days * DAY:
        value = float(values[-1]) if n else None
        return Trend(
            s.cell, s.thresholds, s.joint, s.figure, n, first, last, value, None, None, None,
            False, None, None,
        )  # fmt: skip
    t = (times - times[0]) / DAY
    b = _window(t, 0.0, days)
    baseline = float(np.median(values[b]))
    r = _window(t, t[-1] - days, t[-1])
    tr = t[r]
    slope, intercept = theil_sen(tr, values[r])
    fitted = intercept + slope * t[-1]
    # One log's spread, from the differences of consecutive logs over the whole series (a
    # slow trend moves them all alike: their median goes, the spread stays).
    steps = np.diff(values)
    spread = _spread(steps - np.median(steps)) / math.sqrt(2)
    spread = max(spread, SPREAD_FLOOR * abs(baseline), 1e-12)
    sxx = float(((tr - tr.mean()) ** 2).sum())
    stderr = spread / math.sqrt(sxx) if sxx > 0 else math.inf
    trending = _rising(values, t, days, baseline, spread) and all(
        _rising(values[:-k], t[:-k], days, baseline, spread) for k in range(1, CONFIRM + 1)
    )
    limit = 1.0 if s.figure == "peak_over_bound" else baseline * factor if baseline > 0 else None
    reaches = None
    if trending and limit is not None:
        ahead = max(0.0, (limit - fitted) / slope)
        reaches = float(times[0] + DAY * (t[-1] + ahead))
    fit = ((float(times[r[0]]), intercept + slope * tr[0]), (float(times[-1]), fitted))
    return Trend(
        s.cell, s.thresholds, s.joint, s.figure, n, first, last, float(values[-1]), baseline,
        slope, stderr, trending, limit, reaches, fit,
    )  # fmt: skip


def trends(series: Sequence[Series], days: float, factor: float) -> list[Trend]:
    """Every series' trend, in the order of ``series``."""
    return [judge(s, days, factor) for s in series]


# -- output -------------------------------------------------------------------------------------
FIELDS = (
    "cell",
    "joint",
    "figure",
    "unit",
    "thresholds",
    "logs",
    "first",
    "last",
    "value",
    "baseline",
    "slope_per_day",
    "slope_stderr",
    "trending",
    "limit",
    "reaches_limit",
)


def render(found: Sequence[Trend], fmt: str) -> str:
    """The trends as text: table (for people), json (one array), jsonl (one object a line),
    csv (one row a series)."""
    rows = [t.to_dict() for t in found]
    if fmt == "json":
        return json.dumps(rows, indent=2) + "\n"
    if fmt == "jsonl":
        return "".join(json.dumps(r) + "\n" for r in rows)
    if fmt == "csv":
        out = io.StringIO()
        writer = csv.DictWriter(out, fieldnames=FIELDS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return out.getvalue()
    return _table(found)


def _table(found: Sequence[Trend]) -> str:
    if not found:
        return "no logs in the history\n"
    groups: dict[tuple[str, str], list[Trend]] = {}
    for t in found:
        groups.setdefault((t.cell, t.thresholds), []).append(t)
    lines = []
    for (cell, th), items in groups.items():
        logs = max(t.logs for t in items)
        span = f"{iso_or_none(items[0].first, 0) or '-'} .. {iso_or_none(items[0].last, 0) or '-'}"
        lines.append(f"cell {cell} (thresholds {th[:12]}): {logs} logs, {span}")
        w = max(5, *(len(t.joint) for t in items))
        lines.append(
            f"  {'joint':<{w}} {'figure':<17} {'value':>10} {'baseline':>10} "
            f"{'slope/day':>10} {'trend':<8} reaches limit"
        )
        for t in items:
            slope = "-" if t.slope_per_day is None else f"{t.slope_per_day:+.3g}"
            lines.append(
                f"  {t.joint:<{w}} {t.figure:<17} {_g(t.value):>10} {_g(t.baseline):>10} "
                f"{slope:>10} {'RISING' if t.trending else '-':<8} "
                f"{iso_or_none(t.reaches_limit, 0) or '-'}"
            )
        rising = sorted({t.joint for t in items if t.trending})
        lines.append(f"  trending: {', '.join(rising) if rising else 'none'}")
        lines.append("")
    return "\n".join(lines)


def _g(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"
