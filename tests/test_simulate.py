"""The simulator's core: trajectory, plant integration, closed-loop tracking, faults, API."""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.errors import BadOptions
from tdofdi_cli.model import NominalModel
from tdofdi_cli.simulate import (
    PAPER_DQ,
    PAPER_Q0,
    Fault,
    FaultSpecError,
    QuinticTrajectory,
    SimConfig,
    parse_fault,
    simulate,
)
from tdofdi_cli.simulate.plant import Plant, true_model

PUMA = tuple(f"joint{i}" for i in range(1, 7))


@pytest.fixture(scope="module")
def nominal() -> NominalModel:
    return NominalModel.load()


@pytest.fixture(scope="module")
def paper_run(nominal):
    """The paper's 5 s, 1 kHz run with the default (realistic) true robot."""
    return simulate(SimConfig(), model=nominal)


# -- trajectory ---------------------------------------------------------------------------------
def test_quintic_boundaries_and_derivatives():
    traj = QuinticTrajectory(np.array(PAPER_Q0), np.array(PAPER_DQ), 5.0)
    q, v, a = traj.evaluate(np.array([0.0, 5.0]))
    np.testing.assert_allclose(q[0], PAPER_Q0, atol=0)
    np.testing.assert_allclose(q[1], np.add(PAPER_Q0, PAPER_DQ), atol=1e-15)
    assert np.all(v == 0) and np.all(a == 0)
    # derivatives agree with central differences of the position
    t = np.linspace(0.3, 4.7, 23)
    h = 1e-5
    q_p, v_p, _ = traj.evaluate(t + h)
    q_m, v_m, _ = traj.evaluate(t - h)
    _, v_c, a_c = traj.evaluate(t)
    np.testing.assert_allclose((q_p - q_m) / (2 * h), v_c, atol=1e-8)
    np.testing.assert_allclose((v_p - v_m) / (2 * h), a_c, atol=1e-7)
    # at rest outside the motion
    q_after, v_after, _ = traj.evaluate(np.array([6.0]))
    np.testing.assert_allclose(q_after[0], np.add(PAPER_Q0, PAPER_DQ), atol=1e-15)
    assert np.all(v_after == 0)


# -- plant --------------------------------------------------------------------------------------
@pytest.mark.parametrize("gravity", [True, False])
def test_unforced_energy_is_conserved(nominal, gravity):
    """No friction, no mismatch, u = 0: kinetic + potential energy is constant.

    Bound: |E(t) - E(0)| < 1e-9 J over 1 s of free motion (RK4 with h = 0.1 ms; measured about
    1e-13 J), while the kinetic energy itself swings by more than 1 J (with gravity).
    """
    import pinocchio as pin

    model = nominal.model.copy()
    if not gravity:
        model.gravity = pin.Motion.Zero()
    plant = Plant(model)
    q = np.array(PAPER_Q0)
    v = np.array([0.5, -0.5, 0.5, 1.0, -1.0, 1.0])
    e0 = plant.energy(q, v)
    energies, kinetic = [], []
    data = model.createData()
    for _ in range(1000):
        q, v = plant.step(q, v, np.zeros(6), 1e-3, 10)
        energies.append(plant.energy(q, v))
        kinetic.append(pin.computeKineticEnergy(model, data, q, v))
    drift = np.max(np.abs(np.array(energies) - e0))
    assert drift < 1e-9
    if gravity:
        assert np.ptp(kinetic) > 1.0  # the arm really moved: the test can see drift


def test_rk4_is_fourth_order(nominal):
    """Halving the sub-step divides the error by about 2^4 = 16."""
    plant = Plant(nominal.model.copy())
    q0 = np.array(PAPER_Q0)
    v0 = np.array([1.0, -1.0, 1.0, 2.0, -2.0, 2.0])
    tau = np.array([5.0, -10.0, 3.0, 0.2, 0.1, -0.1])

    def final(sub):
        return plant.step(q0, v0, tau, 0.05, sub)[0]

    ref = final(400)
    e1 = np.max(np.abs(final(5) - ref))
    e2 = np.max(np.abs(final(10) - ref))
    assert 10 < e1 / e2 < 22


