<!-- A second, differently sized robot for tests: nothing in beaconbot may assume the
     shipped model's numbers. It also exercises what the shipped model does not use:
     a rotated chassis inertial, a child body welded to the chassis with geom-derived
     inertia, the rotor inertia and damping given on the dcmotor (motor side, x gear^2)
     instead of the wheel joint, an offset wheel centre of mass, and its own floor.
     SI units. -->
<mujoco model="small_robot">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>
  <default>
    <default class="tyre">
      <geom type="sphere" condim="3" priority="1" friction="0.8 0.005 0.0001" solref="0.004 1"
            solimp="0.95 0.99 0.001" group="3"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" condim="3" friction="0.5"/>
    <body name="chassis" pos="0 0 0.025">
      <freejoint/>
      <!-- 0.5 kg, com 3 cm behind and 1 cm above the axle; principal inertias 1e-3, 2e-3,
           3e-3 rotated 90 deg about x: the 2e-3 axis becomes vertical. -->
      <inertial pos="-0.03 0 0.01" mass="0.5" diaginertia="1e-3 2e-3 3e-3" euler="1.5708 0 0"/>
      <geom name="hull" type="box" size="0.06 0.05 0.01" pos="-0.04 0 0.01" contype="0"
            conaffinity="0" density="0"/>
      <geom name="caster" type="sphere" size="0.01" pos="-0.09 0 -0.015" condim="1" priority="1"
            density="0"/>
      <camera name="camera" pos="-0.1 0 0.06" xyaxes="0 -1 0 0 0 1"/>
      <!-- welded battery: 0.2 kg box 4 x 6 x 2 cm, 5 cm behind the axle, inertia from the geom -->
      <body name="battery" pos="-0.05 0 0">
        <geom type="box" size="0.02 0.03 0.01" mass="0.2" contype="0" conaffinity="0"/>
      </body>
      <body name="left_wheel" pos="0 0.07 0">
        <joint name="left_wheel" type="hinge" axis="0 1 0" damping="2e-4"/>
        <!-- 30 g, spin inertia 9e-6 about y, com 1 mm off the axle (a heavy valve) -->
        <inertial pos="0.001 0 0" mass="0.03" diaginertia="5e-6 9e-6 5e-6"/>
        <geom name="left_tyre" class="tyre" size="0.025" density="0"/>
      </body>
      <body name="right_wheel" pos="0 -0.07 0">
        <joint name="right_wheel" type="hinge" axis="0 1 0" damping="2e-4"/>
        <inertial pos="0.001 0 0" mass="0.03" diaginertia="5e-6 9e-6 5e-6"/>
        <geom name="right_tyre" class="tyre" size="0.025" density="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- 6 V motor: R 8 Ohm, K 0.006, L 0.5 mH, gear 50, rotor 4e-8 kg m^2 (x 2500 at the wheel) -->
    <dcmotor name="left_motor" joint="left_wheel" resistance="8" motorconst="0.006"
             inductance="0.0005 0" gear="50" armature="4e-8" ctrlrange="-6 6"/>
    <dcmotor name="right_motor" joint="right_wheel" resistance="8" motorconst="0.006"
             inductance="0.0005 0" gear="50" armature="4e-8" ctrlrange="-6 6"/>
  </actuator>
</mujoco>
