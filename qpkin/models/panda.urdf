<?xml version="1.0"?>
<robot name="panda">
  <!--
    Franka Emika Panda arm (no hand), kinematic model for qpkin.
    Body frames are the Craig (modified) DH frames of the Franka Control Interface
    documentation: child pos = (a, -sin(alpha) d, cos(alpha) d), quat = RotX(alpha).
      joint  a        d      alpha
      1      0        0.333  0
      2      0        0      -pi/2
      3      0        0.316  pi/2
      4      0.0825   0      pi/2
      5     -0.0825   0.384  -pi/2
      6      0        0      pi/2
      7      0.088    0      pi/2
      flange 0        0.107  0
    tcp = flange * Tz(0.1034) * Rz(-pi/4) (Franka Hand TCP). Masses approximate the
    published link masses; COMs/inertias are box approximations. See README.md.
  -->
  <!-- read by MuJoCo's URDF importer, ignored by other URDF parsers -->
  <mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>
  <material name="panda_color"><color rgba="0.95 0.95 0.95 1"/></material>
  <link name="link0">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.63"/>
      <inertia ixx="0.004053" ixy="0" ixz="0" iyy="0.004053" iyz="0" izz="0.002058"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1"/></geometry>
      <material name="panda_color"/>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 -0.0865" rpy="0 0 0"/>
      <mass value="4.97"/>
      <inertia ixx="0.07661" ixy="0" ixz="0" iyy="0.07661" iyz="0" izz="0.01193"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1465" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.173"/></geometry>
      <material name="panda_color"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="panda_color"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="link0"/>
    <child link="link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 -0.08 0" rpy="0 0 0"/>
      <mass value="0.65"/>
      <inertia ixx="0.007367" ixy="0" ixz="0" iyy="0.0039" iyz="0" izz="0.005027"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="panda_color"/>
    </visual>
    <visual>
      <origin xyz="0 -0.08 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.16"/></geometry>
      <material name="panda_color"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.0388 0 -0.078" rpy="0 0 0"/>
      <mass value="3.23"/>
      <inertia ixx="0.02438" ixy="0" ixz="0" iyy="0.031" iyz="0" izz="0.01438"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.078" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.156"/></geometry>
      <material name="panda_color"/>
    </visual>
    <visual>
      <origin xyz="0.04125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.0825"/></geometry>
      <material name="panda_color"/>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="-0.0413 0.067 0" rpy="0 0 0"/>
      <mass value="3.59"/>
      <inertia ixx="0.03229" ixy="0" ixz="0" iyy="0.02557" iyz="0" izz="0.0289"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.11"/></geometry>
      <material name="panda_color"/>
    </visual>
    <visual>
      <origin xyz="-0.04125 0 0" rpy="0 -1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.0825"/></geometry>
      <material name="panda_color"/>
    </visual>
    <visual>
      <origin xyz="-0.0825 0.067 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.134"/></geometry>
      <material name="panda_color"/>
    </visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <mass value="1.23"/>
      <inertia ixx="0.01025" ixy="0" ixz="0" iyy="0.01025" iyz="0" izz="0.00205"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
      <material name="panda_color"/>
    </visual>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0.0415 0 0" rpy="0 0 0"/>
      <mass value="1.67"/>
      <inertia ixx="0.006958" ixy="0" ixz="0" iyy="0.01023" iyz="0" izz="0.006052"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="panda_color"/>
    </visual>
    <visual>
      <origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.088"/></geometry>
      <material name="panda_color"/>
    </visual>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.0335" rpy="0 0 0"/>
      <mass value="0.74"/>
      <inertia ixx="0.003572" ixy="0" ixz="0" iyy="0.003572" iyz="0" izz="0.0007893"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0335" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.147"/></geometry>
      <material name="panda_color"/>
    </visual>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="elbow"/>
  <joint name="link4_to_elbow" type="fixed">
    <parent link="link4"/>
    <child link="elbow"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>
  <joint name="link7_to_flange" type="fixed">
    <parent link="link7"/>
    <child link="flange"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
  <joint name="flange_to_tcp" type="fixed">
    <parent link="flange"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 -0.7853981633974483"/>
  </joint>
</robot>
