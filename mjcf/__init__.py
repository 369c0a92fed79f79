"""The MJCF templates (``*.xml``), installed as package data and found with :func:`replay.full_car.car.mjcf_path`."""
