"""The MJCF templates, a folder per vehicle (``full_car/``, ``quarter_car/``: the model and the ``scene.xml`` that
puts it on its posts), installed as package data and found with :func:`replay.engine.templates.mjcf_path`."""
