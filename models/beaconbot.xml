<!--
  beaconbot: the Zenkevich–Nazarova (2006) beacon-navigating wheeled robot.

  Two driven wheels on one axle, a passive caster behind, 12 V DC gear motors.
  SI units throughout (m, kg, s, rad, V, A, Ohm, H).  Frames: the chassis frame
  origin is the axle midpoint O' at wheel-centre height; +x points forward
  (the paper's X'), +y to the left (towards the left wheel), +z up.

  Every physical parameter of the reference (Appell) model is read from the
  compiled model by beaconbot.mj.extract_params; nothing is restated in Python.
  See models/README.md for the derivation of each number.
-->
<mujoco model="beaconbot">
  <compiler angle="radian" autolimits="true"/>

  <!-- implicitfast integrates the wheel damping and the dcmotor back-EMF implicitly;
       elliptic cones and a stiff contact keep MuJoCo on the no-slip (Appell) model.
       dt = 1 ms with solref time constant 4 ms (>= 2 dt): see validation/report/. -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>

  <default>
    <default class="beaconbot">
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="0" density="0"/>
        <!-- Wheel tyre: a SPHERE of the wheel radius touching the floor in one point
             (a cylinder makes two contacts across the tread and scrubs in turns).
             priority 1 makes these contact parameters win over the floor's.
             friction: rubber on a hard floor, mu = 0.9 (sliding; condim 3 uses only it). -->
        <default class="tyre">
          <geom type="sphere" condim="3" priority="1" friction="0.9 0.005 0.0001"
                solref="0.004 1" solimp="0.95 0.99 0.001"/>
        </default>
        <!-- Caster ball: frictionless (condim 1 = normal force only).  priority 1 is needed,
             otherwise MuJoCo combines condim with max() and the floor's friction drags it. -->
        <default class="caster">
          <geom type="sphere" condim="1" priority="1" solref="0.004 1" solimp="0.95 0.99 0.001"/>
        </default>
      </default>
      <!-- Wheel hinge: spin about the body y axis, positive = rolling forward.
           armature = reflected rotor inertia J_rotor * gear^2 = 5.0e-7 kg m^2 * 30^2
                    = 4.5e-4 kg m^2 (joint side; the dcmotor's own armature stays 0).
           damping  = gearbox viscous loss at the wheel, 1.0e-3 N m s/rad. -->
      <default class="wheel">
        <joint type="hinge" axis="0 1 0" armature="4.5e-4" damping="1.0e-3"/>
      </default>
      <!-- 12 V gear motor (e.g. a 37 mm brushed motor with a 30:1 gearbox):
           R = 4 Ohm armature resistance, K = 0.012 N m/A = V s/rad (torque = back-EMF
           constant), L = 1 mH armature inductance, gear 30 (motor speed / wheel speed).
           No-load wheel speed 12 / (K gear) = 33.3 rad/s -> 1.33 m/s on a 4 cm wheel;
           stall torque at the wheel gear K 12/R = 1.08 N m. ctrl is the terminal voltage. -->
      <default class="motor">
        <dcmotor resistance="4" motorconst="0.012" inductance="0.001 0" gear="30"
                 ctrlrange="-12 12"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="deck" rgba="0.15 0.17 0.2 1"/>
    <material name="battery" rgba="0.2 0.35 0.7 1"/>
    <material name="motor" rgba="0.6 0.6 0.62 1"/>
    <material name="tyre" rgba="0.08 0.08 0.08 1"/>
    <material name="hub" rgba="0.85 0.55 0.1 1"/>
    <material name="caster" rgba="0.75 0.75 0.78 1"/>
    <material name="camera" rgba="0.1 0.1 0.1 1"/>
    <material name="lens" rgba="0.2 0.5 0.9 1"/>
  </asset>

  <worldbody>
    <!-- Robot at the origin heading +x; axle midpoint at wheel-centre height rho = 0.04 m. -->
    <body name="chassis" childclass="beaconbot" pos="0 0 0.04">
      <freejoint name="root"/>
      <!-- Lumped chassis (deck, battery, motors, electronics, mast, camera, caster):
           m = 2.2 kg, centre of mass 0.060 m behind the axle and 0.010 m above it,
           principal inertias of a 0.24 x 0.18 x 0.06 m assembly with its mass
           concentrated near the middle (Ixx, Iyy, Izz in kg m^2). -->
      <inertial pos="-0.060 0 0.010" mass="2.2" diaginertia="0.0050 0.0080 0.0120"/>

      <!-- Visual geometry -->
      <geom name="deck" class="visual" type="box" size="0.12 0.085 0.003" pos="-0.065 0 0.012"
            material="deck"/>
      <geom name="lower_deck" class="visual" type="box" size="0.10 0.085 0.003" pos="-0.075 0 -0.012"
            material="deck"/>
      <geom name="battery" class="visual" type="box" size="0.05 0.035 0.011" pos="-0.08 0 0"
            material="battery"/>
      <geom name="left_motor_can" class="visual" type="cylinder" size="0.018 0.035"
            pos="0 0.055 0" euler="1.5708 0 0" material="motor"/>
      <geom name="right_motor_can" class="visual" type="cylinder" size="0.018 0.035"
            pos="0 -0.055 0" euler="1.5708 0 0" material="motor"/>
      <!-- camera housing and lens sit just behind the optical centre so they do not block
           the onboard view -->
      <geom name="mast" class="visual" type="cylinder" size="0.006 0.05" pos="-0.175 0 0.065"
            material="motor"/>
      <geom name="camera_body" class="visual" type="box" size="0.015 0.025 0.015"
            pos="-0.175 0 0.125" material="camera"/>
      <geom name="lens" class="visual" type="cylinder" size="0.008 0.004" pos="-0.155 0 0.125"
            euler="0 1.5708 0" material="lens"/>
      <geom name="caster_visual" class="visual" type="sphere" size="0.015" pos="-0.16 0 -0.025"
            material="caster"/>

      <!-- Collision geometry: a hull for bumping into beacons (it never touches the
           floor) and the caster ball, centre 0.16 m behind the axle. -->
      <geom name="hull" class="collision" type="box" size="0.125 0.09 0.02" pos="-0.065 0 0"/>
      <geom name="caster" class="caster" size="0.015" pos="-0.16 0 -0.025"/>

      <!-- Onboard TV camera on the chassis axis, d = 0.15 m behind the axle (x' = -d, y' = 0:
           the geometry of the paper's (26)-(29), see errata 4), 0.125 m above the axle,
           optical axis along +x' (MuJoCo cameras look along their -z). -->
      <camera name="camera" pos="-0.15 0 0.125" xyaxes="0 -1 0 0 0 1" fovy="60"/>

      <!-- Wheels: track l = 0.22 m (wheel centres at y = +-0.11), radius rho = 0.04 m,
           0.10 kg each; inertia of a 0.02 m wide disc: spin m rho^2 / 2 = 8.0e-5,
           diametral m (3 rho^2 + w^2) / 12 = 4.33e-5 kg m^2 (spin axis = body y). -->
      <body name="left_wheel" pos="0 0.11 0">
        <joint name="left_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.10" diaginertia="4.33e-5 8.0e-5 4.33e-5"/>
        <geom name="left_tyre_visual" class="visual" type="cylinder" size="0.04 0.01"
              euler="1.5708 0 0" material="tyre"/>
        <geom name="left_hub_visual" class="visual" type="box" size="0.03 0.0105 0.006"
              material="hub"/>
        <geom name="left_tyre" class="tyre" size="0.04"/>
      </body>
      <body name="right_wheel" pos="0 -0.11 0">
        <joint name="right_wheel" class="wheel"/>
        <inertial pos="0 0 0" mass="0.10" diaginertia="4.33e-5 8.0e-5 4.33e-5"/>
        <geom name="right_tyre_visual" class="visual" type="cylinder" size="0.04 0.01"
              euler="1.5708 0 0" material="tyre"/>
        <geom name="right_hub_visual" class="visual" type="box" size="0.03 0.0105 0.006"
              material="hub"/>
        <geom name="right_tyre" class="tyre" size="0.04"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl = terminal voltage (V); positive drives the robot forward. -->
    <dcmotor name="left_motor" class="motor" joint="left_wheel"/>
    <dcmotor name="right_motor" class="motor" joint="right_wheel"/>
  </actuator>
</mujoco>
