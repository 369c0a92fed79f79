"""What the rig is asked to do: the drive (posts and aeroloaders over time) and the roads it comes from.

- :mod:`~replay.road.drive`: the :class:`~replay.road.drive.Drive` type and road-profile CSVs;
- :mod:`~replay.road.crg`: ASAM OpenCRG road surfaces;
- :mod:`~replay.road.track`: the embedded synthetic default lap;
- :mod:`~replay.road.inputs`: road inputs by name (the paper's sine, a swept sine, the lap, a measured road).

May import: replay (its shared modules), replay.sheets.
"""
