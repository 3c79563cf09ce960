<?xml version="1.0"?>
<!-- Six-joint elbow manipulator with spherical wrist, book §3.2 and Table C.1, with the lengths of
     shared/spec/kinematics.md §7.3: a2 = 0.400, d4 = 0.350, d6 = 0.100 m.
     Joint origins are the DH transforms K_{i-1} = T(a_{i-1}, 0, d_{i-1}) R(x, alpha_{i-1}) of
     shared/spec/kinematics.md §2 ("DH -> URDF mapping"); the flange link is DH frame 6.
     The book puts the base frame S_0 at the shoulder; here T_base = T(0, 0, 0.45): the pedestal
     foot is the URDF root and the shoulder is 0.45 m above it.
     Masses and limits are those of a 6 kg-payload industrial arm of this size;
     `acceleration` (rad/s^2) on <limit> is a medrob extension read by the servo model (other URDF readers ignore it). -->
<robot name="elbow6">
  <!-- medrob: the closed-form model of this arm (book Table C.1), checked against the joint tree on load. -->
  <medrob_kinematics model="elbow6" a2="0.400" d4="0.350" d6="0.100" base_xyz="0 0 0.45"/>
  <link name="base">
    <inertial>
      <origin xyz="0.0000 0.0000 0.1650" rpy="0 0 0"/>
      <mass value="12.0"/>
      <inertia ixx="0.15210" ixy="0" ixz="0" iyy="0.15210" iyz="0" izz="0.08640"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.1650" rpy="0 0 0"/>
      <geometry><cylinder radius="0.12" length="0.3300"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.1650" rpy="0 0 0"/>
      <geometry><cylinder radius="0.12" length="0.3300"/></geometry>
    </visual>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="6.0"/>
      <inertia ixx="0.03215" ixy="0" ixz="0" iyy="0.02430" iyz="0" izz="0.03215"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.09" length="0.1200"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.09" length="0.1200"/></geometry>
    </visual>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0.2000 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.01056" ixy="0" ixz="0" iyy="0.07195" iyz="0" izz="0.07195"/>
    </inertial>
    <collision>
      <origin xyz="0.2000 0.0000 0.0000" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.065" length="0.2800"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.2000 0.0000 0.0000" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.065" length="0.2800"/></geometry>
    </visual>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="0.0000 -0.0700 0.0000" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.01058" ixy="0" ixz="0" iyy="0.00450" iyz="0" izz="0.01058"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 -0.0750 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.1500"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 -0.0750 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.1500"/></geometry>
    </visual>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0.0000 0.0000 0.2400" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.00598" ixy="0" ixz="0" iyy="0.00598" iyz="0" izz="0.00225"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.2350" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.1300"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.2350" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.1300"/></geometry>
    </visual>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0.0000 -0.0100 0.0000" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00083" ixy="0" ixz="0" iyy="0.00081" iyz="0" izz="0.00083"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 -0.0150 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.045" length="0.0300"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 -0.0150 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.045" length="0.0300"/></geometry>
    </visual>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0800" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00013" ixy="0" ixz="0" iyy="0.00013" iyz="0" izz="0.00018"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.0800" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.0400"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.0800" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.0400"/></geometry>
    </visual>
  </link>
  <link name="flange">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.45" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="330" velocity="2.0" acceleration="8.0"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.0 0 0.0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.094395" upper="2.094395" effort="330" velocity="2.0" acceleration="8.0"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.4 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.617994" upper="2.617994" effort="150" velocity="2.5" acceleration="10.0"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.0 0 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141593" upper="3.141593" effort="60" velocity="4.0" acceleration="15.0"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.0 0 0.35" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.181662" upper="2.181662" effort="60" velocity="4.0" acceleration="15.0"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.0 0 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141593" upper="3.141593" effort="30" velocity="5.0" acceleration="20.0"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0.0 0 0.1" rpy="0 0 0"/>
  </joint>
</robot>
