"""``--friction fit`` (the default): calibration identifies each joint's viscous B, Coulomb F_c
and v_ε from the fault-free logs (tdofdi_cli.frictionfit), records them in the thresholds,
and detection adopts them.

Figures (PUMA 560 simulator, the plant's friction the URDF's: B 5.80 / 9.50 / 3.98, F_c 26.0 /
10.6 / 6.36 on joints 1-3; 8 calibration runs of benchmarks/detection.py at 1 ms): identified B
5.78 / 9.11 / 4.21, F_c 26.1 / 11.0 / 6.30; the demeaned RMS of e on joints 1-3 from 7.6 / 5.0 /
2.4 N m (no friction) to 1.8 / 2.8 / 1.1 N m.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tdofdi_cli.errors import ThresholdsMismatch
from tdofdi_cli.friction import FIT_MOVING, FrictionFit, identify_friction, joint_friction
from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import ObserverConfig, compute_residuals
from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings
from tdofdi_cli.simulate import SimConfig, simulate
from tdofdi_cli.thresholds import check_match

from .helpers import run


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.load()


def test_least_squares_recover_the_law_and_leave_unmoved_joints_alone() -> None:
    """e = -τ_f(v) + a constant per log + noise: B, F_c and v_ε come back; a joint that only
    moved one way keeps the fallback (none)."""
    rng = np.random.default_rng(0)
    B, Fc = np.array([3.0, 0.5, 2.0]), np.array([15.0, 2.0, 8.0])
    vs, es = [], []
    for k in range(3):
        t = np.linspace(0, 4, 2000)
        v = np.column_stack(
            [0.6 * np.sin(2 * t + k), 0.3 * np.cos(3 * t), 0.2 + 0.1 * np.sin(t)]  # joint 3: v > 0
        )
        e = -joint_friction(v, B, Fc, 0.02) + 4.0 * k + rng.normal(0, 1.0, v.shape)
        vs.append(v)
        es.append(e)
    fit = identify_friction(vs, es, np.zeros(3), np.zeros(3))
    assert fit.identified == (True, True, False)
    np.testing.assert_allclose(fit.viscous[:2], B[:2], rtol=0.05, atol=0.1)  # noise 1 N m
    np.testing.assert_allclose(fit.coulomb[:2], Fc[:2], rtol=0.05)
    assert fit.velocity[0] == 0.02
    assert fit.viscous[2] == fit.coulomb[2] == 0.0
    assert fit.rms_after[0] < 0.2 * fit.rms_before[0]
    assert (np.asarray(vs[0][:, 2]) > FIT_MOVING).all()


def test_the_coefficients_are_never_negative() -> None:
    """A prediction error that friction would make worse: no friction, not a negative one."""
    v = np.sin(np.linspace(0, 20, 3000))[:, None]
    fit = identify_friction([v], [joint_friction(v, np.array([1.0]), np.array([5.0]))], [0], [0])
    assert fit.identified == (True,)
    assert fit.viscous == (0.0,) and fit.coulomb == (0.0,)


def _sims(n: int, T: float = 1e-3) -> list:
    rng = np.random.default_rng(4)
    out = []
    for i in range(n):
        dq = tuple(rng.uniform(-0.8, 0.8, 6))
        cfg = SimConfig(sample_time=T, seed=40 + i, dq=dq, duration=1.5, hold=0.3)
        out.append(simulate(cfg, NominalModel.load()))
    return out


def _logs(n: int, T: float = 1e-3) -> list:
    return [s.to_joint_log() for s in _sims(n, T)]


def test_calibrate_identifies_records_and_detection_adopts_it(model: NominalModel) -> None:
    logs = _logs(3)
    analysis = Analysis(Settings(), model=model)
    th = analysis.calibrate(logs)
    fit = th.friction_fit
    assert fit is not None and th.config["observer"]["friction"] == "fit"
    B, Fc = model.friction_coefficients  # the simulator's plant has the URDF's friction
    assert abs(fit.coulomb[0] - Fc[0]) < 0.15 * Fc[0]
    assert abs(fit.viscous[0] - B[0]) < 0.25 * B[0]
    assert fit.identified[0]
    assert all(a <= b for a, b in zip(fit.rms_after, fit.rms_before))
    assert fit.rms_after[0] < 0.5 * fit.rms_before[0]
    # detection's model carries the identified friction; the shared model is not changed
    det = Analysis(Settings(), thresholds=th, model=model)
    assert det.model.friction_fit == fit and model.friction_fit is None
    check_match(th, det.model, det.config)
    # other coefficients than the thresholds' are refused
    other = FrictionFit(**{**fit.to_dict(), "coulomb": [0.0] * 6})  # type: ignore[arg-type]
    with pytest.raises(ThresholdsMismatch, match="friction fit coulomb"):
        check_match(th, model.with_friction(other), det.config)


def test_before_calibration_fit_is_the_papers_none(model: NominalModel) -> None:
    """No friction identified yet (residuals without thresholds): n̂ has none."""
    log = _logs(1)[0]
    a = compute_residuals(log, model, ObserverConfig(friction="fit"))
    b = compute_residuals(log, model, ObserverConfig(friction="none"))
    np.testing.assert_array_equal(a.values, b.values)
    ref = compute_residuals(log, model, ObserverConfig(friction="fit"), method="reference")
    ok = a.valid
    assert np.abs(ref.values[ok] - a.values[ok])[:, :6].max() < 1e-12


def test_the_commands_say_and_adopt_the_identified_friction(tmp_path: Any) -> None:
    """calibrate prints what it identified; residuals --thresholds computes the residuals with
    it (as detect does), and without thresholds with none; another --friction is refused."""
    import json

    from tdofdi_cli.writers import write_log

    paths = []
    for i, log in enumerate(_sims(2)):
        paths.append(str(tmp_path / f"cal-{i}.csv"))
        write_log(log, paths[-1])
    th = str(tmp_path / "th.json")
    calibrated = run("calibrate", *paths, "-o", th)
    assert calibrated.exit_code == 0, calibrated.stderr
    fit = json.loads(Path(th).read_text())["config"]["observer"]["friction_fit"]
    assert any(fit["identified"])
    said = next(x for x in calibrated.stderr.splitlines() if "joint friction identified: " in x)
    for j, ok in enumerate(fit["identified"]):
        assert (f"joint{j + 1} F_c" if ok else f"joint{j + 1} none") in said, said
    fitted = run("residuals", paths[0], "--thresholds", th, catch_exceptions=True)
    plain = run("residuals", paths[0], catch_exceptions=True)
    none = run("residuals", paths[0], "--friction", "none", catch_exceptions=True)
    assert fitted.exit_code == plain.exit_code == none.exit_code == 0
    assert plain.stdout == none.stdout != fitted.stdout
    refused = run(
        "residuals", paths[0], "--thresholds", th, "--friction", "urdf", catch_exceptions=True
    )
    assert refused.exit_code == 2 and "friction fit (thresholds) vs urdf" in refused.stderr
