"""CSV logs in the INTERFACE convention: ``time``, ``pos.<joint>``, ``tau.<joint>``, ``vel.<joint>``."""

from __future__ import annotations

import io
import sys

import numpy as np

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs.timebase import fit_grid
from tdofdi_cli.logs.types import JointLog

# Increments further than this from the fitted grid (fraction of T) mean the log is not
# uniformly sampled.
_MAX_JITTER = 0.25


def read_frame(path: str):
    """Read a CSV file (``-``: stdin) into a pandas DataFrame; a BadLog if it is not CSV."""
    import pandas as pd

    source = io.BytesIO(sys.stdin.buffer.read()) if path == "-" else path
    try:
        return pd.read_csv(source, float_precision="round_trip", skipinitialspace=True)
    except FileNotFoundError as err:
        raise BadLog(f"{path}: no such file") from err
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise BadLog(f"{path}: not a readable CSV log ({first})") from err


def numeric_columns(frame, columns: list[str], path: str) -> np.ndarray:
    """The named columns as a float64 array; names the first missing column or bad cell."""
    import pandas as pd

    missing = [c for c in columns if c not in frame.columns]
    if missing:
        have = ", ".join(map(str, frame.columns[:12])) + (", ..." if frame.shape[1] > 12 else "")
        raise BadLog(f"{path}: no column {missing[0]!r} (columns: {have})")
    out = np.empty((len(frame), len(columns)))
    for i, c in enumerate(columns):
        col = frame[c]
        if not pd.api.types.is_numeric_dtype(col):
            conv = pd.to_numeric(col, errors="coerce")
            bad = conv.isna() & col.notna() & (col.astype(str).str.strip() != "")
            if bad.any():
                row = int(np.flatnonzero(bad.to_numpy())[0])
                raise BadLog(
                    f"{path}: row {row + 2}, column {c!r}: {str(col.iloc[row])!r} is not a number"
                )
            col = conv
        out[:, i] = col.to_numpy(dtype=float)
    return out


def read_csv_log(
    path: str,
    joints: tuple[str, ...],
    sample_time: float | None = None,
    want_velocity: bool = False,
) -> JointLog:
    """Read a CSV log of the INTERFACE convention for the given joints (model order)."""
    frame = read_frame(path)
    pos = numeric_columns(frame, [f"pos.{j}" for j in joints], path)
    tau = numeric_columns(frame, [f"tau.{j}" for j in joints], path)
    vel = numeric_columns(frame, [f"vel.{j}" for j in joints], path) if want_velocity else None
    warnings: list[str] = []
    if "time" in frame.columns:
        t = numeric_columns(frame, ["time"], path)[:, 0]
    elif sample_time is not None:
        t = np.arange(len(frame)) * sample_time
        warnings.append(f"no time column: samples taken as {sample_time:g} s apart")
    else:
        raise BadLog(f"{path}: no column 'time' (give --sample-time to read a log without one)")

    keep = np.isfinite(t) & np.isfinite(pos).all(1) & np.isfinite(tau).all(1)
    if vel is not None:
        keep &= np.isfinite(vel).all(1)
    dropped = int((~keep).sum())
    if dropped:
        warnings.append(f"{dropped} rows with empty or NaN fields dropped (treated as gaps)")
        t, pos, tau = t[keep], pos[keep], tau[keep]
        vel = vel[keep] if vel is not None else None
    if len(t) < 4:
        raise BadLog(f"{path}: {len(t)} usable samples; the observer needs at least 4")
    if np.any(np.diff(t) <= 0):
        bad = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise BadLog(
            f"{path}: time does not increase at row {bad + 3} ({t[bad + 1]!r} after {t[bad]!r})"
        )
    t0 = float(t[0])
    t_rel = t - t0
    tb = fit_grid(t_rel, sample_time)
    T = tb.sample_time
    steps = np.diff(tb.grid)
    worst = float(np.max(np.abs(tb.jitter))) if len(t) else 0.0
    if worst > _MAX_JITTER * T or np.any(steps < 1):
        d = np.diff(t_rel)
        raise BadLog(
            f"{path}: sampling is far from uniform: steps from {d.min() * 1e3:.3g} ms to "
            f"{d.max() * 1e3:.3g} ms around {T * 1e3:.4g} ms, timestamps up to "
            f"{worst / T:.2f} periods off the grid"
        )
    skipped = int(np.sum(steps - 1))
    if skipped:
        warnings.append(
            f"{skipped} samples missing in {int(np.sum(steps > 1))} gaps; the observer restarts "
            "after each"
        )
    return JointLog(
        path=path,
        format="csv",
        joints=tuple(joints),
        time=tb.grid * T,
        start_time=t0,
        position=pos,
        torque=tau,
        sample_time=T,
        grid=tb.grid,
        velocity=vel,
        warnings=warnings,
        defects={"dropped_rows": dropped, "missing_samples": skipped},
    )
