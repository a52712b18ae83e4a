<!--
  Scene for the quadrotor: includes quadrotor.xml and adds a floor, lights and a fixed wide camera.
  The world origin is the NED origin of the flights; the floor sits 2 m below it and is visual
  only (contacts are disabled): the paper's rotor-local model is free flight with no ground.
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
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 -2" material="groundplane"
          contype="0" conaffinity="0"/>
    <!-- Looks at the NED origin from 9 m south-east and 2.5 m up: frames the 5 m lemniscate and 3 m spiral. -->
    <camera name="wide" pos="-7 -5.5 2.5" xyaxes="0.618 -0.786 0 0.189 0.148 0.971" fovy="55"/>
  </worldbody>
</mujoco>
