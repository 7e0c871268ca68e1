<mujoco model="birdie_wam_court">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="visual"><geom group="1" mass="0" rgba="0.3 0.3 0.35 1"/></default>
    <default class="occluder"><geom group="2" type="capsule" mass="0" rgba="0.6 0.6 0.65 0.3"/></default>
    <default class="court"><geom group="0"/></default>
  </default>
  <worldbody>
    <geom name="floor" class="court" type="plane" size="20 20 0.1" rgba="0.25 0.45 0.3 1"/>
    <geom name="net" class="court" type="box" pos="3 0 1.17" size="0.002 3.05 0.38" rgba="0.1 0.1 0.1 0.6"/>
    <geom name="post_left" class="court" type="cylinder" fromto="3 3.05 0 3 3.05 1.55" size="0.02" rgba="0.8 0.8 0.8 1"/>
    <geom name="post_right" class="court" type="cylinder" fromto="3 -3.05 0 3 -3.05 1.55" size="0.02" rgba="0.8 0.8 0.8 1"/>
    <geom name="line_baseline_near" class="court" type="box" pos="-3.7 0 0.0005" size="0.02 3.05 0.0005" rgba="1 1 1 1"/>
    <geom name="line_baseline_far" class="court" type="box" pos="9.7 0 0.0005" size="0.02 3.05 0.0005" rgba="1 1 1 1"/>
    <geom name="line_sideline_left" class="court" type="box" pos="3 3.05 0.0005" size="6.7 0.02 0.0005" rgba="1 1 1 1"/>
    <geom name="line_sideline_right" class="court" type="box" pos="3 -3.05 0.0005" size="6.7 0.02 0.0005" rgba="1 1 1 1"/>
    <geom name="line_short_service_near" class="court" type="box" pos="1.02 0 0.0005" size="0.02 3.05 0.0005" rgba="1 1 1 1"/>
    <geom name="line_short_service_far" class="court" type="box" pos="4.98 0 0.0005" size="0.02 3.05 0.0005" rgba="1 1 1 1"/>
    <geom name="line_centre_near" class="court" type="box" pos="-1.34 0 0.0005" size="2.36 0.02 0.0005" rgba="1 1 1 1"/>
    <geom name="line_centre_far" class="court" type="box" pos="7.34 0 0.0005" size="2.36 0.02 0.0005" rgba="1 1 1 1"/>
    <geom name="target" class="court" type="box" pos="6.5 0 0.001" size="1 1 0.001" rgba="0.9 0.6 0.1 0.6"/>
    <geom name="occ_world_0" class="occluder" fromto="0 0 0.05 0 0 0.6" size="0.08"/>
    <geom name="occ_world_1" class="occluder" fromto="0 0 0.62 0 0 0.66" size="0.12"/>
    <body name="link1" pos="0 0 1" gravcomp="1">
      <inertial pos="-0.00443422 -0.00066489 -0.12189039" mass="10.76768767" fullinertia="0.13488033 0.0904633 0.11328369 -0.00012485 0.00213041 -0.00068555"/>
      <joint name="j1" axis="0 0 1" range="-2.61799387799 2.61799387799" armature="0.205" damping="0" actuatorgravcomp="true"/>
      <geom name="occ_link1_0" class="occluder" fromto="0 0 -0.33 0 0 -0.1" size="0.1"/>
      <geom name="occ_link1_1" class="occluder" fromto="0 -0.09 0 0 0.09 0" size="0.08"/>
      <body name="link2" pos="0 0 0" quat="0.707106781187 -0.707106781187 0 0" gravcomp="1">
        <inertial pos="-0.00236983 -0.01542114 0.03105614" mass="3.87493756" fullinertia="0.02140958 0.01377875 0.01558906 -2.461e-05 0.00027172 0.0018192"/>
        <joint name="j2" axis="0 0 1" range="-1.97222205475 1.97222205475" armature="0.094" damping="0" actuatorgravcomp="true"/>
        <body name="link3" pos="0 0 0" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
          <inertial pos="0.00674142 3.309e-05 0.3424923" mass="1.80228141" fullinertia="0.05911077 0.05927043 0.0032455 7.38e-06 0.00249612 1.767e-05"/>
          <joint name="j3" axis="0 0 1" range="-2.74016692563 2.74016692563" armature="0.094" damping="0" actuatorgravcomp="true"/>
          <geom name="occ_link3_0" class="occluder" fromto="0 0 0.06 0 0 0.5" size="0.06"/>
          <body name="link4" pos="0.045 0 0.55" quat="0.707106781187 -0.707106781187 0 0" gravcomp="1">
            <inertial pos="-0.04001488 -0.13271662 -0.00022942" mass="2.40016804" fullinertia="0.01491672 0.00294463 0.01482922 0.00150604 1.741e-05 2.109e-05"/>
            <joint name="j4" axis="0 0 1" range="-0.872664625997 3.14159265359" armature="0.094" damping="0" actuatorgravcomp="true"/>
            <geom name="occ_link4_0" class="occluder" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
            <body name="link5" pos="-0.045 0 0" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
              <inertial pos="8.921e-05 0.00435824 0.29488783" mass="0.12376019" fullinertia="5.029e-05 6.27e-05 7.582e-05 -5e-08 -2e-07 -3.59e-06"/>
              <joint name="j5" axis="0 0 1" range="-4.76474885794 1.23918376892" armature="0.004" damping="0" actuatorgravcomp="true"/>
              <geom name="occ_link5_0" class="occluder" fromto="0 0 0.05 0 0 0.25" size="0.05"/>
              <body name="link6" pos="0 0 0.3" quat="0.707106781187 -0.707106781187 0 0" gravcomp="1">
                <inertial pos="-0.00012262 -0.02468336 -0.01703194" mass="0.41797364" fullinertia="0.00055516 0.00045358 0.00024367 7.4e-07 6.1e-07 4.59e-05"/>
                <joint name="j6" axis="0 0 1" range="-1.57079632679 1.57079632679" armature="0.004" damping="0" actuatorgravcomp="true"/>
                <geom name="occ_link6_0" class="occluder" fromto="0 0 -0.045 0 0 0.045" size="0.045"/>
                <body name="link7" pos="0 0 0" quat="0.707106781187 0.707106781187 0 0" gravcomp="1">
                  <inertial pos="-7.974e-05 0.00016313 0.05676448" mass="0.06864753" fullinertia="3.773e-05 3.806e-05 7.408e-05 -1.9e-07 0 0"/>
                  <joint name="j7" axis="0 0 1" range="-3.00196631343 3.00196631343" armature="0.0008" damping="0" actuatorgravcomp="true"/>
                  <geom name="occ_link7_0" class="occluder" fromto="0 0 0 0 0 0.05" size="0.04"/>
                  <site name="tool_plate" pos="0 0 0.06"/>
                  <body name="racket" pos="0 0 0.06" gravcomp="1">
                    <inertial pos="0 0 0.367" mass="0.085" fullinertia="0.00450921 0.00429421 0.000218525 0 0 0"/>
                    <geom name="racket_handle" class="visual" type="capsule" fromto="0 0 0 0 0 0.2" size="0.015"/>
                    <geom name="racket_shaft" class="visual" type="capsule" fromto="0 0 0.2 0 0 0.45" size="0.005"/>
                    <geom name="racket_head" class="visual" type="ellipsoid" pos="0 0 0.565" size="0.004 0.1 0.115" rgba="0.9 0.9 0.9 0.5"/>
                    <geom name="occ_racket_0" class="occluder" fromto="0 0 0 0 0 0.2" size="0.015"/>
                    <geom name="occ_racket_1" class="occluder" fromto="0 0 0.55 0 0 0.58" size="0.1"/>
                    <site name="string_bed" pos="0 0 0.565"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="shuttle" mocap="true" pos="6.5 0 1.2">
      <geom name="shuttle" type="sphere" size="0.03" group="3" rgba="1 1 1 1"/>
    </body>
  </worldbody>
  <actuator>
    <position name="servo1" joint="j1" kp="900" kv="10" ctrllimited="false" forcelimited="true" forcerange="-25 25"/>
    <position name="servo2" joint="j2" kp="2500" kv="20" ctrllimited="false" forcelimited="true" forcerange="-20 20"/>
    <position name="servo3" joint="j3" kp="600" kv="5" ctrllimited="false" forcelimited="true" forcerange="-15 15"/>
    <position name="servo4" joint="j4" kp="500" kv="2" ctrllimited="false" forcelimited="true" forcerange="-15 15"/>
    <position name="servo5" joint="j5" kp="50" kv="0.5" ctrllimited="false" forcelimited="true" forcerange="-5 5"/>
    <position name="servo6" joint="j6" kp="50" kv="0.5" ctrllimited="false" forcelimited="true" forcerange="-5 5"/>
    <position name="servo7" joint="j7" kp="8" kv="0.05" ctrllimited="false" forcelimited="true" forcerange="-5 5"/>
  </actuator>
  <keyframe><key name="home" qpos="0 -0.25 0 1.9 0 0.8 0" ctrl="0 -0.25 0 1.9 0 0.8 0"/></keyframe>
</mujoco>
