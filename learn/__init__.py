"""Setup sweeps and the learned inverse setup map, built on :mod:`replay` (any of its packages), which never imports
this one.

- the registry of vehicles as the learning side sees them: :mod:`learn.models` (each one's rig, sheets, metrics,
  features, objectives and curves; :mod:`learn.curves`, :mod:`learn.metrics`);
- search spaces: :mod:`learn.bounds` (what every space shares), :mod:`learn.space` with :mod:`learn.families` and
  :mod:`learn.space_extras` (the full car's, ``space*.toml``), :mod:`learn.quarter_car_space` (the quarter car's);
- simulating setups: :mod:`learn.engine` and :mod:`learn.evaluate`; sweeps to a dataset: :mod:`learn.sweep`,
  :mod:`learn.dataset`;
- the inverse map: :mod:`learn.features`, :mod:`learn.inverse`, :mod:`learn.train`, :mod:`learn.closed_loop`,
  :mod:`learn.predict`; what moves what: :mod:`learn.sensitivity`, :mod:`learn.sensitivity_report`;
- optimising: :mod:`learn.optimize` (CMA-ES) and :mod:`learn.pareto` (NSGA-II); reports: :mod:`learn.report`.
"""

import sys

if sys.argv[:1] == ["-m"]:  # imported to run one of the package's commands (python -m ...): see interrupt_as_one_line
    from replay.cli import interrupt_as_one_line

    interrupt_as_one_line()
