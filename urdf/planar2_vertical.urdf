<?xml version="1.0"?>
<!-- The paper's 2-DOF planar arm turned into the vertical x-z plane (gravity acts).
     Parameters of the paper's experiment (docs/method.md): m1 = 7.19 kg, m2 = 1.89 kg,
     l1 = 0.5 m, l2 = 0.35 m, lc1 = 0.19 m, lc2 = 0.12 m, I1 = 0.02 kg m^2, I2 = 0.016 kg m^2
     (about each link's centre of mass, around the joint axis). The off-axis moments only
     keep the inertia physically valid (triangle inequality); planar motion never excites them.
     The base is rolled by +90 deg about x, so the joint axes point along -y and the arm moves in the x-z plane. -->
<robot name="planar2_vertical">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link1_orange"><color rgba="0.95 0.45 0.10 1"/></material>
  <material name="link2_blue"><color rgba="0.15 0.45 0.90 1"/></material>

  <link name="world"/>
  <joint name="base_mount" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.05"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="200" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.19 0 0"/>
      <mass value="7.19"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0"/>
      <geometry><box size="0.5 0.05 0.05"/></geometry>
      <material name="link1_orange"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="100" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.12 0 0"/>
      <mass value="1.89"/>
      <inertia ixx="0.016" ixy="0" ixz="0" iyy="0.016" iyz="0" izz="0.016"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0.05"/>
      <geometry><box size="0.35 0.04 0.04"/></geometry>
      <material name="link2_blue"/>
    </visual>
  </link>

  <!-- The end-effector frame at the tip of link 2 (l2 = 0.35 m). -->
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.35 0 0"/>
  </joint>
  <link name="tool">
    <visual>
      <origin xyz="0 0 0.05"/>
      <geometry><sphere radius="0.025"/></geometry>
      <material name="link2_blue"/>
    </visual>
  </link>
</robot>
