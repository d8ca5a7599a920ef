"""The built-in UR5e, UR10e and Panda against their published parameters and figures.

Each model is checked three ways, none of which reads the URDF it checks:

- g(q) against an independent implementation: forward kinematics written here from the
  published Denavit-Hartenberg table (standard DH for UR, modified DH for the Panda), the
  potential energy of the published masses at the published centres of mass, and its gradient
  by central differences, at random configurations;
- a hand computation of g at a simple pose (UR, arm stretched out horizontally);
- a published figure: the UR's rated payload held at full horizontal reach within the rated
  shoulder torque; the Panda's gravity vector and inertia matrix from Gaz et al.'s own
  published closed-form model.

Then the observer and the simulator run on each through the command line.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tdofdi_cli.model import NominalModel

from .helpers import run

G0 = 9.81  # Pinocchio's default gravity, m/s^2
UR_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

# Universal Robots, "DH Parameters for calculations of kinematics and dynamics": d, a, alpha,
# link mass and centre of mass in DH frame i.
UR_TABLES = {
    "ur5e": dict(
        d=[0.1625, 0, 0, 0.1333, 0.0997, 0.0996],
        a=[0, -0.425, -0.3922, 0, 0, 0],
        alpha=[math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0],
        m=[3.761, 8.058, 2.846, 1.37, 1.3, 0.365],
        c=[
            (0, -0.02561, 0.00193),
            (0.2125, 0, 0.11336),
            (0.15, 0.0, 0.0265),
            (0, -0.0018, 0.01634),
            (0, 0.0018, 0.01634),
            (0, 0, -0.001159),
        ],
        payload=5.0,  # rated payload, kg (UR5e data sheet)
        shoulder_torque=150.0,  # rated torque of the shoulder joint (size 3), N m
    ),
    "ur10e": dict(
        d=[0.1807, 0, 0, 0.17415, 0.11985, 0.11655],
        a=[0, -0.6127, -0.57155, 0, 0, 0],
        alpha=[math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0],
        m=[7.369, 13.051, 3.989, 2.1, 1.98, 0.615],
        c=[
            (0.021, 0.0, 0.027),
            (0.38, 0, 0.158),
            (0.24, 0, 0.068),
            (0, 0.007, 0.018),
            (0, 0.007, 0.018),
            (0, 0, -0.026),
        ],
        payload=12.5,  # rated payload, kg (UR10e data sheet, 2022 on)
        shoulder_torque=330.0,  # rated torque of the shoulder joint (size 4), N m
    ),
}

# Franka: modified DH (a_{i-1}, d_i, alpha_{i-1}); Gaz et al. RA-L 2019, supplementary
# Tables VIII-IX: link masses and centres of mass in link frame i.
PANDA = dict(
    a=[0, 0, 0, 0.0825, -0.0825, 0, 0.088],
    d=[0.333, 0, 0.316, 0, 0.384, 0, 0],
    alpha=[0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2],
    m=[4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522],
    c=[
        (3.875e-03, 2.081e-03, 0),
        (-3.141e-03, -2.872e-02, 3.495e-03),
        (2.7518e-02, 3.9252e-02, -6.6502e-02),
        (-5.317e-02, 1.04419e-01, 2.7454e-02),
        (-1.1953e-02, 4.1065e-02, -3.8437e-02),
        (6.0149e-02, -1.4117e-02, -1.0517e-02),
        (1.0517e-02, -4.252e-03, 6.1597e-02),
    ],
)


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def _potential(q: np.ndarray, frames: list[np.ndarray], tables: dict) -> float:
    height = 0.0
    for T, m, c in zip(frames, tables["m"], tables["c"]):
        height += m * (T @ np.array([*c, 1.0]))[2]
    return G0 * height


def _standard_dh_frames(q: np.ndarray, t: dict) -> list[np.ndarray]:
    """DH frames 1..n: T_i = T_{i-1} Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)."""
    T, out = np.eye(4), []
    for qi, d, a, al in zip(q, t["d"], t["a"], t["alpha"]):
        T = T @ _rot_z(qi) @ _trans(0, 0, d) @ _trans(a, 0, 0) @ _rot_x(al)
        out.append(T)
    return out


def _modified_dh_frames(q: np.ndarray, t: dict) -> list[np.ndarray]:
    """Link frames 1..n: T_i = T_{i-1} Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(q_i) Tz(d_i)."""
    T, out = np.eye(4), []
    for qi, d, a, al in zip(q, t["d"], t["a"], t["alpha"]):
        T = T @ _rot_x(al) @ _trans(a, 0, 0) @ _rot_z(qi) @ _trans(0, 0, d)
        out.append(T)
    return out


def _gravity_from_tables(q: np.ndarray, tables: dict, frames) -> np.ndarray:
    """g(q) = dV/dq by central differences of the published masses' potential energy."""
    h, g = 1e-6, np.zeros(len(q))
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        up = _potential(q + dq, frames(q + dq, tables), tables)
        down = _potential(q - dq, frames(q - dq, tables), tables)
        g[i] = (up - down) / (2 * h)
    return g


