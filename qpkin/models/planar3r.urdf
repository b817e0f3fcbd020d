<?xml version="1.0"?>
<robot name="planar3r">
  <!--
    Planar 3R arm (synthetic test robot): three revolute joints about z, links
    0.4, 0.3, 0.2 m along x, moving in the x-y plane (gravity is along the joint axes).
  -->
  <!-- read by MuJoCo's URDF importer, ignored by other URDF parsers -->
  <mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>
  <material name="planar3r_color"><color rgba="0.3 0.5 0.9 1"/></material>
  <link name="link0">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001233" ixy="0" ixz="0" iyy="0.001233" iyz="0" izz="0.0008333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.04"/></geometry>
      <material name="planar3r_color"/>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.1925 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.002167" ixy="0" ixz="0" iyy="0.01965" iyz="0" izz="0.01855"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
      <material name="planar3r_color"/>
    </visual>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.025" length="0.4"/></geometry>
      <material name="planar3r_color"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="link0"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" velocity="2" effort="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.1425 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.001453" ixy="0" ixz="0" iyy="0.009528" iyz="0" izz="0.008728"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="planar3r_color"/>
    </visual>
    <visual>
      <origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.3"/></geometry>
      <material name="planar3r_color"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" velocity="2" effort="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.0925 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00075" ixy="0" ixz="0" iyy="0.003101" iyz="0" izz="0.002651"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="planar3r_color"/>
    </visual>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.2"/></geometry>
      <material name="planar3r_color"/>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" velocity="2" effort="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="elbow"/>
  <joint name="link2_to_elbow" type="fixed">
    <parent link="link2"/>
    <child link="elbow"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
  <joint name="link3_to_tcp" type="fixed">
    <parent link="link3"/>
    <child link="tcp"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
</robot>
