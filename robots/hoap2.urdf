<?xml version="1.0"?>
<!-- HOAP-2-like upper body: two 4-DOF arms. Dimensions, axes and limits from the Webots
     Hoap2.proto model (see shared/NOTES.md). Root frame: x forward, y left, z up (m, rad).
     At zero angles each arm points forward (+x); SFE = +90 deg points it down. -->
<!-- Visual shapes: links as cylinders, joints as spheres, the torso a box with a head. The
     collision shapes are the same primitives (docs/collisions.md, "The shipped tasks"): the torso
     0.09 x 0.16 x 0.20 m with a 4 cm head, the shoulders 1.8 cm spheres, the upper arms 0.101 m
     cylinders of radius 1.1 cm, the elbows 1.5 cm spheres, the forearms 0.100 m cylinders of
     radius 0.9 cm, the hands 1.3 cm spheres. -->
<robot name="hoap2">
  <material name="body"><color rgba="0.80 0.82 0.86 1"/></material>
  <material name="link"><color rgba="0.55 0.58 0.65 1"/></material>
  <material name="joint"><color rgba="0.22 0.23 0.27 1"/></material>
  <link name="torso">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="-0.034 0 0.02"/><geometry><box size="0.09 0.16 0.20"/></geometry><material name="body"/></visual>
    <collision><origin xyz="-0.034 0 0.02"/><geometry><box size="0.09 0.16 0.20"/></geometry></collision>
    <visual><origin xyz="-0.034 0 0.165"/><geometry><sphere radius="0.04"/></geometry><material name="body"/></visual>
    <collision><origin xyz="-0.034 0 0.165"/><geometry><sphere radius="0.04"/></geometry></collision>
  </link>
  <link name="r_shoulder_pitch">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.018"/></geometry><material name="joint"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.018"/></geometry></collision>
  </link>
  <joint name="r_sfe" type="revolute">
    <parent link="torso"/><child link="r_shoulder_pitch"/>
    <origin xyz="-0.034 -0.0995 0.09" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5882" upper="2.6354" velocity="5.0" effort="1.0"/>
  </joint>
  <link name="r_shoulder_yaw">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="r_saa" type="revolute">
    <parent link="r_shoulder_pitch"/><child link="r_shoulder_yaw"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.6755" upper="0.0175" velocity="5.0" effort="1.0"/>
  </joint>
  <link name="r_upper_arm">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0.0505 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.011" length="0.101"/></geometry><material name="link"/></visual>
    <collision><origin xyz="0.0505 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.011" length="0.101"/></geometry></collision>
  </link>
  <joint name="r_shr" type="revolute">
    <parent link="r_shoulder_yaw"/><child link="r_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1.5882" upper="1.5882" velocity="5.0" effort="1.0"/>
  </joint>
  <link name="r_forearm">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.015"/></geometry><material name="joint"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.015"/></geometry></collision>
    <visual><origin xyz="0.05 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.009" length="0.1"/></geometry><material name="link"/></visual>
    <collision><origin xyz="0.05 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.009" length="0.1"/></geometry></collision>
  </link>
  <joint name="r_eb" type="revolute">
    <parent link="r_upper_arm"/><child link="r_forearm"/>
    <origin xyz="0.101 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0071" upper="0.01745" velocity="5.0" effort="1.0"/>
  </joint>
  <link name="r_hand">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.013"/></geometry><material name="joint"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.013"/></geometry></collision>
  </link>
  <joint name="r_hand_fixed" type="fixed">
    <parent link="r_forearm"/><child link="r_hand"/>
    <origin xyz="0.100 0 0" rpy="0 0 0"/>
  </joint>
  <link name="l_shoulder_pitch">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.018"/></geometry><material name="joint"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.018"/></geometry></collision>
  </link>
  <joint name="l_sfe" type="revolute">
    <parent link="torso"/><child link="l_shoulder_pitch"/>
    <origin xyz="-0.034 0.0995 0.09" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5882" upper="2.6354" velocity="5.0" effort="1.0"/>
  </joint>
  <link name="l_shoulder_yaw">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="l_saa" type="revolute">
    <parent link="l_shoulder_pitch"/><child link="l_shoulder_yaw"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="1.6755" velocity="5.0" effort="1.0"/>
  </joint>
  <link name="l_upper_arm">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0.0505 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.011" length="0.101"/></geometry><material name="link"/></visual>
    <collision><origin xyz="0.0505 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.011" length="0.101"/></geometry></collision>
  </link>
  <joint name="l_shr" type="revolute">
    <parent link="l_shoulder_yaw"/><child link="l_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1.5882" upper="1.5882" velocity="5.0" effort="1.0"/>
  </joint>
  <link name="l_forearm">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.015"/></geometry><material name="joint"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.015"/></geometry></collision>
    <visual><origin xyz="0.05 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.009" length="0.1"/></geometry><material name="link"/></visual>
    <collision><origin xyz="0.05 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.009" length="0.1"/></geometry></collision>
  </link>
  <joint name="l_eb" type="revolute">
    <parent link="l_upper_arm"/><child link="l_forearm"/>
    <origin xyz="0.101 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0071" upper="0.01745" velocity="5.0" effort="1.0"/>
  </joint>
  <link name="l_hand">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.013"/></geometry><material name="joint"/></visual>
    <collision><origin xyz="0 0 0"/><geometry><sphere radius="0.013"/></geometry></collision>
  </link>
  <joint name="l_hand_fixed" type="fixed">
    <parent link="l_forearm"/><child link="l_hand"/>
    <origin xyz="0.100 0 0" rpy="0 0 0"/>
  </joint>
</robot>
