"""The compiled law step: one tick of a law in C++, for a loop whose plant is not simulated.

A robot behind a driver runs ``simulate``'s Python loop (its plant is the driver), where the law's
numpy arithmetic is most of a tick: the 7-DOF NSMC costs some 70 µs in Python. This hands each
tick to the compiled closed loop's own law (nsmc/sim/native/closed_loop.cpp, the same operations
in numpy's order, tests/test_driven_loop.py), bound after the Python law's ``reset`` to its
gains and its state arrays, which the C++ law advances in place as the compiled loop does.

The loop builds a :class:`CompiledStep` before its first read (the model is parsed then, not in
the first tick) and binds it right after the law's reset on the robot's first state. A law the
compiled loop does not know (``compiled_loop.why_not``), ``SimOptions.engine`` "python", or no
native build: the Python law's own ``compute``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from nsmc.control.controller import Controller, RefSample
from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot
from nsmc.sim import compiled_loop, native_build
from nsmc.sim.manifold import is_vector_space
from nsmc.sim.plant import SimOptions

__all__ = ["CompiledStep", "Compute", "for_loop", "why_not"]

#: a law's tick: compute(t, q, q̇, reference sample) → τ
Compute = Callable[[float, np.ndarray, np.ndarray, RefSample], np.ndarray]


class CompiledStep:
    """The compiled tick of one law on ``robot`` (the model the law is reset with)."""

    def __init__(self, robot: Robot) -> None:
        module = native_build.plant_module()
        assert module is not None and hasattr(module, "LawStep")  # for_loop checked
        self._native = module.LawStep(robot.model.saveToString(), is_vector_space(robot.model))

    def bind(self, controller: Controller) -> Compute:
        """``controller.compute``'s compiled twin, for the controller as it is now (reset)."""
        self._native.bind(controller.name, compiled_loop.law_params(controller))
        native = self._native.compute

        def compute(t: float, q: np.ndarray, v: np.ndarray, ref: RefSample) -> np.ndarray:
            return native(t, q, v, ref.q, ref.v, ref.a)

        return compute


def why_not(options: SimOptions, controller: Controller) -> str | None:
    """Why a loop with a plant of its own cannot hand this law's ticks to C++ (None: it can)."""
    if options.engine == "python":
        return "engine 'python'"
    reason = compiled_loop.why_not(controller, None)
    if reason is None and not hasattr(native_build.plant_module(), "LawStep"):
        reason = "the native build has no law step (`nsmc build`)"
    return reason


def for_loop(options: SimOptions, controller: Controller, robot: Robot) -> CompiledStep | None:
    """The compiled step for this law on ``robot`` when it can have one (engine "auto" or
    "compiled"), else None; BadParameter when "compiled" was asked and cannot be."""
    reason = why_not(options, controller)
    if reason is not None:
        if options.engine == "compiled":
            raise BadParameter(f"engine 'compiled' cannot run this law's ticks: {reason}; engine 'auto' falls back to Python")
        return None
    return CompiledStep(robot)
