"""The settings file: parsing and checks directly, then bare ``tdofdi calibrate`` and
``tdofdi detect LOG`` in a folder that holds a tdofdi.toml."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tdofdi_cli.errors import BadSettings
from tdofdi_cli.settings import Settings, find_config, read_settings_file, resolve_settings

from .helpers import jsonl, run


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
    assert s.velocity == "logged" and Path(s.config_path) == tmp_path / "tdofdi.toml"


def test_the_nearest_parent_file_is_found(tmp_path, monkeypatch):
    # as git and ruff: this folder, else the nearest parent with one, up to the root
    (tmp_path / "cell" / "day" / "logs").mkdir(parents=True)
    (tmp_path / "tdofdi.toml").write_text('velocity = "logged"\n')
    monkeypatch.chdir(tmp_path / "cell" / "day" / "logs")
    assert find_config() == tmp_path / "tdofdi.toml"
    assert resolve_settings({}, None).velocity == "logged"
    (tmp_path / "cell" / "tdofdi.toml").write_text('dynamics = "full"\n')
    s = resolve_settings({}, None)
    assert Path(s.config_path) == tmp_path / "cell" / "tdofdi.toml"
    assert s.dynamics == "full" and s.velocity == "difference"  # the nearest only, not merged
    assert find_config(tmp_path / "elsewhere") == tmp_path / "tdofdi.toml"
    assert find_config("/") is None or find_config("/") == Path("/tdofdi.toml")


# One valid value per settings key; the test below fails when a setting is added to the
# table without being settable in the file.
SAMPLES = {
    "robot": "ur5e",
    "urdf": None,
    "joints": ["shoulder_pan_joint", "elbow_joint"],
    "dynamics": "full",
    "inertia": "full",
    "k1": 0.5,
    "k2": [0.5, 0.7],
    "delay_compensation": False,
    "velocity": "logged",
    "implementation": "reference",
    "block_size": 16384,
    "sample_time": 0.002,
    "position_topic": "/js",
    "torque_topic": "/cmd",
    "time_source": "log",
    "torque_pairing": "previous",
    "columns": "time=t,pos=q{n},tau=u{n}",
    "time_unit": "ms",
    "method": "quantile",
    "margin": 0.3,
    "quantile": 0.99,
    "encoder_resolution": 2e-6,
    "friction": "urdf",
    "scheduler": "tcp://10.0.0.5:8786",
    "observer": "momentum",
    "momentum_gain": [40.0, 30.0],
    "thresholds": "th.json",
    "calibration_logs": ["runs/*.csv"],
    "history": "fleet.db",
    "cell": "cell-7",
    "trend_days": 21.0,
    "trend_limit": 2.0,
}


def test_every_setting_of_the_table_is_settable_in_the_file(tmp_path):
    from tdofdi_cli.settings import specs

    assert set(SAMPLES) == set(specs())
    lines = []
    for key, value in SAMPLES.items():
        if value is None:
            continue
        if isinstance(value, bool):
            lines.append(f"{key} = {'true' if value else 'false'}")
        else:
            lines.append(f"{key} = {json.dumps(value)}")
    path = tmp_path / "tdofdi.toml"
    path.write_text("\n".join(lines) + "\n")
    s = resolve_settings({}, str(path))
    assert s.margin == 0.3 and s.method == "quantile" and s.quantile == 0.99
    assert s.encoder_resolution == 2e-6 and s.columns == SAMPLES["columns"]
    assert s.robot == "ur5e" and s.k2 == (0.5, 0.7) and s.delay_compensation is False
    assert s.scheduler == "tcp://10.0.0.5:8786"
    assert s.observer == "momentum" and s.momentum_gain == (40.0, 30.0)
    assert s.block_size == 16384
    assert s.history == str(tmp_path / "fleet.db") and s.cell == "cell-7"
    assert s.trend_days == 21.0 and s.trend_limit == 2.0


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
        ("observer = 'kalman'\n", ["'observer'", "momentum, td"]),
        ("momentum_gain = 0\n", ["'momentum_gain'", "> 0"]),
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
def workdir(tmp_path, monkeypatch, logs):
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
    # the gain in the file now differs from the thresholds' gain: detect must refuse
    with open("tdofdi.toml", "a") as fh:
        fh.write("momentum_gain = 30\n")
    result = run("detect", "validation.csv")
    assert result.exit_code == 2
    assert "momentum_gain" in jsonl(result.stdout)[0]["error"]
    # ...and the command line overrides the file back to the calibration's value
    result = run("detect", "--momentum-gain", "15", "validation.csv")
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


def test_minus_v_says_which_file_is_used(workdir, monkeypatch):
    (workdir / "deeper").mkdir()
    monkeypatch.chdir(workdir / "deeper")
    result = run("-v", "inspect", "../sensor.csv")
    assert result.exit_code == 0, result.stderr
    assert f"settings from {workdir / 'tdofdi.toml'}" in result.stderr
    assert "settings from" not in run("inspect", "../sensor.csv").stderr  # quiet without -v


# -- a command's own options in its table ------------------------------------------------------
def test_command_tables_set_the_commands_own_options(workdir):
    assert run("calibrate").exit_code == 0
    with open("tdofdi.toml", "a") as fh:
        fh.write('\n[detect]\nformat = "csv"\n\n[simulate]\nduration = 0.3\nsettle = 0.05\n')
    result = run("detect", "sensor.csv")
    assert result.exit_code == 1 and result.stdout.startswith("log,status,")  # csv, not jsonl
    result = run("detect", "--format", "jsonl", "sensor.csv")  # the command line wins
    assert jsonl(result.stdout)[0]["status"] == "fault"
    assert run("simulate", "-o", "short.csv").exit_code == 0
    assert len(Path("short.csv").read_text().splitlines()) == 1 + 300


@pytest.mark.parametrize(
    "table, fragments",
    [
        ("[detct]\nformat = 'csv'\n", ["unknown table [detct]", "detect"]),
        ("[detect]\nformatt = 'csv'\n", ["'formatt' in [detect]", "keys: format"]),
        ("[detect]\nformat = 'xml'\n", ["'format' in [detect]", "xml"]),
        ("[detect]\njobs = 'many'\n", ["'jobs' in [detect]"]),
        ("[detect]\nplot = 3\n", ["'plot' in [detect]", "must be a string"]),
        ("[detect]\nforce = true\n", ["'force' in [detect]", "command line only"]),
        ("[detect]\nk1 = 0.5\n", ["'k1' in [detect]", "top of the file"]),
    ],
)
def test_bad_command_tables_are_one_error_line(workdir, table, fragments):
    with open("tdofdi.toml", "a") as fh:
        fh.write("\n" + table)
    one_line_error(run("detect", "sensor.csv"), *fragments)


def test_which_thresholds_file_each_command_uses(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from tdofdi_cli.cli.common import THRESHOLDS_FILE, thresholds_file

    monkeypatch.chdir(tmp_path)
    none, named = SimpleNamespace(thresholds=None), SimpleNamespace(thresholds="cell.json")
    for use in ("write", "need"):  # calibrate, detect
        assert thresholds_file("mine.json", named, use) == "mine.json"
        assert thresholds_file(None, named, use) == "cell.json"
        assert thresholds_file(None, none, use) == THRESHOLDS_FILE
    # plot: the settings file's when it exists, else residuals only
    assert thresholds_file(None, named, "bounds") is None
    (tmp_path / "cell.json").write_text("{}")
    assert thresholds_file(None, named, "bounds") == "cell.json"
    assert thresholds_file(None, none, "bounds") is None
    # residuals: only the one given
    assert thresholds_file(None, named, "given") is None
    assert thresholds_file("mine.json", named, "given") == "mine.json"
