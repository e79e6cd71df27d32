"""How far each plant integrator is from a fine RK4 reference, and what it costs (issue 14).

For each experiment file (default: the xArm7 and Z1 circles), one 12 s closed-loop run per
integrator setting, against the reference: RK4 at ``--reference-factor`` (4) times its own
automatic substeps. Printed per setting: substeps, max |Δq| over the whole run [rad], the worst
relative difference of any non-timing metric of metrics.json (HF shares and settling times are
compared as the issue says: absolute 1e-4, within one period), and the CPU time of the run.

    python tools/plant_accuracy.py                       # the xArm7 and Z1 circles
    python tools/plant_accuracy.py experiments/z1_circle.toml --settings rosenbrock:1,rosenbrock:2,rk4:0

A setting is integrator:substeps (0: automatic). "lie" is a linearly implicit Euler step, here
only as the alternative the choice was measured against (it is not one of the plant's
integrators): q̇⁺ = q̇ + h (H + hJ)⁻¹(τ − C q̇ − g − L(q̇)), q⁺ = q ⊕ h q̇⁺ (one aba, armature + hJ).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pickle
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from nsmc.control.registry import controller_class
from nsmc.experiment.experiment import load_experiment
from nsmc.results.metrics import compute_metrics
from nsmc.sim.joint_losses import joint_losses
from nsmc.sim.nominal import nominal_robot
from nsmc.sim.plant import Plant, choose_integration, make_plant
from nsmc.sim.simulator import simulate

REPO = Path(__file__).resolve().parents[1]
DEFAULT_FILES = [REPO / "experiments" / "xarm7_circle.toml", REPO / "experiments" / "z1_circle.toml"]
DEFAULT_SETTINGS = "rosenbrock:1,rosenbrock:2,rosenbrock:4,lie:1,lie:4,rk4:0,auto:0"
TIMING = {"controller_us_per_step", "real_time_factor"}


class LinearlyImplicitEuler(Plant):
    """The measured alternative to ROS2: one aba per step with hJ in the armature."""

    def step(self, q, v, tau, h, integrator):
        t = None if self.friction is None else np.tanh(v / self.v_smooth)
        jac = self.damping if t is None else self.damping + self.friction_slope * (1.0 - t * t)
        self.implicit_model.armature = self.armature + h * jac
        a = pin.aba(self.implicit_model, self.data, q, v, tau - joint_losses(self.damping, self.friction, v, self.v_smooth))
        v_next = v + h * a
        return pin.integrate(self.model, q, h * v_next), v_next


class NewtonImplicitEuler(Plant):
    """Implicit Euler in the losses (Newton, ``iterations`` aba per step), explicit in the rest:
    q̇⁺ = q̇ + h H⁻¹(τ − C q̇ − g − L(q̇⁺)), q⁺ = q ⊕ h q̇⁺; each iterate
    V ← q̇ + h (H + hJ(V))⁻¹ (τ − C q̇ − g − L(V) + J(V)(V − q̇)), one aba with armature hJ(V)."""

    iterations = 3

    def step(self, q, v, tau, h, integrator):
        V = v
        for _ in range(self.iterations):
            t = None if self.friction is None else np.tanh(V / self.v_smooth)
            jac = self.damping if t is None else self.damping + self.friction_slope * (1.0 - t * t)
            self.implicit_model.armature = self.armature + h * jac
            rhs = tau - joint_losses(self.damping, self.friction, V, self.v_smooth) + jac * (V - v)
            V = v + h * pin.aba(self.implicit_model, self.data, q, v, rhs)
        return pin.integrate(self.model, q, h * V), V


class SecantRosenbrock(Plant):
    """ROS2 twice: the second time with the friction's secant slope over the first step's
    [q̇, q̇⁺] in J instead of its tangent at q̇ (a trial, four aba per step)."""

    def step(self, q, v, tau, h, integrator):
        q1, v1 = self.rosenbrock_step(q, v, tau, h)
        if self.friction is None:
            return q1, v1
        dv = v1 - v
        t0, t1 = np.tanh(v / self.v_smooth), np.tanh(v1 / self.v_smooth)
        tangent = self.friction_slope * (1.0 - t0 * t0)
        safe = np.abs(dv) > 1e-9
        secant = np.where(safe, self.friction * (t1 - t0) / np.where(safe, dv, 1.0), tangent)
        return self._ros2(q, v, tau, h, self.damping + secant)

    def _ros2(self, q, v, tau, h, jac):
        from nsmc.sim.plant import ROS2_GAMMA

        model, data, aba, integrate = self.implicit_model, self.data, pin.aba, pin.integrate
        gh = ROS2_GAMMA * h
        losses = joint_losses(self.damping, self.friction, v, self.v_smooth)
        model.armature = self.armature + gh * jac
        k1_v = aba(model, data, q, v, tau - losses)
        k1_q = v + gh * k1_v
        v2 = v + h * k1_v
        q2 = integrate(model, q, h * k1_q)
        tau2 = tau - joint_losses(self.damping, self.friction, v2, self.v_smooth) + (2.0 * gh) * (jac * k1_v)
        k2_v = aba(model, data, q2, v2, tau2) - 2.0 * k1_v
        k2_q = v2 - 2.0 * k1_q + gh * k2_v
        return integrate(model, q, h * (1.5 * k1_q + 0.5 * k2_q)), v + h * (1.5 * k1_v + 0.5 * k2_v)


ALTERNATIVES = {"lie": LinearlyImplicitEuler, "ie-newton": NewtonImplicitEuler, "ros2-secant": SecantRosenbrock}


def run(experiment, reference, integrator: str, substeps: int):
    """(Result, metrics, CPU seconds) of the file's first controller under one setting."""
    spec = experiment.controllers[0]
    q0, v0 = experiment.initial_state(reference)
    robot = experiment.robot
    alternative = ALTERNATIVES.get(integrator)
    options = dataclasses.replace(experiment.sim, integrator="rk4" if alternative else integrator, substeps=substeps)
    plant = None
    if alternative:
        options = dataclasses.replace(options, substeps=substeps or 1)
        plant = alternative(robot, experiment.scenario, options)
    law = controller_class(spec.name)(**spec.params)
    tic = time.process_time()
    result = simulate(
        robot,
        law,
        reference,
        q0,
        v0=v0,
        scenario=experiment.scenario,
        options=options,
        controller_robot=nominal_robot(robot, spec.nominal),
        plant=plant,
    )
    cpu = time.process_time() - tic
    return result, compute_metrics(result, experiment.metric_options), cpu


