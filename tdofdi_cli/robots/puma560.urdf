<?xml version="1.0"?>
<!--
  Unimation PUMA 560, nominal rigid-body model for tdofdi (built-in robot "puma560").

  Source: P. Corke and B. Armstrong-Helouvry, "A search for consensus among model parameters
  reported for the PUMA 560 robot", Proc. IEEE ICRA 1994, pp. 1608-1613, as tabulated in the
  Robotics Toolbox (mdl_puma560, "params of 8/95"), standard Denavit-Hartenberg convention,
  itself based on B. Armstrong, O. Khatib and J. Burdick, "The explicit dynamic model and
  inertial parameters of the PUMA 560 arm", Proc. IEEE ICRA 1986.

    joint   d [m]    a [m]    alpha     m [kg]  r_com in DH frame i [m]      Ixx, Iyy, Izz [kg m^2]
    1       0        0        +pi/2     0       (0, 0, 0)                    (0, 0.35, 0)
    2       0        0.4318   0         17.4    (-0.3638, 0.006, 0.2275)     (0.13, 0.524, 0.539)
    3       0.15005  0.0203   -pi/2     4.8     (-0.0203, -0.0141, 0.070)    (0.066, 0.086, 0.0125)
    4       0.4318   0        +pi/2     0.82    (0, 0.019, 0)                (1.8e-3, 1.3e-3, 1.8e-3)
    5       0        0        -pi/2     0.34    (0, 0, 0)                    (0.3e-3, 0.4e-3, 0.3e-3)
    6       0        0        0         0.09    (0, 0, 0.032)                (0.15e-3, 0.15e-3, 0.04e-3)

  Non-null shoulder offset d3 = 0.15005 m and elbow offset a3 = 0.0203 m, like the paper's robot.
  Link i's URDF frame is DH frame i-1 rotated by the joint angle about its z axis, so each
  joint axis is z; the inertial origin places DH frame i (translation (a_i, 0, d_i), rotation
  Rx(alpha_i)) and the centre of mass within it. Link 1's mass is not identified in the source
  (it does not enter the dynamics about joint 1's axis); it is given 1e-6 kg here so that the
  URDF stays valid, with the source's Izz = 0.35 kg m^2.

  Reflected rotor inertia Jm G^2 (Jm = 200e-6 kg m^2 for joints 1-3, 33e-6 for 4-6; gear ratios
  62.6111, 107.815, 53.7063, 76.0364, 71.923, 76.686) is not expressible in URDF: tdofdi applies it
  as Pinocchio armature (tdofdi_cli/robots/__init__.py). <dynamics> carries the joint-referenced
  viscous friction B G^2 [N m s/rad] and the mean Coulomb friction |Tc| |G| [N m] of the source:
  the observer's nominal model does not use them; the simulator's true plant does.
-->
<robot name="puma560">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.792526803" upper="2.792526803" effort="200" velocity="5"/>
    <dynamics damping="5.80182" friction="25.9836"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
      <mass value="1e-06"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.35" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.926990817" upper="0.7853981634" effort="200" velocity="5"/>
    <dynamics damping="9.49687" friction="10.6198"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.068 0.006 0.2275" rpy="0 0 0"/>
      <mass value="17.4"/>
      <inertia ixx="0.13" ixy="0" ixz="0" iyy="0.524" iyz="0" izz="0.539"/>
    </inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.7853981634" upper="3.926990817" effort="200" velocity="5"/>
    <dynamics damping="3.98043" friction="6.3642"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0.07 0.16415" rpy="-1.5707963267949 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.066" ixy="0" ixz="0" iyy="0.086" iyz="0" izz="0.0125"/>
    </inertial>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.919862177" upper="2.967059728" effort="200" velocity="5"/>
    <dynamics damping="0.411645" friction="1.06831"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 1.16341e-18 0.4508" rpy="1.5707963267949 0 0"/>
      <mass value="0.82"/>
      <inertia ixx="0.0018" ixy="0" ixz="0" iyy="0.0013" iyz="0" izz="0.0018"/>
    </inertial>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.4318" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.745329252" upper="1.745329252" effort="200" velocity="5"/>
    <dynamics damping="0.427283" friction="0.854445"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="-1.5707963267949 0 0"/>
      <mass value="0.34"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/>
    </inertial>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.64257581" upper="4.64257581" effort="200" velocity="5"/>
    <dynamics damping="0.215823" friction="0.55444"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.032" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="4e-05"/>
    </inertial>
  </link>
  <joint name="flange" type="fixed">
    <parent link="link6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>
</robot>
