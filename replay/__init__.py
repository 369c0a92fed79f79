"""The virtual seven-post rig: the car on four posts in MuJoCo, its force elements, and the lap replay."""

import sys

if sys.argv[:1] == ["-m"]:  # imported to run one of the package's commands (python -m ...): see interrupt_as_one_line
    from replay.cli import interrupt_as_one_line

    interrupt_as_one_line()
