<?xml version="1.0"?>
<!-- A small six-joint elbow manipulator (a replicator of motion replication, book ch. 9): the
     shipped elbow6 at half its size (book Table C.1 with a2 = 0.200, d4 = 0.175, d6 = 0.050 m,
     shoulder 0.225 m above the pedestal foot), masses an eighth, inertias a thirty-second,
     efforts an eighth. Generated from elbow6.urdf by scaling; the joint origins are the DH
     transforms as there. -->
<robot name="elbow6_small">
  <!-- medrob: the closed-form model of this arm (book Table C.1), checked against the joint tree on load. -->
  <medrob_kinematics model="elbow6" a2="0.200" d4="0.175" d6="0.050" base_xyz="0 0 0.225"/>
  <link name="base">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0825" rpy="0 0 0"/>
      <mass value="1.5000"/>
      <inertia ixx="4.753e-03" ixy="0" ixz="0" iyy="4.753e-03" iyz="0" izz="2.700e-03"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.0825" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0600" length="0.1650"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.0825" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0600" length="0.1650"/></geometry>
    </visual>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="0.7500"/>
      <inertia ixx="1.005e-03" ixy="0" ixz="0" iyy="7.594e-04" iyz="0" izz="1.005e-03"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.0450" length="0.0600"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.0450" length="0.0600"/></geometry>
    </visual>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0.1000 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="0.6250"/>
      <inertia ixx="3.300e-04" ixy="0" ixz="0" iyy="2.248e-03" iyz="0" izz="2.248e-03"/>
    </inertial>
    <collision>
      <origin xyz="0.1000 0.0000 0.0000" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.0325" length="0.1400"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.1000 0.0000 0.0000" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.0325" length="0.1400"/></geometry>
    </visual>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="0.0000 -0.0350 0.0000" rpy="0 0 0"/>
      <mass value="0.3125"/>
      <inertia ixx="3.306e-04" ixy="0" ixz="0" iyy="1.406e-04" iyz="0" izz="3.306e-04"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 -0.0375 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.0300" length="0.0750"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 -0.0375 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.0300" length="0.0750"/></geometry>
    </visual>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0.0000 0.0000 0.1200" rpy="0 0 0"/>
      <mass value="0.2250"/>
      <inertia ixx="1.869e-04" ixy="0" ixz="0" iyy="1.869e-04" iyz="0" izz="7.031e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.1175" rpy="0 0 0"/>
      <geometry><capsule radius="0.0250" length="0.0650"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.1175" rpy="0 0 0"/>
      <geometry><capsule radius="0.0250" length="0.0650"/></geometry>
    </visual>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0.0000 -0.0050 0.0000" rpy="0 0 0"/>
      <mass value="0.1000"/>
      <inertia ixx="2.594e-05" ixy="0" ixz="0" iyy="2.531e-05" iyz="0" izz="2.594e-05"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 -0.0075 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.0225" length="0.0150"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 -0.0075 0.0000" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.0225" length="0.0150"/></geometry>
    </visual>
  </link>
  <link name="link_6">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0400" rpy="0 0 0"/>
      <mass value="0.0375"/>
      <inertia ixx="4.062e-06" ixy="0" ixz="0" iyy="4.062e-06" iyz="0" izz="5.625e-06"/>
    </inertial>
    <collision>
      <origin xyz="0.0000 0.0000 0.0400" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0175" length="0.0200"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.0000 0.0000 0.0400" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0175" length="0.0200"/></geometry>
    </visual>
  </link>
  <link name="flange">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0000" rpy="0 0 0"/>
      <mass value="0.0013"/>
      <inertia ixx="3.125e-08" ixy="0" ixz="0" iyy="3.125e-08" iyz="0" izz="3.125e-08"/>
    </inertial>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base"/>
    <child link="link_1"/>
    <origin xyz="0.0000 0.0000 0.2250" rpy="0 0 0"/>
    <axis xyz="0.0000 0.0000 0.5000"/>
    <limit lower="-2.967060" upper="2.967060" effort="41.2" velocity="2.0" acceleration="8.0"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.0000 0.0000 0.0000" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0.0000 0.0000 0.5000"/>
    <limit lower="-2.094395" upper="2.094395" effort="41.2" velocity="2.0" acceleration="8.0"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.2000 0.0000 0.0000" rpy="0 0 0"/>
    <axis xyz="0.0000 0.0000 0.5000"/>
    <limit lower="-2.617994" upper="2.617994" effort="18.8" velocity="2.5" acceleration="10.0"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.0000 0.0000 0.0000" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0.0000 0.0000 0.5000"/>
    <limit lower="-3.141593" upper="3.141593" effort="7.5" velocity="4.0" acceleration="15.0"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.0000 0.0000 0.1750" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0.0000 0.0000 0.5000"/>
    <limit lower="-2.181662" upper="2.181662" effort="7.5" velocity="4.0" acceleration="15.0"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.0000 0.0000 0.0000" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0.0000 0.0000 0.5000"/>
    <limit lower="-3.141593" upper="3.141593" effort="3.8" velocity="5.0" acceleration="20.0"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0.0000 0.0000 0.0500" rpy="0 0 0"/>
  </joint>
</robot>
