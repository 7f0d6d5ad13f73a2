<?xml version="1.0"?>
<!-- The 2-DOF planar imitator of the paper's Figs. 1-2. Both joints rotate about z, so the
     arm moves in the x-y plane; at zero angles it lies along +x. Link lengths: upper link
     0.25 m, forearm 0.30 m; the demonstrator (0.30 m / 0.25 m) has them the other way round, so the
     two share a reach of 0.55 m but need different joint angles for the same hand path
     (the embodiment difference of Fig. 2). Units: m, rad, rad/s. End-effector frame: hand. -->
<!-- Visual shapes (for the 3-D scene only): links as cylinders, joints as spheres. -->
<robot name="planar2_imitator">
  <material name="body"><color rgba="0.80 0.82 0.86 1"/></material>
  <material name="link"><color rgba="0.55 0.58 0.65 1"/></material>
  <material name="joint"><color rgba="0.22 0.23 0.27 1"/></material>
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 -0.02"/><geometry><box size="0.06 0.06 0.02"/></geometry><material name="body"/></visual>
  </link>
  <link name="upper_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.025"/></geometry><material name="joint"/></visual>
    <visual><origin xyz="0.125 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.015" length="0.25"/></geometry><material name="link"/></visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" velocity="3.0" effort="1.0"/>
  </joint>
  <link name="forearm">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.022"/></geometry><material name="joint"/></visual>
    <visual><origin xyz="0.15 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.012" length="0.3"/></geometry><material name="link"/></visual>
  </link>
  <!-- The elbow stops short of folding the forearm back onto the upper link. -->
  <joint name="elbow" type="revolute">
    <parent link="upper_link"/><child link="forearm"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.7925" upper="2.7925" velocity="3.0" effort="1.0"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.018"/></geometry><material name="joint"/></visual>
  </link>
  <joint name="hand_fixed" type="fixed">
    <parent link="forearm"/><child link="hand"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
  </joint>
</robot>
