<!-- The guidance cell: the IRB140 on a 0.55 m pedestal, a floor, lights, and markers the simulator moves:
     the goal (a vertical line, as in the thesis's planar experiments), the start, and the keep-out zone
     around the robot's column that the operator must walk the handle around. -->
<mujoco model="irb140 scene">
  <include file="irb140.xml"/>

  <statistic center="0.3 0 0.4" extent="1.0"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-25"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 2.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 -0.55" material="groundplane"
          contype="0" conaffinity="1"/>
    <!-- a table top at the height of the robot's base: the grip must stay above it -->
    <geom name="pedestal" type="box" size="0.2 0.2 0.275" pos="0 0 -0.275" rgba="0.35 0.35 0.38 1"
          contype="0" conaffinity="1"/>
    <body name="goal_marker" mocap="true" pos="0.10 0.50 0">
      <geom type="cylinder" size="0.004 0.5" pos="0 0 0.0" contype="0" conaffinity="0" rgba="1 0.1 0.1 0.8"/>
      <geom type="cylinder" size="0.03 0.001" pos="0 0 -0.549" contype="0" conaffinity="0" rgba="1 0.1 0.1 1"/>
    </body>
    <body name="start_marker" mocap="true" pos="0.10 -0.50 0">
      <geom type="cylinder" size="0.03 0.001" pos="0 0 -0.549" contype="0" conaffinity="0" rgba="0.1 0.8 0.1 1"/>
    </body>
    <body name="keepout_marker" mocap="true" pos="0 0 0">
      <geom type="cylinder" size="0.25 0.45" pos="0 0 0.45" contype="0" conaffinity="0" rgba="1 0 0 0.08"/>
    </body>
  </worldbody>
</mujoco>
