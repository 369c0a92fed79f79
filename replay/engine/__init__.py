"""The machinery every vehicle runs on: force elements, the compiled callbacks, the rig of cars on posts, the
runner that steps them, and what the rig measures.

- :mod:`~replay.engine.forces`: the force elements (coil spring with stops, damper, anti-roll bar, tyre);
- :mod:`~replay.engine.mujoco_structs`, :mod:`~replay.engine.callback`: where the compiled callbacks read
  MuJoCo's structs, their per-corner helpers, compiling and installing;
- :mod:`~replay.engine.rig`: :class:`~replay.engine.rig.PostRig`, the batched model of N cars on their posts;
- :mod:`~replay.engine.runner`: stepping rigs in ``mujoco.rollout``'s threads, surviving a car that diverges;
- :mod:`~replay.engine.response`, :mod:`~replay.engine.platform`: what a car did (travels, tyre loads, load
  transfer) and its aero platform and grip.

A vehicle (:mod:`replay.full_car`, :mod:`replay.quarter_car`) is a package over this one.

May import: replay (its shared modules), replay.sheets, replay.road.
"""
