<?xml version="1.0"?>
<!-- A valid 3-joint serial chain for nq != nv tests: joint1 is continuous (nq 2, nv 1),
     joint2 prismatic, joint3 revolute, so nq = 4 and nv = 3; `tool` is a fixed frame at the tip.
     Inertias are those of uniform solids about their centres of mass:
     link1 cylinder r 0.05 h 0.3 m 3 kg, link2 box 0.4 x 0.06 x 0.06 m 1.5 kg,
     link3 box 0.25 x 0.04 x 0.04 m 0.8 kg. -->
<robot name="chain_continuous_prismatic">
  <link name="world"/>
  <joint name="base_mount" type="fixed">
    <parent link="world"/>
    <child link="base"/>
  </joint>
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.025"/>
      <geometry><cylinder radius="0.08" length="0.05"/></geometry>
    </visual>
  </link>

  <!-- Turret: spins without limit about the vertical axis. -->
  <joint name="joint1" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <axis xyz="0 0 1"/>
    <limit effort="100" velocity="5"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.15"/>
      <mass value="3"/>
      <inertia ixx="0.024375" ixy="0" ixz="0" iyy="0.024375" iyz="0" izz="0.00375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </visual>
  </link>

  <!-- Horizontal slide along the turret's x axis. -->
  <joint name="joint2" type="prismatic">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.3"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.4" effort="100" velocity="0.5"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.2 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0009" ixy="0" ixz="0" iyy="0.02045" iyz="0" izz="0.02045"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0"/>
      <geometry><box size="0.4 0.06 0.06"/></geometry>
    </visual>
  </link>

  <!-- Wrist pitch about y (gravity acts on it). -->
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="50" velocity="3"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.125 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.000213333" ixy="0" ixz="0" iyy="0.004273333" iyz="0" izz="0.004273333"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0"/>
      <geometry><box size="0.25 0.04 0.04"/></geometry>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.25 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
