"""Per-tick compute of a law behind the safety layer, in the driver loop, without a robot.

The drivers' per-tick figure (law + safety layer, ``meta.json``'s ``tick_compute_us``) on a
robot includes whatever the machine does to the loop; this runs the same loop
(``nsmc.drivers.drive``'s phases, ``simulate(loop_plant=...)``, ``SafetyLayer``) on a driver
that integrates the URDF's own dynamics (armature ARMATURE added, no gravity, like the
simulated FR3), so a law that the server's delay destabilises can still be timed over a
whole run. Usage: python tools/driver_tick_cost.py URDF [LAW] [DURATION] [TORQUE_RATE]
"""

from __future__ import annotations

import sys
import time
from typing import ClassVar

import numpy as np

from nsmc.control.registry import controller_class
from nsmc.drivers.drive import drive, ramped
from nsmc.drivers.driver import Driver
from nsmc.drivers.safety import SafetyLayer, SafetySettings
from nsmc.experiment.default_experiment import build_doc
from nsmc.experiment.experiment import law_setup, parse_experiment
from nsmc.robots.robot import load_robot
from nsmc.sim.plant import SimOptions, make_plant
from nsmc.sim.scenario import Scenario

ARMATURE = 0.1


class IntegratingDriver(Driver):
    """A 'robot' that integrates the plant one period per tick (RK4, 4 substeps), on its own clock,
    its ticks paced at 1 ms of wall time."""

    name = "integrating"
    gravity_compensated: ClassVar[bool] = True

    def __init__(self, robot, q0) -> None:
        self.plant = make_plant(robot, Scenario(), SimOptions())
        self.q, self.v, self.t = np.array(q0, dtype=float), np.zeros(robot.n), 0.0
        self.period = 1e-3
        self.torque_rate_limit = np.full(robot.n, 1000.0)
        self.hold_stiffness = np.array([150.0] * 4 + [60.0, 40.0, 15.0])[: robot.n]
        self.hold_damping = np.array([15.0] * 4 + [6.0, 4.0, 2.0])[: robot.n]
        self.tau = np.zeros(robot.n)
        self.deadline = time.perf_counter()

    def prepare(self) -> None:
        pass

    def state(self):
        return self.q, self.v

    def start(self) -> None:
        pass

    def read(self):
        # like a robot's 1 kHz tick: wait for the next millisecond of wall time (a loop that never
        # waits is preempted mid-tick on a loaded machine, which no robot loop is)
        self.deadline = max(self.deadline + self.period, time.perf_counter())
        time.sleep(max(0.0, self.deadline - time.perf_counter()))
        for _ in range(4):
            self.q, self.v = self.plant.step(self.q, self.v, self.tau, self.period / 4, "rk4")
        self.t += self.period
        return self.t, self.q, self.v

    def write(self, tau) -> None:
        self.tau = np.array(tau)

    def stop(self) -> None:
        self.tau = np.zeros_like(self.tau)


def main() -> None:
    urdf = sys.argv[1]
    law = sys.argv[2] if len(sys.argv) > 2 else "neuro_sliding_mode"
    duration = float(sys.argv[3]) if len(sys.argv) > 3 else 12.0
    doc = build_doc(urdf, duration=duration)
    doc["controllers"] = [{"name": law, "label": law, "gains": "auto"}]
    experiment = parse_experiment(doc, __import__("pathlib").Path("cost.toml"))
    experiment.robot.model.gravity.setZero()
    reference = ramped(experiment.reference(), experiment.robot)
    plant = load_robot(urdf)
    plant.model.gravity.setZero()
    plant.model.armature[:] = ARMATURE
    driver = IntegratingDriver(plant, reference.q[0])
    spec = experiment.controllers[0]
    known, params, _ = law_setup(experiment, spec, reference, reference.q[0], np.zeros(experiment.robot.n))
    rate = float(sys.argv[4]) if len(sys.argv) > 4 else 0.0  # [N m/s]; 0: the driver's 1000
    layer = SafetyLayer(experiment.robot, driver, SafetySettings(torque_rate=rate))
    result = drive(driver, layer, known, controller_class(law)(**params), reference)
    compute = result.meta["driver"]["tick_compute_us"]
    law_us = np.percentile(result.ctrl_time * 1e6, [50, 99])
    print(
        f"{law} on {experiment.robot.name}, {result.t[-1]:g} s: per tick (law + safety) p50 {compute['p50']:.1f}, "
        f"p99 {compute['p99']:.1f}, max {compute['max']:.1f} µs over {compute['ticks']} ticks; the law alone p50 {law_us[0]:.1f}, "
        f"p99 {law_us[1]:.1f} µs"
    )


if __name__ == "__main__":
    main()
