<mujoco model="planar3r">
  <!--
    Planar 3R arm (synthetic test robot): three revolute joints about z, links
    0.4, 0.3, 0.2 m along x, moving in the x-y plane (gravity is along the joint axes).
  -->
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="collision">
      <!-- bounding capsules: contype 2, conaffinity 0 (no contact in simulation, see README) -->
      <geom type="capsule" contype="2" conaffinity="0" group="3" rgba="0.2 0.8 0.2 0.3"/>
    </default>
    <joint type="hinge" axis="0 0 1" damping="0.1" armature="0.1"/>
    <geom contype="0" conaffinity="0" group="1" rgba="0.3 0.5 0.9 1"/>
    <site size="0.01" group="2" rgba="1 0 0 1"/>
  </default>
  <worldbody>
    <body name="link0">
      <inertial pos="0 0 -0.06" mass="0.5" diaginertia="0.001233 0.001233 0.0008333"/>
      <geom type="cylinder" fromto="0 0 -0.08 0 0 -0.04" size="0.05"/>
      <geom name="link0" class="collision" fromto="0 0 -0.08 0 0 -0.04" size="0.060"/>
      <body name="link1">
        <inertial pos="0.1925 0 0" mass="1" diaginertia="0.002167 0.01965 0.01855"/>
        <joint name="joint1" axis="0 0 1" limited="true" range="-2.8 2.8"/>
        <geom type="cylinder" fromto="0 0 -0.03 0 0 0.03" size="0.04"/>
        <geom name="link1" class="collision" fromto="0 0 -0.03 0 0 0.03" size="0.050"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.025"/>
        <geom name="link1_2" class="collision" fromto="0 0 0 0.4 0 0" size="0.035"/>
        <body name="link2" pos="0.4 0 0">
          <inertial pos="0.1425 0 0" mass="0.8" diaginertia="0.001453 0.009528 0.008728"/>
          <joint name="joint2" axis="0 0 1" limited="true" range="-2.8 2.8"/>
          <geom type="cylinder" fromto="0 0 -0.03 0 0 0.03" size="0.035"/>
          <geom name="link2" class="collision" fromto="0 0 -0.03 0 0 0.03" size="0.045"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02"/>
          <geom name="link2_2" class="collision" fromto="0 0 0 0.3 0 0" size="0.030"/>
          <site name="elbow"/>
          <body name="link3" pos="0.3 0 0">
            <inertial pos="0.0925 0 0" mass="0.5" diaginertia="0.00075 0.003101 0.002651"/>
            <joint name="joint3" axis="0 0 1" limited="true" range="-2.8 2.8"/>
            <geom type="cylinder" fromto="0 0 -0.03 0 0 0.03" size="0.03"/>
            <geom name="link3" class="collision" fromto="0 0 -0.03 0 0 0.03" size="0.040"/>
            <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.015"/>
            <geom name="link3_2" class="collision" fromto="0 0 0 0.2 0 0" size="0.025"/>
            <site name="tcp" pos="0.2 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <custom>
    <!-- joint velocity limits (rad/s), read by qpkin.Robot -->
    <numeric name="qpkin/v_max/joint1" data="2"/>
    <numeric name="qpkin/v_max/joint2" data="2"/>
    <numeric name="qpkin/v_max/joint3" data="2"/>
  </custom>
  <keyframe>
    <key name="home" qpos="0.3 0.6 0.6"/>
  </keyframe>
</mujoco>
