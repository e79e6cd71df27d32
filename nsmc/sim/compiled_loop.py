"""The compiled closed loop: a whole run of ``simulate`` in C++ (nsmc/sim/native/closed_loop.cpp).

``simulate`` prepares a run the same way for both engines (the plant's robot, the sensor's
first reading, the law's ``reset``, the torque limits, faults and disturbances, the integrator
and its substeps) and then either steps the Python loop or hands everything to
:func:`run`, which calls the C++ loop once. The C++ loop holds the law's arithmetic written
out in numpy's order, every integrator of ``nsmc.sim.plant``, the sampled reference (the same
arrays the Python loop reads), the scenario's effects and the logs, and computes the
end-effector positions and the errors q ⊖ q_d the Result holds. It releases the GIL for the
whole loop, so runs on threads run in parallel.

What it knows (``LAWS``): the built-in laws as registered, every option of the NSMC. A law it
does not know, a law whose ``compute`` was replaced on the instance or a plant given to
``simulate`` runs in the Python loop; ``SimOptions.engine``
"auto" (default) picks the compiled loop whenever it can, "python" never, "compiled" refuses
a run it cannot take. The sensing noise is drawn by numpy beforehand, in the order the Python
sensor draws it, so both engines see the same draws. A library call never compiles: without
a build (``nsmc build``) "auto" is the Python loop.

The two engines agree to about 1e-15 rad (tests/test_compiled_loop.py): the last bits can
differ where numpy's exp, tanh and dot are not the C library's and a plain sum.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller
from nsmc.control.registry import controller_class
from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot
from nsmc.sim import native_build
from nsmc.sim.joint_losses import FRICTION_SMOOTHING
from nsmc.sim.manifold import is_vector_space
from nsmc.sim.plant import ENGINES, ROS2_GAMMA, SimOptions
from nsmc.sim.reference import Reference
from nsmc.sim.scenario import CurrentLoop, Scenario, Sensor, TorqueNoise

__all__ = ["ENGINES", "LAWS", "choose", "law_params", "recording_switches", "run", "why_not"]

#: Per thread: where the compiled runs put each step's switching decisions (recording_switches)
_recorder = threading.local()


@contextlib.contextmanager
def recording_switches() -> Iterator[list[np.ndarray]]:
    """Within the block, every compiled run of this thread appends to the list it yields an
    array (rows × n) of its law's switching decision per step and DOF: the NSMC's sign(S_q)
    (0 where anti-windup holds it), the sign law's sign(s), CT+I's clamping (1 held); 0 for
    the continuous laws. The equivalence test compares them with the Python laws' own."""
    previous = getattr(_recorder, "runs", None)
    runs: list[np.ndarray] = []
    _recorder.runs = runs
    try:
        yield runs
    finally:
        _recorder.runs = previous


# --- the laws' parameters: the one place that reads gains and state from the controller objects ---
def _nsmc(law: Any) -> dict[str, Any]:
    """controllers/neuro_sliding_mode.py after reset: its resolved gains (inertia scaling and
    the sign flips applied), S(t₀), the input set, and its own σ and Ŵ (advanced in place)."""
    n = law.sigma.size
    tbg = law.tbg
    return {
        "neg_k": law.neg_k,
        "neg_kd": law.neg_kd,
        "ki": law.ki,
        "lam": law.lam,
        "alpha": law.alpha,
        "gamma": np.broadcast_to(law.adaline.gamma, (n,)).astype(float) if np.ndim(law.adaline.gamma) < 2 else np.zeros(n),
        # one rate per weight (the friction weights' own Γ_f): row-major p × n
        **({"rates": np.ascontiguousarray(law.adaline.gamma, dtype=float).ravel()} if np.ndim(law.adaline.gamma) == 2 else {}),
        "S0": law.S0,
        "origin": law.origin,
        "blocks": list(law._block_index),
        "bias": bool(law._bias),
        "friction_velocity": law.friction_velocity,
        "leakage": float(law.leakage),
        "tau_max": law.tau_max,
        "velocity_cutoff": law.velocity_cutoff,
        "t0": float(law.t0),
        "tbg": tbg is not None,
        **(
            {"tbg_time": tbg.t_g, "tbg_delta": tbg.delta, "tbg_t0": tbg.t0, "alpha0": tbg.alpha0, "alpha_c": tbg.alpha_c}
            if tbg is not None
            else {}
        ),
        "sigma": law.sigma,
        "weights": law.adaline.weights,
    }


