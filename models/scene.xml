<!-- beaconbot scene: floor, light and the robot at the origin heading +x. -->
<mujoco model="beaconbot scene">
  <include file="beaconbot.xml"/>

  <statistic center="0 0 0.05" extent="0.6"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="150" elevation="-25" offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
              reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- Flat field; its friction is overridden by the robot's priority-1 tyres and caster. -->
    <geom name="floor" type="plane" size="0 0 0.05" material="groundplane" condim="3"/>
  </worldbody>
</mujoco>
