<!--
  3-inch quadrotor of van Beers et al., "Indicators of resilience for autonomous control systems"
  (Section III-B).  The robot only; scene.xml beside it adds the floor, lights and a fixed camera.

  Frames: MuJoCo world x north, y west, z up; body x forward, y left, z up (FLU).  The plant
  (mjcsd/systems/quadrotor.py) converts to the paper's NED / FRD.  Rotor order and spin follow the
  paper's M_c (the Betaflight order): 1 rear-right, 2 front-right, 3 rear-left, 4 front-left at
  (+-b, +-b) with b = 0.077 m; yaw reaction torque about body z-down +, -, -, +, so about z-up
  -, +, +, -.

  Mass, inertia, thrust and yaw coefficients, the motor time constant, timestep and gravity below
  are the paper's defaults; the plant overwrites them from QuadrotorParameters at load time (and a
  test checks the compiled model against the parameters).

  Thrust kappa omega^2 with a first-order lag on omega (omega-dot = (omega_cmd - omega) / tau):
  over one control period the command c is constant, so with d = omega(0) - c
      omega(t)^2 = c^2 + 2 c d exp(-t / tau) + d^2 exp(-2 t / tau).
  Each rotor has three actuators on its site, one per term, all in units of rad^2/s^2 and with
  gear (0 0 kappa 0 0 -+nu), i.e. thrust along body z-up and the yaw reaction torque:
    rotorN_thrust         no dynamics, ctrl = c^2
    rotorN_thrust_cross   filter with tau,     act set to 2 c d at the start of each period
    rotorN_thrust_square  filter with tau / 2, act set to d^2   at the start of each period
  (the filter actuators keep ctrl = 0, so their act decays exactly as the two exponentials).
  MuJoCo's RK4 then integrates omega^2 continuously inside the period, with no Python work per
  substep.  rotorN_imbalance_x / _y apply the in-plane blade-imbalance force [N] at the propeller
  hub, rotorN_hub, 12 mm above the centre of mass, and rotorN_moment_x / _y an in-plane hub
  moment [N m] there (a cut blade's aerodynamic asymmetry); all zero unless a damaged blade is
  simulated, and the plant compiles the model without them when none is (they cost ~20 % of a
  step even at zero).
  Thrust acts along z, so its torque does not depend on the height of rotorN.
-->
<mujoco model="quadrotor">
  <compiler angle="radian" autolimits="true"/>

  <!-- One RK4 step per 4 ms control period (the paper: 250 Hz, RK4); the plant sets the rate. -->
  <option timestep="0.004" integrator="RK4" gravity="0 0 -9.81" density="0" viscosity="0"/>

  <default>
    <default class="quadrotor">
      <site group="5" size="0.004" rgba="1 0.2 0.2 1"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" material="carbon"/>
        <default class="prop">
          <geom type="cylinder" size="0.0381 0.0015" material="prop"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" density="0" rgba="0.5 0.5 0.5 0.3"/>
      </default>
      <default class="rotor_thrust">
        <general dyntype="none" gaintype="fixed" gainprm="1" biastype="none" ctrllimited="false"/>
      </default>
      <default class="rotor_thrust_lag">
        <general dyntype="filter" dynprm="0.017" gaintype="fixed" gainprm="1" biastype="none"
                 ctrllimited="false" actlimited="false"/>
      </default>
      <default class="rotor_imbalance">
        <general dyntype="none" gaintype="fixed" gainprm="1" biastype="none" ctrllimited="false"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="carbon" rgba="0.12 0.12 0.13 1" specular="0.3" shininess="0.4"/>
    <material name="prop" rgba="0.85 0.85 0.9 0.55"/>
    <material name="pod" rgba="0.9 0.45 0.1 1"/>
  </asset>

  <worldbody>
    <body name="quadrotor" childclass="quadrotor">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.433" diaginertia="8.65e-4 1.07e-3 1.71e-3"/>
      <camera name="chase" mode="trackcom" pos="-0.6 0 0.22" xyaxes="0 -1 0 0.34 0 0.94"/>
      <site name="imu" pos="0 0 0" size="0.006"/>

      <geom name="body_plate" class="visual" type="box" size="0.035 0.025 0.004"/>
      <geom name="battery" class="visual" type="box" size="0.03 0.017 0.012" pos="0 0 0.016" material="pod"/>
      <geom name="arm_rear_right" class="visual" type="capsule" size="0.004" fromto="0 0 0 -0.077 -0.077 0"/>
      <geom name="arm_front_right" class="visual" type="capsule" size="0.004" fromto="0 0 0 0.077 -0.077 0"/>
      <geom name="arm_rear_left" class="visual" type="capsule" size="0.004" fromto="0 0 0 -0.077 0.077 0"/>
      <geom name="arm_front_left" class="visual" type="capsule" size="0.004" fromto="0 0 0 0.077 0.077 0"/>
      <geom name="nose" class="visual" type="sphere" size="0.008" pos="0.04 0 0.004" rgba="0.1 0.8 0.2 1"/>
      <geom name="hull" class="collision" type="box" size="0.115 0.115 0.02"/>

      <site name="rotor1" pos="-0.077 -0.077 0"/>
      <site name="rotor2" pos="0.077 -0.077 0"/>
      <site name="rotor3" pos="-0.077 0.077 0"/>
      <site name="rotor4" pos="0.077 0.077 0"/>
      <geom name="rotor1_motor" class="visual" type="cylinder" size="0.009 0.006" pos="-0.077 -0.077 0.004"/>
      <geom name="rotor2_motor" class="visual" type="cylinder" size="0.009 0.006" pos="0.077 -0.077 0.004"/>
      <geom name="rotor3_motor" class="visual" type="cylinder" size="0.009 0.006" pos="-0.077 0.077 0.004"/>
      <geom name="rotor4_motor" class="visual" type="cylinder" size="0.009 0.006" pos="0.077 0.077 0.004"/>
      <geom name="rotor1_prop" class="prop" pos="-0.077 -0.077 0.012"/>
      <site name="rotor1_hub" pos="-0.077 -0.077 0.012"/>
      <geom name="rotor2_prop" class="prop" pos="0.077 -0.077 0.012"/>
      <site name="rotor2_hub" pos="0.077 -0.077 0.012"/>
      <geom name="rotor3_prop" class="prop" pos="-0.077 0.077 0.012"/>
      <site name="rotor3_hub" pos="-0.077 0.077 0.012"/>
      <geom name="rotor4_prop" class="prop" pos="0.077 0.077 0.012"/>
      <site name="rotor4_hub" pos="0.077 0.077 0.012"/>
    </body>
  </worldbody>

  <actuator>
    <!-- gear: thrust kappa along site z-up, yaw reaction -s_i nu about site z-up (s = +,-,-,+). -->
    <general name="rotor1_thrust" class="rotor_thrust" site="rotor1" gear="0 0 8.72e-7 0 0 -4.29e-9"/>
    <general name="rotor2_thrust" class="rotor_thrust" site="rotor2" gear="0 0 8.72e-7 0 0 4.29e-9"/>
    <general name="rotor3_thrust" class="rotor_thrust" site="rotor3" gear="0 0 8.72e-7 0 0 4.29e-9"/>
    <general name="rotor4_thrust" class="rotor_thrust" site="rotor4" gear="0 0 8.72e-7 0 0 -4.29e-9"/>
    <general name="rotor1_thrust_cross" class="rotor_thrust_lag" site="rotor1" gear="0 0 8.72e-7 0 0 -4.29e-9"/>
    <general name="rotor2_thrust_cross" class="rotor_thrust_lag" site="rotor2" gear="0 0 8.72e-7 0 0 4.29e-9"/>
    <general name="rotor3_thrust_cross" class="rotor_thrust_lag" site="rotor3" gear="0 0 8.72e-7 0 0 4.29e-9"/>
    <general name="rotor4_thrust_cross" class="rotor_thrust_lag" site="rotor4" gear="0 0 8.72e-7 0 0 -4.29e-9"/>
    <general name="rotor1_thrust_square" class="rotor_thrust_lag" dynprm="0.0085" site="rotor1" gear="0 0 8.72e-7 0 0 -4.29e-9"/>
    <general name="rotor2_thrust_square" class="rotor_thrust_lag" dynprm="0.0085" site="rotor2" gear="0 0 8.72e-7 0 0 4.29e-9"/>
    <general name="rotor3_thrust_square" class="rotor_thrust_lag" dynprm="0.0085" site="rotor3" gear="0 0 8.72e-7 0 0 4.29e-9"/>
    <general name="rotor4_thrust_square" class="rotor_thrust_lag" dynprm="0.0085" site="rotor4" gear="0 0 8.72e-7 0 0 -4.29e-9"/>
    <general name="rotor1_imbalance_x" class="rotor_imbalance" site="rotor1_hub" gear="1 0 0 0 0 0"/>
    <general name="rotor1_imbalance_y" class="rotor_imbalance" site="rotor1_hub" gear="0 1 0 0 0 0"/>
    <general name="rotor2_imbalance_x" class="rotor_imbalance" site="rotor2_hub" gear="1 0 0 0 0 0"/>
    <general name="rotor2_imbalance_y" class="rotor_imbalance" site="rotor2_hub" gear="0 1 0 0 0 0"/>
    <general name="rotor3_imbalance_x" class="rotor_imbalance" site="rotor3_hub" gear="1 0 0 0 0 0"/>
    <general name="rotor3_imbalance_y" class="rotor_imbalance" site="rotor3_hub" gear="0 1 0 0 0 0"/>
    <general name="rotor4_imbalance_x" class="rotor_imbalance" site="rotor4_hub" gear="1 0 0 0 0 0"/>
    <general name="rotor4_imbalance_y" class="rotor_imbalance" site="rotor4_hub" gear="0 1 0 0 0 0"/>
    <general name="rotor1_moment_x" class="rotor_imbalance" site="rotor1_hub" gear="0 0 0 1 0 0"/>
    <general name="rotor1_moment_y" class="rotor_imbalance" site="rotor1_hub" gear="0 0 0 0 1 0"/>
    <general name="rotor2_moment_x" class="rotor_imbalance" site="rotor2_hub" gear="0 0 0 1 0 0"/>
    <general name="rotor2_moment_y" class="rotor_imbalance" site="rotor2_hub" gear="0 0 0 0 1 0"/>
    <general name="rotor3_moment_x" class="rotor_imbalance" site="rotor3_hub" gear="0 0 0 1 0 0"/>
    <general name="rotor3_moment_y" class="rotor_imbalance" site="rotor3_hub" gear="0 0 0 0 1 0"/>
    <general name="rotor4_moment_x" class="rotor_imbalance" site="rotor4_hub" gear="0 0 0 1 0 0"/>
    <general name="rotor4_moment_y" class="rotor_imbalance" site="rotor4_hub" gear="0 0 0 0 1 0"/>
  </actuator>

  <sensor>
    <gyro name="body_gyro" site="imu"/>
    <accelerometer name="body_linacc" site="imu"/>
    <framequat name="body_quat" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- Level hover at the NED origin: omega_hover^2 = m g / (4 kappa) = 1.2178e6 rad^2/s^2. -->
    <key name="hover" qpos="0 0 0 1 0 0 0"
         ctrl="1.2178e6 1.2178e6 1.2178e6 1.2178e6 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
