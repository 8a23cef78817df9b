<?xml version="1.0"?>
<!--
  paper4dof: the P-R-R-R arm of the paper, as fixed by spec §1 (values marked * in the spec are
  not in the paper). World frame = base frame, z up, gravity (0, 0, -9.81).
  Inertias are about each link's centre of mass (Table 1 read as kg·dm² = 0.01 kg·m²).
  Tool tip: p = ((l2 + L c3) c2, (l2 + L c3) s2, -0.6 + q1 + l1 - L s3), L = l3 + 0.10.
  Limits: effort = N·K_T·(48 V / 11.5 Ω), velocity = 48 V / (K_e·N) (spec §2).
-->
<robot name="paper4dof">
  <link name="world"/>
  <link name="base_link"/>
  <joint name="base_joint" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- joint1: prismatic along z, origin (0, 0, -0.60)* -->
  <joint name="joint1" type="prismatic">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 -0.6" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.7" effort="354.6" velocity="0.6"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.75"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>

  <!-- joint2: revolute about z, origin (0, 0, l1 = 0.1731) -->
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.1731" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="88.65" velocity="2.4"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.1151 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.028" iyz="0" izz="0.03"/>
    </inertial>
  </link>

  <!-- joint3: revolute about z, origin (l2 = 0.11229, 0, 0), rpy (-pi/2, -pi/2, 0):
       horizontal axis, q3 > 0 pitches link 3 downwards -->
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.11229 0 0" rpy="-1.5707963267948966 -1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.1" upper="3.0" effort="88.65" velocity="2.4"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0.2301 0" rpy="0 0 0"/>
      <mass value="9.165"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.04"/>
    </inertial>
  </link>

  <!-- joint4: revolute about z, origin (0, l3 = 0.1769, 0), rpy (-pi/2, 0, 0); locked at 0 in
       the paper's experiment (hfpc option: lock joint4=0) -->
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0.1769 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="88.65" velocity="2.4"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="1.151"/>
      <inertia ixx="0.07" ixy="0" ixz="0" iyy="0.07" iyz="0" izz="0.09165"/>
    </inertial>
  </link>

  <!-- tool tip: 0.10 m along link4's z axis*, massless -->
  <joint name="tool_joint" type="fixed">
    <parent link="link4"/>
    <child link="tool_tip"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
  </joint>
  <link name="tool_tip"/>

  <!-- Gear ratios N (spec §2): 40 rad/m (0.157 m/rev lead screw), 10, 10, 10 -->
  <transmission name="joint1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor1"><mechanicalReduction>40</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor2"><mechanicalReduction>10</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor3"><mechanicalReduction>10</mechanicalReduction></actuator>
  </transmission>
  <transmission name="joint4_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint4"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="motor4"><mechanicalReduction>10</mechanicalReduction></actuator>
  </transmission>
</robot>
