<!--
  Scene for the quadrotor: includes quadrotor.xml and adds a floor, lights and a fixed wide camera.
  The world origin is the NED origin of the flights and the floor is its z = 0 plane, so the
  trajectories' 2 m altitude (NED z = -2) is 2 m above the floor.  The floor is visual only
  (contacts are disabled): the paper's rotor-local model is free flight with no ground.
-->
<mujoco model="quadrotor scene">
  <include file="quadrotor.xml"/>

  <option>
    <flag contact="disable"/>
  </option>

  <statistic center="0 0 0" extent="1.0"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="-120" elevation="-20" offwidth="1280" offheight="720"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="1 1" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 8" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 0" material="groundplane"
          contype="0" conaffinity="0"/>
    <!-- Looks down 35 deg at the lemniscate's centre (0, 0, 2) from 12.2 m away, 7 m above the
         flight plane and 10 m to the west-north-west, so the whole figure-eight (+-5 m north,
         +-2.5 m east) shows as a figure-eight; the spiral's lower turns are in frame, its top
         (up to 11 m) leaves it (use the chase camera there). -->
    <camera name="wide" pos="-3.6 9.3 9" xyaxes="-0.933 -0.361 0 0.207 -0.536 0.818" fovy="55"/>
  </worldbody>
</mujoco>
