"""The closed loop: a sampled controller (zero-order hold on τ) driving the exact plant.

The simulator owns time and the plant. At each control instant t_k it measures the state
(through the scenario's sensor), asks the controller for τ_k, saturates it at the effort
limit, and integrates the plant over [t_k, t_k + T] with τ_k held, using ``pin.aba`` on
the configuration manifold (RK4 or semi-implicit Euler, with optional substeps). The plant
adds what ``aba`` leaves out: the URDF's viscous damping and smoothed dry friction, the
payload and the disturbances of the scenario.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from nsmc.controller import Controller, RefSample
from nsmc.errors import BadParameter, SimulationDiverged
from nsmc.provenance import versions
from nsmc.reference import Reference
from nsmc.result import Result
from nsmc.robot import FRICTION_SMOOTHING, Robot, joint_losses
from nsmc.scenario import Scenario, Sensor

INTEGRATORS = ("rk4", "euler")


@dataclasses.dataclass(frozen=True)
class SimOptions:
    """How the plant is integrated.

    Attributes:
        integrator: 'rk4' (default) or 'euler' (semi-implicit: v then q).
        substeps: plant steps per control period (τ held across them); 0 picks the fewest
            that keep the URDF's damping and smoothed friction stable (see ``auto_substeps``).
        saturate: clip τ at the URDF's effort limits (where it gives one).
        friction_smoothing: velocity scale of the tanh that smooths dry friction [rad/s].
        divergence_factor: a speed above this many times the velocity limit is divergence
            (1000 rad/s where the URDF gives no limit).
    """

    integrator: str = "rk4"
    substeps: int = 0
    saturate: bool = True
    friction_smoothing: float = FRICTION_SMOOTHING
    divergence_factor: float = 10.0

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise BadParameter(f"unknown integrator '{self.integrator}'; choose from {', '.join(INTEGRATORS)}")
        if not (isinstance(self.substeps, int) and self.substeps >= 0):
            raise BadParameter(f"substeps must be a non-negative integer (0: automatic), got {self.substeps!r}")
        if self.friction_smoothing <= 0 or self.divergence_factor <= 0:
            raise BadParameter("friction_smoothing and divergence_factor must be positive")


class Plant:
    """Forward dynamics of the robot plus the effects ``aba`` ignores."""

    def __init__(self, robot: Robot, scenario: Scenario, options: SimOptions) -> None:
        self.robot = robot
        self.model = robot.model
        self.loaded_model = scenario.payload.add_to(robot, robot.model) if scenario.payload else None
        self.payload_on = scenario.payload.t_on if scenario.payload else np.inf
        self.data = self.model.createData()
        self.damping = robot.damping
        self.friction = robot.friction if np.any(robot.friction) else None
        self.v_smooth = options.friction_smoothing

    def switch_payload(self, t: float) -> None:
        """Carry the payload from its pick time on (the model object is swapped once)."""
        if self.loaded_model is not None and t >= self.payload_on and self.model is not self.loaded_model:
            self.model = self.loaded_model
            self.data = self.model.createData()

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = H⁻¹(τ − damping·q̇ − friction·tanh(q̇/v_s) − C q̇ − g)."""
        return pin.aba(self.model, self.data, q, v, tau - joint_losses(self.damping, self.friction, v, self.v_smooth))

    def step(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float, integrator: str) -> tuple[np.ndarray, np.ndarray]:
        """Advance (q, q̇) by h [s] with τ held."""
        model, f = self.model, self.acceleration
        if integrator == "euler":
            v_next = v + h * f(q, v, tau)
            return pin.integrate(model, q, v_next * h), v_next
        a1 = f(q, v, tau)
        v2 = v + 0.5 * h * a1
        a2 = f(pin.integrate(model, q, 0.5 * h * v), v2, tau)
        v3 = v + 0.5 * h * a2
        a3 = f(pin.integrate(model, q, 0.5 * h * v2), v3, tau)
        v4 = v + h * a3
        a4 = f(pin.integrate(model, q, h * v3), v4, tau)
        q_next = pin.integrate(model, q, (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4))
        return q_next, v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


def auto_substeps(robot: Robot, q: np.ndarray, dt: float, friction_smoothing: float) -> int:
    """Fewest plant steps per period with h·ρ ≤ 1, ρ the fastest dissipative rate at q.

    Joint damping d and the tanh friction (slope f / v_s at rest) act like a damper whose
    rate on DOF i is (d_i + f_i / v_s)·(H⁻¹)_ii [1/s]; explicit RK4 (and Euler) lose
    stability when h·ρ grows past about 2, so light wrists with URDF damping need substeps.
    """
    rate_damping = robot.damping + robot.friction / friction_smoothing
    if not np.any(rate_damping):
        return 1
    Minv = pin.computeMinverse(robot.model, robot.model.createData(), q)
    rho = float(np.max(rate_damping * np.diag(Minv)))
    return max(1, int(np.ceil(dt * rho)))


