<!--
  IndyCar of D'Andrea et al. 2021, Table 1, as a sprung body with four unsprung masses.

  The chassis body sits at the sprung-mass COG. Its three joints (heave along world z, pitch about
  y, roll about the pitched x axis) are the 7-DOF model's body coordinates; ISO 8855 axes: x forward,
  y left, z up; pitch > 0 nose down, roll > 0 left side up. Each wheel is a child of the chassis on
  a slide joint along chassis z, so its joint coordinate IS the suspension travel (> 0 in bump).

  Wheel masses sit in the COG plane (z = 0 in the chassis frame): the 7-DOF model moves unsprung
  masses vertically only, and a mass hung below the COG would add a spurious (m_u z^2) to the roll
  and pitch inertia as the wheels swing with the body. The wheel geoms are drawn at the true wheel
  centre; they are visual only (no contacts: the tyres are force elements of the callback).

  No spring, damper, stop or tyre is modelled natively: the passive-force callback applies them all from
  the setup sheet (the IndyCar's kernel, replay/full_car/kernel.py, over the machinery of replay/engine/callback.py).
  A setup's optional heave springs and dampers (a fixed tendon per axle) and corner inerters (the travel
  joints' armature) are added by replay/full_car/rig.py (add_heave_and_inerters); its heave inerters are no
  element of the model: the control callback adds their mass (replay/full_car/kernel.py). Units: m, kg, kg m^2.

  This file is the template of every car: the vehicle sheet (replay/full_car/cars/indycar.toml by default,
  docs/vehicle_sheet.md) sets the chassis mass and inertia, each wheel's position and mass, the
  aeroloader sites, the unsprung COG heights and the drawn wheels' radii (replay/full_car/car.py, Car.apply).
  The numbers here are the default sheet's, so that the file also loads on its own as that car.
-->
<mujoco model="indycar">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="indycar">
      <geom contype="0" conaffinity="0"/>
      <default class="travel">
        <joint type="slide" axis="0 0 1"/>
      </default>
      <default class="visual">
        <geom group="2" density="0"/>
      </default>
      <default class="wheel_visual">
        <!-- a 0.33 m wheel; Table 1's 0.66/0.70 m "radius" reads as a diameter (replay/full_car/cars/indycar.toml) -->
        <geom group="2" density="0" type="cylinder" size="0.33 0.19" euler="1.5708 0 0" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="aeroloader">
        <site type="sphere" size="0.04" rgba="0.9 0.5 0.1 1" group="3"/>
      </default>
    </default>
  </default>

  <custom>
    <!-- unsprung COG height for load transfer, m: Table 1's dynamic tyre "radius", read as diameter / 2 -->
    <numeric name="front_unsprung_cog_height_m" data="0.33"/>
    <numeric name="rear_unsprung_cog_height_m" data="0.35"/>
  </custom>

  <worldbody>
    <!-- pos z: COG height h = 0.30 m above the ground; the setup sheet's h moves it -->
    <body name="chassis" pos="0 0 0.30" childclass="indycar">
      <joint name="heave" type="slide" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0"/>
      <joint name="roll" type="hinge" axis="1 0 0"/>
      <!-- sprung mass = 673.44 kg vehicle - 2 x 29.4 - 2 x 33.7 kg unsprung; Jx, Jy about the COG -->
      <inertial pos="0 0 0" mass="547.24" diaginertia="120 854.34 900"/>
      <geom name="tub" class="visual" type="box" size="1.9 0.35 0.12" pos="0.2 0 0.05" rgba="0.1 0.3 0.8 1"/>
      <geom name="engine_cover" class="visual" type="box" size="0.6 0.25 0.2" pos="-0.8 0 0.2" rgba="0.1 0.3 0.8 1"/>
      <!-- aeroloader attachment points, in the COG plane: front centre on the front axle, rear pair on the rear axle -->
      <site name="aero_front" class="aeroloader" pos="1.836 0 0"/>
      <site name="aero_rear_left" class="aeroloader" pos="-1.248 0.79 0"/>
      <site name="aero_rear_right" class="aeroloader" pos="-1.248 -0.79 0"/>

      <!-- a2 = 1.248 m to the rear axle and wheelbase l = 3.084 m (front static share a2 / l = 40.5 %), so
           a1 = 1.836 m: Table 1's a1 = 1.8 m does not add up to its wheelbase. Track 1.70 m front, 1.58 m rear -->
      <body name="fl_wheel" pos="1.836 0.85 0">
        <joint name="fl_travel" class="travel"/>
        <inertial pos="0 0 0" mass="29.4" diaginertia="0.01 0.01 0.01"/>
        <geom name="fl_wheel" class="wheel_visual" pos="0 0 0.03"/>
      </body>
      <body name="fr_wheel" pos="1.836 -0.85 0">
        <joint name="fr_travel" class="travel"/>
        <inertial pos="0 0 0" mass="29.4" diaginertia="0.01 0.01 0.01"/>
        <geom name="fr_wheel" class="wheel_visual" pos="0 0 0.03"/>
      </body>
      <body name="rl_wheel" pos="-1.248 0.79 0">
        <joint name="rl_travel" class="travel"/>
        <inertial pos="0 0 0" mass="33.7" diaginertia="0.01 0.01 0.01"/>
        <geom name="rl_wheel" class="wheel_visual" pos="0 0 0.05" size="0.35 0.22"/>
      </body>
      <body name="rr_wheel" pos="-1.248 -0.79 0">
        <joint name="rr_travel" class="travel"/>
        <inertial pos="0 0 0" mass="33.7" diaginertia="0.01 0.01 0.01"/>
        <geom name="rr_wheel" class="wheel_visual" pos="0 0 0.05" size="0.35 0.22"/>
      </body>
    </body>
  </worldbody>
</mujoco>