def test_friction_dissipates_energy(nominal):
    model = nominal.model.copy()
    plant = Plant(model, model.damping, model.friction, 0.01)
    q = np.array(PAPER_Q0)
    v = np.array([0.5, -0.5, 0.5, 1.0, -1.0, 1.0])
    energies = [plant.energy(q, v)]
    for _ in range(300):
        q, v = plant.step(q, v, np.zeros(6), 1e-3, 10)
        energies.append(plant.energy(q, v))
    assert np.all(np.diff(energies) <= 1e-12)
    assert energies[-1] < energies[0] - 0.1
    # Coulomb friction is smooth and odd: tanh(v / v_eps)
    f = plant.friction(np.array([1e-3, 0, 0, 0, 0, 0]))
    assert f[0] == pytest.approx(model.damping[0] * 1e-3 + model.friction[0] * np.tanh(0.1))


def test_true_model_carries_the_payload(nominal):
    import pinocchio as pin

    truth = true_model(nominal.model, payload_mass=1.5, payload_com=(0, 0, 0.1))
    nom_mass = pin.computeTotalMass(nominal.model)
    assert pin.computeTotalMass(truth) == pytest.approx(nom_mass + 1.5)
    assert pin.computeTotalMass(nominal.model) == nom_mass  # the nominal model is untouched
    # the payload's gravity torque on joint 5 at the paper's start: m g times its lever arm
    q = np.array(PAPER_Q0)
    dg = pin.computeGeneralizedGravity(truth, truth.createData(), q) - nominal.gravity(q)
    assert 0.5 < np.max(np.abs(dg)) < 40


def test_substeps_follow_the_friction_stiffness(nominal):
    model = nominal.model.copy()
    q = np.array(PAPER_Q0)
    assert Plant(model).substeps_for(1e-3, q) == 10
    assert Plant(model).substeps_for(5e-3, q) == 50
    stiff = Plant(model, model.damping, model.friction, 1e-4)
    n = stiff.substeps_for(1e-3, q)
    assert n > 10 and 1e-3 / n * stiff.friction_stiffness(q) <= 1.0


# -- closed loop --------------------------------------------------------------------------------
def test_ideal_closed_loop_tracks_the_trajectory(nominal):
    """True robot = nominal, no noise: |q - q_d| < 2e-4 rad (measured 9e-5 rad; what is left
    is the half-period lag of the backward-difference velocity)."""
    result = simulate(SimConfig.ideal(duration=2.0), model=nominal)
    err = np.abs(result.q_true - result.q_desired).max()
    assert err < 2e-4
    np.testing.assert_array_equal(result.q_measured, result.q_true)  # no quantisation
    np.testing.assert_array_equal(result.torque_applied, result.torque_command)


def test_paper_run_tracks_within_bound(paper_run):
    """The tracking bound with the default mismatch: a 1 kg payload and the URDF's friction,
    |q - q_d| < 0.03 rad (measured 0.016 rad, on joint 1 with its 26 N m of Coulomb
    friction). Its speed (the budget: 5 s at 1 kHz in under 10 s) is measured by
    ``benchmarks/simulate.py`` beside its floor, not here."""
    result = paper_run
    assert result.samples == 5000 and result.substeps >= 10
    err = np.abs(result.q_true - result.q_desired)
    assert err.max() < 0.03
    assert err.max() > 1e-3  # the mismatch is real
    # readings are the true positions quantised to 1 µrad
    assert np.abs(result.q_measured - result.q_true).max() <= 0.5e-6 + 1e-12
    steps = np.round(result.q_measured * 1e6)
    np.testing.assert_allclose(result.q_measured * 1e6, steps, atol=1e-6)
    # torque noise: applied - command has the configured 0.05 N m
    assert np.std(result.torque_applied - result.torque_command) == pytest.approx(0.05, rel=0.05)


