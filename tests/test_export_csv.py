"""The residual CSV writer against pandas' to_csv of the same frame."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd

from tdofdi_cli import export
from tdofdi_cli.observer import Residuals


def pandas_text(res: Residuals) -> str:
    """The same frame through pandas' general ``to_csv``: the text the writer must match."""
    frame = pd.DataFrame(res.values, columns=res.names)
    frame.insert(0, "time", np.char.mod("%.6f", res.start_time + res.time))
    buf = io.StringIO()
    frame.to_csv(buf, index=False, na_rep="", float_format="%.10g")
    return buf.getvalue()


def residuals(N=2000, start_time=1.7e9, seed=0) -> Residuals:
    rng = np.random.default_rng(seed)
    values = rng.normal(size=(N, 4)) * 10.0 ** rng.integers(-17, 6, (N, 4))
    values[:3] = np.nan  # warm-up
    values[500:510] = np.nan  # a gap
    values[700, 1] = np.nan  # a lone empty field
    values[701] = [0.0, -0.0, np.inf, -np.inf]
    values[702] = [1e-300, -1.5e300, 123456789012.0, 0.1]
    return Residuals(
        joints=("a", "b"),
        time=np.arange(N) * 1e-3 + 1e-9,
        start_time=start_time,
        sample_time=1e-3,
        values=values,
        grid=np.arange(N),
    )


def test_fast_writer_equals_pandas_to_csv(monkeypatch):
    monkeypatch.setattr(export, "_CSV_BLOCK", 333)  # several blocks, a partial last one
    for start in (1.7e9, 0.0, -12.5):
        res = residuals(start_time=start)
        assert export.residuals_csv_text(res) == pandas_text(res)


def test_values_round_trip_to_ten_digits():
    res = residuals()
    back = pd.read_csv(io.StringIO(export.residuals_csv_text(res)))
    np.testing.assert_allclose(back.iloc[:, 1:].to_numpy(), res.values, rtol=5e-10, equal_nan=True)
