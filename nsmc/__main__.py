"""``python -m nsmc``: the ``nsmc`` command."""

import sys

from nsmc.cli import main

sys.exit(main())
