"""Residual export: the residual CSV of INTERFACE.md."""

from __future__ import annotations

import io
from typing import IO

import numpy as np

from tdofdi_cli.observer import Residuals


def residuals_csv_text(res: Residuals) -> str:
    """``time`` (log time, s), ``r_pos.<joint>`` (rad), ``r_tau.<joint>`` (N m); empty fields
    where a sample has no residual."""
    import pandas as pd

    frame = pd.DataFrame(res.values, columns=res.names)
    # Epoch times (1.7e9 s) need their own format: 10 significant digits would drop the fraction.
    frame.insert(0, "time", np.char.mod("%.6f", res.start_time + res.time))
    buf = io.StringIO()
    frame.to_csv(buf, index=False, na_rep="", float_format="%.10g")
    return buf.getvalue()


def write_residuals_csv(res: Residuals, out: IO[str]) -> None:
    out.write(residuals_csv_text(res))


def residual_rows(res: Residuals) -> np.ndarray:
    """Indices of samples that have a residual."""
    return np.flatnonzero(res.valid)
