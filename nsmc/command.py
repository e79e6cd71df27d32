"""The ``nsmc`` command's entry point (the console script and ``python -m nsmc``).

It imports the command line inside a ``try``: a Ctrl-C while nsmc's modules are still being
imported then exits 130 with one line, as one during the command does, instead of a traceback.
"""

from __future__ import annotations

import sys


def run() -> int:
    try:
        from nsmc.cli import main
    except KeyboardInterrupt:
        print("nsmc: interrupted", file=sys.stderr)
        return 130
    return main()
