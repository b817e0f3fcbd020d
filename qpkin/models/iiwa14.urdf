<?xml version="1.0"?>
<robot name="iiwa14">
  <!--
    KUKA LBR iiwa 14 R820, kinematic model for qpkin.
    Axis offsets: base->A2 0.36 m, A2->A4 0.42 m, A4->A6 0.40 m, A6->flange 0.126 m.
    Body origins split these lengths as in the KUKA-derived iiwa description
    (0.1575+0.2025, 0.2045+0.2155, 0.1845+0.2155, 0.081+0.045). At q = 0 the arm is
    straight up, A2/A6 rotate about +y and A4 about -y. Masses approximate, inertias
    are box approximations. See README.md.
  -->
  <!-- read by MuJoCo's URDF importer, ignored by other URDF parsers -->
  <mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>
  <material name="iiwa14_color"><color rgba="1 0.45 0.1 1"/></material>
  <link name="link0">
    <inertial>
      <origin xyz="0 0 0.0788" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.06096" ixy="0" ixz="0" iyy="0.06096" iyz="0" izz="0.027"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.1575"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.1013" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.04564" ixy="0" ixz="0" iyy="0.04564" iyz="0" izz="0.01307"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2025"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="link0"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.4835298641951802" effort="320"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0.1022 0" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.06569" ixy="0" ixz="0" iyy="0.03267" iyz="0" izz="0.04609"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
    <visual>
      <origin xyz="0 0.10225 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2045"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.2025" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.4835298641951802" effort="320"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.1077" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.03407" ixy="0" ixz="0" iyy="0.03407" iyz="0" izz="0.00845"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2155"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0.2045 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="1.7453292519943295" effort="176"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0.0922 0" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.03746" ixy="0" ixz="0" iyy="0.01901" iyz="0" izz="0.02606"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.13"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
    <visual>
      <origin xyz="0 0.09225 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1845"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="1.3089969389957472" effort="176"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.1077" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.01799" ixy="0" ixz="0" iyy="0.01799" iyz="0" izz="0.00408"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2155"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0.1845 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="2.2689280275926285" effort="110"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0.038 0" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.0144" ixy="0" ixz="0" iyy="0.0108" iyz="0" izz="0.007922"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
    <visual>
      <origin xyz="0 0.0405 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.081"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" velocity="2.356194490192345" effort="40"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0006581" ixy="0" ixz="0" iyy="0.0006581" iyz="0" izz="0.000405"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.045"/></geometry>
      <material name="iiwa14_color"/>
    </visual>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0.081 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261909900763" upper="3.0543261909900763" velocity="2.356194490192345" effort="40"/>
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
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
  <joint name="flange_to_tcp" type="fixed">
    <parent link="flange"/>
    <child link="tcp"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
