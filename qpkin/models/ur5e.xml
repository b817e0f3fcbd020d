<mujoco model="ur5e">
  <!--
    Universal Robots UR5e, kinematic model for qpkin.
    Standard DH (UR published): d1=0.1625 a2=-0.425 a3=-0.3922 d4=0.1333 d5=0.0997
    d6=0.0996, alpha = (pi/2, 0, 0, pi/2, -pi/2, 0). Body link_i = DH frame i-1
    rotated by theta_i; base_link is the UR controller's base frame (the ROS
    ur_description 'base_link' is this frame rotated by pi about z). flange = tcp =
    tool0. Masses from the UR5e datasheet/URDF; inertias are box approximations.
  -->
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="collision">
      <!-- bounding capsules: contype 2, conaffinity 0 (no contact in simulation, see README) -->
      <geom type="capsule" contype="2" conaffinity="0" group="3" rgba="0.2 0.8 0.2 0.3"/>
    </default>
    <joint type="hinge" axis="0 0 1" damping="0.1" armature="0.1"/>
    <geom contype="0" conaffinity="0" group="1" rgba="0.6 0.7 0.8 1"/>
    <site size="0.01" group="2" rgba="1 0 0 1"/>
  </default>
  <worldbody>
    <body name="base_link">
      <inertial pos="0 0 0.045" mass="4" diaginertia="0.0267 0.0267 0.015"/>
      <geom type="cylinder" fromto="0 0 0 0 0 0.09" size="0.075"/>
      <geom name="base_link" class="collision" fromto="0 0 0 0 0 0.09" size="0.085"/>
      <body name="shoulder_link" pos="0 0 0.1625">
        <inertial pos="0 0 -0.0063" mass="3.761" diaginertia="0.0245 0.0245 0.009026"/>
        <joint name="shoulder_pan_joint" axis="0 0 1" limited="true" range="-6.283185307179586 6.283185307179586"/>
        <geom type="cylinder" fromto="0 0 -0.0725 0 0 0.06" size="0.06"/>
        <geom name="shoulder_link" class="collision" fromto="0 0 -0.0725 0 0 0.06" size="0.070"/>
        <body name="upper_arm_link" quat="0.7071067811865476 0.7071067811865476 0 0">
          <inertial pos="-0.2095 0 0.069" mass="8.058" diaginertia="0.05437 0.2398 0.2048"/>
          <joint name="shoulder_lift_joint" axis="0 0 1" limited="true" range="-6.283185307179586 6.283185307179586"/>
          <geom type="cylinder" fromto="0 0 0 0 0 0.138" size="0.06"/>
          <geom name="upper_arm_link" class="collision" fromto="0 0 0 0 0 0.138" size="0.070"/>
          <geom type="capsule" fromto="0 0 0.138 -0.425 0 0.138" size="0.054"/>
          <geom name="upper_arm_link_2" class="collision" fromto="0 0 0.138 -0.425 0 0.138" size="0.064"/>
          <body name="forearm_link" pos="-0.425 0 0">
            <inertial pos="-0.1911 0 0.0725" mass="2.846" diaginertia="0.01503 0.0678 0.05752"/>
            <joint name="elbow_joint" axis="0 0 1" limited="true" range="-6.283185307179586 6.283185307179586"/>
            <geom type="cylinder" fromto="0 0 0.007 0 0 0.138" size="0.05"/>
            <geom name="forearm_link" class="collision" fromto="0 0 0.007 0 0 0.138" size="0.060"/>
            <geom type="capsule" fromto="0 0 0.007 -0.3922 0 0.007" size="0.04"/>
            <geom name="forearm_link_2" class="collision" fromto="0 0 0.007 -0.3922 0 0.007" size="0.050"/>
            <site name="elbow"/>
            <body name="wrist_1_link" pos="-0.3922 0 0">
              <inertial pos="0 0 0.0702" mass="1.37" diaginertia="0.00559 0.00559 0.001461"/>
              <joint name="wrist_1_joint" axis="0 0 1" limited="true" range="-6.283185307179586 6.283185307179586"/>
              <geom type="cylinder" fromto="0 0 0.007 0 0 0.1333" size="0.04"/>
              <geom name="wrist_1_link" class="collision" fromto="0 0 0.007 0 0 0.1333" size="0.050"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.7071067811865476 0.7071067811865476 0 0">
                <inertial pos="0 0 0.0298" mass="1.3" diaginertia="0.005922 0.005922 0.001387"/>
                <joint name="wrist_2_joint" axis="0 0 1" limited="true" range="-6.283185307179586 6.283185307179586"/>
                <geom type="cylinder" fromto="0 0 -0.04 0 0 0.0997" size="0.04"/>
                <geom name="wrist_2_link" class="collision" fromto="0 0 -0.04 0 0 0.0997" size="0.050"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="0.7071067811865476 -0.7071067811865476 0 0">
                  <inertial pos="0 0 0.0298" mass="0.365" diaginertia="0.001661 0.001661 0.0003893"/>
                  <joint name="wrist_3_joint" axis="0 0 1" limited="true" range="-6.283185307179586 6.283185307179586"/>
                  <geom type="cylinder" fromto="0 0 -0.04 0 0 0.0996" size="0.04"/>
                  <geom name="wrist_3_link" class="collision" fromto="0 0 -0.04 0 0 0.0996" size="0.050"/>
                  <site name="flange" pos="0 0 0.0996"/>
                  <site name="tcp" pos="0 0 0.0996"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <custom>
    <!-- joint velocity limits (rad/s), read by qpkin.Robot -->
    <numeric name="qpkin/v_max/shoulder_pan_joint" data="3.141592653589793"/>
    <numeric name="qpkin/v_max/shoulder_lift_joint" data="3.141592653589793"/>
    <numeric name="qpkin/v_max/elbow_joint" data="3.141592653589793"/>
    <numeric name="qpkin/v_max/wrist_1_joint" data="3.141592653589793"/>
    <numeric name="qpkin/v_max/wrist_2_joint" data="3.141592653589793"/>
    <numeric name="qpkin/v_max/wrist_3_joint" data="3.141592653589793"/>
  </custom>
  <keyframe>
    <key name="home" qpos="0 -1.571 1.571 -1.571 -1.571 0"/>
  </keyframe>
</mujoco>
