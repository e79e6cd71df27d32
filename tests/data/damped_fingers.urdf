<?xml version="1.0"?>
<!-- Two light gripper fingers whose damping holds them: D T / H = 30 at T = 1 ms (the fingers of
     MuJoCo's grippers, e.g. robosuite's Jaco hand: 10 g, damping 0.15 N m s/rad). -->
<robot name="damped_fingers">
  <link name="palm">
    <inertial><mass value="0.2"/><origin xyz="0 0 0.01"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="finger_left" type="revolute">
    <parent link="palm"/><child link="left"/><origin xyz="0.02 0 0.02"/><axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="0.5" effort="5" velocity="5"/><dynamics damping="0.15"/>
  </joint>
  <link name="left">
    <inertial><mass value="0.01"/><origin xyz="0 0 0.02"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="finger_right" type="revolute">
    <parent link="palm"/><child link="right"/><origin xyz="-0.02 0 0.02"/><axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="0.5" effort="5" velocity="5"/><dynamics damping="0.15"/>
  </joint>
  <link name="right">
    <inertial><mass value="0.01"/><origin xyz="0 0 0.02"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
</robot>
