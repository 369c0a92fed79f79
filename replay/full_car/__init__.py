"""The full car on the seven-post rig: a sprung body in heave, pitch and roll on four wheels (the paper's 7-DOF
model, D'Andrea et al. 2021), with its anti-roll bars, roll centres, heave elements, inerters and aero.

Any car with a vehicle sheet runs on it; the paper's IndyCar is the default sheet.

- :mod:`~replay.full_car.car`: its fixed data, read from a vehicle sheet (``cars/``, the IndyCar's by default);
- :mod:`~replay.full_car.setup`: its setup sheet (``setups/``, ``baseline.toml`` the documented baseline);
- :mod:`~replay.full_car.forces`: its reference forces (suspension, tyres, load transfer, roll-centre migration)
  from the force elements of :mod:`replay.engine.forces`;
- :mod:`~replay.full_car.kernel`: its callback block, declared once, and its compiled kernel;
- :mod:`~replay.full_car.heave_inerter`: its heave inerters' control callback, which corrects the acceleration;
- :mod:`~replay.full_car.rig`: its spec on the posts, its rig with the aeroloaders, and its response.

Its MJCF is ``mjcf/full_car/``: ``car.xml`` the car, ``scene.xml`` the seven-post rig that includes it.

May import: replay (its shared modules), replay.sheets, replay.road, replay.engine.
"""
