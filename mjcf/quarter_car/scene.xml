<!--
  The quarter car (quarter_car.xml) on one post of the rig: the rig's post (mjcf/full_car/scene.xml), a 50 kg pan
  on a position servo, under its wheel. The template of replay/quarter_car/rig.py (quarter_car_spec). Units: m, kg.
-->
<mujoco model="quarter_car">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="RK4" gravity="0 0 -9.81"/>
  <size nuserdata="20"/>

  <default>
    <default class="post">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
      <joint type="slide" axis="0 0 1"/>
      <!-- the rig's post servo (mjcf/full_car/scene.xml): kp N/m, kv N s/m at 0.7 of critical for 50 kg; stroke, m.
           Soft, as the car's: the feed-forward makes the post follow the road, and a stiff servo's RK4 stages
           were the error at the step (docs/tyre_contact.md) -->
      <position kp="3e6" kv="17146" ctrlrange="-0.2 0.2"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <body name="post" pos="0 0 0" childclass="post" gravcomp="1">
      <joint name="post"/>
      <inertial pos="0 0 -0.02" mass="50" diaginertia="1 1 1"/>
      <geom name="post" type="box" size="0.3 0.22 0.02" pos="0 0 -0.02" rgba="0.5 0.5 0.5 1"/>
    </body>
  </worldbody>

  <include file="quarter_car.xml"/>

  <actuator>
    <position name="post" joint="post" class="post"/>
  </actuator>
</mujoco>
