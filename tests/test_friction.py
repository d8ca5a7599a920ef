"""Friction in n̂ (``ObserverConfig.friction="urdf"``, and ``"fit"``, identified by calibration:
tests/test_friction_fit.py): one definition with the simulator's plant, both observer paths,
recorded in the thresholds, and what it does to the healthy residual.

The simulator's true plant has the URDF's viscous and Coulomb friction (and a payload the
nominal model does not know); the paper's observer leaves friction to δ. Figures measured on
the paper's 5 s run (seed 1) and a 2 s move with a 1 s hold (seed 2), PUMA 560:

- the torque prediction error e (the residual without delay compensation), std on joints 1-3:
  7.1 / 4.8 / 1.2 N m without friction in n̂, 1.8 / 3.4 / 0.7 N m with it at 1 ms;
  6.8 / 3.7 / 1.0 against 0.18 / 1.5 / 0.37 N m at 5 ms (what is left is the payload);
- the filtered torque channel f_tau, max on joints 1-2: 2.5 / 1.7 N m against 0.78 / 1.3 N m at
  1 ms and 1.8 / 1.2 against 0.38 / 0.35 N m at 5 ms (seed 2, where the arm stops and holds:
  the Coulomb term falls by F_c as the velocity reaches zero);
- the per-sample r_tau at 1 ms is quantisation (4 Δ M̂/T²) and does not change.
"""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.channels import statistics
from tdofdi_cli.errors import BadOptions, ThresholdsMismatch
from tdofdi_cli.friction import FRICTION_VELOCITY, joint_friction
from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import ObserverConfig, compute_residuals
from tdofdi_cli.simulate import SimConfig, simulate
from tdofdi_cli.simulate.plant import Plant
from tdofdi_cli.thresholds import Thresholds, check_match, configuration

from .acceptance import simulated

MOVE = dict(
    q0=(1.2, -1.9, 0.3, -1.4, 1.2, 0.2),
    dq=(-0.5, 0.6, -0.4, 0.3, 0.8, -1.0),
    duration=2.0,
    hold=1.0,
)


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.load()


def test_nominal_friction_is_the_plants(model: NominalModel) -> None:
    v = np.linspace(-0.05, 0.05, 6 * 11).reshape(11, 6)
    plant = Plant(model.model, model.model.damping, model.model.friction)
    assert plant.friction_velocity == FRICTION_VELOCITY
    np.testing.assert_array_equal(
        model.friction(v, "urdf"), np.array([plant.friction(x) for x in v])
    )
    B, Fc = model.friction_coefficients
    np.testing.assert_allclose(B, [5.80182, 9.49687, 3.98043, 0.411645, 0.427283, 0.215823])
    np.testing.assert_array_equal(model.friction(v, "urdf"), joint_friction(v, B, Fc))
    # well past v_ε the Coulomb term is F_c sign(v)
    np.testing.assert_allclose(model.friction(np.full(6, -1.0), "urdf"), -B - Fc, rtol=1e-12)


def test_friction_coefficients_follow_the_logs_joint_order() -> None:
    m = NominalModel.load(joints=["joint3", "joint1"])
    B, Fc = m.friction_coefficients
    np.testing.assert_allclose(B, [3.98043, 5.80182])
    np.testing.assert_allclose(Fc, [6.3642, 25.9836])


def test_friction_setting_is_checked_and_recorded(model: NominalModel) -> None:
    with pytest.raises(BadOptions, match="--friction: must be one of none, urdf, fit"):
        ObserverConfig(friction="coulomb")  # type: ignore[arg-type]
    assert ObserverConfig().describe()["friction"] == "fit"  # identified by calibration
    cfg = ObserverConfig(friction="urdf")
    paper = ObserverConfig(friction="none")
    th = Thresholds(["x"], np.array([-1.0]), np.array([1.0]), configuration(model, paper, 1e-3, 10))
    with pytest.raises(ThresholdsMismatch, match="friction none .thresholds. vs urdf"):
        check_match(th, model, cfg)


def _log(T: float, seed: int, model: NominalModel, **traj: object):
    """The run's log; seed 1 with no ``traj`` is the paper's run, which the acceptance tests
    simulate too: simulated once per session (:func:`tests.acceptance.simulated`)."""
    config = SimConfig(sample_time=T, seed=seed, **traj)  # type: ignore[arg-type]
    if seed == 1 and not traj:
        return simulated(config).to_joint_log()
    return simulate(config, model).to_joint_log()


@pytest.mark.parametrize("dynamics, inertia", [("gravity", "diagonal"), ("full", "full")])
@pytest.mark.parametrize("T", [1e-3, 5e-3])
def test_batch_and_reference_agree_with_friction(
    model: NominalModel, T: float, dynamics: str, inertia: str
) -> None:
    """On a plant with Coulomb friction, through rest at both ends of the move. The two
    paths differ by the viscous term at x̂ against z, B (ε_v(k) - ε_v(k-1)): second order in
    the observation error, a few hundredths of a N m (measured: 1 % of the residual's spread
    at 1 ms, up to 7 % at 5 ms, where the spread is 0.06-0.2 N m)."""
    log = _log(T, 3, model, **{**MOVE, "duration": 1.0, "hold": 0.5})
    cfg = ObserverConfig(dynamics=dynamics, inertia=inertia, friction="urdf")  # type: ignore[arg-type]
    batch = compute_residuals(log, model, cfg, method="batch")
    ref = compute_residuals(log, model, cfg, method="reference")
    ok = batch.valid
    assert np.array_equal(ok, ref.valid)
    diff = np.abs(batch.values[ok] - ref.values[ok])
    spread = np.std(batch.values[ok], axis=0)
    assert diff[:, :6].max() < 1e-12
    assert diff[:, 6:].max() < 0.05
    assert (diff[:, 6:].max(axis=0) / spread[6:]).max() < 0.1
    # without the measured Coulomb sign the literal observer diverges at 5 ms; with it, the
    # reference residual is as small as the batch one
    assert np.abs(ref.torque[ok]).max() < 1.2 * np.abs(batch.torque[ok]).max()


@pytest.mark.parametrize("T", [1e-3, 5e-3])
def test_friction_in_the_model_shrinks_the_healthy_residual(model: NominalModel, T: float) -> None:
    for seed, traj in ((1, {}), (2, MOVE)):
        log = _log(T, seed, model, **traj)
        out = {}
        for friction in ("none", "urdf"):
            cfg = ObserverConfig(friction=friction)  # type: ignore[arg-type]
            res = compute_residuals(log, model, cfg, prediction=True, spare_columns=6)
            st = statistics(res, groups=3)
            ok = np.isfinite(st).all(axis=1)
            out[friction] = (np.std(res.prediction[ok], axis=0), np.abs(st[ok, 12:]).max(axis=0))
        e_none, f_none = out["none"]
        e_urdf, f_urdf = out["urdf"]
        # the big joints, where friction is large: e shrinks by 1.4x or more
        assert (e_urdf[:3] < e_none[:3] / 1.4).all(), (seed, e_none, e_urdf)
        # and the filtered channel detection watches, on the base and shoulder
        assert (f_urdf[:2] < 0.9 * f_none[:2]).all(), (seed, f_none, f_urdf)
