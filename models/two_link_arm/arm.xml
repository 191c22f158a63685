<!-- Two-link excavator arm (boom + stick, bucket welded) in the x-z plane.

Joint 1 (boom_joint): boom pin-to-pin line angle above horizontal [rad].
Joint 2 (stick_joint): stick pin-to-pin line angle relative to the boom line [rad].
Both hinges turn about -y, so a positive angle raises the distal end (+z).
Link frames: x along the pin-to-pin line, z perpendicular to it in the arm plane
(upper side), y along the hinge axis. Provenance of every number: README.md.
-->
<mujoco model="two_link_arm">
  <compiler angle="radian" autolimits="true"/>

  <!-- 1 ms: integer divisor of every control period used (0.02 s ... 0.4 s) and well
  below the 20 ms default constraint time constant of the joint limits.
  implicitfast: joint damping integrated implicitly (stable at any damping), one
  evaluation per step (RK4 costs four and treats damping explicitly). -->
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <default class="two_link_arm">
      <joint type="hinge" axis="0 -1 0"/>
      <!-- Visual only (no contacts, no mass): the arm moves in free space. -->
      <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.98 0.65 0.15 1"/>
      <site group="4" rgba="1 0 0 1" size="0.05"/>
      <default class="boom">
        <!-- Reference: range from the source model's boom cylinder stroke (README.md).
        damping [N·m·s/rad], frictionloss [N·m]: untuned, assumed. -->
        <joint range="-0.0158 0.9688" damping="1e4" frictionloss="2e3"/>
        <!-- Worst-case gravity torque 150.8 kN·m (1000 kg payload, full reach):
        250 kN·m gives a 1.66 margin (README.md). -->
        <motor ctrlrange="-2.5e5 2.5e5" forcerange="-2.5e5 2.5e5"/>
      </default>
      <default class="stick">
        <!-- Reference: range from the source model's stick cylinder stroke (README.md).
        damping [N·m·s/rad], frictionloss [N·m]: untuned, assumed. -->
        <joint range="-1.9482 -0.6774" damping="4e3" frictionloss="1e3"/>
        <!-- Worst-case gravity torque 34.8 kN·m: 60 kN·m gives a 1.72 margin. -->
        <motor ctrlrange="-6e4 6e4" forcerange="-6e4 6e4"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Reference: boom foot pin 0.767 + 0.389 m above the ground (source points B, C). -->
    <body name="base" pos="0 0 1.156" childclass="two_link_arm">
      <geom name="base" type="box" pos="0 0 -0.6" size="0.4 0.6 0.55" rgba="0.3 0.3 0.3 1"/>
      <!-- Each link is written in the home pose (turned by its joint's ref about -y), so that
      qpos0 = ref = home: the model opens in the source's reference pose, inside the ranges.
      The joint angle keeps its meaning (the transformation applied is qpos - ref). -->
      <body name="boom" axisangle="0 -1 0 0.5235987755982988">
        <joint name="boom_joint" class="boom" ref="0.5235987755982988"/>
        <!-- Reference: source boom; pin-to-pin 3.845 m; inertia estimated from the mesh. -->
        <inertial pos="1.729 0 0.463" mass="1600" fullinertia="87 1768 1690 -0.2 -14 0.02"/>
        <geom name="boom_foot" type="capsule" fromto="0 0 0 1.729 0 0.6" size="0.15"/>
        <geom name="boom_head" type="capsule" fromto="1.729 0 0.6 3.845 0 0" size="0.15"/>
        <body name="stick" pos="3.845 0 0" axisangle="0 -1 0 -1.0471975511965976">
          <joint name="stick_joint" class="stick" ref="-1.0471975511965976"/>
          <!-- Reference: source arm (stick); pin-to-pin 1.996 m. -->
          <inertial pos="0.476 0 0.119" mass="880" fullinertia="15 302 290 -0.2 23 0.02"/>
          <geom name="stick" type="capsule" fromto="0 0 0 1.996 0 0" size="0.1"/>
          <site name="stick_tip" pos="1.996 0 0"/>
          <!-- Reference: source bucket, welded at its reference pose (70 deg about -y). -->
          <body name="bucket" pos="1.996 0 0" axisangle="0 -1 0 1.2217304763960306">
            <inertial pos="0.231 0 -0.468" mass="450" fullinertia="77 65 55 -0.2 -11 0.02"/>
            <geom name="bucket" type="box" pos="0.231 0 -0.468" size="0.3 0.45 0.35"
                rgba="0.3 0.3 0.3 1"/>
          </body>
          <!-- Point-mass payload at the stick tip: mass set by build_model(). -->
          <body name="payload" pos="1.996 0 0">
            <inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>
            <geom name="payload" type="sphere" size="0.2" rgba="0.45 0.3 0.15 0.6"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="boom_motor" joint="boom_joint" class="boom"/>
    <motor name="stick_motor" joint="stick_joint" class="stick"/>
  </actuator>

  <sensor>
    <jointpos name="boom_pos" joint="boom_joint"/>
    <jointpos name="stick_pos" joint="stick_joint"/>
    <jointvel name="boom_vel" joint="boom_joint"/>
    <jointvel name="stick_vel" joint="stick_joint"/>
    <actuatorfrc name="boom_torque" actuator="boom_motor"/>
    <actuatorfrc name="stick_torque" actuator="stick_motor"/>
    <framepos name="payload_pos" objtype="site" objname="stick_tip"/>
  </sensor>

  <keyframe>
    <!-- Reference: the source model's reference pose, boom 30 deg, stick -60 deg (= qpos0). -->
    <key name="home" qpos="0.5235987755982988 -1.0471975511965976"/>
  </keyframe>
</mujoco>
