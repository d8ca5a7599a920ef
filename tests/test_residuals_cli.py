"""``tdofdi residuals`` through click's CliRunner: output layout and bad input."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

from tdofdi_cli.model import NominalModel
from tdofdi_cli.momentum import MomentumConfig
from tdofdi_cli.momentum import compute_residuals as momentum_residuals

from .conftest import PUMA_JOINTS, assert_one_line_error, write_csv
from .helpers import run


@pytest.fixture
def log_csv(tmp_path, mismatch_log):
    return write_csv(tmp_path / "log.csv", mismatch_log)


def test_residual_csv_layout_and_values(log_csv, mismatch_log, tmp_path):
    out = tmp_path / "r.csv"
    result = run("residuals", str(log_csv), "-o", str(out))
    assert result.exit_code == 0, result.stderr
    frame = pd.read_csv(out)
    names = [f"r_pos.{j}" for j in PUMA_JOINTS] + [f"r_tau.{j}" for j in PUMA_JOINTS]
    assert list(frame.columns) == ["time", *names]
    assert len(frame) == mismatch_log.samples
    # warm-up rows have empty fields
    assert frame.iloc[:3, 1:].isna().all().all() and frame.iloc[3:, 1:].notna().all().all()
    expect = momentum_residuals(mismatch_log, NominalModel.load(), MomentumConfig())
    np.testing.assert_allclose(
        frame[names].to_numpy()[3:], expect.values[3:], rtol=1e-8, atol=1e-15
    )
    np.testing.assert_allclose(frame["time"], mismatch_log.time, atol=1e-6)


def test_stdin_and_stdout(log_csv):
    result = run("residuals", "-", input=log_csv.read_text())
    assert result.exit_code == 0, result.stderr
    frame = pd.read_csv(io.StringIO(result.stdout))
    assert frame.shape == (1000, 13)


def test_options_change_the_result(log_csv):
    td = ("--observer", "td")
    base = pd.read_csv(io.StringIO(run("residuals", str(log_csv), *td).stdout))
    nodelay = pd.read_csv(
        io.StringIO(run("residuals", str(log_csv), *td, "--no-delay-compensation").stdout)
    )
    full = pd.read_csv(
        io.StringIO(
            run("residuals", str(log_csv), *td, "--dynamics", "full", "--inertia", "full").stdout
        )
    )
    assert not np.allclose(base.iloc[4:, 7:], nodelay.iloc[4:, 7:])
    assert not np.allclose(base.iloc[4:, 7:], full.iloc[4:, 7:])
    # Reduced model: only two joints, in the given order.
    two = run("residuals", str(log_csv), "--joints", "joint3,joint2")
    assert list(pd.read_csv(io.StringIO(two.stdout)).columns) == [
        "time",
        "r_pos.joint3",
        "r_pos.joint2",
        "r_tau.joint3",
        "r_tau.joint2",
    ]


def test_reference_implementation_and_gains(log_csv):
    ref = run(
        "residuals", str(log_csv), "--observer", "td", "--implementation", "reference",
        "--k1", "0.5", "--k2", "1.5",
    )  # fmt: skip
    batch = run("residuals", str(log_csv), "--observer", "td")
    a = pd.read_csv(io.StringIO(ref.stdout)).to_numpy()[3:, 1:]
    b = pd.read_csv(io.StringIO(batch.stdout)).to_numpy()[3:, 1:]
    np.testing.assert_allclose(a, b, atol=1e-2)


def test_missing_column_is_named(tmp_path, mismatch_log):
    path = write_csv(tmp_path / "log.csv", mismatch_log)
    frame = pd.read_csv(path).drop(columns=["tau.joint4"])
    frame.to_csv(path, index=False)
    assert_one_line_error(run("residuals", str(path)), "tau.joint4")


def test_non_numeric_cell_names_row_and_column(tmp_path, mismatch_log):
    path = write_csv(tmp_path / "log.csv", mismatch_log)
    frame = pd.read_csv(path)
    frame["pos.joint2"] = frame["pos.joint2"].astype(object)
    frame.loc[41, "pos.joint2"] = "oops"
    frame.to_csv(path, index=False)
    # data row 41 is line 43 of the file (line 1 is the header)
    assert_one_line_error(run("residuals", str(path)), "row 43", "pos.joint2", "oops")


def test_unknown_joint_lists_the_models_joints(log_csv):
    assert_one_line_error(
        run("residuals", str(log_csv), "--joints", "joint1,elbow"),
        "elbow",
        "joint1, joint2, joint3, joint4, joint5, joint6",
    )


def test_bad_gain_and_missing_file(log_csv, tmp_path):
    assert_one_line_error(run("residuals", str(log_csv), "--k1", "2.5"), "0 < k < 2")
    assert_one_line_error(run("residuals", str(tmp_path / "nope.csv")), "nope.csv")
    assert_one_line_error(
        run("residuals", str(log_csv), "--urdf", str(tmp_path / "x.urdf")), "x.urdf"
    )


def test_output_not_left_half_written(log_csv, tmp_path):
    out = tmp_path / "r.csv"
    out.write_text("precious")
    result = run("residuals", str(log_csv), "--joints", "bogus", "-o", str(out))
    assert result.exit_code == 2
    assert out.read_text() == "precious"


def test_version_and_help():
    assert run("--version").stdout.startswith("tdofdi, version")
    assert "residuals" in run("--help").stdout
