"""A Franka arm (FR3, Panda) through its official binding, pylibfranka (the ``franka`` extra).

The robot runs the 1 kHz loop: ``readOnce`` waits for its next state, ``writeOnce`` sends
the torque for that tick. Its clock is ``state.time``. It compensates gravity itself (so
does the simulated FR3 server, franka-sim), so the torque sent is the law's alone.
Connection uses ``RealtimeConfig`` enforce (a real-time kernel) unless told ``ignore`` (a
simulated server, a test bench).
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np

from nsmc.drivers.driver import Driver
from nsmc.errors import RobotLost, RobotUnavailable

#: the arm's published torque-rate limit [N m/s], every joint
TORQUE_RATE = 1000.0
#: joint PD gains of the move to the start and the hold [N m/rad], [N m s/rad]: a quarter of
#: libfranka's example stiffness (600, 250, 150, 50) and less damping; the examples' own values
#: oscillated between the torque limits on the simulated FR3, whose states come 1.5-2 ms of
#: physics apart on a loaded machine
STIFFNESS = (150.0, 150.0, 150.0, 150.0, 60.0, 40.0, 15.0)
DAMPING = (15.0, 15.0, 15.0, 15.0, 6.0, 4.0, 2.0)
#: collision thresholds [N m] and [N]: libfranka's examples' values, wide enough for tracking
COLLISION_TORQUE = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
COLLISION_FORCE = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)
REALTIME = ("enforce", "ignore")


class FrankaDriver(Driver):
    """One Franka at ``host``; ``realtime`` 'enforce' (default) or 'ignore'; ``load``: a
    (mass [kg], centre of mass [m] (3), inertia [kg m²] (9, row-major)) carried on the flange."""

    name = "franka"
    gravity_compensated = True
    #: ticks between a state and the first physics step its answer acts on, the worst case the gain
    #: rule is told (``[hardware] command_delay`` overrides it): libfranka's cycle applies a torque
    #: from the next tick (1); franka-sim's physics and its state stream are two pacers out of phase
    #: and slipping (its physics runs at 0.992-0.996 of the stream's rate), so an answer acts one or
    #: two ticks after the state, and more where the physics slips a step. Measured on franka-sim on a
    #: quiet machine (docs/hardware.md): told 1, the NSMC was stopped by the speed guard within 0.54 s,
    #: twice; told 2 it tracked to 1.1e-4-1.8e-4 rad but joint 4's torque above 25 Hz was 3, 9 and
    #: 17 % of its power (chattering once in three); told 3, 1.3e-4 and 1.8e-4 rad at 0.9 and 1.4 %.
    #: On a real arm this costs loop speed (ρT 0.5 → 0.22), not stability: set 1 there once checked.
    command_delay = 3

    def __init__(self, host: str, realtime: str = "enforce", load: tuple | None = None) -> None:
        if importlib.util.find_spec("pylibfranka") is None:
            raise RobotUnavailable("the franka driver needs pylibfranka: pip install 'nsmc[franka]'")
        if realtime not in REALTIME:
            raise RobotUnavailable(f"--realtime must be one of {', '.join(REALTIME)}, got '{realtime}'")
        import pylibfranka

        self._franka = pylibfranka
        # pylibfranka's exceptions are RuntimeErrors, FrankaException apart
        self._errors = (RuntimeError, pylibfranka.FrankaException)
        self.host, self.realtime, self.load = host, realtime, load
        self.period = 1e-3
        self.torque_rate_limit = np.full(7, TORQUE_RATE)
        self.hold_stiffness, self.hold_damping = np.array(STIFFNESS), np.array(DAMPING)
        config = pylibfranka.RealtimeConfig.kEnforce if realtime == "enforce" else pylibfranka.RealtimeConfig.kIgnore
        try:
            self.robot = pylibfranka.Robot(host, config)
        except pylibfranka.RealtimeException as exc:
            raise RobotUnavailable(
                f"{host}: real-time scheduling refused ({_text(exc)}); use a real-time kernel, or --realtime ignore for a simulated robot"
            ) from None
        except self._errors as exc:
            raise RobotUnavailable(f"{host}: no Franka answers ({_text(exc)})") from None
        self.control: Any = None  # pylibfranka's ActiveControlBase while torque control runs

    def prepare(self) -> None:
        try:
            self.robot.automatic_error_recovery()
            self.robot.set_collision_behavior(COLLISION_TORQUE, COLLISION_TORQUE, COLLISION_FORCE, COLLISION_FORCE)
            if self.load is not None:
                mass, centre, inertia = self.load
                self.robot.set_load(float(mass), list(centre), list(inertia))
        except self._errors as exc:
            raise RobotUnavailable(f"{self.host}: the robot refused its setup ({_text(exc)})") from None

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        try:
            state = self.robot.read_once()
        except self._errors as exc:
            raise RobotLost(f"{self.host}: {_text(exc)}") from None
        return np.array(state.q), np.array(state.dq)

    def start(self) -> None:
        try:
            self.control = self.robot.start_torque_control()
        except self._errors as exc:
            raise RobotLost(f"{self.host}: torque control refused ({_text(exc)})") from None

    def read(self) -> tuple[float, np.ndarray, np.ndarray]:
        try:
            state, _ = self.control.readOnce()
        except self._errors as exc:
            raise RobotLost(f"{self.host}: {_text(exc)}") from None
        return state.time.to_sec(), np.array(state.q), np.array(state.dq)

    def write(self, tau: np.ndarray) -> None:
        try:
            self.control.writeOnce(self._franka.Torques(tau.tolist()))
        except self._errors as exc:
            raise RobotLost(f"{self.host}: {_text(exc)}") from None

    def stop(self) -> None:
        self.control = None
        try:
            self.robot.stop()
        except self._errors as exc:
            raise RobotLost(f"{self.host}: {_text(exc)}") from None

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "host": self.host, "realtime": self.realtime, "load": self.load}


def _text(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:200]
