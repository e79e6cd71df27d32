"""How big a robot file may be: checked before it is parsed (and light to import: the CLI's
parser shows these defaults without loading numpy)."""

MAX_BYTES = 50 * 1024 * 1024
"""Files larger than this are refused before they are read."""

MAX_BODIES = 256
"""Links a URDF, bodies an MJCF file may have (``[robot] max_bodies``, ``--max-bodies`` raise it):
Pinocchio's model data grows about cubically with the bodies (0.24 / 0.70 / 1.9 GB at 100 / 200 /
300 links; Pinocchio's MJCF parser took 21 GB for 900 nested bodies)."""


def over_body_limit(source: object, count: int, noun: str, max_bodies: int) -> str | None:
    """The refusal of a file of ``count`` links or bodies (``noun``) over ``max_bodies``, or None."""
    if count <= max_bodies:
        return None
    return (
        f"{source}: {count} {noun}, over the limit of {max_bodies} bodies (Pinocchio's memory grows about cubically"
        " with them); raise it with [robot] max_bodies or --max-bodies if you mean it"
    )
