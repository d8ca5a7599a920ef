"""The figure of ``tdofdi trend --plot``: one panel per joint, every trended figure against the
date as a fraction of its limit, with the fitted line of the recent window.

Figures of different units share a panel by being divided by their limits (the dashed line at
1 is where a figure reaches its limit; the baseline of a figure whose limit is its baseline
times the factor is at 1 / factor, the grey line); a trending figure is drawn thick, with its
fitted line. matplotlib is imported here only (Agg backend).
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from typing import IO

from tdofdi_cli.history import Series
from tdofdi_cli.trend import Trend


def _date(t: float) -> _dt.datetime:
    return _dt.datetime.fromtimestamp(t, tz=_dt.timezone.utc)


def save_trend_plot(
    out: IO[bytes], found: Sequence[Trend], series: Sequence[Series], factor: float
) -> None:
    """Write the PNG of the trends ``found`` of ``series`` (in the same order)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels: dict[tuple[str, str, str], list[tuple[Trend, Series]]] = {}
    for t, s in zip(found, series):
        panels.setdefault((t.cell, t.thresholds, t.joint), []).append((t, s))
    rows = max(1, len(panels))
    fig = Figure(figsize=(9.0, 2.2 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, 1, squeeze=False, sharex=True)[:, 0]
    if not panels:
        axes[0].text(0.5, 0.5, "no logs in the history", ha="center", va="center")
    for ax, ((cell, _, joint), items) in zip(axes, panels.items()):
        for t, s in items:
            if not s.points or not t.limit:
                continue
            x = [_date(p.time) for p in s.points]
            y = [p.value / t.limit for p in s.points]
            (line,) = ax.plot(
                x, y, ".-", lw=2.2 if t.trending else 0.8, ms=3, label=t.figure, alpha=0.9
            )
            if t.fit is not None and t.trending:
                (a, ya), (b, yb) = t.fit
                ax.plot(
                    [_date(a), _date(b)],
                    [ya / t.limit, yb / t.limit],
                    "--",
                    color=line.get_color(),
                    lw=1.5,
                )
        ax.axhline(1.0 / factor, color="#888888", lw=0.8)
        ax.axhline(1.0, color="#c0392b", lw=1.0, ls="--", label="limit")
        rising = [t.figure for t, _ in items if t.trending]
        ax.set_title(
            f"{cell} {joint}: " + (("RISING " + ", ".join(rising)) if rising else "no trend"),
            fontsize=9,
            loc="left",
            color="#c0392b" if rising else "black",
        )
        ax.set_ylabel("/ limit")
        ax.legend(fontsize=7, loc="upper left", ncol=3)
    fig.suptitle("tdofdi trend: figures over their limits", fontsize=10)
    FigureCanvasAgg(fig)
    fig.savefig(out, format="png", dpi=100)
