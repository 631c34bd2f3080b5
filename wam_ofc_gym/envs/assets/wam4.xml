<!--
  Barrett WAM, 4-DoF (no wrist, blank outer link), torque-controlled.
  Written for wam-ofc-gym from the published numbers; derivation and sources in README.md beside this file.
  Frame: the model frame is Barrett frame 0 (origin at the shoulder centre, z up along the J1 axis).
  Bodies are placed from Barrett's DH table (WAM manual Table 4; libbarrett wam4.conf); every hinge turns
  about its body's local z. Inertials: libbarrett "Sept 2008" link data re-expressed in the body frames,
  products of inertia with the published signs (README.md, "Products of inertia").
  Plant friction (paper Table I): viscous `damping` = B, Coulomb `frictionloss` = b_c.
  Rotor (reflected motor) inertia as `armature` (README.md); the env can switch it off.
  Actuators: `motor`, gear 1, ctrlrange = derived continuous joint torque limits (N m).
-->
<mujoco model="wam4">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler" gravity="0 0 -9.81"/>

  <default>
    <default class="wam">
      <joint type="hinge" axis="0 0 1" limited="true"/>
      <motor gear="1" ctrllimited="true"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" rgba="0.75 0.75 0.78 1"/>
      </default>
      <default class="collision">
        <!-- contype 1, conaffinity 0: the arm touches the floor and the obstacle, never itself -->
        <geom contype="1" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="wam">
      <!-- fixed WAM base: frame 0 is 0.346 m above its bottom -->
      <geom class="visual" type="box" pos="0 0 -0.30" size="0.12 0.12 0.046" rgba="0.3 0.3 0.32 1"/>
      <geom class="visual" type="cylinder" pos="0 0 -0.20" size="0.09 0.06" rgba="0.3 0.3 0.32 1"/>

      <body name="link1">
        <inertial pos="-0.00443 -0.00066 -0.12189" mass="10.7677"
                  fullinertia="0.13488033 0.0904633 0.11328369 -0.00012485 0.00213041 -0.00068555"/>
        <joint name="joint1" range="-2.6 2.6" damping="1.142" frictionloss="2.516" armature="0.2052"/>
        <geom class="visual" type="cylinder" pos="0 0 -0.10" size="0.085 0.05"/>
        <geom class="collision" type="cylinder" pos="0 0 -0.10" size="0.085 0.05"/>

        <body name="link2" quat="0.70710678 -0.70710678 0 0">
          <inertial pos="-0.00237 -0.01542 0.03106" mass="3.8749"
                    fullinertia="0.02140958 0.01558906 0.01377875 -0.00002461 0.00027172 0.0018192"/>
          <joint name="joint2" range="-2.0 2.0" damping="0.946" frictionloss="2.581" armature="0.1888"/>
          <geom class="visual" type="sphere" size="0.07"/>
          <geom class="collision" type="sphere" size="0.07"/>

          <body name="link3" quat="0.70710678 0.70710678 0 0">
            <inertial pos="0.00674 0.00003 0.34249" mass="1.8023"
                      fullinertia="0.05911077 0.05927043 0.0032455 0.00000738 0.00249612 0.00001767"/>
            <joint name="joint3" range="-2.8 2.8" damping="0.309" frictionloss="2.038" armature="0.0669"/>
            <geom class="visual" type="capsule" fromto="0 0 0.08 0 0 0.50" size="0.045"/>
            <geom class="collision" type="capsule" fromto="0 0 0.08 0 0 0.50" size="0.045"/>
            <geom class="visual" type="cylinder" fromto="0.045 -0.05 0.55 0.045 0.05 0.55" size="0.05"/>

            <body name="link4" pos="0.045 0 0.55" quat="0.70710678 -0.70710678 0 0">
              <inertial pos="-0.03405 -0.14054 -0.00003" mass="1.0651"
                        fullinertia="0.01848577 0.00197517 0.01891658 0.00160868 0.00000219 -0.00000515"/>
              <joint name="joint4" range="-0.9 3.1" damping="0.255" frictionloss="0.956" armature="0.0346"/>
              <geom class="visual" type="capsule" fromto="-0.045 -0.04 0 -0.045 -0.33 0" size="0.04"/>
              <geom class="collision" type="capsule" fromto="-0.045 -0.04 0 -0.045 -0.33 0" size="0.04"/>
              <geom class="visual" type="sphere" pos="-0.045 -0.35 0" size="0.03" rgba="0.2 0.2 0.22 1"/>
              <!-- Barrett's 4-DoF tool frame: 0.35 m along the forearm from frame 4 (manual Table 4) -->
              <site name="ee" pos="-0.045 -0.35 0" size="0.01" rgba="1 0.5 0 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor class="wam" name="motor1" joint="joint1" ctrlrange="-62.58 62.58"/>
    <motor class="wam" name="motor2" joint="joint2" ctrlrange="-84.18 84.18"/>
    <motor class="wam" name="motor3" joint="joint3" ctrlrange="-50.11 50.11"/>
    <motor class="wam" name="motor4" joint="joint4" ctrlrange="-26.82 26.82"/>
  </actuator>

  <keyframe>
    <!-- the paper's start posture q0 (section IV-A), held by gravity compensation g(q0) -->
    <key name="home" qpos="0 -0.89 0 2.0"/>
  </keyframe>
</mujoco>