@pytest.mark.parametrize("robot", ["ur5e", "ur10e"])
def test_ur_gravity_matches_published_dh_and_masses(robot):
    model = NominalModel.load(robot=robot)
    assert model.joints == UR_JOINTS
    rng = np.random.default_rng(3)
    for q in rng.uniform(-math.pi, math.pi, (20, 6)):
        expected = _gravity_from_tables(q, UR_TABLES[robot], _standard_dh_frames)
        np.testing.assert_allclose(model.gravity(q), expected, atol=1e-6)


@pytest.mark.parametrize("robot", ["ur5e", "ur10e"])
def test_ur_gravity_by_hand_with_the_arm_stretched_out(robot):
    # q = 0: upper arm and forearm horizontal along the base x axis, joints 2-4 axes horizontal
    # (along -y), the wrist offsets d4, d6 along -y and d5 vertical, and every wrist centre of
    # mass has no x component (DH frames 4-6 keep x along the base x axis). Lifting joint 2
    # by dq raises a point at horizontal distance x from its axis by x dq, so
    #   g2 = g0 [m2 (a2 + c2x) + m3 (a2 + a3 + c3x) + (m4 + m5 + m6) (a2 + a3)],
    #   g3 = g0 [m3 (a3 + c3x) + (m4 + m5 + m6) a3],   g1 = g4 = g5 = g6 = 0.
    t = UR_TABLES[robot]
    m, a, c = t["m"], t["a"], t["c"]
    wrist = m[3] + m[4] + m[5]
    g2 = G0 * (m[1] * (a[1] + c[1][0]) + m[2] * (a[1] + a[2] + c[2][0]) + wrist * (a[1] + a[2]))
    g3 = G0 * (m[2] * (a[2] + c[2][0]) + wrist * a[2])
    got = NominalModel.load(robot=robot).gravity(np.zeros(6))
    np.testing.assert_allclose(got, [0, g2, g3, 0, 0, 0], atol=1e-9)
    # UR5e: g2 = -59.75 N m; UR10e: g2 = -121.3 N m (the arm alone, no payload).
    assert got[1] == pytest.approx({"ur5e": -59.756, "ur10e": -121.287}[robot], abs=0.01)


@pytest.mark.parametrize("robot", ["ur5e", "ur10e"])
def test_ur_holds_its_rated_payload_stretched_out_within_rated_shoulder_torque(robot):
    # Published figures: the rated payload (UR5e 5 kg, UR10e 12.5 kg) at the flange, arm
    # horizontal (its worst static case), needs less than the shoulder's rated torque (150,
    # 330 N m). With the published masses the arm plus payload takes 2/3 and 4/5 of it; link
    # masses off by a factor of two would exceed it.
    import pinocchio as pin

    t = UR_TABLES[robot]
    model = NominalModel.load(robot=robot)
    data = model.model.createData()
    q = np.zeros(6)
    flange = model.model.getFrameId("tool0")
    J = pin.computeFrameJacobian(model.model, data, q, flange, pin.LOCAL_WORLD_ALIGNED)
    payload = J[:3].T @ np.array([0.0, 0.0, t["payload"] * G0])
    shoulder = abs(model.gravity(q)[1] + payload[1])
    assert 0.5 * t["shoulder_torque"] < shoulder < t["shoulder_torque"]
    heavier = abs(2 * model.gravity(q)[1] + payload[1])
    assert heavier > t["shoulder_torque"]


def test_panda_gravity_matches_published_dh_and_masses():
    model = NominalModel.load(robot="panda")
    assert model.joints == tuple(f"panda_joint{i}" for i in range(1, 8))
    rng = np.random.default_rng(4)
    for q in rng.uniform(-2.5, 2.5, (20, 7)):
        expected = _gravity_from_tables(q, PANDA, _modified_dh_frames)
        np.testing.assert_allclose(model.gravity(q), expected, atol=1e-6)


# g(q) of Gaz et al.'s published closed-form model (marcocognetti/FrankaEmikaPandaDynModel,
# cpp/panda_dyn_model_example/src/GravityVector.cpp, g0 = 9.80665), evaluated at these
# configurations. That model is built from the identified dynamic coefficients; the feasible
# physical parameters the paper retrieves (the URDF's) reproduce it to about 0.1 N m.
PANDA_PUBLISHED_GRAVITY = {
    (0, 0, 0, 0, 0, 0, 0): [0, -3.4819, 0, -3.2061, 0, 1.6859, 0],
    (0, -math.pi / 4, 0, -3 * math.pi / 4, 0, math.pi / 2, math.pi / 4): [
        0,
        -1.7388,
        -0.6683,
        18.524,
        0.7158,
        1.6714,
        0,
    ],
    (0.5, 0.8, -0.6, -1.5, 1.0, 1.2, -0.7): [0, -40.9185, -8.9794, 16.0158, 1.0416, 0.309, -0.0507],
    (-1.2, -0.9, 1.5, -2.2, -2.0, 2.5, 1.1): [
        0,
        17.2492,
        -18.6375,
        11.0308,
        -0.4904,
        -1.1232,
        0.0543,
    ],
}
# Diagonal of M(q) from the same model (MassMatrix.cpp) at the "ready" pose above.
PANDA_PUBLISHED_INERTIA_DIAGONAL_READY = [0.4354, 1.4468, 0.8685, 0.7845, 0.0095, 0.0262, 0.0013]