def test_slower_sample_time(nominal):
    result = simulate(SimConfig.ideal(duration=2.0, sample_time=0.005), model=nominal)
    assert result.samples == 400 and result.substeps == 50
    np.testing.assert_allclose(result.time[:3], [0.0, 0.005, 0.01])
    assert np.abs(result.q_true - result.q_desired).max() < 2e-3


def test_deterministic_and_seeded(nominal):
    cfg = SimConfig(duration=0.3, position_noise=1e-5)
    a, b = simulate(cfg, model=nominal), simulate(cfg, model=nominal)
    np.testing.assert_array_equal(a.q_measured, b.q_measured)
    np.testing.assert_array_equal(a.torque_command, b.torque_command)
    c = simulate(cfg.replace(seed=1), model=nominal)
    assert not np.array_equal(a.q_measured, c.q_measured)


def test_other_joint_order_and_subset():
    """A reduced, reordered model: faults and columns follow the log's joint order."""
    joints = ("joint5", "joint2", "joint3")
    cfg = SimConfig(
        joints=joints,
        duration=0.5,
        torque_noise=0.0,
        faults=("actuator:1:offset=2@0.2", "sensor:joint3:bias=0.01@0.1"),
    )
    result = simulate(cfg)
    assert result.joints == joints
    assert result.q_measured.shape == (500, 3)
    # default trajectory for a robot that is not 6-joint: starts mid-range
    model = NominalModel.load(joints=joints)
    lo = model.model.lowerPositionLimit[model.perm]
    hi = model.model.upperPositionLimit[model.perm]
    np.testing.assert_allclose(result.q_desired[0], 0.5 * (lo + hi))
    du = result.torque_applied - result.torque_command
    np.testing.assert_allclose(du[200:, 0], 2.0)
    assert np.all(du[:200] == 0) and np.all(du[:, 1:] == 0)
    assert result.truth()["faults"][0]["joint"] == "joint3"  # earliest first
    assert result.truth()["faults"][1]["joint"] == "joint5"


def test_logged_velocity_is_true_velocity_plus_noise(nominal):
    result = simulate(SimConfig(duration=0.5, log_velocity=True), model=nominal)
    noise = result.velocity - result.v_true
    assert np.std(noise) == pytest.approx(1e-3, rel=0.1)
    assert simulate(SimConfig(duration=0.5), model=nominal).velocity is None


def test_to_joint_log(nominal):
    result = simulate(SimConfig(duration=0.2, start_time=1.7e9), model=nominal)
    log = result.to_joint_log()
    assert log.joints == PUMA and log.samples == 200 and log.sample_time == 1e-3
    np.testing.assert_array_equal(log.grid, np.arange(200))
    np.testing.assert_array_equal(log.position, result.q_measured)
    np.testing.assert_array_equal(log.torque, result.torque_command)
    assert log.start_time == 1.7e9 and log.time[0] == 0.0
    assert log.segments() == [(0, 200)]


def test_bad_settings(nominal):
    with pytest.raises(BadOptions, match="q0 has 2 values"):
        simulate(SimConfig(q0=(0.0, 1.0)), model=nominal)
    with pytest.raises(BadOptions, match="sample time"):
        simulate(SimConfig(sample_time=0.0), model=nominal)
    with pytest.raises(FaultSpecError, match="after the log ends"):
        simulate(SimConfig(duration=1.0, faults=("sensor:1:freeze@3",)), model=nominal)
    with pytest.raises(FaultSpecError, match="out of range"):
        simulate(SimConfig(duration=1.0, faults=("sensor:7:freeze@0.1",)), model=nominal)


