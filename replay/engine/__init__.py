"""The machinery every vehicle runs on: force elements, the compiled callbacks, the rig of cars on posts, the
runner that steps them, and what the rig measures.

- :mod:`~replay.engine.forces`: the force elements (coil spring with stops, damper, anti-roll bar, tyre);
- :mod:`~replay.engine.blocks`: the words the compiled callbacks read (userdata, ``rig_parameters``' header, a
  vehicle's block layout, packed tables);
- :mod:`~replay.engine.corner_helpers`: the compiled per-corner helpers every vehicle's kernel is built on;
- :mod:`~replay.engine.mujoco_structs`, :mod:`~replay.engine.mujoco_access`: where the compiled callbacks read
  MuJoCo's structs, and the reads themselves (with mjData's stack and the mass matrix's factorisation);
- :mod:`~replay.engine.callback`: compiling the callbacks and installing them, the post servo, the Python reference;
- :mod:`~replay.engine.rig`: :class:`~replay.engine.rig.PostRig`, the batched model of N cars on their posts;
- :mod:`~replay.engine.runner`: stepping rigs in ``mujoco.rollout``'s threads, surviving a car that diverges;
- :mod:`~replay.engine.response`, :mod:`~replay.engine.platform`: what a car did (travels, tyre loads, load
  transfer) and its aero platform and grip.

A vehicle (:mod:`replay.full_car`, :mod:`replay.quarter_car`) is a package over this one.

May import: replay (its shared modules), replay.sheets, replay.road.
"""
