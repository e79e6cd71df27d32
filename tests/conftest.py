"""Test-session set-up shared by every test file."""

from __future__ import annotations

import signal

# A shell that starts the suite in the background (an asynchronous list, e.g. `.ci/run &`)
# hands it SIGINT ignored, and children inherit an ignored signal: the Ctrl-C tests would
# then interrupt nothing. With a handler installed here, subprocesses start with SIGINT at
# its default and see it as a terminal's Ctrl-C.
signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_sessionstart(session) -> None:
    """Build the native plant step (about 20 s on a fresh machine) before any test runs, so no
    test's subprocess, with its own timeout, pays for the compile in its place."""
    from nsmc.sim import native_build

    native_build.prepare()
