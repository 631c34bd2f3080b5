<!-- Scene for the 7-DoF WAM: the robot (wam7.xml) plus floor, light, target marker and an optional
     obstacle (a soft "balloon", disabled by the env unless asked for: it is then invisible and collides
     with nothing). The planner's internal model never contains the obstacle. -->
<mujoco model="wam7_scene">
  <include file="wam7.xml"/>
  <statistic center="0.2 0 0.2" extent="1.2"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20" offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture type="2d" name="groundplane" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.15 0.2 0.25"
             width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 0 2.5" dir="0 0 -1" directional="true"/>
    <!-- the floor is the bottom of the WAM base, 0.346 m below frame 0 -->
    <geom name="floor" type="plane" pos="0 0 -0.346" size="0 0 0.05" material="groundplane"
          contype="0" conaffinity="1"/>
    <camera name="side" pos="0.25 -1.9 0.45" xyaxes="1 0 0 0 0.2 1"/>
    <body name="target" mocap="true" pos="0.55 0 0.25">
      <site name="target" type="sphere" size="0.02" rgba="0.1 0.8 0.2 0.7"/>
      <site name="target_z" type="capsule" fromto="0 0 0 0 0 0.06" size="0.004" rgba="0.1 0.3 0.9 0.7"/>
      <site name="target_x" type="capsule" fromto="0 0 0 0.06 0 0" size="0.004" rgba="0.9 0.1 0.1 0.7"/>
    </body>
    <!-- soft obstacle: a compliant contact (solref time constant 0.05 s), force read by the env -->
    <body name="obstacle" mocap="true" pos="0.22 0 0.42">
      <geom name="obstacle" type="sphere" size="0.08" rgba="0.9 0.2 0.2 0.5" contype="0" conaffinity="1"
            solref="0.05 1" solimp="0.5 0.95 0.05" condim="1"/>
    </body>
  </worldbody>
</mujoco>