# -- faults -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "spec, expect",
    [
        ("sensor:joint5:drift=0.1@2.0", Fault("sensor", "joint5", "drift", 0.1, 2.0)),
        ("sensor:5:bias=-0.002@2.7", Fault("sensor", 5, "bias", -0.002, 2.7)),
        ("sensor:3:freeze@3", Fault("sensor", 3, "freeze", None, 3.0)),
        ("actuator:5:null@2.0-2.5", Fault("actuator", 5, "null", None, 2.0, 2.5)),
        ("ACTUATOR:joint2:Scale=0.4@2.2", Fault("actuator", "joint2", "scale", 0.4, 2.2)),
        ("actuator:1:offset=15@1.6", Fault("actuator", 1, "offset", 15.0, 1.6)),
        ("actuator:1:offset=1e1@.5-1e0", Fault("actuator", 1, "offset", 10.0, 0.5, 1.0)),
        ("actuator:2:ramp=40/0.3@2.0", Fault("actuator", 2, "ramp", 40.0, 2.0, rise=0.3)),
        ("actuator:1:push=-50/.3@2-3", Fault("actuator", 1, "push", -50.0, 2.0, 3.0, 0.3)),
    ],
)
def test_parse_fault(spec, expect):
    assert parse_fault(spec) == expect
    assert parse_fault(parse_fault(spec).spec) == expect  # the spec round-trips


@pytest.mark.parametrize(
    "spec, why",
    [
        ("sensor:5:bias=0.1", "no @START"),
        ("sensor:bias=0.1@2", "three fields"),
        ("motor:5:null@2", "not sensor or actuator"),
        ("sensor:5:null@2", "not one of bias, drift, freeze"),
        ("sensor:5:bias@2", "needs a finite value"),
        ("sensor:5:freeze=1@2", "takes no value"),
        ("sensor:5:bias=abc@2", "not a number"),
        ("sensor:5:bias=0.1@-2", "not START or START-END"),
        ("sensor:5:bias=0.1@3-2", "not after its start"),
        ("sensor:0:bias=0.1@2", "1-based"),
        ("actuator:5:scale=nan@2", "finite"),
        ("actuator:2:ramp=40@2", "needs ramp=O/D"),
        ("actuator:2:push=40/0@2", "over D > 0 s"),
        ("actuator:2:ramp=40/soon@2", "rise time 'soon' is not a number"),
        ("actuator:2:offset=4/0.3@2", "takes no rise time"),
    ],
)
def test_parse_fault_rejects(spec, why):
    with pytest.raises(FaultSpecError, match=why) as info:
        parse_fault(spec)
    assert "\n" not in str(info.value)


def _quantised(q):
    return np.round(q * 1e6) / 1e6


def test_sensor_faults_on_the_readings(nominal):
    """bias, drift and freeze change the readings exactly as specified, in their windows.

    Off-grid START 0.3004 s maps to sample 301 (the first sample at or after it); END is
    exclusive.
    """
    cfg = SimConfig(
        duration=1.0,
        torque_noise=0.0,
        faults=(
            "sensor:joint2:bias=0.002@0.3004-0.6",
            "sensor:4:drift=0.1@0.5",
            "sensor:joint6:freeze@0.25-0.75",
        ),
    )
    result = simulate(cfg, model=nominal)
    t = result.time
    dev = result.q_measured - _quantised(result.q_true)
    on = (t >= 0.3004) & (t < 0.6)
    np.testing.assert_allclose(dev[on, 1], 0.002, atol=1e-15)
    assert np.all(dev[~on, 1] == 0)
    assert np.flatnonzero(on)[0] == 301
    drift = np.where(t >= 0.5, 0.1 * (t - 0.5), 0.0)
    np.testing.assert_allclose(dev[:, 3], drift, atol=1e-15)
    frozen = (t >= 0.25) & (t < 0.75)
    np.testing.assert_array_equal(result.q_measured[frozen, 5], result.q_measured[249, 5])
    assert np.all(dev[~frozen, 5] == 0)
    assert np.ptp(result.q_true[frozen, 5]) > 1e-3  # the joint kept moving under the freeze
    # the untouched joints read true positions
    assert np.all(dev[:, [0, 2, 4]] == 0)
    truth = {f["joint"]: f for f in result.truth()["faults"]}
    assert truth["joint2"]["onset_offset"] == pytest.approx(0.301)
    assert truth["joint2"]["end_offset"] == pytest.approx(0.6)
    assert truth["joint4"]["onset_offset"] == pytest.approx(0.5)
    assert truth["joint6"]["onset_sample"] == 250
    assert [f["type"] for f in result.truth()["faults"]] == ["sensor"] * 3


