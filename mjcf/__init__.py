"""The MJCF templates (``*.xml``), installed as package data and found with :func:`replay.car.mjcf_path`."""
