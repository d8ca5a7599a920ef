"""Residual figures: the core figure directly, ``tdofdi plot`` through CliRunner."""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import ObserverConfig, compute_residuals
from tdofdi_cli.plot import _envelope, residual_figure

from .conftest import PUMA_JOINTS
from .helpers import png_size, run


@pytest.fixture(scope="module")
def residuals(mismatch_log):
    return compute_residuals(mismatch_log, NominalModel.load(), ObserverConfig())


def test_figure_without_thresholds_has_units_and_joint_names(residuals):
    fig = residual_figure(residuals, title="run.csv")
    axes = np.array(fig.axes).reshape(6, 6)  # r_pos, r_tau, f_tau, s_tau, h_tau, level of e
    assert [ax.get_ylabel() for ax in axes[:, 0]] == list(PUMA_JOINTS)
    assert "µrad" in axes[0, 0].get_title() or "mrad" in axes[0, 0].get_title()
    assert "r_tau [N m]" in axes[0, 1].get_title()
    assert "f_tau [N m]" in axes[0, 2].get_title()
    assert "s_tau [N m]" in axes[0, 3].get_title()
    assert "h_tau [N m]" in axes[0, 4].get_title()
    assert "prediction error" in axes[0, 5].get_title()
    assert "since the log's first sample [s]" in axes[-1, 0].get_xlabel()
    assert "run.csv" in fig.texts[0].get_text() or "run.csv" in fig._suptitle.get_text()


def test_position_unit_follows_the_size(residuals):
    fig = residual_figure(residuals)
    assert "[µrad]" in fig.axes[0].get_title()  # 1 µrad encoders: residuals of a few µrad
    big = residuals.__class__(**{**residuals.__dict__, "values": residuals.values * 1e3})
    assert "[mrad]" in residual_figure(big).axes[0].get_title()


def test_envelope_keeps_the_peaks():
    t = np.arange(200_000) * 1e-3
    y = np.zeros_like(t)
    y[123_457] = 5.0
    y[7] = -3.0
    tt, yy = _envelope(t, y)
    assert len(tt) <= 20_001
    assert yy.max() == 5.0 and yy.min() == -3.0


def test_plot_command_with_thresholds_marks_the_verdict(thresholds, logs, tmp_path):
    out = tmp_path / "sensor.png"
    result = run("plot", logs["sensor"], "--thresholds", thresholds, "-o", str(out))
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""
    w, h = png_size(out)
    assert w > 800 and h > 600 and out.stat().st_size > 30_000


def test_plot_command_without_thresholds_and_errors(logs, tmp_path):
    out = tmp_path / "r.png"
    result = run("plot", logs["validation"], "-o", str(out))
    assert result.exit_code == 0, result.stderr
    png_size(out)
    result = run("plot", str(tmp_path / "missing.csv"), "-o", str(tmp_path / "m.png"))
    assert result.exit_code == 2 and not (tmp_path / "m.png").exists()
    result = run("plot", logs["validation"])
    assert result.exit_code == 2 and "-o" in result.stderr


# -- the level of the prediction error, zoom panels, long logs ------------------------------
def long_residuals(seconds: float = 600.0, onset: float = 300.0, step: float = 5.0):
    """Residuals of a 1 kHz log of ``seconds`` with white noise everywhere and an actuator
    step of ``step`` N m on joint2's prediction error from ``onset`` on (f_tau, r_tau see it
    only at the onset, as on a real plant)."""
    from tdofdi_cli.observer import Residuals

    T = 1e-3
    N = int(round(seconds / T))
    rng = np.random.default_rng(0)
    values = np.column_stack([rng.normal(0, 1e-6, (N, 6)), rng.normal(0, 0.5, (N, 6))])
    prediction = rng.normal(0, 0.5, (N, 6))
    k = int(round(onset / T))
    prediction[k:, 1] += step
    values[k : k + 2, 7] += step / 2  # the two samples in which r_tau sees the step
    return Residuals(
        joints=PUMA_JOINTS,
        time=np.arange(N) * T,
        start_time=0.0,
        sample_time=T,
        values=values,
        grid=np.arange(N),
        prediction=prediction,
    )


def fault_report(joint: str, onset: float) -> dict:
    return {
        "log": "long.mcap",
        "status": "fault",
        "faults": [
            {
                "joint": joint,
                "type": "actuator",
                "mode": "offset",
                "onset_time": onset,
                "onset_offset": onset,
                "size": 5.0,
                "unit": "N m",
                "components": [f"f_tau.{joint}"],
            }
        ],
        "alarms": [],
        "joints": [
            {"joint": j, "status": "fault" if j == joint else "ok", "peak_over_threshold": 1.0}
            for j in PUMA_JOINTS
        ],
    }


@pytest.mark.slow
def test_a_persistent_fault_stays_visible_in_the_level_and_zoom_panels():
    from tdofdi_cli.plot import ZOOM_AFTER, ZOOM_BEFORE, prediction_level

    res = long_residuals()
    level = prediction_level(res, healthy_until=300.0)
    k = 300_000
    after, before = level[k + 100 :, 1], level[20 : k - 100, 1]
    # the level stays at the step for the whole second half of a 600 s log
    assert np.all(np.abs(after - 5.0) < 1.5) and np.all(np.abs(before) < 1.5)
    fig = residual_figure(res, report=fault_report("joint2", 300.0))
    cols = 6  # r_pos, r_tau, f_tau, s_tau, h_tau, level of e
    main, zoom = fig.axes[: 6 * cols], fig.axes[6 * cols :]
    assert len(zoom) == cols  # one zoom row for the fault: every column
    for ax in zoom:
        a, b = ax.get_xlim()
        assert (a, b) == pytest.approx((300.0 - ZOOM_BEFORE, 300.0 + ZOOM_AFTER))
        assert "joint2" in ax.get_title() and "zoom" in ax.get_title()
    assert main[0].get_xlim() == pytest.approx((0.0, 599.999))
    # every curve of the main panels is drawn with at most ~MAX_POINTS points, peaks kept
    lines = [ln for ax in main for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    assert lines and all(len(ln.get_xdata()) <= 20_001 for ln in lines)
    level_line = max(main[cols + cols - 1].get_lines(), key=lambda ln: len(ln.get_xdata()))
    x, y = np.asarray(level_line.get_xdata()), np.asarray(level_line.get_ydata())
    assert np.nanmin(y[x > 300.1]) > 2.0  # joint2's level panel: above the noise after onset


def test_zoom_panels_for_at_most_three_faults():
    res = long_residuals(seconds=4.0, onset=2.0)
    report = fault_report("joint2", 2.0)
    report["faults"] = [{**report["faults"][0], "onset_offset": t} for t in (0.5, 1.5, 2.0, 3.0)]
    fig = residual_figure(res, report=report)
    assert len(fig.axes) == 6 * 6 + 3 * 6  # six columns, three zoom rows
