<?xml version="1.0"?>
<!-- Mobile C-arm, book §3.5 and Fig. 1.10, Table 3.2 (P R P R R): J1 lift d1 along z0, J2 "wig-wag" theta2
     about z1 (typical range +-10 deg), J3 horizontal arm d3 along v, J4 angulation theta4 about v, J5 orbital
     rotation theta5 of the C about z4. Offsets a4 = |O3 O4| = 0.15 m and a5 = |O4 O5| = 0.10 m (not isocentric).
     Joint origins are the DH transforms K_{i-1} of shared/spec/kinematics.md section 2; the `beam` link is DH frame 5:
     origin O5 (midpoint between source and detector), z = beam axis u, detector at +u (spec K-A27), source at -u,
     source-to-image distance 1.0 m. The C itself is a half circle of radius 0.5 m about O5 in the x5-z5 plane.
     Limits and speeds are those of a motorised mobile C-arm; `acceleration` on <limit> is a medrob extension. -->
<robot name="carm">
  <!-- medrob: the closed-form model (book Table 3.2), checked against the joint tree on load. -->
  <medrob_kinematics model="carm" a4="0.15" a5="0.1"/>
  <link name="base">
    <inertial>
      <origin xyz="0 -0.45 0.15" rpy="0 0 0"/>
      <mass value="150"/>
      <inertia ixx="10" ixy="0" ixz="0" iyy="10" iyz="0" izz="10"/>
    </inertial>
    <collision>
      <origin xyz="0.000000 -0.500000 0.150000" rpy="0.000000000 0.000000000 0.000000000"/>
      <geometry><box size="0.6 0.8 0.3"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.000000 -0.500000 0.150000" rpy="0.000000000 0.000000000 0.000000000"/>
      <geometry><box size="0.6 0.8 0.3"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.000000 -0.150000 0.550000" rpy="0.000000000 0.000000000 0.000000000"/>
      <geometry><cylinder radius="0.09" length="0.500000"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.000000 -0.150000 0.550000" rpy="0.000000000 0.000000000 0.000000000"/>
      <geometry><cylinder radius="0.09" length="0.500000"/></geometry>
    </visual>
  </link>
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/>
    </inertial>
    <collision>
      <origin xyz="0.000000 -0.100000 0.000000" rpy="0.000000000 0.000000000 0.000000000"/>
      <geometry><box size="0.22 0.3 0.22"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.000000 -0.100000 0.000000" rpy="0.000000000 0.000000000 0.000000000"/>
      <geometry><box size="0.22 0.3 0.22"/></geometry>
    </visual>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
  </link>
  <link name="link_3">
    <inertial>
      <origin xyz="0 0 -0.7" rpy="0 0 0"/>
      <mass value="15"/>
      <inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.3"/>
    </inertial>
    <!-- The physical arm ends at the back of the C, 0.45 m behind O3. -->
    <collision>
      <origin xyz="0 0 -0.75" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.5"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 -0.75" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.5"/></geometry>
    </visual>
  </link>
  <link name="link_4">
    <inertial>
      <origin xyz="0.075 0 0" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <link name="link_5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="60"/>
      <inertia ixx="5" ixy="0" ixz="0" iyy="5" iyz="0" izz="5"/>
    </inertial>
    <collision>
      <origin xyz="-0.466506 -0.025000 -0.000000" rpy="1.570796327 -0.000000000 0.261799388"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.466506 -0.025000 -0.000000" rpy="1.570796327 -0.000000000 0.261799388"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.341506 -0.241506 -0.000000" rpy="1.570796327 -0.000000000 0.785398163"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.341506 -0.241506 -0.000000" rpy="1.570796327 -0.000000000 0.785398163"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.125000 -0.366506 -0.000000" rpy="1.570796327 -0.000000000 1.308996939"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.125000 -0.366506 -0.000000" rpy="1.570796327 -0.000000000 1.308996939"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.125000 -0.366506 0.000000" rpy="1.570796327 0.000000000 1.832595715"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.125000 -0.366506 0.000000" rpy="1.570796327 0.000000000 1.832595715"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.341506 -0.241506 0.000000" rpy="1.570796327 0.000000000 2.356194490"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.341506 -0.241506 0.000000" rpy="1.570796327 0.000000000 2.356194490"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.466506 -0.025000 0.000000" rpy="1.570796327 0.000000000 2.879793266"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.466506 -0.025000 0.000000" rpy="1.570796327 0.000000000 2.879793266"/>
      <geometry><capsule radius="0.045" length="0.258819"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.580000 0.100000 -0.000000" rpy="1.5707963267948966 0 1.5707963267948966"/>
      <geometry><box size="0.22 0.22 0.16"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.580000 0.100000 -0.000000" rpy="1.5707963267948966 0 1.5707963267948966"/>
      <geometry><box size="0.22 0.22 0.16"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.540000 0.100000 0.000000" rpy="1.5707963267948966 0 1.5707963267948966"/>
      <geometry><box size="0.4 0.4 0.08"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.540000 0.100000 0.000000" rpy="1.5707963267948966 0 1.5707963267948966"/>
      <geometry><box size="0.4 0.4 0.08"/></geometry>
    </visual>
  </link>
  <link name="beam">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="source">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="detector">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="lift" type="prismatic">
    <parent link="base"/>
    <child link="link_1"/>
    <origin xyz="0.000000 0.000000 0.000000" rpy="0.000000000 0.000000000 0.000000000"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.550000000" upper="1.250000000" effort="2000" velocity="0.1" acceleration="0.5"/>
  </joint>
  <joint name="wigwag" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.000000 0.000000 0.000000" rpy="0.000000000 0.000000000 0.000000000"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.174532925" upper="0.174532925" effort="200" velocity="0.2" acceleration="1.0"/>
  </joint>
  <joint name="arm" type="prismatic">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.000000 0.000000 0.000000" rpy="-1.570796327 0.000000000 0.000000000"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.400000000" upper="1.000000000" effort="1000" velocity="0.1" acceleration="0.5"/>
  </joint>
  <joint name="angulation" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.000000 0.000000 0.000000" rpy="0.000000000 0.000000000 -1.570796327"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592654" upper="3.141592654" effort="300" velocity="0.5" acceleration="1.0"/>
  </joint>
  <joint name="orbital" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.150000 0.000000 0.000000" rpy="1.570796327 0.000000000 0.000000000"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.745329252" upper="1.745329252" effort="300" velocity="0.5" acceleration="1.0"/>
  </joint>
  <joint name="beam_joint" type="fixed">
    <parent link="link_5"/>
    <child link="beam"/>
    <origin xyz="0.000000 0.100000 0.000000" rpy="1.5707963267948966 0 1.5707963267948966"/>
  </joint>
  <joint name="source_joint" type="fixed">
    <parent link="link_5"/>
    <child link="source"/>
    <origin xyz="-0.500000 0.100000 -0.000000" rpy="1.5707963267948966 0 1.5707963267948966"/>
  </joint>
  <joint name="detector_joint" type="fixed">
    <parent link="link_5"/>
    <child link="detector"/>
    <origin xyz="0.500000 0.100000 0.000000" rpy="1.5707963267948966 0 1.5707963267948966"/>
  </joint>
</robot>