@pytest.mark.parametrize("q", list(PANDA_PUBLISHED_GRAVITY))
def test_panda_gravity_matches_gaz_published_model(q):
    got = NominalModel.load(robot="panda").gravity(np.array(q)) * 9.80665 / G0
    np.testing.assert_allclose(got, PANDA_PUBLISHED_GRAVITY[q], atol=0.15)


def test_panda_inertia_matches_gaz_published_model():
    q = np.array([0, -math.pi / 4, 0, -3 * math.pi / 4, 0, math.pi / 2, math.pi / 4])
    diag = np.diag(NominalModel.load(robot="panda").inertia(q))
    # Within 0.03 kg m^2 (M[1,1] = 1.45 to 0.2 %); the largest relative gaps are on the light
    # wrist joints, whose inertias the identification determines least well.
    np.testing.assert_allclose(diag, PANDA_PUBLISHED_INERTIA_DIAGONAL_READY, rtol=0, atol=0.03)


@pytest.mark.parametrize(
    "robot, q0, dq, fault, joint",
    [
        (
            "ur5e",
            "0,-1.2,1.2,-1.5,-1.5,0",
            "0.3,0.3,-0.3,0.2,0.3,0.4",
            "sensor:2:bias=0.002@0.8",
            "shoulder_lift_joint",
        ),
        ("panda", None, None, "actuator:2:offset=5@0.8", "panda_joint2"),
    ],
)
def test_simulate_calibrate_detect_on_builtin_robot(tmp_path, robot, q0, dq, fault, joint):
    motion = ["--q0", q0, "--dq", dq] if q0 else []
    common = ["--robot", robot, "--duration", "1.2", *motion]
    logs = []
    for seed in (1, 2):
        path = str(tmp_path / f"healthy{seed}.csv")
        assert run("-q", "simulate", "-o", path, "--seed", str(seed), *common).exit_code == 0
        logs.append(path)
    faulty = str(tmp_path / "faulty.csv")
    assert (
        run("-q", "simulate", "-o", faulty, "--seed", "5", "--fault", fault, *common).exit_code == 0
    )
    th = str(tmp_path / "thresholds.json")
    assert run("-q", "calibrate", "--robot", robot, *logs, "-o", th).exit_code == 0
    assert (
        json.loads((tmp_path / "thresholds.json").read_text())["config"]["model"]["name"] == robot
    )
    result = run("-q", "detect", "--thresholds", th, "--format", "jsonl", faulty)
    assert result.exit_code == 1, result.output
    report = json.loads(result.output)
    assert report["faults"][0]["joint"] == joint
    assert report["faults"][0]["type"] == fault.split(":")[0]
    assert report["faults"][0]["onset_offset"] == pytest.approx(0.8, abs=0.01)


def test_the_robot_option_names_every_builtin_robot():
    from tdofdi_cli.robots import BUILTIN_ROBOTS
    from tdofdi_cli.settings import specs

    for name in BUILTIN_ROBOTS:
        assert name in specs()["robot"].help


def test_builtin_panda_explains_the_real_panda_log(tmp_path):
    # The real Panda's excitation run (recorded by Gaz et al. for their identification): the
    # built-in model's torque residual is smaller on joints 1-6 than with example-robot-data's
    # description, which has the same link values plus a 0.73 kg Franka Hand on the flange
    # (on joint 7, which turns the flange about its axis, the hand's mass does not show).
    import pandas as pd

    from .conftest import PANDA_LOG, PANDA_URDF

    joints = ",".join(f"panda_joint{i}" for i in range(1, 8))
    rms = {}
    for name, model in (("builtin", ["--robot", "panda"]), ("erd", ["--urdf", str(PANDA_URDF)])):
        out = tmp_path / f"{name}.csv"
        result = run("-q", "residuals", str(PANDA_LOG), *model, "--joints", joints, "-o", str(out))
        assert result.exit_code == 0, result.output
        frame = pd.read_csv(out)
        tau = frame[[c for c in frame.columns if c.startswith("r_tau.")]].to_numpy()
        rms[name] = np.sqrt(np.nanmean(tau**2, axis=0))
    assert np.all(rms["builtin"][:6] < rms["erd"][:6]), rms
    assert rms["builtin"][6] < 1.05 * rms["erd"][6], rms
    assert rms["builtin"][:4].max() < 1.0  # N m (0.34, 0.53, 0.30, 0.52 on joints 1-4)
