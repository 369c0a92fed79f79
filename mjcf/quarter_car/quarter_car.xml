<!--
  The quarter car of D'Andrea et al. 2021 (section 2.2, eq. 1-2): a sprung mass, an unsprung mass, spring k,
  damper c and inerter b between them, tyre p under the wheel. scene.xml puts it on the rig's post.

  Masses are the IndyCar's front-left corner (Table 1, mjcf/full_car/car.xml): the sprung mass is half the front
  axle's share of the sprung body, 547.24 kg x a2 / l / 2 = 547.24 x 1.248 / 3.084 / 2 = 110.7256 kg;
  the unsprung mass is 29.4 kg.

  The body slides along world z (joint "heave", its displacement from design). The wheel is its child
  on a slide joint (joint "travel"), so the joint coordinate IS the suspension travel, > 0 in bump, and
  the wheel's height is heave + travel. An inerter b between body and wheel stores 1/2 b travel_rate^2:
  exactly the travel joint's armature, which replay/quarter_car/rig.py (quarter_car_spec) sets from the setup
  sheet's inerter_kg. Spring, damper, stops and tyre are applied by the callback (the quarter car's kernel,
  replay/quarter_car/kernel.py, over the machinery of replay/engine/callback.py), as on the full car.
  Units: m, kg.
-->
<mujoco model="quarter_car">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="quarter_car">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
      <joint type="slide" axis="0 0 1"/>
    </default>
  </default>

  <worldbody>
    <!-- the sprung mass, its COG at the wheel centre's design height plus a drawn-only body above -->
    <body name="body" pos="0 0 0.33" childclass="quarter_car">
      <joint name="heave"/>
      <inertial pos="0 0 0" mass="110.7256" diaginertia="1 1 1"/>
      <geom name="body" type="box" size="0.3 0.3 0.08" pos="0 0 0.25" rgba="0.1 0.3 0.8 1"/>
      <body name="wheel" pos="0 0 0">
        <joint name="travel"/>
        <inertial pos="0 0 0" mass="29.4" diaginertia="0.01 0.01 0.01"/>
        <geom name="wheel" type="cylinder" size="0.33 0.19" euler="1.5708 0 0" rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