def _losses(law: Any) -> dict[str, Any]:
    """The joint losses a computed-torque law compensates (its nominal model's)."""
    return {"damping": law.damping, "friction": law.friction, "lossless": law.lossless, "smoothing": FRICTION_SMOOTHING}


def _computed_torque(law: Any) -> dict[str, Any]:
    return {"kp": law.gains["kp"], "kv": law.gains["kv"], **_losses(law)}


def _computed_torque_integral(law: Any) -> dict[str, Any]:
    return {**_computed_torque(law), "ki": law.gains["ki"], "tau_max": law.tau_max, "z": law.z}


def _pd_gravity(law: Any) -> dict[str, Any]:
    return {"kp": law.gains["kp"], "kv": law.gains["kv"]}


def _sliding_mode(law: Any) -> dict[str, Any]:
    g = law.gains
    # the C++ side keeps the short names: lam is Λ, k the switching gain K
    return {
        "lam": g["surface_rate"],
        "kd": g["kd"],
        "k": g["switching_gain"],
        "phi": float(law.params.phi),
        "model_term": bool(law.params.model_term),
    }


def _slotine_li(law: Any) -> dict[str, Any]:
    g = law.gains
    low, high = law.box if law.box is not None else (None, None)
    return {"lam": g["surface_rate"], "kd": g["kd"], "Gamma": law.Gamma, "pi_hat": law.pi_hat, "box_low": low, "box_high": high}


#: The laws the compiled loop runs, by registry name: what it reads from a reset law.
LAWS: dict[str, Callable[[Any], dict[str, Any]]] = {
    "neuro_sliding_mode": _nsmc,
    "computed_torque": _computed_torque,
    "computed_torque_integral": _computed_torque_integral,
    "pd_gravity": _pd_gravity,
    "sliding_mode": _sliding_mode,
    "slotine_li": _slotine_li,
}


def why_not(controller: Controller, plant: object | None) -> str | None:
    """Why this run cannot take the compiled loop (None: it can)."""
    name = getattr(controller, "name", type(controller).__name__)
    if name not in LAWS:
        return f"the compiled loop has no law '{name}'"
    try:
        registered = controller_class(name)
    except BadParameter:
        registered = None
    if type(controller) is not registered:
        return f"'{name}' is not the registered class {name} (a subclass or another law of that name)"
    if "compute" in vars(controller):
        return f"'{name}' has its compute replaced on the instance"
    if plant is not None:
        return "a plant was given to simulate"
    module = native_build.plant_module()
    if module is None or not hasattr(module, "run_loop"):
        return "the native build is not there (`nsmc build`)"
    return None


def choose(options: SimOptions, controller: Controller, plant: object | None) -> bool:
    """True when this run takes the compiled loop; BadParameter when "compiled" was asked and cannot be."""
    if options.engine == "python":
        return False
    reason = why_not(controller, plant)
    if reason is not None and options.engine == "compiled":
        raise BadParameter(f"engine 'compiled' cannot run this: {reason}; engine 'auto' falls back to Python")
    return reason is None


def _model_text(model: pin.Model) -> str:
    return model.saveToString()


