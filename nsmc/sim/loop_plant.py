"""The seam between the closed loop and what it drives: a simulated plant or a robot's driver.

The sampled-data loop (``nsmc.sim.simulator.simulate``) does, at every control instant, the
same four things whatever stands behind the seam: read the state, let the law compute τ,
clip τ at the limit in force, write it. :class:`LoopPlant` is that interface; the simulator's
own plant is :class:`SimulatedPlant` (the exact Pinocchio dynamics under the scenario's
actuator faults, payload and disturbances, integrated over one period with τ held), and a
hardware driver implements the same four members to run a law on a robot with the same loop.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from nsmc.sim.plant import Plant
from nsmc.sim.scenario import CurrentLoop, TorqueNoise


class LoopPlant(Protocol):
    """What the closed loop drives, one control period at a time."""

    #: the nominal control period T [s]
    period: float

    def read(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(t, q, v) at this tick: the time [s], the configuration (nq) and velocity (nv)."""
        ...

    def write(self, tau: np.ndarray) -> None:
        """Apply τ (nv) and hold it until the next tick, which the next ``read`` returns."""
        ...

    def stop(self) -> None:
        """End the run (a driver stops the robot; a simulated plant has nothing to do)."""
        ...


class SimulatedPlant:
    """The simulator's plant behind the seam: ``plant.step`` over the period's substeps.

    Args:
        plant: the one-step dynamics (``Plant``, ``NativePlant`` or a peer simulator's plant).
        times: the control instants t_k [s] (the reference's grid, as Python floats).
        period: the control period T [s] (the reference's spacing).
        q, v: the state at t_0.
        integrator, substeps: the integration of one period (``choose_integration``).
        actuator: per-step gains of a failing actuator (rows: k), or None.
        disturbance: per-step torques added to τ (rows: k), or None.
        payload: whether the plant switches a payload on or off during the run.
        current_loop: the actuators' first-order current loop (``CurrentLoop``), or None: the
            torque of each substep is its mean over the substep, the command held.
        torque_noise: the actuators' torque noise (``TorqueNoise``), one draw per period, or None.
    """

    def __init__(
        self,
        plant: Plant,
        times: list[float],
        period: float,
        q: np.ndarray,
        v: np.ndarray,
        integrator: str,
        substeps: int,
        actuator: np.ndarray | None = None,
        disturbance: np.ndarray | None = None,
        payload: bool = False,
        current_loop: CurrentLoop | None = None,
        torque_noise: TorqueNoise | None = None,
    ) -> None:
        self.plant, self.times = plant, times
        self.period = period
        self.q, self.v = q, v
        self.integrator, self.substeps = integrator, substeps
        self.h = period / substeps  # the substep, as the simulator has always computed it
        self.actuator, self.disturbance, self.payload = actuator, disturbance, payload
        self.current_loop, self.torque_noise = current_loop, torque_noise
        self.k = 0

    def read(self) -> tuple[float, np.ndarray, np.ndarray]:
        return self.times[self.k], self.q, self.v

    def write(self, tau: np.ndarray) -> None:
        k = self.k
        if self.actuator is not None:
            tau = tau * self.actuator[k]
        if self.payload:
            self.plant.switch_payload(self.times[k])
        applied = tau if self.disturbance is None else tau + self.disturbance[k]
        q, v, step, h, integrator = self.q, self.v, self.plant.step, self.h, self.integrator
        if self.current_loop is not None or self.torque_noise is not None:
            noise = self.torque_noise.draw() if self.torque_noise is not None else 0.0
            lag = self.current_loop
            for _ in range(self.substeps):
                # the disturbance is external: only the actuators' own torque passes the current loop
                motor = lag.advance(tau) if lag is not None else tau
                external = 0.0 if self.disturbance is None else self.disturbance[k]
                q, v = step(q, v, motor + noise + external, h, integrator)
            self.q, self.v = q, v
            self.k = k + 1
            return
        for _ in range(self.substeps):
            q, v = step(q, v, applied, h, integrator)
        self.q, self.v = q, v
        self.k = k + 1

    def stop(self) -> None:
        pass
