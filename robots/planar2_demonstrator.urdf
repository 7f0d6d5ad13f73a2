<?xml version="1.0"?>
<!-- The 2-DOF planar demonstrator of the paper's Figs. 1-2. Both joints rotate about z, so the
     arm moves in the x-y plane; at zero angles it lies along +x. Link lengths: upper link
     0.30 m, forearm 0.25 m; the imitator (0.25 m / 0.30 m) has them the other way round, so the
     two share a reach of 0.55 m but need different joint angles for the same hand path
     (the embodiment difference of Fig. 2). Units: m, rad, rad/s. End-effector frame: hand. -->
<robot name="planar2_demonstrator">
  <link name="base">
    <inertial><origin xyz="0 0 0"/><mass value="1.0"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <link name="upper_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" velocity="3.0" effort="1.0"/>
  </joint>
  <link name="forearm">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <!-- The elbow stops short of folding the forearm back onto the upper link. -->
  <joint name="elbow" type="revolute">
    <parent link="upper_link"/><child link="forearm"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.7925" upper="2.7925" velocity="3.0" effort="1.0"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0 0 0"/><mass value="0.01"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  </link>
  <joint name="hand_fixed" type="fixed">
    <parent link="forearm"/><child link="hand"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
</robot>
