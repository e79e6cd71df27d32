"""``python -m nsmc``: the ``nsmc`` command."""

import sys

from nsmc.command import run

sys.exit(run())
