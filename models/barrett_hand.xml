<!--
  BarrettHand BH8-280 (fingertip torque sensors), written for kbgrasp from published kinematics.
  Sources and derivation: models/README.md, "BarrettHand" ("step N" is its derivation step;
  its "Sources" table names the published data behind each).

  Frames. The root body `bhand` has its origin on the mounting face (the WAM flange):
    +z  out of the palm: the approach direction;
    +y  toward F3 (the fixed finger);
    +x  toward F2 (F1 sits at -x, F2 at +x, both opposite F3 at zero spread).
  Site `palm` is the grasp frame: the centre of the palm face, same axes.

  Fingers. Each finger link has x along the link, z along its joint axis and +y on the
  grasp side, so a positive joint angle closes the finger. Inner joints go 0 (open, flat)
  to 140 deg; the outer (distal) joint is relative to the inner link, 0 to 48 deg, on top
  of a fixed 42 deg bend. The distal follows the inner at 1/3 while the clutch is
  engaged; the breakaway (TorqueSwitch) is emulated by kbgrasp.robot.hand.BarrettHandController,
  which drives the `*_inner` and `*_outer` position actuators (stall-and-hold: the worm
  drive is not backdrivable, so a stopped finger keeps its target).
  Spread: F1 turns about -z and F2 about +z, so equal joint values mirror each other;
  an equality keeps f2_spread = f1_spread and one actuator drives f1_spread.

  Gravity compensation (gravcomp="1" on every body) is delivered like the WAM's: the arm
  carries the hand without sagging at the flange.

  Strain gauges: `*_strain` sensors read the torque the drive applies about each distal
  joint [N m], which at rest equals the external torque on the fingertip link (step 7).
