"""Residual figures in the style of the paper's Figs. 4-6.

One row per joint: the position residual (in µrad or mrad), the torque residual and the
filtered torque residual (N m) against the time since the log's first sample, with the
calibrated lower and upper bounds as dashed lines, samples beyond them red, the onset (and
end) of each detected fault and the onsets of the alarms it caused marked, the verdict in the
title. A last column shows the level of the torque prediction error e (its mean over the
filtered channel's window, less its level before the first fault): the residuals are
differences and return inside their bounds right after an actuator fault's onset, while the
level stays where the fault put it for as long as the fault lasts; a sensor fault shows there
as an impulse. Below, one row of zoom panels per fault (at most :data:`MAX_ZOOMS`):
its joint's curves from :data:`ZOOM_BEFORE` s before its onset to :data:`ZOOM_AFTER` s after,
with its mode and figures, so that the onset reads in a log of any length (the main panels of
a 600 s log draw each curve as its min/max envelope, every peak kept). matplotlib is
imported here only, with the Agg backend (no display needed).
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from tdofdi_cli.observer import Residuals

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# Above this many samples a curve is drawn as its min/max envelope over bins of samples.
MAX_POINTS = 20_000

_FAULT = "#c0392b"
_ALARM = "#e67e22"
_TRACE = "#1f4e79"
_BOUND = "#555555"
# Zoom panels: at most this many faults, this long before and after each onset (s).
MAX_ZOOMS = 3
ZOOM_BEFORE = 0.1
ZOOM_AFTER = 0.3
LEVEL_TITLE = "torque prediction error e, level [N m]"


def _position_unit(res: Residuals, th: Any | None) -> tuple[str, float]:
    """µrad when the bounds (or, without thresholds, the typical residual) are below 1 mrad."""
    n = len(res.joints)
    if th is not None:
        ref = float(np.max(np.abs(np.concatenate([th.lower[:n], th.upper[:n]]))))
    else:
        vals = np.abs(res.position[np.isfinite(res.position)])
        ref = float(np.quantile(vals, 0.99)) if vals.size else 0.0
    return ("µrad", 1e6) if ref < 1e-3 else ("mrad", 1e3)


def _envelope(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """At most about MAX_POINTS points that keep every peak (min and max per bin)."""
    if len(t) <= MAX_POINTS:
        return t, y
    bins = MAX_POINTS // 2
    edges = np.linspace(0, len(t), bins + 1).astype(int)
    tt, yy = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = y[a:b]
        if not np.isfinite(seg).any():
            tt += [t[a]]
            yy += [np.nan]
            continue
        i, j = np.nanargmin(seg), np.nanargmax(seg)
        for k in sorted((i, j)):
            tt.append(t[a + k])
            yy.append(seg[k])
    return np.asarray(tt), np.asarray(yy)


def verdict(report: dict[str, Any] | None) -> str:
    """One line: HEALTHY, or the first fault (type, joint, onset, size)."""
    from tdofdi_cli.report import headline

    if report is None:
        return "residuals only (no thresholds)"
    return headline({**report, "log": ""}).split(": ", 1)[1].replace(" — ", ": ", 1)


def residual_figure(
    res: Residuals,
    thresholds: Any | None = None,
    report: dict[str, Any] | None = None,
    title: str | None = None,
) -> Figure:
    """A matplotlib Figure of ``res`` (see the module docstring)."""
    from matplotlib.figure import Figure

    from tdofdi_cli.export import GROUPS, groups, monitored
    from tdofdi_cli.report import figures

    joints = list(res.joints)
    n = len(joints)
    t = np.asarray(res.time, dtype=float)
    unit, scale = _position_unit(res, thresholds)
    # Without thresholds, still the filtered torque residual: actuator steps show there.
    names, values = monitored(res, thresholds, filtered=True if thresholds is None else None)
    faults = [] if report is None else report.get("faults", [])
    level = prediction_level(res, min((f["onset_offset"] for f in faults), default=None))
    alarms = [] if report is None else report.get("alarms", [])
    status = {}
    if report is not None:
        status = {j["joint"]: j["status"] for j in report.get("joints", [])}

    # (first column in values, or None for the prediction error level; title; scale)
    columns: list[tuple[int | None, str, float]] = []
    for g, prefix in enumerate(groups(names)):
        what, u = GROUPS.get(prefix, (prefix, ""))
        if u == "rad":
            columns.append((g * n, f"{what} {prefix} [{unit}]", scale))
        else:
            columns.append((g * n, f"{what} {prefix} [{u}]", 1.0))
    columns.append((None, LEVEL_TITLE, 1.0))
    zooms = faults[:MAX_ZOOMS]
    C = len(columns)
    fig = Figure(figsize=(4.0 * C, 1.45 * n + 1.3 + 2.0 * len(zooms)), layout="constrained")
    grid = fig.add_gridspec(n + len(zooms), C, height_ratios=[1.0] * n + [1.25] * len(zooms))
    axes = np.empty((n, C), dtype=object)
    for i in range(n):
        for c in range(C):
            axes[i, c] = fig.add_subplot(grid[i, c], sharex=axes[0, 0] if i or c else None)
            if i < n - 1:
                axes[i, c].tick_params(labelbottom=False)

    def trace(col: int | None, i: int, s: float) -> np.ndarray:
        return (level[:, i] if col is None else values[:, col + i]) * s

    def draw(ax: Axes, i: int, col: int | None, s: float, tt: np.ndarray, y: np.ndarray) -> None:
        """One residual (or level) of joint i against tt, with its bounds and crossings."""
        tt_, yy = _envelope(tt, y)
        ax.plot(tt_, yy, color=_TRACE, linewidth=0.8, zorder=2, label="residual")
        if col is None:
            ax.axhline(0.0, color=_BOUND, linewidth=0.6, zorder=1)
        elif thresholds is not None and thresholds.watched(col + i):
            lo, hi = thresholds.lower[col + i] * s, thresholds.upper[col + i] * s
            for b in (lo, hi):
                ax.axhline(b, color=_BOUND, linestyle="--", linewidth=0.9, zorder=3, label="bounds")
            _limits(ax, yy, lo, hi)
            # Samples beyond a bound, drawn on top: a one-sample spike stays visible.
            with np.errstate(invalid="ignore"):
                out = (y > hi) | (y < lo)
            if out.any():
                _crossings(ax, tt[out], y[out], hi - lo)
        ax.grid(True, linewidth=0.3, alpha=0.6)
        ax.tick_params(labelsize=8)

    def onsets(ax: Axes, joint: str) -> None:
        for f in faults:
            mine = f["joint"] == joint
            ax.axvline(
                f["onset_offset"],
                color=_FAULT,
                linewidth=1.0 if mine else 0.6,
                linestyle="--" if mine else ":",
                alpha=0.8 if mine else 0.5,
                zorder=1,
                label="fault onset" if mine else "_",
            )
            if mine and f.get("end_offset") is not None:
                ax.axvline(
                    f["end_offset"],
                    color=_FAULT,
                    linewidth=1.0,
                    linestyle=(0, (1, 1)),
                    zorder=1,
                    label="fault end",
                )
        for a in alarms:
            if a["joint"] == joint:
                ax.axvline(
                    a["onset_offset"],
                    color=_ALARM,
                    linewidth=1.0,
                    linestyle="-.",
                    zorder=1,
                    label="alarm onset",
                )

    for i, joint in enumerate(joints):
        for c, (col, label, s) in enumerate(columns):
            ax = axes[i, c]
            draw(ax, i, col, s, t, trace(col, i, s))
            onsets(ax, joint)
            if i == 0:
                ax.set_title(label, fontsize=10)
            if i == n - 1:
                ax.set_xlabel("time since the log's first sample [s]", fontsize=9)
        st = status.get(joint, "")
        colour = {"fault": _FAULT, "alarm": _ALARM}.get(st, "black")
        axes[i, 0].set_ylabel(
            joint + (f"\n{st}" if st else ""),
            fontsize=10,
            color=colour,
            fontweight="bold" if st in ("fault", "alarm") else "normal",
        )
        if st == "fault":
            for ax in axes[i]:
                ax.set_facecolor("#fdf0ee")
    for f in faults:
        row = joints.index(f["joint"]) if f["joint"] in joints else None
        if row is None:
            continue
        # in the column of the first component that crossed
        prefixes = groups(names)
        first = (f.get("components") or ["r_pos" if f["unit"] == "rad" else "r_tau"])[0]
        prefix = first.split(".", 1)[0]
        c = prefixes.index(prefix) if prefix in prefixes else 0
        axes[row, c].annotate(
            f"{f['type']} fault onset\n{f['onset_offset']:.3f} s",
            xy=(f["onset_offset"], 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(6, -4),
            textcoords="offset points",
            ha="left",
            va="top",
            fontsize=8,
            color=_FAULT,
            zorder=5,
            bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "none", "pad": 1.0},
        )
    if len(t):
        axes[0, 0].set_xlim(t[0], t[-1])
    # Zoom panels: the faulty joint's residuals and level around each onset.
    for z, f in enumerate(zooms):
        if f["joint"] not in joints:
            continue
        i = joints.index(f["joint"])
        a, b = zoom_window(t, f)
        rows = slice(int(np.searchsorted(t, a)), int(np.searchsorted(t, b, side="right")))
        for c, (col, label, s) in enumerate(columns):
            ax = fig.add_subplot(grid[n + z, c])
            draw(ax, i, col, s, t[rows], trace(col, i, s)[rows])
            onsets(ax, f["joint"])
            ax.set_xlim(a, b)
            ax.set_facecolor("#fbfbfb")
            ax.set_title(
                f"{f['joint']}, {label.split(' [')[0].rsplit(' ', 1)[-1]}: zoom {a:.3f}-{b:.3f} s",
                fontsize=9,
            )
            if c == 0:
                ax.set_ylabel(f"zoom\n{f['joint']}", fontsize=10, color=_FAULT, fontweight="bold")
                ax.text(
                    0.01,
                    0.97,
                    f"{f['type']} fault ({f.get('mode', '?')}): {figures(f)}",
                    transform=ax.transAxes,
                    ha="left",
                    va="top",
                    fontsize=8,
                    color=_FAULT,
                    zorder=5,
                    bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "none", "pad": 1.0},
                )
            ax.set_xlabel("time since the log's first sample [s]", fontsize=8)
    head = title if title is not None else (report or {}).get("log", "residuals")
    colour = {"fault": _FAULT, "healthy": "#1e7b34"}.get(str((report or {}).get("status")), "black")
    fig.suptitle(f"{head} — {verdict(report)}", fontsize=12, fontweight="bold", color=colour)
    legend: dict[str, Any] = {}
    for ax in fig.axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(label, handle)
    if len(legend) > 1:
        fig.legend(
            legend.values(),
            legend.keys(),
            loc="outside lower center",
            ncol=len(legend),
            fontsize=8,
            frameon=False,
        )
    return fig


def prediction_level(res: Residuals, healthy_until: float | None = None) -> np.ndarray:
    """The level of the torque prediction error e (N m, (N, n)): its mean over the filtered
    channel's window (m samples) less its median before ``healthy_until`` (s after the first
    sample: the first fault's onset; None: over the whole log), so that a persistent actuator
    fault shows as a level that stays away from zero, a sensor fault as an impulse."""
    from tdofdi_cli.channels import filter_length, prediction_error

    e = prediction_error(res)
    m = filter_length(res.sample_time)
    out = np.full(e.shape, np.nan)
    ok = np.isfinite(e).all(axis=1)
    idx = np.flatnonzero(ok)
    if idx.size < m:
        return out
    S = np.cumsum(np.vstack([np.zeros((1, e.shape[1])), e[idx]]), axis=0)
    mean = (S[m:] - S[:-m]) / m
    span = res.grid[idx[m - 1 :]] - res.grid[idx[: len(idx) - m + 1]]
    mean[span > 1.5 * m] = np.nan  # windows across a gap
    out[idx[m - 1 :]] = mean
    ref = out
    if healthy_until is not None:
        before = out[res.time < healthy_until]
        if np.isfinite(before).all(axis=1).sum() >= m:
            ref = before
    return out - np.nan_to_num(np.nanmedian(ref, axis=0))


def zoom_window(t: np.ndarray, fault: dict[str, Any]) -> tuple[float, float]:
    """Seconds shown around a fault's onset: ZOOM_BEFORE before to ZOOM_AFTER after (at
    least 20 samples either side), within the log."""
    T = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    t0 = float(fault["onset_offset"])
    a = max(float(t[0]), t0 - max(ZOOM_BEFORE, 20 * T))
    b = min(float(t[-1]), t0 + max(ZOOM_AFTER, 20 * T))
    return a, b


def _crossings(ax: Axes, t: np.ndarray, y: np.ndarray, width: float) -> None:
    """Dots on the samples beyond a bound; triangles at the edge for those cut off by the
    axis limits, with the peak written next to the largest."""
    lo_v, hi_v = ax.get_ylim()
    inside = (y >= lo_v) & (y <= hi_v)
    size = 14 if inside.sum() < 50 else 5  # long crossings: a red line, not a sausage
    ax.scatter(t[inside], y[inside], s=size, color=_FAULT, zorder=4, label="beyond a bound")
    for mask, edge, marker in ((y > hi_v, hi_v, "^"), (y < lo_v, lo_v, "v")):
        if mask.any():
            ax.scatter(
                t[mask],
                np.full(mask.sum(), edge),
                s=30,
                marker=marker,
                color=_FAULT,
                zorder=4,
                clip_on=False,
                label="off the scale",
            )
    if not inside.all():
        k = int(np.argmax(np.abs(y)))
        ax.annotate(
            f"peak {y[k]:+.3g}",
            xy=(t[k], hi_v if y[k] > 0 else lo_v),
            xytext=(-4, -10 if y[k] > 0 else 10),
            textcoords="offset points",
            ha="right",
            va="center",
            fontsize=8,
            color=_FAULT,
        )


def _limits(ax: Axes, y: np.ndarray, lo: float, hi: float) -> None:
    """Keep the bounds readable: the axis shows them with some room, and the whole trace
    unless it dwarfs them, in which case the trace is cut at 12 bound widths (its peaks are
    in the report)."""
    finite = y[np.isfinite(y)]
    top = max(hi, float(finite.max())) if finite.size else hi
    bottom = min(lo, float(finite.min())) if finite.size else lo
    width = hi - lo
    top = min(top, hi + 6 * width)
    bottom = max(bottom, lo - 6 * width)
    pad = 0.08 * (top - bottom)
    ax.set_ylim(bottom - pad, top + pad)


def save_residual_plot(
    out: str | Path | IO[bytes],
    res: Residuals,
    thresholds: Any | None = None,
    report: dict[str, Any] | None = None,
    title: str | None = None,
    dpi: int = 110,
) -> None:
    """Write the figure as PNG to a path or a binary file object."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = residual_figure(res, thresholds, report, title)
    FigureCanvasAgg(fig)
    fig.savefig(out, format="png", dpi=dpi)
