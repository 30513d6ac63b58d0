<!-- Search arena template. saccl/world.py sizes the floor, adds the walls, obstacle slots, the source
     marker and the cameras' placement from the scenario, then attaches the robot (robot.xml).
     Frame: origin at the corner of the entrance wall; x in [0, W], y in [0, H]; entrance is y = 0. -->
<mujoco model="saccl_arena">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="implicitfast"/>

  <visual>
    <!-- No multisampling or shadows: ~7x cheaper frames on the llvmpipe software renderer. -->
    <quality offsamples="0" shadowsize="0"/>
    <global offwidth="640" offheight="640" fovy="45"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
    <map znear="0.01" zfar="200"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.82 0.80" rgb2="0.74 0.74 0.72" width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="10 10" texuniform="false" reflectance="0"/>
    <material name="wall" rgba="0.45 0.45 0.5 1"/>
  </asset>

  <default>
    <default class="arena">
      <default class="floor">
        <geom type="plane" group="0" material="floor" friction="1.0 0.005 0.0001"/>
      </default>
      <default class="wall">
        <geom type="box" group="1" material="wall"/>
      </default>
      <default class="obstacle">
        <!-- Radiation obstacles: their own geom group, so that chord rays test only them. -->
        <geom type="box" group="3" rgba="0.55 0.35 0.2 0.9"/>
      </default>
      <default class="marker">
        <site group="0" type="sphere" size="0.25" rgba="1 0 0 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="sun" directional="true" pos="0 0 10" dir="0 0 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <geom name="floor" class="floor" size="10 10 0.05" pos="10 10 0"/>
    <camera name="topdown" pos="10 10 25" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <site name="source" class="marker" pos="10 10 0.15"/>
  </worldbody>
</mujoco>
