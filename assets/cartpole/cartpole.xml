<!-- Inverted pendulum on a cart (paper Section III-A-1), nominal parameters.

     x (joint "slider") is the cart position along world +x; theta (joint "hinge", about +y) is the
     pole angle, 0 upright, positive tilting the pole towards +x.  The actuator "force" drives the
     cart through the paper's first-order lag (tau = 33.3 ms) as MuJoCo filter dynamics, so its
     activation is the actual force u_act and its control the commanded force u_cmd.
     mjcsd.systems.cartpole overrides the masses, inertia, damping, actuator and gravity from
     CartPoleParameters when it compiles the model; the numbers here are the nominal ones, so
     that this file alone is the nominal plant.  Geoms are visual only: nothing collides. -->
<mujoco model="cartpole">
  <compiler angle="radian" autolimits="true"/>

  <!-- 100 Hz, RK4 (Section III-A-1); the pendulum never touches anything. -->
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>

  <asset>
    <material name="cart" rgba="0.25 0.45 0.75 1"/>
    <material name="pole" rgba="0.85 0.55 0.2 1"/>
    <material name="rail" rgba="0.4 0.4 0.4 1"/>
  </asset>

  <worldbody>
    <geom name="rail" class="visual" type="box" size="10 0.01 0.01" pos="0 0 1.2" material="rail"/>
    <body name="cart" pos="0 0 1.2">
      <joint name="slider" type="slide" axis="1 0 0" damping="0.1"/>
      <!-- M = 2.0 kg; the cart only translates, so its rotational inertia never enters. -->
      <inertial pos="0 0 0" mass="2.0" diaginertia="0.01 0.01 0.01"/>
      <geom name="cart" class="visual" type="box" size="0.15 0.08 0.06" material="cart"/>
      <camera name="track" mode="trackcom" pos="0 -3 0.3" xyaxes="1 0 0 0 0 1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" damping="0.01"/>
        <!-- m = 0.5 kg at l = 0.5 m from the pivot; I = 0.005 kg m^2 about the centre of mass. -->
        <inertial pos="0 0 0.5" mass="0.5" diaginertia="0.005 0.005 0.005"/>
        <geom name="pole" class="visual" type="capsule" fromto="0 0 0 0 0 1.0" size="0.02"
              material="pole"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- u_act' = (u_cmd - u_act) / tau (eq. u_act_cartpole); "filter", not "filterexact": RK4
         integrates the activation with the state, as the paper does. No input bounds. -->
    <general name="force" joint="slider" dyntype="filter" dynprm="0.0333" gainprm="1"
             biastype="none"/>
  </actuator>

  <keyframe>
    <key name="upright" qpos="0 0" qvel="0 0" act="0"/>
  </keyframe>
</mujoco>
