<!-- Differential-drive survey robot carrying a gamma detector.
     Robot only (Menagerie style): scenes compose it with the arena through mujoco.MjSpec (saccl/world.py).
     Frame: the root body origin is on the wheel axle; x forward, y left, z up. Units: m, kg, s, rad, N*m. -->
<mujoco model="saccl_robot">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="robot">
      <geom group="2" contype="1" conaffinity="1" friction="1.0 0.005 0.0001"/>
      <site group="2"/>
      <default class="chassis">
        <geom type="box" rgba="0.15 0.35 0.75 1" density="400"/>
      </default>
      <default class="wheel">
        <!-- Spheres, not cylinders: cylinders contact at two points and scrub, turning 4-15% slow (bench/bench_wheels.py). -->
        <geom type="sphere" size="0.08" mass="0.5" rgba="0.1 0.1 0.1 1" friction="1.2 0.005 0.0001"/>
        <joint type="hinge" axis="0 1 0" damping="0.01" armature="0.002"/>
      </default>
      <default class="caster">
        <!-- priority/condim/zero friction so the floor's friction does not make the caster drag. -->
        <geom type="sphere" size="0.04" mass="0.2" rgba="0.6 0.6 0.6 1" priority="1" condim="1" friction="0 0 0"/>
      </default>
      <default class="wheel_motor">
        <!-- Velocity servo with a torque limit: without it the robot flips or pops wheelies. -->
        <velocity kv="2.0" ctrlrange="-20 20" forcerange="-1.0 1.0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="robot" pos="0 0 0.08">
      <freejoint name="robot_root"/>
      <geom name="chassis" class="chassis" pos="-0.04 0 0.03" size="0.2 0.13 0.05"/>
      <geom name="detector_housing" class="chassis" type="cylinder" pos="0 0 0.11" size="0.05 0.03" rgba="0.95 0.8 0.1 1" density="200"/>
      <site name="detector" pos="0 0 0.11" size="0.02" rgba="1 0.9 0 1"/>
      <site name="lidar" pos="0 0 0.03" size="0.015" rgba="0 1 0 1"/>
      <site name="heading" pos="0.22 0 0.03" size="0.015" rgba="1 0 0 1"/>
      <camera name="chase" mode="trackcom" pos="-2.5 0 2.0" xyaxes="0 -1 0 0.6 0 0.8" fovy="60"/>
      <body name="left_wheel" pos="0 0.17 0">
        <joint name="left_wheel" class="wheel"/>
        <geom name="left_wheel" class="wheel"/>
      </body>
      <body name="right_wheel" pos="0 -0.17 0">
        <joint name="right_wheel" class="wheel"/>
        <geom name="right_wheel" class="wheel"/>
      </body>
      <geom name="caster" class="caster" pos="-0.19 0 -0.04"/>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel" class="wheel_motor" joint="left_wheel"/>
    <velocity name="right_wheel" class="wheel_motor" joint="right_wheel"/>
  </actuator>
</mujoco>
