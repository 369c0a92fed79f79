"""Setup sweeps and the learned inverse setup map (built on :mod:`replay`, which never imports this)."""

import sys

if sys.argv[:1] == ["-m"]:  # imported to run one of the package's commands (python -m ...): see interrupt_as_one_line
    from replay.cli import interrupt_as_one_line

    interrupt_as_one_line()
