"""The settings file: parsing and checks directly, then bare ``tdofdi calibrate`` and
``tdofdi detect LOG`` in a folder that holds a tdofdi.toml."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from tdofdi_cli.cli.main import cli
from tdofdi_cli.errors import BadSettings
from tdofdi_cli.settings import Settings, read_settings_file, resolve_settings

from .test_calibrate_detect_cli import jsonl, logs  # noqa: F401


def run(*args):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def one_line_error(result, *fragments):
    assert result.exit_code == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    for f in fragments:
        assert f in lines[0], lines[0]


# -- the file itself -------------------------------------------------------------------------
def test_every_key_is_read_and_paths_are_relative_to_the_file(tmp_path):
    (tmp_path / "conf").mkdir()
    path = tmp_path / "conf" / "tdofdi.toml"
    path.write_text(
        """
robot = "puma560"
joints = ["joint1", "joint2"]
dynamics = "full"
inertia = "full"
k1 = 0.5
k2 = [0.5, 0.7]
delay_compensation = false
velocity = "logged"
implementation = "reference"
sample_time = 0.002
position_topic = "/js"
torque_topic = "/cmd"
time_source = "log"
torque_pairing = "previous"
thresholds = "th.json"
calibration_logs = ["runs/*.csv", "/abs/x.mcap"]
"""
    )
    s = resolve_settings({}, str(path))
    assert s == Settings(
        robot="puma560",
        joints=("joint1", "joint2"),
        dynamics="full",
        inertia="full",
        k1=(0.5,),
        k2=(0.5, 0.7),
        delay_compensation=False,
        velocity="logged",
        implementation="reference",
        sample_time=0.002,
        position_topic="/js",
        torque_topic="/cmd",
        time_source="log",
        torque_pairing="previous",
        thresholds=str(tmp_path / "conf" / "th.json"),
        calibration_logs=(str(tmp_path / "conf" / "runs/*.csv"), "/abs/x.mcap"),
        config_path=str(path),
    )


def test_command_line_overrides_the_file(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text('robot = "puma560"\nk1 = 0.5\ndynamics = "full"\n')
    s = resolve_settings({"k1": (1.5,), "dynamics": None, "urdf": "arm.urdf"}, str(path))
    assert s.k1 == (1.5,)
    assert s.dynamics == "full"  # not given on the command line: the file's
    assert s.urdf == "arm.urdf" and s.robot is None  # --urdf replaces the file's robot


def test_defaults_without_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve_settings({}, None) == Settings()


def test_the_working_directory_file_is_found(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("tdofdi.toml").write_text('velocity = "logged"\n')
    s = resolve_settings({}, None)
    assert s.velocity == "logged" and s.config_path == "tdofdi.toml"


@pytest.mark.parametrize(
    "text, fragments",
    [
        ("modle = 'x'\n", ["unknown settings key 'modle'", "known keys"]),
        ("k1 = 'fast'\n", ["'k1'", "number"]),
        ("k1 = [1.0, true]\n", ["'k1'"]),
        ("k2 = 2.5\n", ["'k2'", "0 < k < 2"]),
        ("delay_compensation = 1\n", ["'delay_compensation'", "true or false"]),
        ("sample_time = -1\n", ["'sample_time'", "positive"]),
        ("sample_time = true\n", ["'sample_time'"]),
        ("joints = [1, 2]\n", ["'joints'"]),
        ("dynamics = 'fancy'\n", ["'dynamics'", "gravity, full, none"]),
        ("torque_pairing = 'nearest'\n", ["'torque_pairing'"]),
        ("calibration_logs = 3\n", ["'calibration_logs'"]),
        ("robot = 'puma560'\nurdf = 'a.urdf'\n", ["'robot'", "'urdf'"]),
        ("k1 = \n", ["not valid TOML"]),
    ],
)
def test_bad_keys_and_types_name_the_key(tmp_path, text, fragments):
    path = tmp_path / "tdofdi.toml"
    path.write_text(text)
    with pytest.raises(BadSettings) as err:
        read_settings_file(path)
    for f in fragments:
        assert f in str(err.value)


def test_joints_as_a_comma_separated_string(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text('joints = "joint3, joint2"\n')
    assert read_settings_file(path)["joints"] == ("joint3", "joint2")


# -- through the commands --------------------------------------------------------------------
@pytest.fixture
def workdir(tmp_path, monkeypatch, logs):  # noqa: F811
    """A folder with runs/healthy*.csv, the faulty logs and a tdofdi.toml naming them."""
    (tmp_path / "runs").mkdir()
    for i in range(3):
        shutil.copy(logs[f"healthy{i}"], tmp_path / "runs" / f"healthy{i}.csv")
    for name in ("sensor", "validation"):
        shutil.copy(logs[name], tmp_path / f"{name}.csv")
    (tmp_path / "tdofdi.toml").write_text(
        'robot = "puma560"\n'
        'calibration_logs = ["runs/healthy*.csv"]\n'
        'thresholds = "out/thresholds.json"\n'
    )
    (tmp_path / "out").mkdir()
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_bare_calibrate_then_detect_use_the_file(workdir):
    result = run("calibrate")
    assert result.exit_code == 0, result.stderr
    th = json.loads((workdir / "out" / "thresholds.json").read_text())
    assert [Path(x["log"]).resolve() for x in th["leave_one_out"]] == [
        (workdir / "runs" / f"healthy{i}.csv").resolve() for i in range(3)
    ]
    result = run("detect", "sensor.csv")
    assert result.exit_code == 1, result.stderr
    assert jsonl(result.stdout)[0]["faults"][0]["joint"] == "joint5"
    result = run("detect", "validation.csv")
    assert result.exit_code == 0, result.stderr


def test_options_in_the_file_reach_the_observer(workdir):
    assert run("calibrate").exit_code == 0
    # k1 in the file now differs from the thresholds' k1: detect must refuse
    with open("tdofdi.toml", "a") as fh:
        fh.write("k1 = 0.5\n")
    result = run("detect", "validation.csv")
    assert result.exit_code == 2
    assert "k1" in jsonl(result.stdout)[0]["error"]
    # ...and the command line overrides the file back to the calibration's value
    result = run("detect", "--k1", "1.0", "validation.csv")
    assert result.exit_code == 0, result.stdout


def test_config_option_points_elsewhere(workdir, tmp_path_factory, monkeypatch):
    elsewhere = tmp_path_factory.mktemp("elsewhere")
    monkeypatch.chdir(elsewhere)
    result = run("calibrate", "--config", str(workdir / "tdofdi.toml"))
    assert result.exit_code == 0, result.stderr
    assert (workdir / "out" / "thresholds.json").exists()
    result = run("detect", "--config", str(workdir / "tdofdi.toml"), str(workdir / "sensor.csv"))
    assert result.exit_code == 1


def test_unknown_key_or_wrong_type_is_exit_2_naming_the_key(workdir):
    Path("tdofdi.toml").write_text('thresholds = "th.json"\nmargin_of_error = 3\n')
    one_line_error(run("calibrate"), "margin_of_error")
    one_line_error(run("detect", "sensor.csv"), "margin_of_error")
    Path("tdofdi.toml").write_text("thresholds = 3\n")
    one_line_error(run("detect", "sensor.csv"), "'thresholds'", "a path")
    one_line_error(run("detect", "--config", "nope.toml", "sensor.csv"), "nope.toml")
