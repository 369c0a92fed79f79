<!--
  The seven-post rig: four wheel pans (posts) on world slide joints with position servos, and three
  aeroloaders pushing on the car's body. Includes the car (car.xml).

  Posts are ideal motion sources: the tyre reaction is taken by the servo hydraulics, so the tyre
  force acts on the wheel only (replay/engine/callback.py) and the post follows its command; the replay
  adds velocity and acceleration feed-forward to the command so that the post tracks the road.
  Units: m, kg, N/m (kp), N s/m (kv), N (aeroloader forces).

  The template of the rig: replay/full_car/rig.py (car_spec) puts each post under its wheel and sets its stroke
  from the vehicle sheet (replay/full_car/cars/indycar.toml by default); the numbers here are that sheet's.
-->
<mujoco model="seven_post_rig">
  <compiler angle="radian" autolimits="true"/>
  <!-- RK4 at 3 ms, the largest step within the accuracy budget of bench/bench_convergence.py
       (tests/test_convergence.py, docs/tyre_contact.md); implicitfast adds numerical damping (11 % tyre-force error at
       1 ms, docs/physics.md section 6). Nothing in the rig collides (the tyres are force elements), so collision
       detection is off. -->
  <option timestep="0.003" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <size nuserdata="20"/>

  <default>
    <default class="rig">
      <geom contype="0" conaffinity="0"/>
      <default class="post">
        <joint type="slide" axis="0 0 1"/>
        <!-- the pan's top face is the road surface: at z = 0 in design position -->
        <geom type="box" size="0.3 0.22 0.02" pos="0 0 -0.02" rgba="0.5 0.5 0.5 1" group="2" density="0"/>
        <!-- kp: N/m, kv: N s/m, 0.7 of critical for the 50 kg post; ctrlrange is the post's stroke, m. The feed-forward
             makes the post follow the road; the servo only holds the integration's drift, so it is soft enough
             (245 rad/s, omega h = 0.74 at the step) that RK4 keeps its order on it: a stiff servo's stages are what
             the tyre loads' error came from (docs/tyre_contact.md) -->
        <position kp="3e6" kv="17146" ctrlrange="-0.2 0.2"/>
      </default>
    </default>
  </default>

  <include file="car.xml"/>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="6 4 0.1" pos="0 0 -0.25" rgba="0.8 0.8 0.8 1" contype="0" conaffinity="0"/>
    <!-- posts carry their own weight (gravcomp): the servo sees only what it must move -->
    <body name="fl_post" pos="1.836 0.85 0" childclass="post" gravcomp="1">
      <joint name="fl_post"/>
      <inertial pos="0 0 -0.02" mass="50" diaginertia="1 1 1"/>
      <geom name="fl_post"/>
    </body>
    <body name="fr_post" pos="1.836 -0.85 0" childclass="post" gravcomp="1">
      <joint name="fr_post"/>
      <inertial pos="0 0 -0.02" mass="50" diaginertia="1 1 1"/>
      <geom name="fr_post"/>
    </body>
    <body name="rl_post" pos="-1.248 0.79 0" childclass="post" gravcomp="1">
      <joint name="rl_post"/>
      <inertial pos="0 0 -0.02" mass="50" diaginertia="1 1 1"/>
      <geom name="rl_post"/>
    </body>
    <body name="rr_post" pos="-1.248 -0.79 0" childclass="post" gravcomp="1">
      <joint name="rr_post"/>
      <inertial pos="0 0 -0.02" mass="50" diaginertia="1 1 1"/>
      <geom name="rr_post"/>
    </body>
  </worldbody>

  <actuator>
    <position name="fl_post" joint="fl_post" class="post"/>
    <position name="fr_post" joint="fr_post" class="post"/>
    <position name="rl_post" joint="rl_post" class="post"/>
    <position name="rr_post" joint="rr_post" class="post"/>
    <!-- the aeroloaders, a force along the body z at each of car.xml's aeroloader sites (N, > 0 pulls the body up),
         are applied by the compiled callback (replay/full_car/kernel.py): a site actuator's transmission costs O(model
         size) -->
  </actuator>

  <keyframe>
    <!-- design position: every travel, angle and post at zero -->
    <key name="static" qpos="0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
