<mujoco model="panda">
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
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="collision">
      <!-- bounding capsules: contype 2, conaffinity 0 (no contact in simulation, see README) -->
      <geom type="capsule" contype="2" conaffinity="0" group="3" rgba="0.2 0.8 0.2 0.3"/>
    </default>
    <joint type="hinge" axis="0 0 1" damping="0.1" armature="0.1"/>
    <geom contype="0" conaffinity="0" group="1" rgba="0.95 0.95 0.95 1"/>
    <site size="0.01" group="2" rgba="1 0 0 1"/>
  </default>
  <worldbody>
    <body name="link0">
      <inertial pos="0 0 0.05" mass="0.63" diaginertia="0.004053 0.004053 0.002058"/>
      <geom type="cylinder" fromto="0 0 0 0 0 0.1" size="0.07"/>
      <geom name="link0" class="collision" fromto="0 0 0 0 0 0.1" size="0.080"/>
      <body name="link1" pos="0 0 0.333">
        <inertial pos="0 0 -0.0865" mass="4.97" diaginertia="0.07661 0.07661 0.01193"/>
        <joint name="joint1" axis="0 0 1" limited="true" range="-2.8973 2.8973"/>
        <geom type="capsule" fromto="0 0 -0.233 0 0 -0.06" size="0.06"/>
        <geom name="link1" class="collision" fromto="0 0 -0.233 0 0 -0.06" size="0.070"/>
        <geom type="cylinder" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
        <geom name="link1_2" class="collision" fromto="0 0 -0.06 0 0 0.06" size="0.070"/>
        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <inertial pos="0 -0.08 0" mass="0.65" diaginertia="0.007367 0.0039 0.005027"/>
          <joint name="joint2" axis="0 0 1" limited="true" range="-1.7628 1.7628"/>
          <geom type="cylinder" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <geom name="link2" class="collision" fromto="0 0 -0.06 0 0 0.06" size="0.070"/>
          <geom type="capsule" fromto="0 0 0 0 -0.16 0" size="0.06"/>
          <geom name="link2_2" class="collision" fromto="0 0 0 0 -0.16 0" size="0.070"/>
          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <inertial pos="0.0388 0 -0.078" mass="3.23" diaginertia="0.02438 0.031 0.01438"/>
            <joint name="joint3" axis="0 0 1" limited="true" range="-2.8973 2.8973"/>
            <geom type="capsule" fromto="0 0 -0.156 0 0 0" size="0.06"/>
            <geom name="link3" class="collision" fromto="0 0 -0.156 0 0 0" size="0.070"/>
            <geom type="capsule" fromto="0 0 0 0.0825 0 0" size="0.055"/>
            <geom name="link3_2" class="collision" fromto="0 0 0 0.0825 0 0" size="0.065"/>
            <body name="link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
              <inertial pos="-0.0413 0.067 0" mass="3.59" diaginertia="0.03229 0.02557 0.0289"/>
              <joint name="joint4" axis="0 0 1" limited="true" range="-3.0718 -0.0698"/>
              <geom type="cylinder" fromto="0 0 -0.055 0 0 0.055" size="0.055"/>
              <geom name="link4" class="collision" fromto="0 0 -0.055 0 0 0.055" size="0.065"/>
              <geom type="capsule" fromto="0 0 0 -0.0825 0 0" size="0.055"/>
              <geom name="link4_2" class="collision" fromto="0 0 0 -0.0825 0 0" size="0.065"/>
              <geom type="capsule" fromto="-0.0825 0 0 -0.0825 0.134 0" size="0.055"/>
              <geom name="link4_3" class="collision" fromto="-0.0825 0 0 -0.0825 0.134 0" size="0.065"/>
              <site name="elbow"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <inertial pos="0 0 -0.15" mass="1.23" diaginertia="0.01025 0.01025 0.00205"/>
                <joint name="joint5" axis="0 0 1" limited="true" range="-2.8973 2.8973"/>
                <geom type="capsule" fromto="0 0 -0.25 0 0 -0.05" size="0.05"/>
                <geom name="link5" class="collision" fromto="0 0 -0.25 0 0 -0.05" size="0.060"/>
                <body name="link6" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <inertial pos="0.0415 0 0" mass="1.67" diaginertia="0.006958 0.01023 0.006052"/>
                  <joint name="joint6" axis="0 0 1" limited="true" range="-0.0175 3.7525"/>
                  <geom type="cylinder" fromto="0 0 -0.05 0 0 0.05" size="0.05"/>
                  <geom name="link6" class="collision" fromto="0 0 -0.05 0 0 0.05" size="0.060"/>
                  <geom type="capsule" fromto="0 0 0 0.088 0 0" size="0.045"/>
                  <geom name="link6_2" class="collision" fromto="0 0 0 0.088 0 0" size="0.055"/>
                  <body name="link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                    <inertial pos="0 0 0.0335" mass="0.74" diaginertia="0.003572 0.003572 0.0007893"/>
                    <joint name="joint7" axis="0 0 1" limited="true" range="-2.8973 2.8973"/>
                    <geom type="cylinder" fromto="0 0 -0.04 0 0 0.107" size="0.04"/>
                    <geom name="link7" class="collision" fromto="0 0 -0.04 0 0 0.107" size="0.050"/>
                    <site name="flange" pos="0 0 0.107"/>
                    <site name="tcp" pos="0 0 0.2104" quat="0.9238795325112867 0 0 -0.3826834323650898"/>
                  </body>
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
    <numeric name="qpkin/v_max/joint1" data="2.175"/>
    <numeric name="qpkin/v_max/joint2" data="2.175"/>
    <numeric name="qpkin/v_max/joint3" data="2.175"/>
    <numeric name="qpkin/v_max/joint4" data="2.175"/>
    <numeric name="qpkin/v_max/joint5" data="2.61"/>
    <numeric name="qpkin/v_max/joint6" data="2.61"/>
    <numeric name="qpkin/v_max/joint7" data="2.61"/>
  </custom>
  <keyframe>
    <key name="home" qpos="0 -0.785 0 -2.356 0 1.571 0.785"/>
  </keyframe>
</mujoco>