def simulate(
    robot: Robot,
    controller: Controller,
    reference: Reference,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    scenario: Scenario | None = None,
    options: SimOptions | None = None,
    controller_robot: Robot | None = None,
    progress: Callable[[int, int], None] | None = None,
    observer: Callable[[int, float, np.ndarray], None] | None = None,
) -> Result:
    """Run the closed loop over the reference's time grid.

    Args:
        robot: the plant (its model is the exact dynamics).
        controller: the law; reset here with ``controller_robot`` (default: ``robot``, i.e.
            model-based laws get the exact model unless a nominal one is given).
        reference: samples on the control grid; its spacing is the control period T.
        q0, v0: initial state (nq, nv); v0 defaults to rest.
        progress: called as progress(k, N) now and then.
        observer: called as observer(k, t_k, q_k) at every step (the live viewer's hook,
            ``nsmc run --view``); None, the default, costs one test per step.

    Raises:
        SimulationDiverged: with the time and joint, carrying the partial Result.
    """
    scenario = scenario or Scenario()
    options = options or SimOptions()
    n, dt, steps = robot.n, reference.dt, reference.t.size - 1
    q = np.array(q0, dtype=float)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float)
    if q.shape != (robot.nq,) or v.shape != (n,):
        raise BadParameter(f"initial state needs q of size {robot.nq} and v of size {n}, got {q.size} and {v.size}")

    controller_robot = controller_robot or robot
    if scenario.friction is not None:  # the plant's own extra friction, unknown to the controller
        robot = scenario.friction.add_to(robot)
    plant = Plant(robot, scenario, options)
    sensor = Sensor(robot, scenario.sensing, dt)
    disturbance = scenario.disturbance_torque(reference.t, n)
    limit = scenario.torque_limits(robot, options.saturate)
    actuator = scenario.actuator_gains(reference.t, robot)  # None unless an actuator fails
    v_max = np.where(np.isfinite(robot.velocity_limit), options.divergence_factor * robot.velocity_limit, 1000.0)
    substeps = options.substeps or auto_substeps(robot, q, dt, options.friction_smoothing)
    h = dt / substeps

    log = {name: np.zeros((steps + 1, n)) for name in ("tau", "tau_cmd", "v", "e_q", "e_v")}
    log_q = np.zeros((steps + 1, robot.nq))
    p = np.zeros((steps + 1, 3))
    ctrl_time = np.zeros(steps + 1)
    ref_q, ref_v, ref_a = reference.q, reference.v, reference.a

    q_meas, v_meas = sensor.measure(q, v)
    controller.reset(controller_robot, 0.0, q_meas, v_meas, RefSample(ref_q[0], ref_v[0], ref_a[0]))
    wall_start = time.perf_counter()
    rows = steps + 1
    for k in range(steps + 1):
        t = reference.t[k]
        if k > 0:
            q_meas, v_meas = sensor.measure(q, v)
        tic = time.perf_counter()
        tau_cmd = controller.compute(t, q_meas, v_meas, RefSample(ref_q[k], ref_v[k], ref_a[k]))
        ctrl_time[k] = time.perf_counter() - tic
        tau = np.clip(tau_cmd, -limit, limit)
        if actuator is not None:
            tau = tau * actuator[k]
        log_q[k] = q
        log["v"][k] = v
        log["tau"][k] = tau
        log["tau_cmd"][k] = tau_cmd
        log["e_q"][k] = pin.difference(robot.model, ref_q[k], q)
        log["e_v"][k] = v - ref_v[k]
        p[k] = robot.ee_position(q)
        if observer is not None:  # nsmc run --view
            observer(k, t, q)
        if progress is not None and k % 500 == 0:
            progress(k, steps)
        if k == steps:
            break
        plant.switch_payload(t)
        applied = tau + disturbance[k]
        for _ in range(substeps):
            q, v = plant.step(q, v, applied, h, options.integrator)
        bad = ~np.isfinite(v) | (np.abs(v) > v_max) | ~np.all(np.isfinite(q))
        if bad.any():
            joint = robot.dof_names[int(np.argmax(bad))]
            rows = k + 1
            message = (
                f"simulation diverged at t = {reference.t[k + 1]:.4f} s: joint '{joint}' speed {v[int(np.argmax(bad))]:.3g} rad/s"
            )
            result = _result(
                robot, controller, reference, log_q, log, p, ctrl_time, scenario, options, substeps, wall_start, rows
            )
            raise SimulationDiverged(message, result)
    if progress is not None:
        progress(steps, steps)
    return _result(robot, controller, reference, log_q, log, p, ctrl_time, scenario, options, substeps, wall_start, rows)


def _result(robot, controller, reference, log_q, log, p, ctrl_time, scenario, options, substeps, wall_start, rows) -> Result:
    wall = time.perf_counter() - wall_start
    meta = {
        "robot": {
            "name": robot.name,
            "urdf": str(robot.urdf_path),
            "n": robot.n,
            "nq": robot.nq,
            "ee_frame": robot.ee_frame,
            "locked": dict(robot.locked),
        },
        "dof_names": robot.dof_names,
        "controller": controller.describe(),
        "scenario": dataclasses.asdict(scenario),
        "simulation": {
            **dataclasses.asdict(options),
            "substeps_used": substeps,
            "dt": reference.dt,
            "duration": float(reference.t[rows - 1]),
        },
        "reference": reference.kind,
        "wall_time": wall,
        "real_time_factor": float(reference.t[rows - 1]) / wall if wall > 0 else float("inf"),
        "partial": rows < reference.t.size,
        "versions": versions(),
    }
    result = Result(
        t=reference.t[:rows].copy(),
        q=log_q[:rows],
        v=log["v"][:rows],
        tau=log["tau"][:rows],
        tau_cmd=log["tau_cmd"][:rows],
        q_d=reference.q[:rows].copy(),
        v_d=reference.v[:rows].copy(),
        a_d=reference.a[:rows].copy(),
        e_q=log["e_q"][:rows],
        e_v=log["e_v"][:rows],
        p=p[:rows],
        p_d=reference.p[:rows].copy(),
        ctrl_time=ctrl_time[:rows],
        meta=meta,
    )
    return result
