<?xml version="1.0"?>
<!-- A six-axis arm whose link inertias fall from 5.8 kg to a 79 g wrist, with no effort limits
     (effort="0"): the masses, centres of mass, principal moments and joint limits of an
     industrial KUKA KR5 description, rounded to three digits. H_jj spans 2.7 down to 3e-5 kg m²;
     the wrist's cross paths (tests/test_default_experiment.py) diverged the NSMC within 10 ms. -->
<robot name="light_wrist">
<link name="base"/>
<link name="l1">
  <inertial>
  <origin xyz="0.036 0.0078 -0.0865"/>
  <mass value="5.77"/>
  <inertia ixx="0.0327" iyy="0.0374" izz="0.0349" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  </link>
<joint name="j1" type="revolute">
  <parent link="base"/>
  <child link="l1"/>
  <origin rpy="3.141592653589793 0 0" xyz="0 0 0.4"/>
  <axis xyz="0 0 1"/>
  <limit effort="0" lower="-2.705" upper="2.705" velocity="3"/>
  </joint>
<link name="l2">
  <inertial>
  <origin xyz="0.0061 0.0401 -0.115"/>
  <mass value="4.65"/>
  <inertia ixx="0.0663" iyy="0.0704" izz="0.0103" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  </link>
<joint name="j2" type="revolute">
  <parent link="l1"/>
  <child link="l2"/>
  <origin rpy="1.5707963267948966 0 0" xyz="0.18 0 0"/>
  <axis xyz="0 0 1"/>
  <limit effort="0" lower="-3.1416" upper="1.1345" velocity="3"/>
  </joint>
<link name="l3">
  <inertial>
  <origin xyz="0.0755 -0.0465 -0.0051"/>
  <mass value="4.36"/>
  <inertia ixx="0.0202" iyy="0.0247" izz="0.0178" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  </link>
<joint name="j3" type="revolute">
  <parent link="l2"/>
  <child link="l3"/>
  <origin rpy="0 0 0" xyz="0.6 0 0"/>
  <axis xyz="0 0 1"/>
  <limit effort="0" lower="-0.2618" upper="2.7576" velocity="3"/>
  </joint>
<link name="l4">
  <inertial>
  <origin xyz="0.0857 -0.0015 -0.0027"/>
  <mass value="2.07"/>
  <inertia ixx="0.00445" iyy="0.00883" izz="0.0101" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  </link>
<joint name="j4" type="revolute">
  <parent link="l3"/>
  <child link="l4"/>
  <origin rpy="0 -1.5707963267948966 0" xyz="0 -0.12 0"/>
  <axis xyz="0 0 1"/>
  <limit effort="0" lower="-6.1087" upper="6.1087" velocity="3"/>
  </joint>
<link name="l5">
  <inertial>
  <origin xyz="0 0 0"/>
  <mass value="0.328"/>
  <inertia ixx="0.000222" iyy="0.000321" izz="0.000276" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  </link>
<joint name="j5" type="revolute">
  <parent link="l4"/>
  <child link="l5"/>
  <origin rpy="0 1.5707963267948966 0" xyz="0 0 -0.62"/>
  <axis xyz="0 0 1"/>
  <limit effort="0" lower="-2.2689" upper="2.2689" velocity="3"/>
  </joint>
<link name="l6">
  <inertial>
  <origin xyz="0.0098 0 0"/>
  <mass value="0.079"/>
  <inertia ixx="3.53e-05" iyy="2.3e-05" izz="2.29e-05" ixy="0" ixz="0" iyz="0"/>
  </inertial>
  </link>
<joint name="j6" type="revolute">
  <parent link="l5"/>
  <child link="l6"/>
  <origin rpy="0 -1.5707963267948966 0" xyz="0 0 0"/>
  <axis xyz="0 0 1"/>
  <limit effort="0" lower="-6.1087" upper="6.1087" velocity="3"/>
  </joint>
<link name="tool0"/>
  <joint name="j6-tool0" type="fixed">
  <parent link="l6"/>
  <child link="tool0"/>
  <origin xyz="0 0 -0.115"/>
  </joint>
</robot>
