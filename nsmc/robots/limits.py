"""How big a robot file may be: checked before it is parsed (and light to import: the CLI's
parser shows these defaults without loading numpy)."""

MAX_BYTES = 50 * 1024 * 1024
"""Files larger than this are refused before they are read."""

MAX_BODIES = 256
"""Links a URDF may have (``[robot] max_bodies``, ``--max-bodies`` raise it): Pinocchio's model
data grows about cubically with the bodies (0.24 / 0.70 / 1.9 GB at 100 / 200 / 300 links)."""
