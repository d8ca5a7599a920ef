"""``--observer momentum`` end to end through click's CliRunner, with the commands' defaults
otherwise: calibrate records the method and its gain, detect finds and isolates faults with
the same report, plots and residual files work, and methods are never mixed.

Logs: ``conftest.closed_loop_log`` (1 s at 1 kHz, payload and viscous friction the nominal
model does not know), written as CSV: three fault-free runs, one more fault-free run on
another trajectory, one with a 0.2 mrad sensor bias on joint5 and one with a 20 N m
actuator offset on joint3, both from sample 600: conftest's session-wide ``logs``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from .conftest import CLI_ONSET as ONSET
from .conftest import assert_one_line_error
from .helpers import run


def healthy(logs: dict[str, str]) -> list[str]:
    return [logs[f"healthy{i}"] for i in range(3)]


@pytest.fixture(scope="module")
def momentum_th(logs: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("mth") / "momentum.json"
    result = run(
        "calibrate",
        "--observer",
        "momentum",
        "--momentum-gain",
        "40",
        *healthy(logs),
        "-o",
        str(path),
    )
    assert result.exit_code == 0, result.stderr
    return str(path)


@pytest.fixture(scope="module")
def td_th(logs: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> str:
    """The td observer's thresholds: ``tdofdi calibrate --observer td`` on the same three
    fault-free logs."""
    path = tmp_path_factory.mktemp("td") / "td.json"
    result = run("calibrate", "--observer", "td", *healthy(logs), "-o", str(path))
    assert result.exit_code == 0, result.stderr
    return str(path)


def test_thresholds_record_the_method_and_its_gain(momentum_th: str, td_th: str) -> None:
    data = json.loads(Path(momentum_th).read_text())
    obs = data["config"]["observer"]
    assert obs["observer"] == "momentum" and obs["momentum_gain"] == [40.0]
    assert "k1" not in obs and "dynamics" not in obs  # td's settings do not apply
    # per joint: the position-consistency channel, the momentum residual, the window steps
    groups = [c.split(".")[0] for c in data["components"]]
    assert groups == [g for g in ("r_pos", "r_tau", "f_tau", "s_tau", "h_tau") for _ in range(6)]
    assert json.loads(Path(td_th).read_text())["config"]["observer"]["observer"] == "td"


def test_detect_finds_and_isolates_both_fault_classes(
    momentum_th: str, logs: dict[str, str]
) -> None:
    args = ["detect", "--observer", "momentum", "--momentum-gain", "40", "--format", "jsonl"]
    result = run(*args, "--thresholds", momentum_th, logs["actuator"], logs["sensor"])
    assert result.exit_code == 1, result.stderr
    actuator, sensor = (json.loads(line) for line in result.stdout.splitlines())
    f = actuator["faults"][0]
    assert (f["joint"], f["type"], f["unit"]) == ("joint3", "actuator", "N m")
    # onset at e's change point when r (lagging) crossed first; size from e's step
    assert abs(f["onset_offset"] - ONSET * 1e-3) <= 0.003
    assert f.get("detection_offset", f["onset_offset"]) >= f["onset_offset"]
    assert f["size"] == pytest.approx(20.0, rel=0.25)
    f = sensor["faults"][0]
    assert (f["joint"], f["type"], f["unit"]) == ("joint5", "sensor", "rad")
    assert abs(f["onset_offset"] - ONSET * 1e-3) <= 0.002
    assert f["size"] == pytest.approx(2e-4, rel=0.3)
    result = run(*args, "--thresholds", momentum_th, logs["validation"])
    assert result.exit_code == 0, result.stdout


def test_mixing_methods_is_refused_naming_both(
    momentum_th: str, td_th: str, logs: dict[str, str]
) -> None:
    # no method given: the thresholds' own, with its gain
    for th in (momentum_th, td_th):
        result = run("detect", "--format", "jsonl", "--thresholds", th, logs["validation"])
        assert result.exit_code == 0, result.stdout
    result = run(
        "detect", "--observer", "td", "--format", "jsonl", "--thresholds", momentum_th,
        logs["validation"],
    )  # fmt: skip
    assert result.exit_code == 2
    err = json.loads(result.stdout)["error"]
    assert "observer momentum (thresholds) vs td" in err
    result = run(
        "detect", "--observer", "momentum", "--format", "jsonl", "--thresholds", td_th,
        logs["validation"],
    )  # fmt: skip
    assert result.exit_code == 2
    assert "observer td (thresholds) vs momentum" in json.loads(result.stdout)["error"]
    # the same method with another gain: named like any other option
    result = run(
        "detect", "--momentum-gain", "50", "--format", "jsonl", "--thresholds", momentum_th,
        logs["validation"],
    )  # fmt: skip
    assert result.exit_code == 2
    assert "momentum_gain 40 (thresholds) vs 50" in json.loads(result.stdout)["error"]


def test_the_other_methods_options_are_refused(logs: dict[str, str], tmp_path: object) -> None:
    out = str(tmp_path) + "/th.json"  # type: ignore[operator]
    result = run("calibrate", "--observer", "momentum", "--k1", "0.5", *healthy(logs), "-o", out)
    assert_one_line_error(result, "--k1", "--observer momentum")
    result = run(
        "calibrate", "--observer", "td", "--momentum-gain", "10", *healthy(logs), "-o", out
    )
    assert_one_line_error(result, "--momentum-gain", "--observer td")
    result = run("calibrate", "--k1", "0.5", *healthy(logs), "-o", out)  # momentum's default
    assert_one_line_error(result, "--k1", "--observer momentum")


def test_plot_and_residual_files_work_unchanged(
    momentum_th: str, logs: dict[str, str], tmp_path: object
) -> None:
    png = f"{tmp_path}/a.png"
    csv = f"{tmp_path}/a.csv"
    args = ["detect", "--observer", "momentum", "--momentum-gain", "40", "-q"]
    result = run(
        *args, "--thresholds", momentum_th, "--plot", png, "--residuals-out", csv,
        logs["actuator"],
    )  # fmt: skip
    assert result.exit_code == 1, result.stderr
    assert Path(png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = Path(csv).read_text().split("\n", 1)[0].strip().split(",")
    assert "r_tau.joint3" in header and not any(h.startswith("f_tau") for h in header)
    result = run("plot", "--observer", "momentum", logs["actuator"], "-o", f"{tmp_path}/b.png")
    assert result.exit_code == 0, result.stderr
