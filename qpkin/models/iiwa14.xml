<mujoco model="iiwa14">
  <!--
    KUKA LBR iiwa 14 R820, kinematic model for qpkin.
    Axis offsets: base->A2 0.36 m, A2->A4 0.42 m, A4->A6 0.40 m, A6->flange 0.126 m.
    Body origins split these lengths as in the KUKA-derived iiwa description
    (0.1575+0.2025, 0.2045+0.2155, 0.1845+0.2155, 0.081+0.045). At q = 0 the arm is
    straight up, A2/A6 rotate about +y and A4 about -y. Masses approximate, inertias
    are box approximations. See README.md.
  -->
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="collision">
      <!-- bounding capsules: contype 2, conaffinity 0 (no contact in simulation, see README) -->
      <geom type="capsule" contype="2" conaffinity="0" group="3" rgba="0.2 0.8 0.2 0.3"/>
    </default>
    <joint type="hinge" axis="0 0 1" damping="0.1" armature="0.1"/>
    <geom contype="0" conaffinity="0" group="1" rgba="1 0.45 0.1 1"/>
    <site size="0.01" group="2" rgba="1 0 0 1"/>
  </default>
  <worldbody>
    <body name="link0">
      <inertial pos="0 0 0.0788" mass="5" diaginertia="0.06096 0.06096 0.027"/>
      <geom type="cylinder" fromto="0 0 0 0 0 0.1575" size="0.09"/>
      <geom name="link0" class="collision" fromto="0 0 0 0 0 0.1575" size="0.100"/>
      <body name="link1" pos="0 0 0.1575">
        <inertial pos="0 0 0.1013" mass="4" diaginertia="0.04564 0.04564 0.01307"/>
        <joint name="joint1" axis="0 0 1" limited="true" range="-2.9670597283903604 2.9670597283903604"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.2025" size="0.07"/>
        <geom name="link1" class="collision" fromto="0 0 0 0 0 0.2025" size="0.080"/>
        <body name="link2" pos="0 0 0.2025" quat="0 0 0.7071067811865476 0.7071067811865476">
          <inertial pos="0 0.1022 0" mass="4" diaginertia="0.06569 0.03267 0.04609"/>
          <joint name="joint2" axis="0 0 1" limited="true" range="-2.0943951023931953 2.0943951023931953"/>
          <geom type="cylinder" fromto="0 0 -0.07 0 0 0.07" size="0.07"/>
          <geom name="link2" class="collision" fromto="0 0 -0.07 0 0 0.07" size="0.080"/>
          <geom type="capsule" fromto="0 0 0 0 0.2045 0" size="0.07"/>
          <geom name="link2_2" class="collision" fromto="0 0 0 0 0.2045 0" size="0.080"/>
          <body name="link3" pos="0 0.2045 0" quat="0 0 0.7071067811865476 0.7071067811865476">
            <inertial pos="0 0 0.1077" mass="3" diaginertia="0.03407 0.03407 0.00845"/>
            <joint name="joint3" axis="0 0 1" limited="true" range="-2.9670597283903604 2.9670597283903604"/>
            <geom type="capsule" fromto="0 0 0 0 0 0.2155" size="0.065"/>
            <geom name="link3" class="collision" fromto="0 0 0 0 0 0.2155" size="0.075"/>
            <body name="link4" pos="0 0 0.2155" quat="0.7071067811865476 0.7071067811865476 0 0">
              <inertial pos="0 0.0922 0" mass="2.7" diaginertia="0.03746 0.01901 0.02606"/>
              <joint name="joint4" axis="0 0 1" limited="true" range="-2.0943951023931953 2.0943951023931953"/>
              <geom type="cylinder" fromto="0 0 -0.065 0 0 0.065" size="0.065"/>
              <geom name="link4" class="collision" fromto="0 0 -0.065 0 0 0.065" size="0.075"/>
              <geom type="capsule" fromto="0 0 0 0 0.1845 0" size="0.065"/>
              <geom name="link4_2" class="collision" fromto="0 0 0 0 0.1845 0" size="0.075"/>
              <site name="elbow"/>
              <body name="link5" pos="0 0.1845 0" quat="0 0 0.7071067811865476 0.7071067811865476">
                <inertial pos="0 0 0.1077" mass="1.7" diaginertia="0.01799 0.01799 0.00408"/>
                <joint name="joint5" axis="0 0 1" limited="true" range="-2.9670597283903604 2.9670597283903604"/>
                <geom type="capsule" fromto="0 0 0 0 0 0.2155" size="0.06"/>
                <geom name="link5" class="collision" fromto="0 0 0 0 0 0.2155" size="0.070"/>
                <body name="link6" pos="0 0 0.2155" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <inertial pos="0 0.038 0" mass="1.8" diaginertia="0.0144 0.0108 0.007922"/>
                  <joint name="joint6" axis="0 0 1" limited="true" range="-2.0943951023931953 2.0943951023931953"/>
                  <geom type="cylinder" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
                  <geom name="link6" class="collision" fromto="0 0 -0.06 0 0 0.06" size="0.070"/>
                  <geom type="capsule" fromto="0 0 0 0 0.081 0" size="0.055"/>
                  <geom name="link6_2" class="collision" fromto="0 0 0 0 0.081 0" size="0.065"/>
                  <body name="link7" pos="0 0.081 0" quat="0 0 0.7071067811865476 0.7071067811865476">
                    <inertial pos="0 0 0.0225" mass="0.3" diaginertia="0.0006581 0.0006581 0.000405"/>
                    <joint name="joint7" axis="0 0 1" limited="true" range="-3.0543261909900763 3.0543261909900763"/>
                    <geom type="cylinder" fromto="0 0 0 0 0 0.045" size="0.045"/>
                    <geom name="link7" class="collision" fromto="0 0 0 0 0 0.045" size="0.055"/>
                    <site name="flange" pos="0 0 0.045"/>
                    <site name="tcp" pos="0 0 0.045"/>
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
    <numeric name="qpkin/v_max/joint1" data="1.4835298641951802"/>
    <numeric name="qpkin/v_max/joint2" data="1.4835298641951802"/>
    <numeric name="qpkin/v_max/joint3" data="1.7453292519943295"/>
    <numeric name="qpkin/v_max/joint4" data="1.3089969389957472"/>
    <numeric name="qpkin/v_max/joint5" data="2.2689280275926285"/>
    <numeric name="qpkin/v_max/joint6" data="2.356194490192345"/>
    <numeric name="qpkin/v_max/joint7" data="2.356194490192345"/>
  </custom>
  <keyframe>
    <key name="home" qpos="0 0.5 0 -1.2 0 1 0"/>
  </keyframe>
</mujoco>
