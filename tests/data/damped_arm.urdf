<?xml version="1.0"?>
<!-- A light two-link arm whose joint damping carries most of its load (1 N m s/rad on links of
     0.3 and 0.2 kg, as on iCub's arm): the damping load D q̇_d is what the NSMC must learn. -->
<robot name="damped_arm">
  <link name="base"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="10"/><dynamics damping="1.0"/>
  </joint>
  <link name="upper">
    <inertial><mass value="0.3"/><origin xyz="0.08 0 0"/><inertia ixx="1e-4" iyy="6e-4" izz="6e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="0.16 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="10"/><dynamics damping="1.0"/>
  </joint>
  <link name="fore">
    <inertial><mass value="0.2"/><origin xyz="0.07 0 0"/><inertia ixx="5e-5" iyy="3e-4" izz="3e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="tip_joint" type="fixed"><parent link="fore"/><child link="tip"/><origin xyz="0.14 0 0"/></joint>
  <link name="tip"/>
</robot>
