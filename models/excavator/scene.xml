<mujoco model="excavator scene">
  <include file="excavator.xml"/>

  <statistic center="0.3 0 0" extent="0.8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="90" elevation="-15"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
      reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <!-- The testbed stands on a 0.40 m stand so the bucket (lowest reach -0.30 m) never
         touches the floor in free motion. The stand is visual only. -->
    <geom name="floor" pos="0 0 -0.4" size="0 0 0.05" type="plane" material="groundplane"/>
    <geom name="stand" type="box" pos="0 0 -0.2" size="0.08 0.06 0.2" rgba="0.4 0.4 0.45 1"
      contype="0" conaffinity="0"/>
    <camera name="side" pos="0.3 -1.4 0.1" xyaxes="1 0 0 0 0 1" mode="fixed"/>
  </worldbody>
</mujoco>
