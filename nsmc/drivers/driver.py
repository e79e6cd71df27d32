"""The Driver: a robot's torque interface as the closed loop drives it.

A driver connects to one robot family, reads its state at each of the robot's ticks, sends a
torque held until the next tick, and stops the robot. It satisfies ``nsmc.sim.loop_plant``'s
``LoopPlant``, so the simulator's loop drives it in place of the simulated plant, always
behind the safety layer (``nsmc.drivers.safety``). A second robot family is a new file
beside ``franka.py``, not a new loop.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import numpy as np

from nsmc.errors import BadParameter

#: the most ticks of command delay a driver may be told ([hardware] command_delay): the gain rule's
#: delayed bounds are found by bisection on (z − 1)² z^d + a(z − 1) + b, and 10 ticks is a 10 ms loop
MAX_COMMAND_DELAY = 10


def checked_command_delay(value: Any, where: str) -> int | None:
    """A robot's command delay as given (``--command-delay`` or ``[hardware] command_delay``, named
    by ``where``), None when not given; BadParameter unless a whole number of ticks in [0, MAX]."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_COMMAND_DELAY):
        raise BadParameter(f"{where} must be a whole number of ticks from 0 to {MAX_COMMAND_DELAY}, got {value!r}")
    return value


class Driver(abc.ABC):
    """One connected robot with a torque interface.

    Attributes:
        name: the driver's name (``nsmc drive --driver NAME``).
        period: the robot's nominal control period T [s].
        torque_rate_limit: the published bound on dτ/dt per joint [N m/s].
        hold_stiffness, hold_damping: joint PD gains [N m/rad], [N m s/rad] with which the
            arm is moved to the start and held (the robot family's own safe values).
        gravity_compensated: the robot adds g(q) to every command itself; the laws' model
            must then hold no gravity.
        command_delay: the ticks between the state a command answers and the tick the robot
            applies it from, the worst case (the gain rule is told: nsmc.control.auto_gains, "The
            learning rate under a delay"); a family's default, ``[hardware] command_delay`` a robot's.
    """

    name: ClassVar[str]
    period: float
    torque_rate_limit: np.ndarray
    hold_stiffness: np.ndarray
    hold_damping: np.ndarray
    gravity_compensated: ClassVar[bool] = False
    command_delay: int = 0

    @abc.abstractmethod
    def prepare(self) -> None:
        """Before moving: recover from errors, set collision behaviour and load."""

    @abc.abstractmethod
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) read once without controlling (a dry run, the start of a move)."""

    @abc.abstractmethod
    def start(self) -> None:
        """Start torque control: from here on ``read``/``write`` run at the robot's ticks."""

    @abc.abstractmethod
    def read(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(t [s] on the robot's clock, q, q̇) at the next tick; raises RobotLost."""

    @abc.abstractmethod
    def write(self, tau: np.ndarray) -> None:
        """Send τ [N m] for this tick; raises RobotLost."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop the robot (its own stop); torque control ends."""

    def describe(self) -> dict[str, Any]:
        """What ran, for meta.json."""
        return {
            "name": self.name, "period": self.period, "torque_rate_limit": self.torque_rate_limit.tolist(),
            "command_delay": self.command_delay,
        }  # fmt: skip
