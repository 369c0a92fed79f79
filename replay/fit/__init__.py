"""Fitting the rig to a log: the car identified from the log's slow response, the drive found by drive-file
iteration, and whether the result is credible.

- :mod:`~replay.fit.pipeline`: the whole way from a log file to a drive on an identified car, its files written;
- :mod:`~replay.fit.slow_response`, :mod:`~replay.fit.identification`: what identification varies and compares,
  and its fit (the posterior's mode and its uncertainty);
- :mod:`~replay.fit.drive_iteration`, :mod:`~replay.fit.frequency_response`, :mod:`~replay.fit.drive_signals`:
  drive-file iteration, the frequency response it inverts, and the signals it measures;
- :mod:`~replay.fit.credibility`: behaviours no car has, named with their likely cause.

May import: replay (its shared modules), replay.sheets, replay.road, replay.engine, replay.full_car,
replay.telemetry, replay.output (the drive's files and figures).
"""
