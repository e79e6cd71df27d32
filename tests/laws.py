"""Test-only control laws shared by several test files."""

from __future__ import annotations

import dataclasses

import numpy as np

from nsmc.control.controller import Controller


@dataclasses.dataclass(frozen=True)
class NoParams:
    pass


class ZeroTorque(Controller):
    """τ = 0: free motion of the plant."""

    name = "zero_torque"
    Params = NoParams

    def _reset(self, robot, t0, q0, v0, ref0) -> None:
        self.n = robot.n

    def compute(self, t, q, v, ref) -> np.ndarray:
        return np.zeros(self.n)
