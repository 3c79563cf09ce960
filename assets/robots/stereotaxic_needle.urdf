<?xml version="1.0"?>
<!-- The needle mechanism of a stereotaxic frame (book §1.1.3, Fig. 1.13-1.14, Ex. 1.1; spec kinematics.md §3.9,
     registration.md §9.4), mounted on the frame base (part A): the base link is the frame's coordinate system
     (origin at the frame base's centroid, z along the localizer rods). J1-J3 translate the revolute centre along
     the frame's x, y, z; theta4 turns about x and theta5 about -y, so the needle runs from the centre along
     e = R(x, theta4) R(y, -theta5) e_x = (cos t5, -sin t4 sin t5, cos t4 sin t5) to its tip 0.1 m away (eq. 1.3,
     R = 100 mm). The flange is the needle's tip, its z along the needle. The mechanism touches nothing in the
     simulation (visual geometry only): the needle goes into the head, which physics would push away.
     Limits and speeds are those of a motorised stereotaxic frame; `acceleration` on <limit> is a medrob
     extension. -->
<robot name="stereotaxic_needle">
  <!-- medrob: the closed-form model (eq. 1.3 with the prismatic offset), checked against the joint tree on load. -->
  <medrob_kinematics model="stereotaxic" radius="0.1"/>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.07 0" rpy="0 0 0"/>
      <geometry><box size="0.24 0.02 0.02"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0.13 0" rpy="0 0 0"/>
      <geometry><box size="0.24 0.02 0.02"/></geometry>
    </visual>
    <visual>
      <origin xyz="-0.11 0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.2 0.02"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.11 0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.2 0.02"/></geometry>
    </visual>
  </link>
  <link name="slide_x">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <link name="slide_y">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <link name="slide_z">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
    </visual>
  </link>
  <link name="arc">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.003" length="0.06"/></geometry>
    </visual>
  </link>
  <link name="needle_holder">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.0009" length="0.1"/></geometry>
    </visual>
  </link>
  <link name="flange"/>
  <joint name="t1" type="prismatic">
    <parent link="base"/>
    <child link="slide_x"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.15" upper="0.15" effort="200" velocity="0.1" acceleration="0.5"/>
  </joint>
  <joint name="t2" type="prismatic">
    <parent link="slide_x"/>
    <child link="slide_y"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.1" upper="0.25" effort="200" velocity="0.1" acceleration="0.5"/>
  </joint>
  <joint name="t3" type="prismatic">
    <parent link="slide_y"/>
    <child link="slide_z"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.05" upper="0.35" effort="200" velocity="0.1" acceleration="0.5"/>
  </joint>
  <joint name="theta4" type="revolute">
    <parent link="slide_z"/>
    <child link="arc"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="20" velocity="0.5" acceleration="1.0"/>
  </joint>
  <joint name="theta5" type="revolute">
    <parent link="arc"/>
    <child link="needle_holder"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="3.141592653589793" effort="20" velocity="0.5" acceleration="1.0"/>
  </joint>
  <joint name="tip" type="fixed">
    <parent link="needle_holder"/>
    <child link="flange"/>
    <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
