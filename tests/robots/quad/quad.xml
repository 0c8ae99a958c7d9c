<!--
  A small quadruped written as MuJoCo Menagerie writes its models, for the tests of "bring your own
  robot": foot spheres as geoms (and sites) inside the calf bodies, no foot bodies; the file's own
  <option cone="elliptic" impratio="100"/>, condim-6 feet and default contype/conaffinity everywhere
  (full self-collision); visual geoms drawn from mesh files that are not shipped; its own position
  actuators and a keyframe. Masses and lengths are near a Unitree Go1's.
-->
<mujoco model="quad">
  <compiler angle="radian" meshdir="assets" autolimits="true"/>

  <option cone="elliptic" impratio="100"/>

  <default>
    <default class="quad">
      <geom friction="0.6" margin="0.001" condim="1"/>
      <joint axis="0 1 0" damping="1" armature="0.01" frictionloss="0.2"/>
      <position kp="100" forcerange="-23.7 23.7"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.863 0.863"/>
      </default>
      <default class="hip">
        <joint range="-0.686 4.501"/>
      </default>
      <default class="knee">
        <joint range="-2.818 -0.888"/>
        <position forcerange="-35.55 35.55"/>
      </default>
      <default class="visual">
        <geom type="mesh" group="2" material="dark"/>
      </default>
      <default class="collision">
        <geom group="3" type="capsule"/>
        <default class="foot">
          <geom type="sphere" size="0.022" pos="0 0 -0.213" priority="1" solimp="0.015 1 0.031" condim="6"
            friction="0.8 0.02 0.01"/>
        </default>
      </default>
    </default>
  </default>

  <asset>
    <material name="dark" rgba="0.1 0.1 0.1 1"/>
    <mesh class="quad" file="trunk.stl"/>
    <mesh class="quad" file="hip.stl"/>
    <mesh class="quad" file="thigh.stl"/>
    <mesh class="quad" file="calf.stl"/>
  </asset>

  <worldbody>
    <body name="trunk" pos="0 0 0.445" childclass="quad">
      <camera name="tracking" mode="trackcom" pos="0 -1 0.8" xyaxes="1 0 0 0 1 1"/>
      <light pos="0 0 5" mode="trackcom" diffuse="0.8 0.8 0.8"/>
      <inertial pos="0.0223 0.002 -0.0005" mass="5.204" diaginertia="0.0168 0.063 0.0717"/>
      <freejoint/>
      <geom class="visual" mesh="trunk"/>
      <geom class="collision" size="0.1881 0.04675 0.057" type="box"/>
      <site name="imu" pos="0 0 0"/>
      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="0 -0.008 0" mass="0.68" diaginertia="0.0007 0.0005 0.0004"/>
        <joint class="abduction" name="FR_hip_joint"/>
        <geom class="visual" mesh="hip"/>
        <geom class="collision" size="0.046" fromto="0 -0.03 0 0 -0.06 0"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.003 0.02 -0.03" mass="1.01" diaginertia="0.0048 0.0046 0.0007"/>
          <joint class="hip" name="FR_thigh_joint"/>
          <geom class="visual" mesh="thigh"/>
          <geom class="collision" size="0.02" fromto="0 0 0 0 0 -0.2"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.004 0 -0.146" mass="0.2" diaginertia="0.0015 0.0015 0.00004"/>
            <joint class="knee" name="FR_calf_joint"/>
            <geom class="visual" mesh="calf"/>
            <geom class="collision" size="0.011" fromto="0 0 0 0 0 -0.18"/>
            <geom name="FR" class="foot"/>
            <site name="FR" pos="0 0 -0.213" type="sphere" size="0.023" group="5"/>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="0 0.008 0" mass="0.68" diaginertia="0.0007 0.0005 0.0004"/>
        <joint class="abduction" name="FL_hip_joint"/>
        <geom class="visual" mesh="hip"/>
        <geom class="collision" size="0.046" fromto="0 0.03 0 0 0.06 0"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.003 -0.02 -0.03" mass="1.01" diaginertia="0.0048 0.0046 0.0007"/>
          <joint class="hip" name="FL_thigh_joint"/>
          <geom class="visual" mesh="thigh"/>
          <geom class="collision" size="0.02" fromto="0 0 0 0 0 -0.2"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.004 0 -0.146" mass="0.2" diaginertia="0.0015 0.0015 0.00004"/>
            <joint class="knee" name="FL_calf_joint"/>
            <geom class="visual" mesh="calf"/>
            <geom class="collision" size="0.011" fromto="0 0 0 0 0 -0.18"/>
            <geom name="FL" class="foot"/>
            <site name="FL" pos="0 0 -0.213" type="sphere" size="0.023" group="5"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0 -0.008 0" mass="0.68" diaginertia="0.0007 0.0005 0.0004"/>
        <joint class="abduction" name="RR_hip_joint"/>
        <geom class="visual" mesh="hip"/>
        <geom class="collision" size="0.046" fromto="0 -0.03 0 0 -0.06 0"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.003 0.02 -0.03" mass="1.01" diaginertia="0.0048 0.0046 0.0007"/>
          <joint class="hip" name="RR_thigh_joint"/>
          <geom class="visual" mesh="thigh"/>
          <geom class="collision" size="0.02" fromto="0 0 0 0 0 -0.2"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.004 0 -0.146" mass="0.2" diaginertia="0.0015 0.0015 0.00004"/>
            <joint class="knee" name="RR_calf_joint"/>
            <geom class="visual" mesh="calf"/>
            <geom class="collision" size="0.011" fromto="0 0 0 0 0 -0.18"/>
            <geom name="RR" class="foot"/>
            <site name="RR" pos="0 0 -0.213" type="sphere" size="0.023" group="5"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0 0.008 0" mass="0.68" diaginertia="0.0007 0.0005 0.0004"/>
        <joint class="abduction" name="RL_hip_joint"/>
        <geom class="visual" mesh="hip"/>
        <geom class="collision" size="0.046" fromto="0 0.03 0 0 0.06 0"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.003 -0.02 -0.03" mass="1.01" diaginertia="0.0048 0.0046 0.0007"/>
          <joint class="hip" name="RL_thigh_joint"/>
          <geom class="visual" mesh="thigh"/>
          <geom class="collision" size="0.02" fromto="0 0 0 0 0 -0.2"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.004 0 -0.146" mass="0.2" diaginertia="0.0015 0.0015 0.00004"/>
            <joint class="knee" name="RL_calf_joint"/>
            <geom class="visual" mesh="calf"/>
            <geom class="collision" size="0.011" fromto="0 0 0 0 0 -0.18"/>
            <geom name="RL" class="foot"/>
            <site name="RL" pos="0 0 -0.213" type="sphere" size="0.023" group="5"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="abduction" name="FR_hip" joint="FR_hip_joint"/>
    <position class="hip" name="FR_thigh" joint="FR_thigh_joint"/>
    <position class="knee" name="FR_calf" joint="FR_calf_joint"/>
    <position class="abduction" name="FL_hip" joint="FL_hip_joint"/>
    <position class="hip" name="FL_thigh" joint="FL_thigh_joint"/>
    <position class="knee" name="FL_calf" joint="FL_calf_joint"/>
    <position class="abduction" name="RR_hip" joint="RR_hip_joint"/>
    <position class="hip" name="RR_thigh" joint="RR_thigh_joint"/>
    <position class="knee" name="RR_calf" joint="RR_calf_joint"/>
    <position class="abduction" name="RL_hip" joint="RL_hip_joint"/>
    <position class="hip" name="RL_thigh" joint="RL_thigh_joint"/>
    <position class="knee" name="RL_calf" joint="RL_calf_joint"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0.27 1 0 0 0 0 0.9 -1.8 0 0.9 -1.8 0 0.9 -1.8 0 0.9 -1.8" ctrl="0 0.9 -1.8 0 0.9 -1.8 0 0.9 -1.8 0 0.9 -1.8"/>
  </keyframe>
</mujoco>
