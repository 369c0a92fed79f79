"""Setup sheets as data: the characteristic-curve tables, every quantity's race-car range, and the reading each
sheet section shares (a corner's keys and per-corner overrides, the heave element and inerters, the aero map).

- :mod:`~replay.sheets.tables`: validated monotone-cubic lookup tables, the form of every curve;
- :mod:`~replay.sheets.limits`: a race car's range of every setup quantity, stated once;
- :mod:`~replay.sheets.sheet`: a sheet's error, numbers and curves within range, known keys, its TOML;
- :mod:`~replay.sheets.corner_setup`, :mod:`~replay.sheets.heave`, :mod:`~replay.sheets.aero_map`: the sections
  every vehicle's sheet is built from.

A vehicle's own sheet type (the full car's :class:`replay.full_car.setup.Setup`, the quarter car's
:class:`replay.quarter_car.setup.QuarterCarSetup`) lives with the vehicle.

May import: replay (its shared modules).
"""
