"""Calibration hygiene through the command line: a faulty log among the calibration logs is
named with the advice to drop it (not to raise the margin), and detect warns per joint when a
log leaves the envelope the calibration logs covered."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tdofdi_cli.envelope import envelope, outside

from .conftest import closed_loop_log, write_csv
from .helpers import run


@pytest.fixture(scope="module")
def folder(tmp_path_factory: Any) -> Path:
    d = tmp_path_factory.mktemp("hygiene")
    for seed, scale in [(0, 0.3), (1, 0.25), (2, -0.3)]:
        write_csv(d / f"healthy{seed}.csv", closed_loop_log(seed=seed, scale=scale))
    write_csv(d / "actuator.csv", closed_loop_log(seed=5, scale=0.28, actuator=(2, 20.0, 600)))
    write_csv(d / "sensor.csv", closed_loop_log(seed=6, scale=0.28, sensor=(4, 2e-3, 600)))
    write_csv(d / "fast.csv", closed_loop_log(seed=7, scale=0.9))
    return d


@pytest.mark.parametrize("faulty", ["actuator", "sensor"])
def test_a_faulty_calibration_log_is_named_with_the_advice_to_drop_it(
    folder: Path, faulty: str
) -> None:
    healthy = sorted(str(p) for p in folder.glob("healthy*.csv"))
    out = folder / f"th-{faulty}.json"
    result = run("calibrate", *healthy, str(folder / f"{faulty}.csv"), "-o", str(out))
    assert result.exit_code == 0, result.stderr
    loo = {Path(x["log"]).stem: x for x in json.loads(out.read_text())["leave_one_out"]}
    assert loo[faulty]["outlier"] and loo[faulty]["peak_over_threshold"] > 3
    assert not any(loo[h]["outlier"] for h in ("healthy0", "healthy1", "healthy2"))
    lines = [ln for ln in result.stderr.splitlines() if "stands out" in ln]
    assert len(lines) == 1 and f"{faulty}.csv" in lines[0] and "drop it" in lines[0]
    # The margin advice is never about the faulty log: it counts the other logs that would
    # raise alarms (with friction identified, the sensor case's healthy2, the only one of
    # the three 1 s runs that moves the negative way, crosses s_tau.joint3 at 1.39 times the
    # bound of the others: a call for more varied runs, which the advice says).
    others = sum(1 for k, x in loo.items() if x["alarms"] and not x["outlier"])
    assert others == 0 or f"{others} of 4 logs would raise alarms" in result.stderr
    assert not (others == 0 and "raise --margin" in result.stderr)


def test_healthy_calibration_logs_are_no_outliers(folder: Path) -> None:
    healthy = sorted(str(p) for p in folder.glob("healthy*.csv"))
    out = folder / "th.json"
    result = run("calibrate", *healthy, "-o", str(out), "--force")
    assert result.exit_code == 0 and "stands out" not in result.stderr
    data = json.loads(out.read_text())
    assert not any(x["outlier"] for x in data["leave_one_out"])


def test_detect_warns_when_a_log_leaves_the_calibrated_envelope(folder: Path) -> None:
    healthy = sorted(str(p) for p in folder.glob("healthy*.csv"))
    th = folder / "th-env.json"
    assert run("calibrate", *healthy, "-o", str(th)).exit_code == 0
    result = run("detect", "--thresholds", str(th), "--format", "json", str(folder / "fast.csv"))
    report = json.loads(result.stdout)[0]
    beyond = [w for w in report["warnings"] if "leaves the calibrated envelope" in w]
    assert beyond and any(w.startswith("joint1 ") and "speed" in w for w in beyond)
    same = run("detect", "--thresholds", str(th), "--format", "json", healthy[0])
    assert not [w for w in json.loads(same.stdout)[0]["warnings"] if "envelope" in w]


def test_envelope_of_a_known_motion() -> None:
    T = 1e-3
    t = np.arange(2000) * T
    q = np.column_stack([0.5 * np.sin(2 * np.pi * t), np.zeros_like(t)])
    u = np.column_stack([3.0 * np.cos(t), -np.ones_like(t)])
    env = envelope(q, u, np.arange(2000), T, 10)
    assert env["speed"][0] == pytest.approx(np.pi, rel=0.01)  # 0.5 * 2 pi
    assert env["acceleration"][0] == pytest.approx(0.5 * (2 * np.pi) ** 2, rel=0.02)
    assert env["speed"][1] == 0 and env["torque"] == pytest.approx([3.0, 1.0])
    faster = {k: [2 * x for x in v] for k, v in env.items()}
    warnings = outside(faster, env, ["a", "b"])
    assert len(warnings) == 2 and warnings[0].startswith("a leaves the calibrated envelope")
    assert outside(env, env, ["a", "b"]) == []
