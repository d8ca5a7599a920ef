"""``tdofdi simulate`` through click's CliRunner."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tdofdi_cli.logs import read_log
from tdofdi_cli.simulate import SimConfig, simulate

from .conftest import assert_one_line_error
from .helpers import run

PUMA = tuple(f"joint{i}" for i in range(1, 7))


def test_writes_log_and_truth(tmp_path):
    out, truth = tmp_path / "run.csv", tmp_path / "truth.json"
    result = run(
        "simulate", "-o", str(out), "--duration", "0.5", "--seed", "3",
        "--fault", "sensor:joint5:drift=0.1@0.2", "--fault", "actuator:2:offset=5@0.3004",
        "--truth", str(truth),
    )  # fmt: skip
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""  # stdout carries data only; the note goes to stderr
    log = read_log(str(out), PUMA)
    assert log.samples == 500 and log.start_time == 0.0
    # the same run through the Python API
    expect = simulate(
        SimConfig(
            duration=0.5,
            seed=3,
            faults=("sensor:joint5:drift=0.1@0.2", "actuator:2:offset=5@0.3004"),
        )
    )
    np.testing.assert_array_equal(log.position, expect.q_measured)
    np.testing.assert_array_equal(log.torque, expect.torque_command)
    faults = json.loads(truth.read_text())["faults"]
    assert [(f["joint"], f["type"]) for f in faults] == [
        ("joint5", "sensor"),
        ("joint2", "actuator"),
    ]
    assert faults[0]["onset_offset"] == pytest.approx(0.2)
    assert faults[1]["onset_offset"] == pytest.approx(0.301)
    assert faults[1]["mode"] == "offset" and faults[1]["value"] == 5.0


@pytest.mark.parametrize(
    "args, name",
    [((), "run.mcap"), ((), "run.bag"), (("--format", "rosbag2-sqlite3"), "run_bag")],
)
def test_bag_formats_use_an_epoch_start(tmp_path, args, name):
    out = tmp_path / name
    result = run("simulate", "-o", str(out), "--duration", "0.2", "--ideal", *args)
    assert result.exit_code == 0, result.stderr
    log = read_log(str(out), PUMA)
    assert log.samples == 200
    assert log.start_time == pytest.approx(1.7e9)


def test_options_reach_the_simulator(tmp_path):
    out = tmp_path / "run.csv"
    result = run(
        "simulate", "-o", str(out), "--joints", "joint2,joint3", "--q0", "-1.5,0.5",
        "--dq", "0.3,-0.2", "--duration", "0.4", "--hold", "0.1", "--sample-time", "0.002",
        "--log-velocity", "--ideal", "--payload-mass", "2", "--settle", "0",
    )  # fmt: skip
    assert result.exit_code == 0, result.stderr
    log = read_log(str(out), ("joint2", "joint3"), want_velocity=True)
    assert log.samples == 250 and log.sample_time == pytest.approx(0.002)
    np.testing.assert_allclose(log.position[0], [-1.5, 0.5])
    # at the goal, up to the PD's steady-state error under the 2 kg payload
    np.testing.assert_allclose(log.position[-1], [-1.2, 0.3], atol=0.03)
    assert log.velocity is not None
    expect = simulate(
        SimConfig.ideal(
            joints=("joint2", "joint3"),
            q0=(-1.5, 0.5),
            dq=(0.3, -0.2),
            duration=0.4,
            hold=0.1,
            sample_time=0.002,
            log_velocity=True,
            payload_mass=2.0,
            settle=0.0,
        )
    )
    np.testing.assert_array_equal(log.position, expect.q_measured)


@pytest.mark.parametrize(
    "spec, fragment",
    [
        ("sensor:5:bias=0.1", "no @START"),
        ("sensor:5:wobble=1@2", "not one of bias, drift, freeze"),
        ("actuator:joint9:null@0.1", "no joint 'joint9'"),
        ("actuator:8:null@0.1", "out of range"),
        ("actuator:1:null@5", "after the log ends"),
    ],
)
def test_bad_fault_is_a_one_line_usage_error(tmp_path, spec, fragment):
    out = tmp_path / "run.csv"
    result = run("simulate", "-o", str(out), "--duration", "0.2", "--fault", spec)
    assert_one_line_error(result, fragment)
    assert not out.exists()


def test_existing_output_is_not_overwritten(tmp_path):
    out = tmp_path / "run.mcap"
    out.write_bytes(b"precious")
    result = run("simulate", "-o", str(out), "--duration", "0.1")
    assert_one_line_error(result, "exists", "--force")
    assert out.read_bytes() == b"precious"
    truth = tmp_path / "t.json"
    truth.write_text("{}")
    result = run(
        "simulate", "-o", str(tmp_path / "new.csv"), "--duration", "0.1", "--truth", str(truth)
    )
    assert_one_line_error(result, "t.json exists")
    assert not (tmp_path / "new.csv").exists()
    result = run("simulate", "-o", str(out), "--duration", "0.1", "--force")
    assert result.exit_code == 0, result.stderr
    assert out.read_bytes().startswith(b"\x89MCAP")


def test_unknown_format_and_bad_numbers(tmp_path):
    assert_one_line_error(
        run("simulate", "-o", str(tmp_path / "out"), "--duration", "0.1"), "--format"
    )
    assert_one_line_error(
        run("simulate", "-o", str(tmp_path / "a.csv"), "--q0", "1,x"), "not a comma-separated list"
    )
    assert_one_line_error(
        run("simulate", "-o", str(tmp_path / "a.csv"), "--sample-time", "0"), "positive"
    )
    assert_one_line_error(
        run("simulate", "-o", str(tmp_path / "a.csv"), "--q0", "1,2"), "q0 has 2 values"
    )


def test_quiet_and_no_progress_in_a_pipe(tmp_path):
    result = run("-q", "simulate", "-o", str(tmp_path / "a.csv"), "--duration", "0.2")
    assert result.exit_code == 0 and result.stderr == ""
    result = run("simulate", "-o", str(tmp_path / "b.csv"), "--duration", "0.2")
    assert "simulating" not in result.stderr  # no bar when stderr is not a terminal
    assert "wrote" in result.stderr


def test_progress_bar_on_a_terminal(tmp_path, monkeypatch):
    from tdofdi_cli.cli import simulate_cmd

    monkeypatch.setattr(simulate_cmd, "show_progress", lambda: True)
    result = run("simulate", "-o", str(tmp_path / "a.csv"), "--duration", "0.3")
    assert result.exit_code == 0
    assert "simulating" in result.stderr


def test_help_documents_the_fault_spec():
    result = run("simulate", "--help")
    assert result.exit_code == 0
    assert "KIND:JOINT:MODE[=VALUE]@START[-END]" in result.stdout
