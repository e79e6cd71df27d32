"""Two checks of the stiff-loss plant (issue 14) that are measurements, not suite tests.

    python tools/stiff_plant_checks.py mujoco   # xArm7 and Z1, friction removed: ROS2 vs MuJoCo implicitfast
    python tools/stiff_plant_checks.py tiago    # Tiago's 7-DOF arm (other joints locked), 12 s
    python tools/stiff_plant_checks.py speed    # before/after on the xArm7 and Z1 circles, alternated 5 times

``mujoco``: each file's NSMC run, 12 s, with the URDF's dry friction removed from the robot
(MuJoCo has no tanh friction; the damping stays, as MuJoCo's dof_damping): nsmc's plant with
ROS2 at one step per 1 ms period, MuJoCo's ``implicitfast`` at 1 ms (its counterpart: implicit
in the joint damping) and RK4 at 4 × its automatic substeps as the reference. Printed: max |Δq|
of each against the reference and against each other, and the CPU time of each run.

``tiago``: example-robot-data's tiago_no_hand.urdf with the torso, head and wheels locked
(the 7 arm joints left: URDF damping 1 N m s/rad and 1 N m dry friction on each), computed torque
(kp 400, kv 40) on a 12 s multisine, integrator "auto" (ROS2 at one step); CPU and wall time.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

import nsmc
from nsmc.control.registry import controller_class
from nsmc.experiment.experiment import load_experiment
from nsmc.sim.nominal import nominal_robot
from nsmc.sim.peers.mujoco_plant import MujocoPlant
from nsmc.sim.plant import choose_integration
from nsmc.sim.simulator import simulate

REPO = Path(__file__).resolve().parents[1]
FILES = [REPO / "experiments" / "xarm7_circle.toml", REPO / "experiments" / "z1_circle.toml"]


def without_friction(robot: nsmc.Robot) -> nsmc.Robot:
    model = robot.model.copy()
    model.upperDryFrictionLimit[:] = 0.0
    model.lowerDryFrictionLimit[:] = 0.0
    return robot.copy_with_model(model)


def mujoco_check() -> None:
    for path in FILES:
        experiment = load_experiment(path)
        robot = without_friction(experiment.robot)
        reference = experiment.reference()
        q0, v0 = experiment.initial_state(reference)
        spec = experiment.controllers[0]
        _, rk4 = choose_integration(robot, q0, experiment.dt, dataclasses.replace(experiment.sim, integrator="rk4"))
        for law_name, params in ((spec.name, spec.params), ("computed_torque", {"kp": 400.0, "kv": 40.0})):
            _compare_with_mujoco(experiment, robot, reference, q0, v0, law_name, params, rk4)


def _compare_with_mujoco(experiment, robot, reference, q0, v0, law_name, params, rk4) -> None:
    """One law's 12 s run on the reference, nsmc's ROS2, MuJoCo's implicitfast and nsmc's RK4."""
    runs = {}
    for label, integrator, substeps, plant in (
        ("reference", "rk4", 4 * rk4, None),
        ("nsmc ROS2 x1", "rosenbrock", 1, None),
        ("MuJoCo implicitfast 1 ms", "rosenbrock", 1, MujocoPlant(robot)),  # its "rosenbrock" is implicitfast
        ("nsmc RK4 auto", "rk4", rk4, None),
    ):
        options = dataclasses.replace(experiment.sim, integrator=integrator, substeps=substeps)
        law = controller_class(law_name)(**params)
        tic = time.process_time()
        result = simulate(robot, law, reference, q0, v0, experiment.scenario, options, plant=plant)
        runs[label] = (result, time.process_time() - tic)
    ref = runs["reference"][0].q
    late = runs["reference"][0].t >= 1.0
    print(
        f"{experiment.name} without dry friction (damping kept), {law_name}, reference RK4 x {4 * rk4}"
        f" (its max |e_q| after 1 s: {np.abs(runs['reference'][0].e_q[late]).max():.2e} rad):"
    )
    for label, (result, cpu) in runs.items():
        print(f"  {label:<26} max |q - q_ref| {np.abs(result.q - ref).max():.2e} rad   CPU {cpu:6.2f} s")
    ours, theirs = runs["nsmc ROS2 x1"][0].q, runs["MuJoCo implicitfast 1 ms"][0].q
    print(f"  ROS2 x1 against MuJoCo implicitfast: max |dq| {np.abs(ours - theirs).max():.2e} rad")


def tiago_check() -> None:
    import pinocchio as pin

    from nsmc.robots.robot import Robot, _lock_joints, example_robot_data_share

    urdf = example_robot_data_share() / "example-robot-data" / "robots" / "tiago_description" / "robots" / "tiago_no_hand.urdf"
    lock = {name: 0.0 for name in ("torso_lift_joint", "head_1_joint", "head_2_joint", "wheel_left_joint", "wheel_right_joint")}
    # load_robot refuses this file (link 'base_antenna_left_link': inertia not positive definite,
    # eigenvalues down to -3.5e-8): that link is fixed to the base, so the arm's dynamics are
    # built here the way load_robot builds them, without its URDF check
    model = _lock_joints(pin.buildModelFromUrdf(str(urdf)), lock, urdf)
    robot = Robot("tiago_arm", urdf, model, "arm_tool_link", (), lock, ())
    print(f"Tiago arm: n = {robot.n}, damping {robot.damping}, friction {robot.friction}")
    q_c = robot.neutral() + np.array([0.2, 0.3, -0.5, 1.2, 0.0, 0.3, 0.0])
    reference = nsmc.multisine(robot, q_c, 0.2, [0.2, 0.5], duration=12.0, dt=1e-3, seed=1)
    for integrator in ("auto",):
        law = nsmc.make_controller("computed_torque", kp=400.0, kv=40.0)
        tic, tic_wall = time.process_time(), time.perf_counter()
        result = simulate(robot, law, reference, reference.q[0], None, options=nsmc.SimOptions(integrator=integrator))
        cpu, wall = time.process_time() - tic, time.perf_counter() - tic_wall
        sim = result.meta["simulation"]
        print(
            f"  {integrator} -> {sim['integrator_used']} x {sim['substeps_used']}: 12 s simulated in {cpu:.2f} s CPU ({wall:.2f} s wall),"
            f" max |e_q| after 1 s {np.abs(result.e_q[1000:]).max():.2e} rad"
        )
    _, rk4 = choose_integration(robot, reference.q[0], 1e-3, nsmc.SimOptions(integrator="rk4"))
    head = nsmc.Reference(
        reference.t[:501], reference.q[:501], reference.v[:501], reference.a[:501], reference.p[:501], reference.kind
    )
    tic = time.process_time()
    exact = simulate(
        robot,
        nsmc.make_controller("computed_torque", kp=400.0, kv=40.0),
        head,
        head.q[0],
        None,
        options=nsmc.SimOptions(integrator="rk4"),
    )
    cpu = time.process_time() - tic
    print(
        f"  RK4 x {rk4} (its automatic substeps) over the first 0.5 s: {cpu:.1f} s CPU ({12.0 / 0.5 * cpu:.0f} s for 12 s);"
        f" ROS2 x 1 within {np.abs(result.q[:501] - exact.q).max():.2e} rad of it"
    )


def speed_check(rounds: int = 5) -> None:
    """Before: RK4 at the substeps the plant chose before this issue (h·max_i J_i (H⁻¹)_ii ≤ 1, the
    rule Euler still uses; the RK4 step itself is unchanged, bit for bit). After: "auto". The
    two alternate, ``rounds`` times each, in this one process; CPU time of whole simulate() calls."""
    from nsmc.sim.plant import auto_substeps

    for path in FILES:
        experiment = load_experiment(path)
        reference = experiment.reference()
        q0, v0 = experiment.initial_state(reference)
        spec = experiment.controllers[0]
        robot = experiment.robot
        before = auto_substeps(robot, q0, experiment.dt, experiment.sim.friction_smoothing, "euler")
        settings = {f"before: RK4 x {before}": ("rk4", before), "after: auto": ("auto", 0)}
        cpu = {label: [] for label in settings}
        used = {}
        for _ in range(rounds):
            for label, (integrator, substeps) in settings.items():
                options = dataclasses.replace(experiment.sim, integrator=integrator, substeps=substeps)
                law = controller_class(spec.name)(**spec.params)
                tic = time.process_time()
                result = simulate(robot, law, reference, q0, v0, experiment.scenario, options, nominal_robot(robot, spec.nominal))
                cpu[label].append(time.process_time() - tic)
                used[label] = f"{result.meta['simulation']['integrator_used']} x {result.meta['simulation']['substeps_used']}"
        print(f"{experiment.name} ({experiment.duration:g} s simulated), {rounds} alternating runs each:")
        for label, values in cpu.items():
            values = sorted(values)
            median = values[len(values) // 2]
            print(
                f"  {label:<18} ({used[label]:<15}) CPU min {values[0]:7.2f} s, median {median:7.2f} s;"
                f" real-time factor {experiment.duration / median:6.1f} (median)"
            )


if __name__ == "__main__":
    {"mujoco": mujoco_check, "tiago": tiago_check, "speed": speed_check}[sys.argv[1]]()