def metric_gap(metrics: dict, ref: dict, period: float) -> tuple[float, str, bool]:
    """(worst relative gap of the plain metrics, the key where it is, every rule of the issue met)."""
    worst, worst_key, where, ok = 0.0, "", "", True
    for key, value in ref.items():
        if key in TIMING or key in ("window", "partial"):
            continue
        a, b = np.atleast_1d(np.asarray(metrics[key], dtype=float)), np.atleast_1d(np.asarray(value, dtype=float))
        if key.startswith("settling"):
            same = (np.isinf(a) & np.isinf(b) & (a == b)) | (np.isfinite(a) & np.isfinite(b) & (np.abs(a - b) <= period))
            if not np.all(same):
                ok, where = False, f"{where} {key}".strip()
            continue
        if key.endswith("hf_fraction"):
            if np.max(np.abs(a - b)) > 1e-4:
                ok, where = False, f"{where} {key}".strip()
            continue
        rel = float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))
        if rel > worst:
            worst, worst_key = rel, key
    return worst, f"{worst_key} {where}".strip(), ok and worst <= 0.01


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", type=Path, default=DEFAULT_FILES)
    parser.add_argument("--settings", default=DEFAULT_SETTINGS, help=f"integrator:substeps,... (default {DEFAULT_SETTINGS})")
    parser.add_argument("--reference-factor", type=int, default=4, help="reference: RK4 at this many times its own substeps")
    parser.add_argument("--reference-cache", type=Path, default=None, help="a folder to keep the reference runs in")
    parser.add_argument("--duration", type=float, default=None, help="seconds simulated (default: the file's)")
    args = parser.parse_args()
    settings = [(s.split(":")[0], int(s.split(":")[1])) for s in args.settings.split(",")]
    for path in args.files:
        experiment = load_experiment(path)
        if args.duration:
            experiment.duration = args.duration
        reference = experiment.reference()
        q0, _ = experiment.initial_state(reference)
        _, rk4_auto = choose_integration(
            experiment.robot, q0, experiment.dt, dataclasses.replace(experiment.sim, integrator="rk4", substeps=0)
        )
        plant = type(make_plant(experiment.robot, experiment.scenario, experiment.sim)).__name__
        ref_substeps = args.reference_factor * rk4_auto
        print(
            f"{experiment.name}: reference RK4 x {ref_substeps} ({args.reference_factor} x its automatic {rk4_auto}), plant {plant}"
        )
        cached = args.reference_cache / f"{experiment.name}-rk4x{ref_substeps}.pkl" if args.reference_cache else None
        if cached and cached.exists():
            ref_result, ref_metrics, ref_cpu = pickle.loads(cached.read_bytes())
        else:
            ref_result, ref_metrics, ref_cpu = run(experiment, reference, "rk4", ref_substeps)
            if cached:
                cached.parent.mkdir(parents=True, exist_ok=True)
                cached.write_bytes(pickle.dumps((ref_result, ref_metrics, ref_cpu)))
        print(f"  reference: {ref_cpu:.1f} s CPU, final |e_q| {np.abs(ref_result.e_q[-1]).max():.2e} rad")
        print(
            f"  {'setting':<14} {'substeps':>8} {'max |dq| [rad]':>15} {'metric gap':>11} {'rules':>6} {'CPU [s]':>8} {'RTF':>6}  (worst, failed)"
        )
        for integrator, substeps in settings:
            result, metrics, cpu = run(experiment, reference, integrator, substeps)
            used = result.meta["simulation"]
            dq = float(np.max(np.abs(result.q - ref_result.q))) if result.q.shape == ref_result.q.shape else math.inf
            gap, key, ok = metric_gap(metrics, ref_metrics, experiment.dt)
            name = f"{integrator}:{substeps}" + (f"→{used['integrator_used']}" if integrator == "auto" else "")
            print(
                f"  {name:<14} {used['substeps_used']:>8} {dq:>15.2e} {100 * gap:>9.3f} % {'met' if ok else 'NOT':>6}"
                f" {cpu:>8.2f} {experiment.duration / cpu:>6.1f}  ({key})",
                flush=True,
            )


if __name__ == "__main__":
    main()
