"""One exception root for everything nsmc refuses, with specific subclasses.

Every message names the file, key, joint or link at fault so the CLI can print it as
one line and exit 2.
"""

from __future__ import annotations

import contextlib
import difflib
import signal
import sys
import threading
from collections.abc import Iterator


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


class RobotUnavailable(NsmcError):
    """A robot that cannot be driven: no answer at the address, refused real-time settings,
    a driver's package not installed. A refused start (exit 2)."""


class RobotLost(NsmcError):
    """The robot went away or refused a command mid-run (network gone, a reflex)."""


class DriveStopped(NsmcError):
    """A driven run stopped before its end: a safety trip, the robot lost, or Ctrl-C
    (``interrupted``). ``reason`` is what the run's status says after ``stopped: ``;
    ``result`` holds every sample up to the stop."""

    def __init__(self, reason: str, result=None, interrupted: bool = False):
        super().__init__(f"stopped: {reason}")
        self.reason, self.result, self.interrupted = reason, result, interrupted


class BadResults(NsmcError):
    """A results folder that is missing files, corrupted or from an incompatible version."""


class ViewerError(NsmcError):
    """The browser viewer cannot start or go on (meshcat server failed, bad --rate, ...)."""


#: deprecation notices already printed in this process (each is said once)
_SAID: set[str] = set()


def deprecated(where: str, old: str, new: str) -> None:
    """A renamed spelling that still works: one line on stderr, once per process for the same
    place and spelling (a sweep parses its base many times), naming the new spelling."""
    line = f"nsmc: warning: {where}: {old} is deprecated; write {new}"
    if line not in _SAID:
        _SAID.add(line)
        print(line, file=sys.stderr, flush=True)


def close_matches(word: str, choices) -> str:
    """A ' (did you mean ...?)' hint, or '' when nothing is close."""
    matches = difflib.get_close_matches(word, list(choices), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(matches)}?)" if matches else ""


class DeferredInterrupt:
    """Ctrl-C held back while a block runs (:func:`interrupts_deferred`): ``requested`` says
    whether one came; a second Ctrl-C stops the block at once (KeyboardInterrupt)."""

    def __init__(self) -> None:
        self.requested = False


@contextlib.contextmanager
def interrupts_deferred(notice: str | None = None) -> Iterator[DeferredInterrupt]:
    """Hold Ctrl-C back during the block, e.g. an import that would swallow it (trimesh's
    ``except BaseException`` around optional imports) or the writing of a results folder
    that must not be lost. Off the main thread (where signals cannot be handled) it is a no-op."""
    state = DeferredInterrupt()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return

    def handler(signum, frame) -> None:
        if state.requested:
            raise KeyboardInterrupt
        state.requested = True
        if notice:
            print(notice, file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield state
    finally:
        signal.signal(signal.SIGINT, previous)


#: a Ctrl-C came since the command started (``sticky_interrupts``), whether or not its
#: KeyboardInterrupt got through
_interrupt_requested = False


@contextlib.contextmanager
def sticky_interrupts() -> Iterator[None]:
    """Within the block, Ctrl-C raises KeyboardInterrupt as Python's own handler does, and is
    remembered: where a library swallows the exception (importlib's module-lock callback, a
    weakref callback, goes on after Python's "Exception ignored" traceback, which is then not
    printed; an ``except BaseException`` around an optional import says nothing), the command
    still stops at its next checkpoint (:func:`raise_if_interrupted`). The command line runs
    inside it (main thread only); the handler, the hook and the memory end with it."""
    global _interrupt_requested

    def handler(signum, frame) -> None:
        global _interrupt_requested
        _interrupt_requested = True
        raise KeyboardInterrupt

    def unraisable(info) -> None:  # "Exception ignored in ...": not a traceback for a Ctrl-C remembered
        if not (isinstance(info.exc_value, KeyboardInterrupt) and _interrupt_requested):
            hook(info)

    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, None):
        yield  # off the main thread signals cannot be handled; an ignored Ctrl-C (a job in the background) stays so
        return
    _interrupt_requested = False
    previous, hook = signal.signal(signal.SIGINT, handler), sys.unraisablehook
    sys.unraisablehook = unraisable
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        sys.unraisablehook = hook
        _interrupt_requested = False


def interrupt_requested() -> bool:
    """Whether a Ctrl-C came since :func:`sticky_interrupts` was installed."""
    return _interrupt_requested


def interrupt_answered() -> None:
    """A command for which Ctrl-C is the usual way to end (``nsmc view``'s live replay) says it
    took this one as that: the command then ends as it would have (exit 0)."""
    global _interrupt_requested
    _interrupt_requested = False


def raise_if_interrupted() -> None:
    """A checkpoint: KeyboardInterrupt if a Ctrl-C came (a swallowed one included). Every nsmc
    command that caught one on purpose ends right after, so a checkpoint never re-raises into
    work that should go on."""
    if _interrupt_requested:
        raise KeyboardInterrupt


@contextlib.contextmanager
def uninterrupted_import() -> Iterator[None]:
    """An import during which Ctrl-C is held back and raised after it (never swallowed)."""
    with interrupts_deferred() as state:
        yield
    if state.requested:
        raise KeyboardInterrupt
