"""Fast paths of the batch observer against the general ones on the same inputs.

- the composite-rigid-body diag(M̂) and g(q) (``model.CompositeDiagonal``) against
  ``pin.crba`` / ``computeGeneralizedGravity`` and against the rnea-pass evaluation;
- full M̂ through Pinocchio's aba and a gravity-free rnea against forming M̂ and solving.
"""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import ObserverConfig, batch_segment, measured_velocity

from .conftest import PANDA_URDF as PANDA

PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]

MODELS = {
    "puma": lambda: NominalModel.load(),
    "puma-reduced-reordered": lambda: NominalModel.load(joints=["joint5", "joint2", "joint3"]),
    "panda-arm": lambda: NominalModel.load(urdf=PANDA, joints=PANDA_ARM),
}


@pytest.fixture(scope="module", params=sorted(MODELS))
def model(request):
    return MODELS[request.param]()


def test_composite_pass_is_used_and_matches_crba(model):
    assert model.composite is not None
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, (50, model.n))
    terms = model.batch_terms(q, None, "gravity", "diagonal", "none")
    for k in range(len(q)):
        np.testing.assert_allclose(
            terms.inertia[k], np.diag(model.inertia(q[k])), rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(terms.bias[k], model.gravity(q[k]), rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("dynamics", ["gravity", "full", "none"])
def test_composite_pass_equals_rnea_passes(model, dynamics):
    rng = np.random.default_rng(4)
    N = 10_000  # several chunks, a partial last one
    q = rng.uniform(-np.pi, np.pi, (N, model.n))
    v = rng.uniform(-2, 2, (N, model.n))
    fast = model.batch_terms(q, v, dynamics, "diagonal", "none")
    slow = model._batch_terms_rnea(q, v, dynamics, "diagonal")
    np.testing.assert_allclose(fast.inertia, slow.inertia, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast.bias, slow.bias, rtol=1e-11, atol=1e-11)


def test_prismatic_joints_fall_back_to_rnea_passes():
    model = NominalModel.load(urdf=PANDA)  # arm plus two prismatic finger joints
    assert model.composite is None
    rng = np.random.default_rng(5)
    q = rng.uniform(-1, 1, (20, model.n)) * 0.02
    terms = model.batch_terms(q, None, "gravity", "diagonal", "none")
    for k in range(len(q)):
        np.testing.assert_allclose(terms.inertia[k], np.diag(model.inertia(q[k])), atol=1e-12)
        np.testing.assert_allclose(terms.bias[k], model.gravity(q[k]), atol=1e-11)


@pytest.mark.parametrize("dynamics", ["gravity", "full", "none"])
def test_aba_and_gravity_free_rnea_match_formed_inertia(model, dynamics):
    rng = np.random.default_rng(6)
    N = 40
    q = rng.uniform(-np.pi, np.pi, (N, model.n))
    v = rng.uniform(-2, 2, (N, model.n))
    u = rng.uniform(-30, 30, (N, model.n))
    x = rng.uniform(-1, 1, (N, model.n))
    terms = model.batch_terms(q, v, dynamics, "full", "none")
    acc = model.batch_acceleration(q, v, u, dynamics, "none")
    prod = model.batch_inertia_product(q, x)
    for k in range(N):
        M = terms.inertia[k]
        np.testing.assert_allclose(
            acc[k], np.linalg.solve(M, u[k] - terms.bias[k]), rtol=1e-9, atol=1e-9
        )
        np.testing.assert_allclose(prod[k], M @ x[k], rtol=1e-11, atol=1e-11)


def _formed_segment(q, v, u, T, model, config):
    """batch_segment's formulas with M̂ formed and solved: the general path."""
    L, n = q.shape
    out = np.full((L, 2 * n), np.nan)
    z0 = 1 if config.velocity == "difference" else 0
    vv = np.where(np.isfinite(v), v, 0.0)
    terms = model.batch_terms(q[z0 : L - 1], vv[z0 : L - 1], config.dynamics, "full", "none")
    M = terms.inertia
    acc = np.linalg.solve(M, (u[z0 : L - 1] - terms.bias)[..., None])[..., 0]
    eta_q = q[z0 + 1 :] - q[z0:-1] - T * v[z0:-1]
    eta_v = v[z0 + 1 :] - v[z0:-1] - T * acc
    if config.delay_compensation:
        dq, dv, Mk = eta_q[1:] - eta_q[:-1], eta_v[1:] - eta_v[:-1], M[1:]
    else:
        dq, dv, Mk = eta_q, eta_v, M
    out[config.warmup :, :n] = dq
    out[config.warmup :, n:] = np.einsum("kij,kj->ki", Mk, dv) / T
    return out


@pytest.mark.parametrize("dynamics", ["gravity", "full", "none"])
@pytest.mark.parametrize("delay", [True, False])
def test_full_inertia_segment_equals_formed_inertia(mismatch_log, dynamics, delay):
    model = NominalModel.load()
    config = ObserverConfig(dynamics=dynamics, inertia="full", delay_compensation=delay, k1=(0.5,))
    q, u, T = mismatch_log.position, mismatch_log.torque, mismatch_log.sample_time
    v = measured_velocity(q, T)
    fast = batch_segment(q, v, u, T, model, config)
    slow = _formed_segment(q, v, u, T, model, config)
    assert np.array_equal(np.isnan(fast), np.isnan(slow))
    ok = np.isfinite(slow)
    # torque residuals are M̂/T times differences of ~1 rad/s velocities: 1e-9 N m is round-off
    np.testing.assert_allclose(fast[ok], slow[ok], rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "config",
    [
        ObserverConfig(),
        ObserverConfig(dynamics="full"),
        ObserverConfig(dynamics="full", inertia="full", k2=(0.7,)),
        ObserverConfig(velocity="logged", delay_compensation=False),
    ],
    ids=["paper", "full-dynamics", "full", "logged-no-delay"],
)
def test_windowed_batch_path_equals_one_pass(mismatch_log, monkeypatch, config):
    import tdofdi_cli.observer as obs
    from tdofdi_cli.logs.types import JointLog

    model = NominalModel.load()
    log = mismatch_log
    if config.velocity == "logged":
        log = JointLog(
            **{**log.__dict__, "velocity": measured_velocity(log.position, log.sample_time)}
        )
    monkeypatch.setattr(obs, "_WINDOW", 10**9)
    whole = obs.compute_residuals(log, model, config).values
    monkeypatch.setattr(obs, "_WINDOW", 37)  # many windows, threaded on the numpy path
    windowed = obs.compute_residuals(log, model, config).values
    assert np.array_equal(whole, windowed, equal_nan=True)
    q, u, T = log.position, log.torque, log.sample_time
    v = log.velocity if config.velocity == "logged" else measured_velocity(q, T)
    assert np.array_equal(batch_segment(q, v, u, T, model, config), whole, equal_nan=True)


def _with_gaps(log):
    """The log with a skipped sample, a short run of exactly `warmup` samples and a long gap."""
    from tdofdi_cli.logs.types import JointLog

    keep = np.r_[0:300, 301:500, 520:523, 600 : len(log.time)]
    return JointLog(
        **{
            **log.__dict__,
            "time": log.time[keep],
            "position": log.position[keep],
            "torque": log.torque[keep],
            "grid": log.grid[keep],
            "velocity": measured_velocity(log.position, log.sample_time)[keep],
        }
    )


@pytest.mark.parametrize(
    "config",
    [
        ObserverConfig(),
        ObserverConfig(dynamics="full", inertia="full"),
        ObserverConfig(delay_compensation=False),
        ObserverConfig(velocity="logged", k1=(0.5,)),
    ],
    ids=["paper", "full", "no-delay", "logged"],
)
@pytest.mark.parametrize("window", [37, 10**9])
def test_prediction_error_from_the_same_pass_equals_a_second_pass(
    mismatch_log, monkeypatch, config, window
):
    from dataclasses import replace

    import tdofdi_cli.observer as obs

    monkeypatch.setattr(obs, "_WINDOW", window)
    model = NominalModel.load()
    log = _with_gaps(mismatch_log)
    plain = replace(config, delay_compensation=False)
    second = obs.compute_residuals(log, model, plain).torque  # the general path
    for method in ("batch", "reference"):
        res = obs.compute_residuals(log, model, config, method=method, prediction=True)
        # without the delay term it is the path's own torque residual (detect's definition)
        expected = second if config.delay_compensation else res.torque
        assert np.array_equal(res.prediction, expected, equal_nan=True)
    assert obs.compute_residuals(log, model, config).prediction is None


def test_normalised_residuals_equal_the_two_quotient_form():
    from types import SimpleNamespace

    from tdofdi_cli.thresholds import Thresholds

    th = SimpleNamespace(upper=np.array([0.3, 2.0, 5.0]), lower=np.array([-0.2, -1.0, -7.0]))
    v = np.random.default_rng(0).normal(size=(10_000, 3)) * 3
    v[::7], v[1::11], v[2::13], v[3::17], v[4::19] = np.nan, -0.0, 0.0, np.inf, -np.inf
    with np.errstate(invalid="ignore"):
        general = np.where(v >= 0, v / th.upper, -v / th.lower)
    fast = Thresholds.normalised(th, v)
    assert np.array_equal(fast, general, equal_nan=True)
    finite = np.isfinite(general)
    assert np.array_equal(np.signbit(fast[finite]), np.signbit(general[finite]))  # -0 stays -0


@pytest.mark.parametrize("gaps", [True, False], ids=["gaps", "one-run"])
@pytest.mark.parametrize("delay", [True, False])
def test_filtered_torque_equals_the_fancy_indexed_form(mismatch_log, delay, gaps):
    from tdofdi_cli.channels import filter_length, filtered_torque

    model = NominalModel.load()
    log = _with_gaps(mismatch_log) if gaps else mismatch_log
    res = compute_residuals_with_prediction(log, model, ObserverConfig(delay_compensation=delay))
    m = filter_length(res.sample_time)
    # the general path: the formula as first written, with fancy-indexed copies
    e = res.prediction
    out = np.full(e.shape, np.nan)
    idx = np.flatnonzero(np.isfinite(e).all(axis=1))
    width = 2 * m if delay else m
    S = np.vstack([np.zeros((1, e.shape[1])), np.cumsum(e[idx], axis=0)])
    p = np.arange(width, idx.size + 1)
    f = (S[p] - 2 * S[p - m] + S[p - 2 * m]) / m if delay else (S[p] - S[p - m]) / m
    span = res.grid[idx[p - 1]] - res.grid[idx[p - width]]
    ok = span <= 1.5 * width
    out[idx[p - 1][ok]] = f[ok]
    assert np.array_equal(filtered_torque(res, m), out, equal_nan=True)


def compute_residuals_with_prediction(log, model, config):
    from tdofdi_cli.observer import compute_residuals

    return compute_residuals(log, model, config, prediction=True)


def test_crossings_block_by_block_equal_the_whole_array():
    from tdofdi_cli.channels import crossings, normalised

    upper, lower = np.array([0.3, 2.0, 5.0]), np.array([-0.2, -1.0, -7.0])
    stats = np.random.default_rng(1).normal(size=(1000, 3)) * 2
    stats[:3], stats[500, 1] = np.nan, np.inf
    absnu = np.nan_to_num(np.abs(normalised(stats, lower, upper)), nan=0.0)
    over, peak = crossings(stats, lower, upper, block=77)
    assert np.array_equal(over, absnu > 1.0)
    assert np.array_equal(peak, absnu.max(axis=0))


def test_shared_statistics_equal_the_stacked_copy(mismatch_log):
    from tdofdi_cli.channels import filtered_torque, held_torque, slow_torque, statistics

    model = NominalModel.load()
    log = _with_gaps(mismatch_log)
    res = compute_residuals_with_prediction(log, model, ObserverConfig())
    values = res.values.copy()
    general = np.hstack([values, filtered_torque(res), slow_torque(res), held_torque(res)])
    stats = statistics(res, share=True)
    assert np.array_equal(stats, general, equal_nan=True)
    assert np.array_equal(res.values, values, equal_nan=True)
    assert np.shares_memory(res.values, stats)


def test_csv_read_without_usecols_equals_with_and_trailing_delimiters_parse(tmp_path, monkeypatch):
    import tdofdi_cli.logs.csvlog as csvlog
    from tdofdi_cli.logs import read_log

    from .conftest import PUMA_JOINTS, make_log, write_csv

    rng = np.random.default_rng(7)
    log = make_log(rng.normal(size=(300, 6)), rng.normal(size=(300, 6)), 1e-3)
    only = write_csv(tmp_path / "only.csv", log)  # every column wanted: read without usecols
    text = only.read_text().splitlines()
    extra = tmp_path / "extra.csv"  # one column not wanted: read with usecols
    extra.write_text("\n".join(f"{line},{'note' if i == 0 else i}" for i, line in enumerate(text)))
    trailing = tmp_path / "trailing.csv"  # a delimiter at the end of every data row
    trailing.write_text("\n".join([text[0]] + [line + "," for line in text[1:]]) + "\n")
    logs = [read_log(str(p), PUMA_JOINTS) for p in (only, extra, trailing)]
    monkeypatch.setattr(csvlog, "_WHOLE_PARSE_BYTES", 0)  # a large file: always usecols
    logs += [read_log(str(p), PUMA_JOINTS) for p in (only, trailing)]
    for other in logs[1:]:
        for f in ("time", "position", "torque", "grid"):
            assert np.array_equal(getattr(other, f), getattr(logs[0], f)), f
    np.testing.assert_array_equal(logs[0].torque, log.torque)


def test_statistics_in_the_residuals_spare_columns_equal_the_copy(mismatch_log):
    from tdofdi_cli.channels import statistics
    from tdofdi_cli.observer import compute_residuals

    model = NominalModel.load()
    log = _with_gaps(mismatch_log)
    plain = compute_residuals(log, model, ObserverConfig(), prediction=True)
    roomy = compute_residuals(log, model, ObserverConfig(), prediction=True, spare_columns=12)
    assert np.array_equal(roomy.values, plain.values, equal_nan=True)
    general = statistics(plain)  # a new array
    fast = statistics(roomy, share=True)  # the residuals' own array, nothing copied
    assert fast is roomy.values.base
    assert np.array_equal(fast, general, equal_nan=True)
