<!-- Small-scale (about 1:14) Liebherr backhoe excavator arm: boom, stick and bucket, each
     driven by a flow-fed hydraulic cylinder. See README.md for every number and its source. -->
<mujoco model="excavator">
  <compiler angle="radian" autolimits="true"/>

  <!-- 1 ms physics step: the 20 ms (50 Hz PWM) control period is 20 steps. implicitfast
       integrates the actuator and joint damping implicitly. -->
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="excavator">
      <!-- Every hinge turns about -y, so a positive angle turns a link's x axis from +x towards +z
           (boom up, stick out, bucket open). -->
      <joint axis="0 -1 0" damping="0.005"/>
      <site size="0.004" rgba="0.9 0.1 0.1 1" group="4"/>
      <default class="link">
        <geom type="box" rgba="0.95 0.75 0.1 1" group="2"/>
      </default>
      <default class="cylinder">
        <geom type="cylinder" contype="0" conaffinity="0" group="2"/>
        <default class="barrel">
          <geom rgba="0.25 0.25 0.25 1"/>
        </default>
        <default class="rod">
          <geom rgba="0.8 0.8 0.85 1"/>
          <!-- armature: inertance of the oil in the hoses, rho*l*(A1^2 + A2^2)/A_hose = 850 kg/m^3
               * 0.3 m * (4.04e-8 + 2.27e-8) m^4 / 1.26e-5 m^2 (4 mm bore hose) = 1.3 kg, taken as
               1 kg. It also keeps the stiff servo on the light rod stable at a 1 ms step.
               damping: seal friction as viscous damping (assumed). -->
          <joint type="slide" axis="1 0 0" armature="1" damping="20"/>
        </default>
      </default>
      <!-- intvelocity: the actuator state integrates the commanded rod speed (flow / area) into a
           stroke set point that a stiff servo follows, like oil trapped in a flow-fed cylinder.
           Reference: kp = 3e6 N/m ~ oil-column stiffness beta*(A1^2/V1 + A2^2/V2) with
           beta_eff = 7e8 Pa, A1 = 2.01e-4 m^2, A2 = 1.51e-4 m^2, V1 = V2 = 1.5e-5 m^3 (README).
           Force range: retract 10 bar * annulus = -150.8 N, extend 10 bar * piston = 201.1 N.
           ctrl: commanded rod speed [m/s]; |ctrl| <= 0.3 m/s, above the 0.25 m/s at which the
           fully open return edge (1.2 mm^2) lets a load within the force range overrun on the
           make-up check (10 bar on the annulus), and the 111 mm/s of 1 L/min into it (a safety
           clamp, not the hydraulics). -->
      <intvelocity kp="3e6" ctrlrange="-0.3 0.3" forcerange="-150.8 201.1"/>
      <!-- Stiff loop closure: time constant 2 ms (2 timesteps, MuJoCo's safe minimum) and a
           constant impedance of 0.99 (0.999 rings against the servo at a 1 ms step). -->
      <equality solref="0.002 1" solimp="0.99 0.99 0.001"/>
    </default>
  </default>

  <worldbody>
    <!-- Turret, fixed: the test stand carries it 0.40 m above the floor of scene.xml. -->
    <body name="base" childclass="excavator">
      <geom name="turret" class="link" pos="0 0 0.06" size="0.09 0.07 0.06" rgba="0.3 0.3 0.3 1"/>
      <geom name="boom_foot" class="link" pos="0.05 0 0.11" size="0.03 0.03 0.05"/>
      <site name="boom_cyl_base_pin" pos="0.0776 0 0.0749"/>

      <!-- Every body is written in the home pose and its joint's ref is the joint's value there,
           so qpos0 = home with the loops closed. A joint applies qpos - ref, so the values keep
           their meaning: hinge 0 = the link's x axis along its parent's; pivot 0 = the barrel at
           0.5373 (boom), 0.1160 (stick), 0.1369 (bucket) rad about -y; slide 0 = the rod end at
           L_min from the base pin. Each barrel sits at its base pin, pointing at its rod pin in
           the home pose; its rod body at L_min + the home stroke along the barrel axis. -->
      <body name="boom_cyl_barrel" pos="0.0776 0 0.0749" axisangle="0 -1 0 0.537284572555">
        <joint name="boom_cyl_pivot" ref="-1.54274446595e-05"/>
        <inertial pos="0.06 0 0" mass="0.06" diaginertia="3e-6 9e-5 9e-5"/>
        <geom name="boom_cyl_barrel" class="barrel" fromto="0 0 0 0.125 0 0" size="0.01"/>
        <body name="boom_cyl_rod" pos="0.187731904121 0 0">
          <joint name="boom_cyl_slide" class="rod" range="0 0.09" ref="0.0477319041207"/>
          <inertial pos="-0.055 0 0" mass="0.04" diaginertia="3e-7 4e-5 4e-5"/>
          <geom name="boom_cyl_rod" class="rod" fromto="-0.11 0 0 0 0 0" size="0.004"/>
          <site name="boom_cyl_rod_end"/>
        </body>
      </body>

      <body name="boom" pos="0.05 0 0.15" axisangle="0 -1 0 0.25">
        <joint name="boom" range="-0.38 0.86" ref="0.25"/>
        <!-- Slender beam 0.40 m, 0.6 kg: Iyy = Izz = m l^2 / 12. -->
        <inertial pos="0.2 0 0" mass="0.6" diaginertia="6.5e-5 8e-3 8e-3"/>
        <geom name="boom" class="link" pos="0.2 0 0" size="0.2 0.012 0.015"/>
        <site name="boom_cyl_rod_pin" pos="0.1882 0 -0.0264"/>
        <site name="stick_cyl_base_pin" pos="0.2288 0 0.0364"/>

        <body name="stick_cyl_barrel" pos="0.2288 0 0.0364" axisangle="0 -1 0 0.116042193993">
          <joint name="stick_cyl_pivot" ref="4.21939928867e-05"/>
          <inertial pos="0.055 0 0" mass="0.06" diaginertia="3e-6 8e-5 8e-5"/>
          <geom name="stick_cyl_barrel" class="barrel" fromto="0 0 0 0.115 0 0" size="0.01"/>
          <body name="stick_cyl_rod" pos="0.168341787341 0 0">
            <joint name="stick_cyl_slide" class="rod" range="0 0.08" ref="0.0383417873412"/>
            <inertial pos="-0.05 0 0" mass="0.04" diaginertia="3e-7 3.5e-5 3.5e-5"/>
            <geom name="stick_cyl_rod" class="rod" fromto="-0.1 0 0 0 0 0" size="0.004"/>
            <site name="stick_cyl_rod_end"/>
          </body>
        </body>

        <body name="stick" pos="0.4 0 0" axisangle="0 -1 0 -1.65">
          <joint name="stick" range="-2.51 -0.87" ref="-1.65"/>
          <!-- 0.266 m beam (0.056 m rear lever + 0.21 m), 0.3 kg. -->
          <inertial pos="0.085 0 0.005" mass="0.3" diaginertia="2e-5 1.8e-3 1.8e-3"/>
          <geom name="stick" class="link" pos="0.077 0 0" size="0.133 0.01 0.012"/>
          <site name="stick_cyl_rod_pin" pos="-0.0554 0 -0.0084"/>
          <site name="bucket_cyl_base_pin" pos="0.0545 0 0.0219"/>

          <body name="bucket_cyl_barrel" pos="0.0545 0 0.0219" axisangle="0 -1 0 0.136919063094">
            <joint name="bucket_cyl_pivot" ref="1.90630941432e-05"/>
            <inertial pos="0.05 0 0" mass="0.06" diaginertia="3e-6 7e-5 7e-5"/>
            <geom name="bucket_cyl_barrel" class="barrel" fromto="0 0 0 0.105 0 0" size="0.01"/>
            <body name="bucket_cyl_rod" pos="0.15435354482 0 0">
              <joint name="bucket_cyl_slide" class="rod" range="0 0.07" ref="0.0343535448199"/>
              <inertial pos="-0.045 0 0" mass="0.04" diaginertia="3e-7 3e-5 3e-5"/>
              <geom name="bucket_cyl_rod" class="rod" fromto="-0.09 0 0 0 0 0" size="0.004"/>
              <site name="bucket_cyl_rod_end"/>
            </body>
          </body>

          <body name="bucket" pos="0.21 0 0" axisangle="0 -1 0 -0.6">
            <joint name="bucket" range="-1.61 0.33" ref="-0.6"/>
            <!-- Bucket frame: x from the hinge to the cutting edge; the back shell is on +z, the
                 opening on -z (the side the tip moves to when the bucket curls, q3 < 0). -->
            <inertial pos="0.045 0 0.02" mass="0.15" diaginertia="1.5e-4 1.7e-4 1e-4"/>
            <geom name="bucket_back" class="link" pos="0.05 0 0.035" size="0.05 0.04 0.003"/>
            <geom name="bucket_floor" class="link" pos="0.097 0 0.017" size="0.003 0.04 0.018"/>
            <geom name="bucket_lug" class="link" pos="-0.005 0 0.02" size="0.02 0.008 0.018"/>
            <site name="bucket_cyl_rod_pin" pos="-0.0264 0 0.034"/>
            <site name="tip" pos="0.1 0 0"/>
            <!-- Payload: a point mass in the cavity; build_model() sets its mass. -->
            <body name="payload" pos="0.05 0 0.02">
              <site name="payload" size="0.008" rgba="0.5 0.3 0.1 1" group="2"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- The base is welded to the world, so MuJoCo's parent-child filter does not cover
         base-boom; the other pairs are not parent and child and may overlap in this simplified
         geometry. -->
    <exclude name="base_boom" body1="base" body2="boom"/>
    <exclude name="base_stick" body1="base" body2="stick"/>
    <exclude name="base_bucket" body1="base" body2="bucket"/>
    <exclude name="boom_bucket" body1="boom" body2="bucket"/>
  </contact>

  <equality>
    <!-- Rod end to the driven link: closes each cylinder loop. -->
    <connect name="boom_cyl_loop" class="excavator" site1="boom_cyl_rod_end" site2="boom_cyl_rod_pin"/>
    <connect name="stick_cyl_loop" class="excavator" site1="stick_cyl_rod_end" site2="stick_cyl_rod_pin"/>
    <connect name="bucket_cyl_loop" class="excavator" site1="bucket_cyl_rod_end" site2="bucket_cyl_rod_pin"/>
  </equality>

  <actuator>
    <intvelocity name="boom_cyl" class="excavator" joint="boom_cyl_slide" actrange="0 0.09"/>
    <intvelocity name="stick_cyl" class="excavator" joint="stick_cyl_slide" actrange="0 0.08"/>
    <intvelocity name="bucket_cyl" class="excavator" joint="bucket_cyl_slide" actrange="0 0.07"/>
  </actuator>

  <!-- home = qpos0: hinges (0.25, -1.65, -0.6) rad with the loops closed, and each actuator
       state at its stroke (the state dtdc_twin.machines.excavator.model.set_configuration gives;
       MJCF has no initial actuator state, so act is 0 after a plain reset and this keyframe is
       what starts the servos at the strokes). qpos order: boom pivot, boom stroke, boom, stick
       pivot, stick stroke, stick, bucket pivot, bucket stroke, bucket. -->
  <keyframe>
    <key name="home"
      qpos="-1.54274446595e-05 0.0477319041207 0.25 4.21939928867e-05 0.0383417873412 -1.65 1.90630941432e-05 0.0343535448199 -0.6"
      act="0.0477319041207 0.0383417873412 0.0343535448199"/>
  </keyframe>

  <sensor>
    <!-- Measured: the linear displacement sensors (stroke [m]). -->
    <jointpos name="boom_stroke" joint="boom_cyl_slide"/>
    <jointpos name="stick_stroke" joint="stick_cyl_slide"/>
    <jointpos name="bucket_stroke" joint="bucket_cyl_slide"/>
    <!-- Ground truth. -->
    <jointpos name="boom_angle" joint="boom"/>
    <jointpos name="stick_angle" joint="stick"/>
    <jointpos name="bucket_angle" joint="bucket"/>
    <jointvel name="boom_rate" joint="boom"/>
    <jointvel name="stick_rate" joint="stick"/>
    <jointvel name="bucket_rate" joint="bucket"/>
    <jointvel name="boom_stroke_rate" joint="boom_cyl_slide"/>
    <jointvel name="stick_stroke_rate" joint="stick_cyl_slide"/>
    <jointvel name="bucket_stroke_rate" joint="bucket_cyl_slide"/>
    <actuatorfrc name="boom_cyl_force" actuator="boom_cyl"/>
    <actuatorfrc name="stick_cyl_force" actuator="stick_cyl"/>
    <actuatorfrc name="bucket_cyl_force" actuator="bucket_cyl"/>
    <framepos name="tip_pos" objtype="site" objname="tip"/>
    <framelinvel name="tip_vel" objtype="site" objname="tip"/>
    <framexaxis name="bucket_xaxis" objtype="body" objname="bucket"/>
  </sensor>
</mujoco>
