<?xml version="1.0"?>
<!-- A three-link arm whose wrist is two coaxial joints with a near-massless link between them
     (icub-models' iCubLisboa01 neck has such a direction): turning wrist_a one way and wrist_b the
     other moves only that link's 1e-9 kg m², so H's coupling λ_max(H⁻¹ diag H) is about 1e6 at
     every posture and the gain rule's shared ω would be a millionth of its rate. -->
<robot name="coaxial_wrist">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0.15 0 0"/><mass value="2.0"/><inertia ixx="0.002" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="80" velocity="3"/>
  </joint>
  <link name="fore">
    <inertial><origin xyz="0.15 0 0"/><mass value="1.0"/><inertia ixx="0.001" iyy="0.008" izz="0.008" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="3"/>
  </joint>
  <link name="spacer">
    <inertial><mass value="1e-4"/><inertia ixx="1e-9" iyy="1e-9" izz="1e-9" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wrist_a" type="revolute">
    <parent link="fore"/><child link="spacer"/><origin xyz="0.3 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="3"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0.05 0.04 0"/><mass value="0.5"/><inertia ixx="0.0005" iyy="0.0005" izz="0.0005" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wrist_b" type="revolute">
    <parent link="spacer"/><child link="hand"/><axis xyz="1 0 0"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="3"/>
  </joint>
</robot>
