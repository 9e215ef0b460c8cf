<!--
  ABB IRB140 with a Robotiq FT300 force/torque sensor and a guidance handle.
  One flat file (no <frame>, no nested <include>) so that Pinocchio's MJCF parser reads it completely.
  Every body frame is parallel to the world frame at q = 0 and sits on its joint axis, so each joint
  axis below is the DH axis z_{i-1} of MODEL.md (thesis table 4.1) evaluated at q = 0, all signs +1
  (ABB's own joint convention). Sources and estimates: README.md in this folder.
  Units: SI, angles in radians.
-->
<mujoco model="irb140">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <!-- Joint speed limits [rad/s] (IRB140 datasheet: 200, 200, 260, 360, 360, 450 deg/s).
       MuJoCo has no joint speed attribute; the controller reads these numbers from this file. -->
  <custom>
    <numeric name="qd_max_rad_s" data="3.4907 3.4907 4.5379 6.2832 6.2832 7.8540"/>
  </custom>

  <default>
    <default class="irb140">
      <!-- armature: reflected rotor inertia, an estimate (README step 5); damping: viscous friction estimate -->
      <joint damping="2.0" armature="0.5"/>
      <position kp="0"/>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0" rgba="0.93 0.49 0.10 1"/>
      </default>
      <default class="collision">
        <!-- the robot collides with the environment only (contype 1 meets conaffinity 1 of the floor) -->
        <geom type="capsule" contype="1" conaffinity="0" group="3" density="0" rgba="0.5 0.5 0.5 0.3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="irb140">
      <inertial pos="-0.082 0 0.060" mass="26.29" diaginertia="0.30 0.30 0.30"/>
      <geom class="visual" type="cylinder" size="0.13 0.075" pos="0 0 0.075" rgba="0.2 0.2 0.2 1"/>
      <body name="link1" gravcomp="1">
        <inertial pos="0.028 0.044 0.263" mass="34.51" diaginertia="0.508 0.461 0.456"/>
        <joint name="j1" axis="0 0 1" range="-3.14159 3.14159" armature="1.2" actuatorfrcrange="-300 300" actuatorgravcomp="true"/>
        <geom class="visual" type="cylinder" size="0.11 0.1" pos="0 0 0.25"/>
        <geom class="visual" fromto="0.07 -0.13 0.352 0.07 0.13 0.352" size="0.09"/>
        <geom class="collision" type="cylinder" size="0.12 0.1" pos="0 0 0.25"/>
        <geom class="collision" fromto="0.07 -0.13 0.352 0.07 0.13 0.352" size="0.095"/>
        <body name="link2" pos="0.07 0 0.352" gravcomp="1">
          <inertial pos="-0.010 -0.092 0.198" mass="16.06" diaginertia="0.330 0.279 0.095"/>
          <joint name="j2" axis="0 1 0" range="-1.57080 1.91986" armature="1.2" actuatorfrcrange="-400 400" actuatorgravcomp="true"/>
          <geom class="visual" fromto="0 -0.10 0 0 -0.10 0.36" size="0.06"/>
          <geom class="collision" fromto="0 -0.10 0 0 -0.10 0.36" size="0.065"/>
          <body name="link3" pos="0 0 0.36" gravcomp="1">
            <inertial pos="0.020 0.008 -0.006" mass="17.02" diaginertia="0.068 0.200 0.183"/>
            <joint name="j3" axis="0 1 0" range="-4.01426 0.87266" armature="0.6" actuatorfrcrange="-200 200" actuatorgravcomp="true"/>
            <geom class="visual" fromto="0 -0.12 0 0 0.06 0" size="0.08"/>
            <geom class="visual" fromto="-0.10 0 0 0.14 0 0" size="0.075"/>
            <geom class="collision" fromto="0 -0.12 0 0 0.06 0" size="0.085"/>
            <geom class="collision" fromto="-0.10 0 0 0.14 0 0" size="0.08"/>
            <body name="link4" pos="0.18 0 0" gravcomp="1">
              <inertial pos="0.132 -0.001 -0.001" mass="3.75" diaginertia="0.0073 0.0154 0.0173"/>
              <joint name="j4" axis="1 0 0" range="-3.49066 3.49066" armature="0.15" actuatorfrcrange="-60 60" actuatorgravcomp="true"/>
              <geom class="visual" fromto="0 0 0 0.22 0 0" size="0.055"/>
              <geom class="collision" fromto="0 0 0 0.22 0 0" size="0.06"/>
              <body name="link5" pos="0.2 0 0" gravcomp="1">
                <inertial pos="-0.001 0.001 0" mass="0.308" diaginertia="1.5e-4 2.4e-4 1.5e-4"/>
                <joint name="j5" axis="0 1 0" range="-2.00713 2.00713" armature="0.1" actuatorfrcrange="-60 60" actuatorgravcomp="true"/>
                <geom class="visual" fromto="0 -0.045 0 0 0.045 0" size="0.042"/>
                <geom class="collision" fromto="0 -0.045 0 0 0.045 0" size="0.045"/>
                <body name="link6" pos="0.065 0 0" gravcomp="1">
                  <inertial pos="-0.013 0 0" mass="0.055" diaginertia="1e-5 1e-5 1e-5"/>
                  <joint name="j6" axis="1 0 0" range="-6.98132 6.98132" armature="0.05" actuatorfrcrange="-30 30" actuatorgravcomp="true"/>
                  <geom class="visual" type="cylinder" fromto="-0.012 0 0 0 0 0" size="0.032" rgba="0.3 0.3 0.3 1"/>
                  <!-- ABB tool0: origin at the flange centre, z along the flange normal, x down at q = 0 -->
                  <site name="tool0" quat="0.70710678 0 0.70710678 0" size="0.005"/>
                  <!-- Robotiq FT300: 0.300 kg, 75 mm diameter, 41.5 mm tall with its mounting plate -->
                  <body name="ft300" quat="0.70710678 0 0.70710678 0" gravcomp="1">
                    <inertial pos="0 0 0.02075" mass="0.300" diaginertia="1.49e-4 1.49e-4 2.11e-4"/>
                    <geom class="visual" type="cylinder" size="0.0375 0.02075" pos="0 0 0.02075" rgba="0.15 0.15 0.15 1"/>
                    <site name="ft_sensor" pos="0 0 0.0415" size="0.006" rgba="0 0.6 1 1"/>
                    <!-- handle: an aluminium adapter and grip bar along tool z (estimate 0.40 kg) -->
                    <body name="handle" pos="0 0 0.0415" gravcomp="1">
                      <inertial pos="0 0 0.075" mass="0.400" diaginertia="6.8e-4 6.8e-4 5.8e-5"/>
                      <geom class="visual" type="cylinder" size="0.025 0.01" pos="0 0 0.01" rgba="0.7 0.7 0.72 1"/>
                      <geom class="visual" fromto="0 0 0.02 0 0 0.14" size="0.017" rgba="0.1 0.1 0.1 1"/>
                      <geom class="collision" fromto="0 0 0.0 0 0 0.14" size="0.02"/>
                      <site name="grip" pos="0 0 0.09" size="0.008" rgba="1 0.9 0 1"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- IRC5-like axis servo: joint position reference (kp) plus joint speed reference (kv), i.e.
       tau = kp (q_ref - q) + kv (qd_ref - qd) + gravity feed-forward (gravcomp, routed through the actuators).
       Gains give a ~10 Hz, well-damped loop at the home pose's joint inertia (README step 6). -->
  <actuator>
    <position name="j1_pos" class="irb140" joint="j1" kp="14400" inheritrange="1"/>
    <position name="j2_pos" class="irb140" joint="j2" kp="21900" inheritrange="1"/>
    <position name="j3_pos" class="irb140" joint="j3" kp="5400" inheritrange="1"/>
    <position name="j4_pos" class="irb140" joint="j4" kp="680" inheritrange="1"/>
    <position name="j5_pos" class="irb140" joint="j5" kp="460" inheritrange="1"/>
    <position name="j6_pos" class="irb140" joint="j6" kp="200" inheritrange="1"/>
    <velocity name="j1_vel" class="irb140" joint="j1" kv="410" ctrlrange="-3.4907 3.4907"/>
    <velocity name="j2_vel" class="irb140" joint="j2" kv="630" ctrlrange="-3.4907 3.4907"/>
    <velocity name="j3_vel" class="irb140" joint="j3" kv="155" ctrlrange="-4.5379 4.5379"/>
    <velocity name="j4_vel" class="irb140" joint="j4" kv="20" ctrlrange="-6.2832 6.2832"/>
    <velocity name="j5_vel" class="irb140" joint="j5" kv="13" ctrlrange="-6.2832 6.2832"/>
    <velocity name="j6_vel" class="irb140" joint="j6" kv="5.6" ctrlrange="-7.8540 7.8540"/>
  </actuator>

  <sensor>
    <!-- What the ft300 body exchanges with link6, in the ft_sensor site frame: sensor + handle weight + hand -->
    <force name="ft_force" site="ft_sensor"/>
    <torque name="ft_torque" site="ft_sensor"/>
  </sensor>

  <keyframe>
    <!-- grip at (0.50, 0, 0.45) m, handle pointing down (tool0 z = -world z) -->
    <key name="home" qpos="0 0.153303 0.008661 0 1.408831 0" ctrl="0 0.153303 0.008661 0 1.408831 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
