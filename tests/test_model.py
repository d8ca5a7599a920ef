"""The nominal model: Pinocchio's terms against closed forms, reduction, errors."""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.errors import BadModel
from tdofdi_cli.model import NominalModel

MASS, LENGTH, IYY, G0 = 2.0, 0.7, 0.03, 9.81

PENDULUM = f"""<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/>
  </joint>
  <link name="arm">
    <inertial>
      <origin xyz="0 0 {-LENGTH}"/>
      <mass value="{MASS}"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="{IYY}" iyz="0" izz="0.01"/>
    </inertial>
  </link>
</robot>
"""


@pytest.fixture
def pendulum(tmp_path):
    path = tmp_path / "pendulum.urdf"
    path.write_text(PENDULUM)
    return NominalModel.load(urdf=path)


def test_pendulum_terms_match_closed_form(pendulum):
    # Hanging at q = 0, rotating about y: height -l cos q, so g(q) = m g0 l sin q and
    # M = Iyy + m l^2; C v = 0 for one joint.
    for q in np.linspace(-2.5, 2.5, 11):
        assert pendulum.inertia([q])[0, 0] == pytest.approx(IYY + MASS * LENGTH**2, rel=1e-12)
        assert pendulum.gravity([q])[0] == pytest.approx(MASS * G0 * LENGTH * np.sin(q), abs=1e-12)
        assert pendulum.nonlinear([q], [1.3])[0] == pytest.approx(pendulum.gravity([q])[0])


def test_pendulum_batch_terms_match_closed_form(pendulum):
    q = np.linspace(-2.5, 2.5, 101)[:, None]
    terms = pendulum.batch_terms(q, None, "gravity", "diagonal", "none")
    np.testing.assert_allclose(terms.inertia[:, 0], IYY + MASS * LENGTH**2, rtol=1e-12)
    np.testing.assert_allclose(terms.bias[:, 0], MASS * G0 * LENGTH * np.sin(q[:, 0]), atol=1e-12)


def test_batch_terms_match_single_sample_terms_on_puma():
    model = NominalModel.load()
    rng = np.random.default_rng(1)
    q = rng.uniform(-2, 2, (40, 6))
    v = rng.uniform(-1, 1, (40, 6))
    full = model.batch_terms(q, v, "full", "full", "none")
    diag = model.batch_terms(q, v, "gravity", "diagonal", "none")
    for k in range(40):
        M = model.inertia(q[k])
        np.testing.assert_allclose(full.inertia[k], M, atol=1e-10)
        np.testing.assert_allclose(diag.inertia[k], np.diag(M), atol=1e-10)
        np.testing.assert_allclose(full.bias[k], model.nonlinear(q[k], v[k]), atol=1e-10)
        np.testing.assert_allclose(diag.bias[k], model.gravity(q[k]), atol=1e-10)
    assert np.all(model.batch_terms(q, v, "none", "diagonal", "none").bias == 0)


def test_builtin_puma_matches_published_gravity_load():
    # Corke's Robotics Toolbox: p560.gravload(qz) = [0 37.4837 0.2489 0 0 0] N m.
    model = NominalModel.load()
    np.testing.assert_allclose(model.gravity(np.zeros(6)), [0, 37.4837, 0.2489, 0, 0, 0], atol=5e-4)
    # Reflected rotor inertia is included as armature (Jm G^2 = 2.3248 kg m^2 on joint 2).
    assert model.inertia(np.zeros(6))[1, 1] > 2.3248


def test_reduced_model_locks_other_joints_and_follows_given_order():
    full = NominalModel.load()
    red = NominalModel.load(joints=["joint3", "joint2"])
    assert red.joints == ("joint3", "joint2") and red.n == 2
    q6 = np.zeros(6)
    q6[1], q6[2] = 0.4, -0.3
    np.testing.assert_allclose(red.gravity([-0.3, 0.4]), full.gravity(q6)[[2, 1]], atol=1e-12)
    M = full.inertia(q6)[np.ix_([2, 1], [2, 1])]
    np.testing.assert_allclose(red.inertia([-0.3, 0.4]), M, atol=1e-12)
    assert red.digest != full.digest


def test_unknown_joint_lists_model_joints():
    with pytest.raises(BadModel, match="joint9.*joint1, joint2, joint3, joint4, joint5, joint6"):
        NominalModel.load(joints=["joint1", "joint9"])


def test_unreadable_and_invalid_urdf(tmp_path):
    with pytest.raises(BadModel, match="cannot read URDF"):
        NominalModel.load(urdf=tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(BadModel, match="cannot parse URDF"):
        NominalModel.load(urdf=bad)


def test_multi_dof_joint_refused(tmp_path):
    text = PENDULUM.replace('type="revolute"', 'type="floating"')
    path = tmp_path / "floating.urdf"
    path.write_text(text)
    with pytest.raises(BadModel, match="degrees of freedom"):
        NominalModel.load(urdf=path, joints=["hinge"])


def test_unknown_robot():
    with pytest.raises(BadModel, match="built-in robots: panda, puma560, ur10e, ur5e"):
        NominalModel.load(robot="r2d2")