-->
<mujoco model="barrett_hand">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="bhand">
      <joint damping="0.01" armature="0.002"/>
      <default class="bhand_visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0" rgba="0.25 0.25 0.27 1"/>
      </default>
      <!-- Every hand collider carries pad contact values: stiff (solref 4 ms) so a 2 mm blade
           is not pinched through, condim 6 (torsional + rolling friction) against twist, and
           priority 2 so these values win against knife, foam and board (models/README.md, "Contact and solver settings").
           Rolling friction 2 mm (MuJoCo's default is 1 mm) stands for the few-mm contact patch
           of a loaded pad; with 1 mm a narrow blade pinched near its spine rolled 5-9 deg in
           3 s about the line of the three tip contacts (models/README.md). -->
      <default class="bhand_collision">
        <geom type="capsule" group="3" density="0" contype="2" conaffinity="1" condim="6" priority="2"
          friction="1 0.02 0.002" solref="0.004 1" solimp="0.95 0.99 0.001" rgba="0.8 0.4 0.1 0.5"/>
        <default class="bhand_pad">
          <geom rgba="0.9 0.6 0.2 0.6"/>
        </default>
      </default>
      <default class="spread">
        <joint axis="0 0 1" range="0 3.1416" armature="0.0005" damping="0.05"/>
        <position kp="20" kv="0.3" ctrlrange="0 3.1416" forcerange="-5 5"/>
      </default>
      <!-- Inner joint: 125:1 worm drive; armature = rotor inertia 1.41e-7 x 125^2 (step 5). -->
      <default class="inner">
        <joint axis="0 0 1" range="0 2.4435" armature="0.0022"/>
        <position kp="30" kv="0.5" ctrlrange="0 2.4435" forcerange="-5 5"/>
      </default>
      <!-- Outer joint: 93.75:1 from the motor; armature = 1.41e-7 x 93.75^2. -->
      <default class="outer">
        <joint axis="0 0 1" range="0 0.8378" armature="0.0012"/>
        <position kp="10" kv="0.1" ctrlrange="0 0.8378" forcerange="-2 2"/>
      </default>
      <site size="0.004" rgba="1 0 0 1" group="4"/>
    </default>
  </default>

  <worldbody>
    <body name="bhand" gravcomp="1" childclass="bhand">
      <!-- Palm with the fixed F3 knuckle, BHMP mass properties (step 4). -->
      <inertial pos="0.00005 -0.00446 0.03727" mass="0.60858"
        fullinertia="6.986e-4 5.035e-4 6.225e-4 2.76e-7 -7.81e-7 -6.44e-5"/>
      <geom name="palm_shell_visual" class="bhand_visual" type="cylinder" size="0.0445 0.0375" pos="0 0 0.0375"/>
      <geom name="f3_knuckle_visual" class="bhand_visual" type="box" size="0.0125 0.015 0.025" pos="0 0.05 0.065"/>
      <geom name="palm_shell" class="bhand_collision" type="cylinder" size="0.0445 0.0375" pos="0 0 0.0375"/>
      <geom name="palm_pad" class="bhand_pad" type="box" size="0.040 0.022 0.002" pos="0 0 0.077"/>
      <geom name="f3_knuckle" class="bhand_collision" type="box" size="0.0125 0.015 0.025" pos="0 0.05 0.065"/>
      <site name="palm" pos="0 0 0.079" group="4"/>

      <!-- F1: spread link at x = -0.025 turning about -z; inner axis 0.050 out, 0.0339 up (step 1). -->
      <body name="f1_knuckle" gravcomp="1" pos="-0.025 0 0.0415" quat="0.70711 0 0 -0.70711">
        <inertial pos="0.030616 0.000073 0.011201" mass="0.14109"
          fullinertia="2.067e-5 7.411e-5 6.821e-5 2.6e-7 6.35e-6 1.7e-8"/>
        <joint name="f1_spread" class="spread" axis="0 0 -1"/>
        <geom name="f1_knuckle_visual" class="bhand_visual" type="box" size="0.0385 0.0125 0.027" pos="0.0265 0 0.0215"/>
        <geom name="f1_knuckle" class="bhand_collision" type="box" size="0.0385 0.0125 0.027" pos="0.0265 0 0.0215"/>
        <body name="f1_prox" gravcomp="1" pos="0.050 0 0.0339" quat="0.70711 0.70711 0 0">
          <inertial pos="0.023133 0.000786 0.000528" mass="0.062139"
            fullinertia="4.816e-6 4.332e-5 4.444e-5 5.8e-7 -7.25e-7 0"/>
          <joint name="f1_inner" class="inner"/>
          <geom name="f1_prox_visual" class="bhand_visual" size="0.011" fromto="0 0 0 0.070 0 0"/>
          <geom name="f1_prox" class="bhand_pad" size="0.011" fromto="0.008 0 0 0.066 0 0"/>
          <body name="f1_dist" gravcomp="1" pos="0.070 0.003 0" quat="0.93358 0 0 0.35837">
            <inertial pos="0.02295 0.001074 0.000418" mass="0.04166"
              fullinertia="3.12e-6 1.695e-5 1.581e-5 4.51e-7 -2.98e-7 0"/>
            <joint name="f1_outer" class="outer"/>
            <geom name="f1_dist_visual" class="bhand_visual" size="0.0095" fromto="0 0 0 0.048 0 0"/>
            <geom name="f1_tip" class="bhand_pad" size="0.0095" fromto="0.006 0 0 0.048 0 0"/>
            <site name="f1_tip" pos="0.048 0.0095 0"/>
          </body>
        </body>
      </body>

      <!-- F2: the mirror image of F1 at x = +0.025, turning about +z. -->
      <body name="f2_knuckle" gravcomp="1" pos="0.025 0 0.0415" quat="0.70711 0 0 -0.70711">
        <inertial pos="0.030616 0.000073 0.011201" mass="0.14109"
          fullinertia="2.067e-5 7.411e-5 6.821e-5 2.6e-7 6.35e-6 1.7e-8"/>
        <joint name="f2_spread" class="spread" axis="0 0 1"/>
        <geom name="f2_knuckle_visual" class="bhand_visual" type="box" size="0.0385 0.0125 0.027" pos="0.0265 0 0.0215"/>
        <geom name="f2_knuckle" class="bhand_collision" type="box" size="0.0385 0.0125 0.027" pos="0.0265 0 0.0215"/>
        <body name="f2_prox" gravcomp="1" pos="0.050 0 0.0339" quat="0.70711 0.70711 0 0">
          <inertial pos="0.023133 0.000786 0.000528" mass="0.062139"
            fullinertia="4.816e-6 4.332e-5 4.444e-5 5.8e-7 -7.25e-7 0"/>
          <joint name="f2_inner" class="inner"/>
          <geom name="f2_prox_visual" class="bhand_visual" size="0.011" fromto="0 0 0 0.070 0 0"/>
          <geom name="f2_prox" class="bhand_pad" size="0.011" fromto="0.008 0 0 0.066 0 0"/>
          <body name="f2_dist" gravcomp="1" pos="0.070 0.003 0" quat="0.93358 0 0 0.35837">
            <inertial pos="0.02295 0.001074 0.000418" mass="0.04166"
              fullinertia="3.12e-6 1.695e-5 1.581e-5 4.51e-7 -2.98e-7 0"/>
            <joint name="f2_outer" class="outer"/>
            <geom name="f2_dist_visual" class="bhand_visual" size="0.0095" fromto="0 0 0 0.048 0 0"/>
            <geom name="f2_tip" class="bhand_pad" size="0.0095" fromto="0.006 0 0 0.048 0 0"/>
            <site name="f2_tip" pos="0.048 0.0095 0"/>
          </body>
        </body>
      </body>

      <!-- F3: inner axis fixed to the palm at (0, +0.050, 0.0754); link x = +y of the palm. -->
      <body name="f3_prox" gravcomp="1" pos="0 0.050 0.0754" quat="0.5 0.5 0.5 0.5">
        <inertial pos="0.023133 0.000786 0.000528" mass="0.062139"
          fullinertia="4.816e-6 4.332e-5 4.444e-5 5.8e-7 -7.25e-7 0"/>
        <joint name="f3_inner" class="inner"/>
        <geom name="f3_prox_visual" class="bhand_visual" size="0.011" fromto="0 0 0 0.070 0 0"/>
        <geom name="f3_prox" class="bhand_pad" size="0.011" fromto="0.008 0 0 0.066 0 0"/>
        <body name="f3_dist" gravcomp="1" pos="0.070 0.003 0" quat="0.93358 0 0 0.35837">
          <inertial pos="0.02295 0.001074 0.000418" mass="0.04166"
            fullinertia="3.12e-6 1.695e-5 1.581e-5 4.51e-7 -2.98e-7 0"/>
          <joint name="f3_outer" class="outer"/>
          <geom name="f3_dist_visual" class="bhand_visual" size="0.0095" fromto="0 0 0 0.048 0 0"/>
          <geom name="f3_tip" class="bhand_pad" size="0.0095" fromto="0.006 0 0 0.048 0 0"/>
          <site name="f3_tip" pos="0.048 0.0095 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- One spread motor drives F1 and F2 through gears, equal and opposite (step 3). -->
    <joint name="spread_mirror" joint1="f2_spread" joint2="f1_spread" polycoef="0 1 0 0 0"
      solref="0.004 1"/>
  </equality>

  <actuator>
    <position name="spread" class="spread" joint="f1_spread"/>
    <position name="f1_inner" class="inner" joint="f1_inner"/>
    <position name="f2_inner" class="inner" joint="f2_inner"/>
    <position name="f3_inner" class="inner" joint="f3_inner"/>
    <position name="f1_outer" class="outer" joint="f1_outer"/>
    <position name="f2_outer" class="outer" joint="f2_outer"/>
    <position name="f3_outer" class="outer" joint="f3_outer"/>
  </actuator>

  <sensor>
    <jointactuatorfrc name="f1_strain" joint="f1_outer"/>
    <jointactuatorfrc name="f2_strain" joint="f2_outer"/>
    <jointactuatorfrc name="f3_strain" joint="f3_outer"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0 0 0 0 0 0" ctrl="0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
