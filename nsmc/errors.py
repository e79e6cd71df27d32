"""One exception root for everything nsmc refuses, with specific subclasses.

Every message names the file, key, joint or link at fault so the CLI can print it as
one line and exit 2.
"""

from __future__ import annotations

import difflib


class NsmcError(Exception):
    """Root of every error nsmc raises on purpose (bad input, divergence, ...)."""


class BadRobotFile(NsmcError):
    """A URDF that cannot be trusted: malformed, dangling references, unphysical inertia."""


class UnknownRobot(NsmcError):
    """A robot name that is neither a file, a shipped URDF nor an example-robot-data name."""


class FloatingBase(NsmcError):
    """A model whose root can move freely; nsmc handles fixed-base arms only."""


class BadExperimentFile(NsmcError):
    """An experiment or sweep file with an unknown key, wrong type or invalid value."""


class BadParameter(NsmcError):
    """A controller or scenario parameter with an invalid value (sign, length, ...)."""


class UnknownController(NsmcError):
    """A controller name that no registered controller answers to."""


class BadReference(NsmcError):
    """A reference that cannot be built (e.g. inverse kinematics fails on the path)."""


class SimulationDiverged(NsmcError):
    """The closed loop left the finite or physically plausible state space.

    ``result`` holds the partial log up to the step before divergence.
    """

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


class RunsInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study: ``runs`` are the finished runs, ``pending`` the labels not done.

    A KeyboardInterrupt, so that code which does not expect it still stops as on Ctrl-C.
    """

    def __init__(self, runs: list, pending: list[str]):
        super().__init__(f"interrupted with {len(runs)} run(s) done and {len(pending)} not")
        self.runs, self.pending = runs, pending


class BadResults(NsmcError):
    """A results folder that is missing files, corrupted or from an incompatible version."""


class ViewerError(NsmcError):
    """The browser viewer cannot start or go on (meshcat server failed, bad --rate, ...)."""


def close_matches(word: str, choices) -> str:
    """A ' (did you mean ...?)' hint, or '' when nothing is close."""
    matches = difflib.get_close_matches(word, list(choices), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(matches)}?)" if matches else ""
