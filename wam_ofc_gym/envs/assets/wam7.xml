<!--
  Barrett WAM, 7-DoF with wrist (no hand), torque-controlled.
  Written for wam-ofc-gym from the published numbers; derivation and sources in README.md beside this file.
  Frame: Barrett frame 0 (shoulder centre, z up). Bodies from the DH table of the WAM manual Table 5 /
  libbarrett wam7w.conf (alpha7 = 0, d7 = 0.06). Links 1-3 as in wam4.xml; link 4 with the wrist motors and
  links 5-7 from libbarrett's "March 2009" set, products of inertia with the published signs.
-->
<mujoco model="wam7">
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
        <geom contype="1" conaffinity="0" group="3" rgba="0.8 0.3 0.3 0.3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="wam">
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
              <inertial pos="-0.03946592 -0.11927695 0.00006822" mass="2.17266212"
                        fullinertia="0.01067491 0.00282036 0.01058659 0.00135557 0.00004503 0.00011002"/>
              <joint name="joint4" range="-0.9 3.1" damping="0.255" frictionloss="0.956" armature="0.0346"/>
              <geom class="visual" type="capsule" fromto="-0.045 -0.04 0 -0.045 -0.26 0" size="0.045"/>
              <geom class="collision" type="capsule" fromto="-0.045 -0.04 0 -0.045 -0.26 0" size="0.045"/>

              <body name="link5" pos="-0.045 0 0" quat="0.70710678 0.70710678 0 0">
                <inertial pos="0.00005483 0.00148493 0.27113714" mass="0.35655692"
                          fullinertia="0.00037112 0.00038209 0.00019434 -0.00000003 0.00000008 0.00001613"/>
                <joint name="joint5" range="-4.76 1.24" damping="0.025" frictionloss="0.323" armature="0.0032"/>
                <geom class="visual" type="sphere" pos="0 0 0.30" size="0.045"/>
                <geom class="collision" type="sphere" pos="0 0 0.30" size="0.045"/>

                <body name="link6" pos="0 0 0.30" quat="0.70710678 -0.70710678 0 0">
                  <inertial pos="-0.00005923 -0.02419052 -0.01686123" mass="0.40915886"
                            fullinertia="0.00054889 0.00045133 0.00023846 0.0000001 0.00000019 0.0000443"/>
                  <joint name="joint6" range="-1.6 1.6" damping="0.039" frictionloss="0.315" armature="0.0032"/>
                  <geom class="visual" type="cylinder" fromto="0 0 -0.03 0 0 0.03" size="0.035"/>

                  <body name="link7" quat="0.70710678 0.70710678 0 0">
                    <inertial pos="0.00014836 0.00007252 0.05664815" mass="0.0754827"
                              fullinertia="0.00003911 0.00003877 0.00007614 0.00000019 0 0"/>
                    <joint name="joint7" range="-3.0 3.0" damping="0.004" frictionloss="0.066" armature="0.0003"/>
                    <geom class="visual" type="cylinder" fromto="0 0 0.03 0 0 0.06" size="0.04" rgba="0.2 0.2 0.22 1"/>
                    <geom class="collision" type="cylinder" fromto="0 0 0.03 0 0 0.06" size="0.04"/>
                    <!-- tool flange: 0.06 m past the wrist centre (manual Table 5), axes of DH frame 7 -->
                    <site name="ee" pos="0 0 0.06" size="0.01" rgba="1 0.5 0 1"/>
                  </body>
                </body>
              </body>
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
    <motor class="wam" name="motor5" joint="joint5" ctrlrange="-6.75 6.75"/>
    <motor class="wam" name="motor6" joint="joint6" ctrlrange="-6.75 6.75"/>
    <motor class="wam" name="motor7" joint="joint7" ctrlrange="-1.36 1.36"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 -0.89 0 2.0 0 0 0"/>
  </keyframe>
</mujoco>
