<!--
  Barrett WAM 7-DOF arm (no hand), Menagerie style.

  Every number is traced in models/README.md ("WAM", derivation steps 1-11). "step N" below is
  that section's derivation step; its "Sources" table names the datasheets and code behind each.

  Control: position servos, ctrl = joint target [rad]. Actuator kv plus joint damping is 0.05 s x kp on every
  joint, so a trajectory is followed 50 ms late but on its path; to remove the lag, command
  ctrl = q_des + 0.05 * qdot_des (README step 7). Give an attached hand's bodies gravcomp="1" too.

  Frames: the base body's origin is the centre of the mounting face (z up, J1 axis along z). Each linkN body
  has its joint jN at its origin, rotating about local +z (step 1, equal to the LB7 standard-DH chain
  with frame 0 0.346 m above the mounting face). attachment_site is the flange face: 0.0609 m along link7 +z,
  identity orientation, so a hand attached there has its +z pointing out of the flange.
-->
<mujoco model="wam">
  <compiler angle="radian" autolimits="true"/>

  <!-- Implicit-in-velocity integration keeps the actuator kv and the joint damping stable at 2 ms. -->
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="wam">
      <!-- actuatorgravcomp: the gravity-compensation torque (body gravcomp="1" below) is delivered by the joint's
           motor, like libbarrett's separate gravity term, so PD + gravity together stay inside actuatorfrcrange. -->
      <joint type="hinge" axis="0 0 1" actuatorgravcomp="true"/>
      <site group="4" rgba="1 0.5 0 1" size="0.005"/>

      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" material="wam_white"/>
        <default class="visual_dark">
          <geom material="wam_black"/>
        </default>
        <default class="visual_metal">
          <geom material="wam_metal"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" density="0"/>
      </default>

      <!-- Drive groups (step 2): large = J1-J4 (1.49 N m motors), small = J5-J7 (wrist motors); the group holds
           the passive joint damping. Per-joint classes keep each joint's range, armature and torque limit next to
           its servo gains: range = UM/LBcal hard stop minus 0.05 rad (steps 4 and 6); ctrlrange = range; armature =
           reflected rotor inertia; kp = libbarrett joint_position_control kp; kv = 0.05 s * kp - damping;
           forcerange = actuatorfrcrange = JHU URDF effort. -->
      <default class="large">
        <joint damping="0.5"/>
        <default class="j1">
          <joint range="-2.55 2.55" armature="0.2052" actuatorfrcrange="-60 60"/>
          <position ctrlrange="-2.55 2.55" kp="900" kv="44.5" forcerange="-60 60"/>
        </default>
        <default class="j2">
          <joint range="-1.95 1.95" armature="0.1888" actuatorfrcrange="-60 60"/>
          <position ctrlrange="-1.95 1.95" kp="2500" kv="124.5" forcerange="-60 60"/>
        </default>
        <default class="j3">
          <joint range="-2.75 2.75" armature="0.0669" actuatorfrcrange="-45 45"/>
          <position ctrlrange="-2.75 2.75" kp="600" kv="29.5" forcerange="-45 45"/>
        </default>
        <default class="j4">
          <joint range="-0.85 3.05" armature="0.0346" actuatorfrcrange="-30 30"/>
          <position ctrlrange="-0.85 3.05" kp="500" kv="24.5" forcerange="-30 30"/>
        </default>
      </default>
      <default class="small">
        <joint damping="0.05"/>
        <default class="j5">
          <joint range="-4.71 1.19" armature="0.00323" actuatorfrcrange="-10 10"/>
          <position ctrlrange="-4.71 1.19" kp="50" kv="2.45" forcerange="-10 10"/>
        </default>
        <default class="j6">
          <joint range="-1.55 1.55" armature="0.00323" actuatorfrcrange="-10 10"/>
          <position ctrlrange="-1.55 1.55" kp="50" kv="2.45" forcerange="-10 10"/>
        </default>
        <default class="j7">
          <joint range="-2.95 2.95" armature="0.000317" actuatorfrcrange="-10 10"/>
          <position ctrlrange="-2.95 2.95" kp="8" kv="0.35" forcerange="-10 10"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="wam_white" rgba="0.9 0.9 0.88 1" specular="0.4" shininess="0.3"/>
    <material name="wam_black" rgba="0.12 0.12 0.12 1" specular="0.4" shininess="0.3"/>
    <material name="wam_metal" rgba="0.6 0.6 0.62 1" specular="0.8" shininess="0.6"/>
  </asset>

  <worldbody>
    <!-- Fixed base: 9.97 kg (AC-02 via UW, step 3). Only the mass is sourced; the CoM and inertia are those of
         a solid box filling the base envelope (step 8). A fixed body's inertia never enters the dynamics. -->
    <body name="base" childclass="wam">
      <inertial mass="9.97" pos="-0.04 0 0.08" diaginertia="0.0864 0.1123 0.1728"/>
      <geom name="base_visual" class="visual_dark" type="box" pos="-0.04 0 0.08" size="0.18 0.14 0.08"/>
      <geom name="base_collision" class="collision" type="box" pos="-0.04 0 0.08" size="0.18 0.14 0.08"/>

      <!-- link1: shoulder housing, J1 base yaw. Origin = DH frame 0 (J1/J2 axis intersection). -->
      <body name="link1" pos="0 0 0.346" gravcomp="1">
        <inertial mass="10.7677" pos="-0.00443 -0.00066 -0.12189"
            fullinertia="0.13488033 0.0904633 0.11328369 -0.00012485 0.00213041 -0.00068555"/>
        <joint name="j1" class="j1"/>
        <geom name="link1_housing_visual" class="visual" type="cylinder" pos="0 0 -0.123" size="0.14 0.063"/>
        <geom name="link1_ear_left_visual" class="visual" type="box" pos="0 0.142 0.0095" size="0.07 0.032 0.08"/>
        <geom name="link1_ear_right_visual" class="visual" type="box" pos="0 -0.142 0.0095" size="0.07 0.032 0.08"/>
        <geom name="link1_housing_collision" class="collision" type="cylinder" pos="0 0 -0.123" size="0.14 0.063"/>
        <geom name="link1_ear_left_collision" class="collision" type="box" pos="0 0.142 0.0095"
            size="0.07 0.032 0.08"/>
        <geom name="link1_ear_right_collision" class="collision" type="box" pos="0 -0.142 0.0095"
            size="0.07 0.032 0.08"/>

        <!-- link2: shoulder pitch, J2. -->
        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
          <inertial mass="3.8749" pos="-0.00237 -0.01542 0.03106"
              fullinertia="0.02140958 0.01558906 0.01377875 -2.461e-05 0.00027172 0.0018192"/>
          <joint name="j2" class="j2"/>
          <geom name="link2_visual" class="visual_dark" type="box" pos="0 -0.02275 0" size="0.0635 0.08625 0.06"/>
          <geom name="link2_collision" class="collision" type="box" pos="0 -0.02275 0" size="0.0635 0.08625 0.06"/>

          <!-- link3: upper arm, J3 shoulder roll. -->
          <body name="link3" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
            <inertial mass="1.8023" pos="0.00674 3e-05 0.34249"
                fullinertia="0.05911077 0.05927043 0.0032455 7.38e-06 0.00249612 1.767e-05"/>
            <joint name="j3" class="j3"/>
            <geom name="link3_tube_visual" class="visual" type="capsule" fromto="0 0 0 0 0 0.55" size="0.045"/>
            <geom name="link3_elbow_visual" class="visual_dark" type="cylinder" pos="0.045 0 0.55"
                quat="0.7071067811865476 0.7071067811865476 0 0" size="0.04 0.045"/>
            <geom name="link3_tube_collision" class="collision" type="capsule" fromto="0 0 0 0 0 0.55" size="0.045"/>
            <geom name="link3_elbow_collision" class="collision" type="cylinder" pos="0.045 0 0.55"
                quat="0.7071067811865476 0.7071067811865476 0 0" size="0.04 0.045"/>

            <!-- link4: elbow and forearm, J4. -->
            <body name="link4" pos="0.045 0 0.55" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
              <inertial mass="2.17266212" pos="-0.03946592 -0.11927695 6.822e-05"
                  fullinertia="0.01067491 0.00282036 0.01058659 0.00135557 4.503e-05 0.00011002"/>
              <joint name="j4" class="j4"/>
              <geom name="link4_elbow_visual" class="visual_dark" type="box" pos="-0.0185 -0.0125 0"
                  size="0.0715 0.0655 0.0445"/>
              <geom name="link4_forearm_visual" class="visual" type="capsule" fromto="-0.045 -0.05 0 -0.045 -0.23 0"
                  size="0.045"/>
              <geom name="link4_elbow_collision" class="collision" type="box" pos="-0.0185 -0.0125 0"
                  size="0.0715 0.0655 0.0445"/>
              <geom name="link4_forearm_collision" class="collision" type="capsule"
                  fromto="-0.045 -0.05 0 -0.045 -0.23 0" size="0.045"/>

              <!-- link5: wrist yaw, J5. The body origin is the wrist centre (d5 = 0.30 folded into the offset). -->
              <body name="link5" pos="-0.045 -0.3 0" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
                <inertial mass="0.35655692" pos="5.483e-05 0.00148493 -0.02886286"
                    fullinertia="0.00037112 0.00038209 0.00019434 -3e-08 8e-08 1.613e-05"/>
                <joint name="j5" class="j5"/>
                <geom name="link5_visual" class="visual_dark" type="cylinder" pos="0 0 -0.0015" size="0.0425 0.0255"/>
                <geom name="link5_collision" class="collision" type="cylinder" pos="0 0 -0.0015"
                    size="0.0425 0.0255"/>

                <!-- link6: wrist pitch, J6. -->
                <body name="link6" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
                  <inertial mass="0.40915886" pos="-5.923e-05 -0.02419052 -0.01686123"
                      fullinertia="0.00054889 0.00045133 0.00023846 1e-07 1.9e-07 4.43e-05"/>
                  <joint name="j6" class="j6"/>
                  <geom name="link6_visual" class="visual_dark" type="box" pos="0 -0.0175 -0.0075"
                      size="0.0444 0.0425 0.0515"/>
                  <geom name="link6_collision" class="collision" type="box" pos="0 -0.0175 -0.0075"
                      size="0.0444 0.0425 0.0515"/>

                  <!-- link7: wrist roll and output plate, J7. -->
                  <body name="link7" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
                    <inertial mass="0.0754827" pos="0.00014836 7.252e-05 0.05754815"
                        fullinertia="3.911e-05 3.877e-05 7.614e-05 1.9e-07 0 0"/>
                    <joint name="j7" class="j7"/>
                    <geom name="link7_visual" class="visual_metal" type="cylinder" pos="0 0 0.05445"
                        size="0.0445 0.00645"/>
                    <geom name="link7_collision" class="collision" type="cylinder" pos="0 0 0.05445"
                        size="0.0445 0.00645"/>
                    <site name="attachment_site" pos="0 0 0.0609"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="link1" body2="link3"/>
    <exclude body1="link4" body2="link6"/>
    <exclude body1="link5" body2="link7"/>
  </contact>

  <actuator>
    <position name="j1" joint="j1" class="j1"/>
    <position name="j2" joint="j2" class="j2"/>
    <position name="j3" joint="j3" class="j3"/>
    <position name="j4" joint="j4" class="j4"/>
    <position name="j5" joint="j5" class="j5"/>
    <position name="j6" joint="j6" class="j6"/>
    <position name="j7" joint="j7" class="j7"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0.5 0 1.8 0 0.8416 0" ctrl="0 0.5 0 1.8 0 0.8416 0"/>
    <key name="rest" qpos="0 -1.95 0 3.05 0 0 0" ctrl="0 -1.95 0 3.05 0 0 0"/>
  </keyframe>
</mujoco>