def test_actuator_faults_on_the_applied_torque(nominal):
    cfg = SimConfig(
        duration=1.0,
        torque_noise=0.0,
        faults=(
            "actuator:joint5:null@0.4",
            "actuator:2:scale=0.4@0.2-0.5",
            "actuator:joint3:offset=-1.5@0.6003-0.8",
        ),
    )
    result = simulate(cfg, model=nominal)
    t, u, a = result.time, result.torque_command, result.torque_applied
    null = t >= 0.4
    assert np.all(a[null, 4] == 0) and np.all(a[~null, 4] == u[~null, 4])
    scale = (t >= 0.2) & (t < 0.5)
    np.testing.assert_allclose(a[scale, 1], 0.4 * u[scale, 1], rtol=1e-15)
    assert np.all(a[~scale, 1] == u[~scale, 1])
    offset = (t >= 0.6003) & (t < 0.8)
    assert np.flatnonzero(offset)[0] == 601
    np.testing.assert_allclose(a[offset, 2], u[offset, 2] - 1.5, atol=1e-12)
    assert np.all(a[~offset, 2] == u[~offset, 2])
    assert np.all(a[:, [0, 3, 5]] == u[:, [0, 3, 5]])
    assert [f["type"] for f in result.truth()["faults"]] == ["actuator"] * 3


def test_ramp_and_push_on_the_applied_torque(nominal):
    """ramp=O/D: 0 at START, O from START + D on, linear between; push=O/D with END: the same
    rise and a fall to 0 over the D s before END (here a trapezoid and a triangle), on an arm
    holding still after a short move."""
    cfg = SimConfig(
        duration=0.2,
        hold=1.0,
        torque_noise=0.0,
        faults=(
            "actuator:2:ramp=40/0.3@0.4",
            "actuator:joint1:push=50/0.2@0.3-0.9",
            "actuator:joint3:push=-20/0.2@0.5-0.7",
        ),
    )
    result = simulate(cfg, model=nominal)
    t, du = result.time, result.torque_applied - result.torque_command
    ramp = np.clip((t - 0.4) / 0.3, 0.0, 1.0) * 40
    np.testing.assert_allclose(du[:, 1], ramp, atol=1e-9)
    assert du[400, 1] == 0 and du[401, 1] > 0  # the onset sample carries zero, as drift does
    trapezoid = np.clip(np.minimum((t - 0.3) / 0.2, (0.9 - t) / 0.2), 0.0, 1.0) * 50
    np.testing.assert_allclose(du[:, 0], np.where(t < 0.9, trapezoid, 0.0), atol=1e-9)
    triangle = np.clip(np.minimum((t - 0.5) / 0.2, (0.7 - t) / 0.2), 0.0, 1.0) * -20
    np.testing.assert_allclose(du[:, 2], triangle, atol=1e-9)
    assert abs(du[600, 2]) == pytest.approx(10, rel=1e-9)  # the apex: O (END - START) / 2D
    assert np.all(du[:, 3:] == 0)
    truth = {f["joint"]: f for f in result.truth()["faults"]}
    assert truth["joint2"]["mode"] == "ramp" and truth["joint2"]["rise"] == 0.3
    assert truth["joint2"]["type"] == "actuator" and truth["joint2"]["onset_offset"] == 0.4
    assert truth["joint1"]["spec"] == "actuator:joint1:push=50/0.2@0.3-0.9"


