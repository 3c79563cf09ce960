<?xml version="1.0"?>
<!-- Seven-joint DLR/KUKA-type arm, book §3.3, Table 3.1 (= Table D.1) with the lengths of Table 3.3:
     d1 = 0.340, d3 = 0.400, d5 = 0.400, d7 = 0.111 m, all a_i = 0; ranges ±170° (roll) / ±120° (pitch).
     Joint origins are the DH transforms K_{i-1} = T(a_{i-1}, 0, d_{i-1}) R(x, alpha_{i-1}) of
     shared/spec/kinematics.md §2 ("DH -> URDF mapping"), so the frame after joint i+1's origin is DH frame i
     and the flange link is DH frame 7. T_base = I: the base frame is on the floor (the table has d1).
     Masses and velocity limits are those of a 7 kg-payload lightweight arm of this size;
     `acceleration` (rad/s^2) on <limit> is a medrob extension read by the servo model (other URDF readers ignore it). -->
<robot name="lbr7">
  <!-- medrob: the closed-form model of this arm (book Table 3.1/3.3), checked against the joint tree on load. -->
  <medrob_kinematics model="lbr7" d1="0.340" d3="0.400" d5="0.400" d7="0.111"/>
  <link name="base">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0500" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.01929" ixy="0" ixz="0" iyy="0.01929" iyz="0" izz="0.03025"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.0500" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.1000"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.0500" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.1000"/></geometry>
    </visual>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0.0000 0.0000 0.2100" rpy="0 0 0"/>
      <mass value="3.4"/>
      <inertia ixx="0.02110" ixy="0" ixz="0" iyy="0.02110" iyz="0" izz="0.00956"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.2100" rpy="0 0 0"/>
      <geometry><capsule radius="0.075" length="0.1000"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.2100" rpy="0 0 0"/>
      <geometry><capsule radius="0.075" length="0.1000"/></geometry>
    </visual>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0.0000 -0.0900 0.0000" rpy="0 0 0"/>
      <mass value="3.4"/>
      <inertia ixx="0.02249" ixy="0" ixz="0" iyy="0.00956" iyz="0" izz="0.02249"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 -0.0900 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.075" length="0.1800"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 -0.0900 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.075" length="0.1800"/></geometry>
    </visual>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="0.0000 0.0000 0.2700" rpy="0 0 0"/>
      <mass value="2.8"/>
      <inertia ixx="0.01425" ixy="0" ixz="0" iyy="0.01425" iyz="0" izz="0.00592"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.2600" rpy="0 0 0"/>
      <geometry><capsule radius="0.065" length="0.1200"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.2600" rpy="0 0 0"/>
      <geometry><capsule radius="0.065" length="0.1200"/></geometry>
    </visual>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0.0000 -0.0900 0.0000" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.01691" ixy="0" ixz="0" iyy="0.00570" iyz="0" izz="0.01691"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 -0.0900 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.065" length="0.1800"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 -0.0900 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.065" length="0.1800"/></geometry>
    </visual>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0.0000 0.0000 0.2600" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.00720" ixy="0" ixz="0" iyy="0.00720" iyz="0" izz="0.00306"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.2550" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.1300"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.2550" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.1300"/></geometry>
    </visual>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="0.0000 -0.0200 0.0000" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.00312" ixy="0" ixz="0" iyy="0.00324" iyz="0" izz="0.00312"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 -0.0150 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.0300"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 -0.0150 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.0300"/></geometry>
    </visual>
  </link>
  <link name="link_7">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0900" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00016" ixy="0" ixz="0" iyy="0.00016" iyz="0" izz="0.00024"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.0905" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.0410"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.0905" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.0410"/></geometry>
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
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="176" velocity="1.483" acceleration="5.0"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.0 0 0.34" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.094395" upper="2.094395" effort="176" velocity="1.483" acceleration="5.0"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.0 0 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="110" velocity="1.745" acceleration="6.0"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.0 0 0.4" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.094395" upper="2.094395" effort="110" velocity="1.309" acceleration="6.0"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.0 0 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="110" velocity="2.269" acceleration="8.0"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.0 0 0.4" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.094395" upper="2.094395" effort="40" velocity="2.356" acceleration="8.0"/>
  </joint>
  <joint name="joint_7" type="revolute">
    <parent link="link_6"/>
    <child link="link_7"/>
    <origin xyz="0.0 0 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="40" velocity="2.356" acceleration="8.0"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="link_7"/>
    <child link="flange"/>
    <origin xyz="0.0 0 0.111" rpy="0 0 0"/>
  </joint>
</robot>
