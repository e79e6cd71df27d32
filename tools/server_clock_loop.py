"""A law in the driver loop on a plant that behaves like franka-sim on a loaded machine.

franka-sim publishes its states at the pace the client answers (1.8-2.1 ms of wall time each
on this 2-core machine under load) while its physics runs on its own wall clock (0.7-0.9 of real
time), and ``state.time`` counts 1 ms per state: each tick then carries RATIO periods of physics
on average (``motion_clock_ratio`` in meta.json read 1.25-1.62 there), JITTER either side, and
the torque answering state k moves the arm from state k + 2. This driver does the same to the
served URDF's dynamics (armature ARMATURE added, no gravity: the server compensates it), on
nsmc's own plant, unpaced, behind the real safety layer (1000 N m/s), through ``drive``'s
phases, with gains from the model told the one tick of delay and the armature.

Usage: python tools/server_clock_loop.py URDF [LAW] [RATIO] [JITTER] [DURATION]
(RATIO, JITTER in periods, quarter periods resolved; defaults 1, 0, 6 s).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from driver_tick_cost import IntegratingDriver  # this folder's

from nsmc.control.registry import controller_class
from nsmc.drivers.drive import drive, ramped
from nsmc.drivers.safety import SafetyLayer
from nsmc.errors import DriveStopped
from nsmc.experiment.default_experiment import build_doc
from nsmc.experiment.experiment import law_setup, parse_experiment
from nsmc.results.metrics import compute_metrics
from nsmc.results.status import run_status
from nsmc.robots.robot import load_robot

ARMATURE = 0.1  # [kg m²], tests/franka_server.py's
SUBSTEPS = 4  # RK4 steps per period (IntegratingDriver's)


class ServerClockDriver(IntegratingDriver):
    """Each tick integrates ``ratio`` ± ``jitter`` periods (uniform, in quarter periods), unpaced,
    and the clock advances one period; a torque written after a state applies from the next tick on."""

    name = "server-clock"
    command_delay = 1

    def __init__(self, robot, q0, ratio: float, jitter: float, seed: int = 0) -> None:
        super().__init__(robot, q0)
        self.pending = np.zeros(robot.n)
        low, high = max(1, round((ratio - jitter) * SUBSTEPS)), max(1, round((ratio + jitter) * SUBSTEPS))
        self.steps = (low, high)
        self.rng = np.random.default_rng(seed)

    def read(self):
        low, high = self.steps
        for _ in range(int(self.rng.integers(low, high + 1))):
            self.q, self.v = self.plant.step(self.q, self.v, self.tau, self.period / SUBSTEPS, "rk4")
        self.tau = self.pending  # the command answering the last state, from this tick on
        self.t += self.period
        return self.t, self.q, self.v

    def write(self, tau) -> None:
        self.pending = np.array(tau)

    def stop(self) -> None:
        self.pending = np.zeros_like(self.pending)


def main() -> None:
    urdf = sys.argv[1]
    law = sys.argv[2] if len(sys.argv) > 2 else "neuro_sliding_mode"
    ratio, jitter = (float(sys.argv[i]) if len(sys.argv) > i else d for i, d in ((3, 1.0), (4, 0.0)))
    duration = float(sys.argv[5]) if len(sys.argv) > 5 else 6.0
    doc = build_doc(urdf, duration=duration)
    doc["controllers"] = [{"name": law, "label": law, "gains": "auto"}]
    experiment = parse_experiment(doc, Path("server_clock.toml"))
    for robot in (experiment.robot, plant := load_robot(urdf)):
        robot.model.gravity.setZero()
        robot.model.armature[:] = ARMATURE
    reference = ramped(experiment.reference(), experiment.robot)
    driver = ServerClockDriver(plant, reference.q[0], ratio, jitter)
    known, params, _ = law_setup(
        experiment, experiment.controllers[0], reference, reference.q[0], np.zeros(plant.n), driver.command_delay
    )
    layer = SafetyLayer(experiment.robot, driver)
    try:
        result, status = drive(driver, layer, known, controller_class(law)(**params), reference), None
    except DriveStopped as stop:
        result, status = stop.result, f"stopped: {stop.reason}"
    metrics = compute_metrics(result, experiment.metric_options)
    counts = result.meta["driver"]
    print(
        f"{law}, ratio {ratio:g} ± {jitter:g}: {status or run_status(metrics)} at {result.t[-1]:.3f} s; worst-joint RMS"
        f" {max(metrics['rms_joint_error']):.3g} rad, max Cartesian {metrics['max_cartesian_error'] * 1e3:.3g} mm, τ power"
        f" >25 Hz up to {max(metrics['torque_hf_fraction']):.2f}, rate-limited {sum(counts['rate_limited_ticks'])}"
        f" joint-ticks, motion/clock {counts['motion_clock_ratio']:.3f}"
    )


if __name__ == "__main__":
    main()