def test_actuator_fault_moves_the_arm_from_the_next_sample(nominal):
    """Torque is held over [t_k, t_k + T): a fault from sample k_f first shows in q(k_f + 1)."""
    cfg = SimConfig(duration=0.6, torque_noise=0.0)
    healthy = simulate(cfg, model=nominal)
    faulty = simulate(cfg.replace(faults=("actuator:5:null@0.5",)), model=nominal)
    kf = 500
    np.testing.assert_array_equal(faulty.q_true[: kf + 1], healthy.q_true[: kf + 1])
    assert np.abs(faulty.q_true[kf + 1, 4] - healthy.q_true[kf + 1, 4]) > 1e-8
    assert faulty.truth()["faults"][0]["onset_offset"] == pytest.approx(0.5)


def test_sensor_fault_reaches_the_controller(nominal):
    """The controller uses the faulty reading: a bias changes the command at the onset sample."""
    cfg = SimConfig(duration=0.6, torque_noise=0.0)
    healthy = simulate(cfg, model=nominal)
    faulty = simulate(cfg.replace(faults=("sensor:5:bias=0.001@0.5",)), model=nominal)
    np.testing.assert_array_equal(faulty.torque_command[:500], healthy.torque_command[:500])
    assert np.abs(faulty.torque_command[500, 4] - healthy.torque_command[500, 4]) > 0.05


_TWO_LINK = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <joint name="a" type="continuous"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <dynamics damping="0.5" friction="0.3"/></joint>
  <link name="l1"><inertial><origin xyz="0.2 0 0"/><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="b" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.4 0 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="50" velocity="3"/></joint>
  <link name="l2"><inertial><origin xyz="0.15 0 0"/><mass value="1"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
</robot>
"""


def test_urdf_with_a_continuous_joint(tmp_path):
    """Continuous joints are integrated as angles (beyond pi here); other robots work by URDF."""
    urdf = tmp_path / "two.urdf"
    urdf.write_text(_TWO_LINK)
    cfg = SimConfig(
        urdf=str(urdf),
        joints=("b", "a"),
        q0=(0.1, 3.0),
        dq=(0.5, 1.0),
        duration=1.0,
        hold=0.2,
        payload_mass=0.2,
        torque_noise=0.0,
        faults=("sensor:a:bias=0.01@0.5",),
    )
    result = simulate(cfg)
    assert result.joints == ("b", "a")
    assert np.abs(result.q_true - result.q_desired).max() < 0.02
    assert result.q_true[-1, 1] > np.pi  # past the (cos, sin) wrap-around
    dev = result.q_measured - _quantised(result.q_true)
    np.testing.assert_allclose(dev[500:, 1], 0.01, atol=1e-12)
    assert np.all(dev[:, 0] == 0)


def test_mismatch_is_what_the_delayed_estimate_removes(paper_run, nominal):
    """The true robot's model errors (payload, friction) show as a lasting torque residual of the
    paper's baseline observer and are removed by the time-delayed estimate (eq. 21), the
    paper's claim, so the simulated mismatch is of the kind the method is built for."""
    from tdofdi_cli.observer import ObserverConfig, compute_residuals

    log = paper_run.to_joint_log()
    tau = slice(6, 12)
    with_delay = compute_residuals(log, nominal, ObserverConfig()).values[10:, tau]
    baseline = compute_residuals(log, nominal, ObserverConfig(delay_compensation=False)).values[
        10:, tau
    ]
    # joints 1-2: tens of N m of friction and payload gravity in the baseline residual's mean
    assert np.all(np.abs(baseline.mean(0))[:2] > 10.0)
    assert np.all(np.abs(with_delay.mean(0)) < 0.05)
