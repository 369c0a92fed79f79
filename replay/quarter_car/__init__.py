"""The paper's quarter car (D'Andrea et al. 2021, section 2.2, eq. 1-2) on one post of the rig.

It is a second vehicle over the same machinery, not a copy: its setup sheet has the full car's corner
keys (:class:`replay.quarter_car.setup.QuarterCarSetup`), its spring, damper and tyre are the full car's
force elements (:func:`replay.engine.forces.corner_elements`), the compiled callback runs its own small
kernel over the same per-corner helpers, and its rig is a :class:`replay.engine.rig.PostRig`: the same post servo with
feed-forward, drive preparation, batched rollout and divergence handling as the seven-post rig. A
drive's first road column (front left) is the road under its wheel.

- :mod:`~replay.quarter_car.setup`: its setup sheet;
- :mod:`~replay.quarter_car.car`: its fixed data (its masses, read from its MJCF);
- :mod:`~replay.quarter_car.forces`: its reference forces;
- :mod:`~replay.quarter_car.kernel`: its callback block and compiled kernel;
- :mod:`~replay.quarter_car.rig`: its MJCF spec, rig and response;
- :mod:`~replay.quarter_car.linear`: the closed-form linear model (transfer functions, modes);
- :mod:`~replay.quarter_car.frf`: the frequency response measured on the rig with stepped sines;
- :mod:`~replay.quarter_car.plots` and :mod:`~replay.quarter_car.cli`: ``python -m replay.quarter_car``.

Coordinates: heave z of the sprung mass and travel s = wheel - body (> 0 in bump); the wheel is at
z + s. With road r, spring k, damper c, inerter b, tyre stiffness p and damping c_t, the paper's
eq. 1-2 (written about the static equilibrium) are

    m_s z'' = k s + c s' + b s''
    m_u (z + s)'' = -(k s + c s' + b s'') + p (r - z - s) + c_t (r' - z' - s')

Its MJCF is ``mjcf/quarter_car/``: ``quarter_car.xml`` the car, ``scene.xml`` the post that carries it.

May import: replay (its shared modules), replay.sheets, replay.road, replay.engine, replay.output.
"""
