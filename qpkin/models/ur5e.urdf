<?xml version="1.0"?>
<robot name="ur5e">
  <!--
    Universal Robots UR5e, kinematic model for qpkin.
    Standard DH (UR published): d1=0.1625 a2=-0.425 a3=-0.3922 d4=0.1333 d5=0.0997
    d6=0.0996, alpha = (pi/2, 0, 0, pi/2, -pi/2, 0). Body link_i = DH frame i-1
    rotated by theta_i; base_link is the UR controller's base frame (the ROS
    ur_description 'base_link' is this frame rotated by pi about z). flange = tcp =
    tool0. Masses from the UR5e datasheet/URDF; inertias are box approximations.
  -->
  <!-- read by MuJoCo's URDF importer, ignored by other URDF parsers -->
  <mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>
  <material name="ur5e_color"><color rgba="0.6 0.7 0.8 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.0267" ixy="0" ixz="0" iyy="0.0267" iyz="0" izz="0.015"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.09"/></geometry>
      <material name="ur5e_color"/>
    </visual>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 -0.0063" rpy="0 0 0"/>
      <mass value="3.761"/>
      <inertia ixx="0.0245" ixy="0" ixz="0" iyy="0.0245" iyz="0" izz="0.009026"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.00625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1325"/></geometry>
      <material name="ur5e_color"/>
    </visual>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="-0.2095 0 0.069" rpy="0 0 0"/>
      <mass value="8.058"/>
      <inertia ixx="0.05437" ixy="0" ixz="0" iyy="0.2398" iyz="0" izz="0.2048"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.069" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.138"/></geometry>
      <material name="ur5e_color"/>
    </visual>
    <visual>
      <origin xyz="-0.2125 0 0.138" rpy="0 -1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
      <material name="ur5e_color"/>
    </visual>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="forearm_link">
    <inertial>
      <origin xyz="-0.1911 0 0.0725" rpy="0 0 0"/>
      <mass value="2.846"/>
      <inertia ixx="0.01503" ixy="0" ixz="0" iyy="0.0678" iyz="0" izz="0.05752"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.131"/></geometry>
      <material name="ur5e_color"/>
    </visual>
    <visual>
      <origin xyz="-0.1961 0 0.007" rpy="0 -1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.3922"/></geometry>
      <material name="ur5e_color"/>
    </visual>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0 0.0702" rpy="0 0 0"/>
      <mass value="1.37"/>
      <inertia ixx="0.00559" ixy="0" ixz="0" iyy="0.00559" iyz="0" izz="0.001461"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.1263"/></geometry>
      <material name="ur5e_color"/>
    </visual>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0.0298" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.005922" ixy="0" ixz="0" iyy="0.005922" iyz="0" izz="0.001387"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02985" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.1397"/></geometry>
      <material name="ur5e_color"/>
    </visual>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0.0298" rpy="0 0 0"/>
      <mass value="0.365"/>
      <inertia ixx="0.001661" ixy="0" ixz="0" iyy="0.001661" iyz="0" izz="0.0003893"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0298" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.1396"/></geometry>
      <material name="ur5e_color"/>
    </visual>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="elbow"/>
  <joint name="forearm_link_to_elbow" type="fixed">
    <parent link="forearm_link"/>
    <child link="elbow"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>
  <joint name="wrist_3_link_to_flange" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
  <joint name="flange_to_tcp" type="fixed">
    <parent link="flange"/>
    <child link="tcp"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