def _noise(sensor: Sensor, steps: int, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The sensor's draws for the measurements at k = 1..steps (row k), in the order
    ``Sensor.measure`` takes them (q's n, then q̇'s n, each step): Generator.normal(0, s) is
    0 + s·z of the same standard normal z, so the values are those the Python loop would see."""
    s = sensor.sensing
    draw_v = bool(s.v_noise) and s.velocity != "finite_difference"
    widths = [w for w, on in ((n, bool(s.q_noise)), (n, draw_v)) if on]
    if not widths:
        return None, None
    z = sensor.rng.standard_normal((steps, sum(widths)))
    q_noise = v_noise = None
    at = 0
    if s.q_noise:
        q_noise = np.zeros((steps + 1, n))
        q_noise[1:] = 0.0 + s.q_noise * z[:, :n]
        at = n
    if draw_v:
        v_noise = np.zeros((steps + 1, n))
        v_noise[1:] = 0.0 + s.v_noise * z[:, at : at + n]
    return q_noise, v_noise


@dataclasses.dataclass
class Outcome:
    """What the compiled loop returns besides the logs it filled."""

    rows: int
    diverged: bool
    controller_time: float
    plant_time: float
    p: np.ndarray
    e_q: np.ndarray
    q: np.ndarray  # the state after the last step (the diverged one, if it diverged)
    v: np.ndarray


def run(
    robot: Robot,
    controller: Controller,
    reference: Reference,
    q0: np.ndarray,
    v0: np.ndarray,
    q_meas: np.ndarray,
    v_meas: np.ndarray,
    *,
    scenario: Scenario,
    options: SimOptions,
    controller_robot: Robot,
    sensor: Sensor,
    limit: np.ndarray,
    actuator: np.ndarray | None,
    disturbance: np.ndarray | None,
    v_max: np.ndarray,
    integrator: str,
    substeps: int,
    log: Any,
    observer: Callable[[int, float, np.ndarray], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Outcome:
    """One whole run in C++, after ``simulate`` has reset ``controller`` on the first reading
    (q_meas, v_meas) of ``sensor``; fills ``log`` (q, v, tau_cmd, ctrl_time). ``observer`` and
    ``progress`` are called as the Python loop calls them (every step; every 500 steps), from
    the loop, which takes the GIL for them."""

    steps, n, nq = reference.t.size - 1, robot.n, robot.nq
    recorded = getattr(_recorder, "runs", None)
    switches = np.zeros((steps + 1, n)) if recorded is not None else None
    q_noise, v_noise = _noise(sensor, steps, n) if not scenario.sensing.ideal else (None, None)
    rows = steps + 1
    p, e_q = np.zeros((rows, 3)), np.zeros((rows, n))
    final_q, final_v = np.zeros(nq), np.zeros(n)
    friction = robot.friction if np.any(robot.friction) else None
    stribeck = scenario.friction.stribeck_term(robot) if scenario.friction is not None and friction is not None else None
    payload = scenario.payload
    c = np.ascontiguousarray
    spec = {
        "model": _model_text(robot.model),
        "payload_model": _model_text(payload.add_to(robot, robot.model)) if payload is not None else None,
        "payload_on": float(payload.t_on) if payload is not None else float("inf"),
        "damping": c(robot.damping, dtype=float),
        "friction": None if friction is None else c(friction, dtype=float),
        "stribeck": None if stribeck is None else c(stribeck, dtype=float),
        "stribeck_velocity": float(scenario.friction.stribeck_velocity) if scenario.friction and stribeck is not None else 1.0,
        "v_smooth": float(options.friction_smoothing),
        "gamma": ROS2_GAMMA,
        "integrator": integrator,
        "substeps": int(substeps),
        "h": reference.dt / substeps,
        "t": c(reference.t, dtype=float),
        "ref_q": c(reference.q, dtype=float),
        "ref_v": c(reference.v, dtype=float),
        "ref_a": c(reference.a, dtype=float),
        "q0": c(q0, dtype=float),
        "v0": c(v0, dtype=float),
        "q_meas0": c(q_meas, dtype=float),
        "v_meas0": c(v_meas, dtype=float),
        "limit": c(limit, dtype=float),
        "v_max": c(v_max, dtype=float),
        "disturbance": None if disturbance is None else c(disturbance, dtype=float),
        "actuator": None if actuator is None else c(actuator, dtype=float),
        "sensing_ideal": scenario.sensing.ideal,
        "q_noise": q_noise,
        "v_noise": v_noise,
        "resolution": float(scenario.sensing.resolution),
        "finite_difference": scenario.sensing.velocity == "finite_difference",
        **_chain(sensor, scenario, robot, reference.dt, substeps, steps),
        "dt": float(sensor.dt),
        "origin": sensor.origin,
        "previous_q": sensor.previous_q if sensor.previous_q is not None else c(q_meas, dtype=float),
        "law": controller.name,
        "law_model": _model_text(controller_robot.model) if controller.name != "neuro_sliding_mode" else None,
        "law_params": law_params(controller),
        "log_q": log.q,
        "log_v": log.v,
        "log_tau_cmd": log.tau_cmd,
        "ctrl_time": log.ctrl_time,
        "p": p,
        "e_q": e_q,
        "switches": switches,
        "final_q": final_q,
        "final_v": final_v,
        "ee_frame": int(robot.ee_frame_id),
        "vector_space": is_vector_space(robot.model) and is_vector_space(controller_robot.model),
    }
    if observer is not None or progress is not None:

        def tick(k: int, t: float) -> None:
            if observer is not None:
                observer(k, t, log.q[k])  # the row just logged: the state at t_k
            if progress is not None and k % 500 == 0 and k < steps:
                progress(k, steps)

        spec["tick"], spec["tick_every"] = tick, 1 if observer is not None else 500
    module = native_build.plant_module()
    assert module is not None  # choose() said so
    done, diverged, controller_time, plant_time = module.run_loop(spec)
    if recorded is not None and switches is not None:
        recorded.append(switches[:done])
    return Outcome(done, diverged, controller_time, plant_time, p[:done], e_q[:done], final_q, final_v)


def _chain(sensor: Sensor, scenario: Scenario, robot: Robot, dt: float, substeps: int, steps: int) -> dict[str, Any]:
    """The realistic chain's part of the spec: the sensor's per-joint steps, filter and delay
    with the state the Python sensor left after the first measurement, and the actuators' noise
    (drawn by numpy as ``TorqueNoise`` draws it, one row per write) and current loop."""
    s, act, c = scenario.sensing, scenario.actuation, np.ascontiguousarray
    out: dict[str, Any] = {
        "filtered": s.velocity == "filtered",
        "blend": float(sensor.blend),
        "delay": int(s.delay),
        "torque_noise": None,
    }
    if sensor.step is not None and not s.resolution:
        out["steps"] = c(sensor.step, dtype=float)
    if sensor.v_filtered is not None:
        out["v_filtered"] = c(sensor.v_filtered, dtype=float)
    if s.delay:
        out["queue_size"] = len(sensor.queue)
        out["queue_q"] = c(np.array([m[0] for m in sensor.queue]), dtype=float)
        out["queue_v"] = c(np.array([m[1] for m in sensor.queue]), dtype=float)
    if act.torque_noise:
        noise = TorqueNoise(robot, act.torque_noise, act.seed)
        rows = np.zeros((steps + 1, robot.n))
        rows[:steps] = noise.scale * noise.rng.standard_normal((steps, robot.n))
        out["torque_noise"] = rows
    if act.current_lag:
        loop = CurrentLoop(act.current_lag, dt / substeps, robot.n)
        out["lag_decay"], out["lag_mean"] = loop.decay, loop.mean
    return out


def law_params(controller: Controller) -> dict[str, Any]:
    """The law's parameters for the C++ loop, every array C-contiguous float64 (the law's own
    state arrays are passed as they are: the loop advances them in place)."""
    out = {}
    for key, value in LAWS[controller.name](controller).items():
        if isinstance(value, np.ndarray):
            if not (value.dtype == np.float64 and value.flags.c_contiguous):
                value = np.ascontiguousarray(value, dtype=float)
        elif isinstance(value, (tuple, list)) and key != "blocks":
            value = np.ascontiguousarray(value, dtype=float)
        out[key] = value
    return out
