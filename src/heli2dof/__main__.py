"""``python -m heli2dof``."""

import sys

from heli2dof.cli import run

sys.exit(run())
