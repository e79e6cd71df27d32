"""The native (C++) plant step against the Python one it replaces: the same numbers, bit for bit.

``nsmc.sim.plant.NativePlant`` runs ``Plant.step`` in C++ (nsmc/sim/native/plant_step.cpp). These
tests hold it to exact equality, not a tolerance: the same RK4 and Euler stages, aba and
integrate, on named robots (revolute, continuous joints, URDF damping and friction with
substeps), on random chains, through a payload picked up mid-run and in whole closed loops.
They also check the build itself: it must succeed here (CI builds it from scratch), two
processes building at once give one build, and a machine that cannot build falls back to
the Python step with one line saying why.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from random_chains import joints, load_chain, random_state

import nsmc
from nsmc.control.registry import controller_class
from nsmc.experiment.experiment import load_experiment
from nsmc.sim import native_build
from nsmc.sim.joint_losses import FRICTION_SMOOTHING
from nsmc.sim.nominal import nominal_robot
from nsmc.sim.plant import NativePlant, Plant, SimOptions, auto_substeps, make_plant
from nsmc.sim.scenario import Payload, Scenario
from nsmc.sim.simulator import simulate

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def module():
    built = native_build.prepare()
    assert built is not None, "the native plant step did not build here (see the 'nsmc:' line on stderr)"
    return built


def _march(plant: Plant, q: np.ndarray, v: np.ndarray, integrator: str, steps: int, seed: int):
    """(q, v) after ``steps`` plant steps (h as simulate picks it for T = 1 ms) under a random
    torque held for 10 steps at a time."""
    rng = np.random.default_rng(seed)
    h = 1e-3 / auto_substeps(plant.robot, q, 1e-3, FRICTION_SMOOTHING, integrator)
    for k in range(steps):
        if k % 10 == 0:
            tau = rng.uniform(-2.0, 2.0, v.size)
        q, v = plant.step(q, v, tau, h, integrator)
    assert np.all(np.isfinite(v)), "the march diverged: equal NaNs would prove nothing"
    return q, v


@pytest.mark.parametrize("integrator", ["rk4", "euler", "rosenbrock"])
@pytest.mark.parametrize("name", ["planar2", "ur5", "double_pendulum_continuous"])
def test_native_step_equals_the_python_step_bit_for_bit(module, name, integrator):
    robot = nsmc.load_robot(name)
    python = Plant(robot, Scenario(), SimOptions(integrator=integrator))
    native = NativePlant(robot, Scenario(), SimOptions(integrator=integrator), module)
    q0, v0 = random_state(robot, seed=3, speed=1.0)
    q_py, v_py = _march(python, q0, v0, integrator, 300, seed=5)
    q_c, v_c = _march(native, q0, v0, integrator, 300, seed=5)
    assert np.linalg.norm(v_py - v0) > 1e-3  # the state moved: the comparison means something
    np.testing.assert_array_equal(q_c, q_py)
    np.testing.assert_array_equal(v_c, v_py)


@pytest.mark.parametrize("integrator", ["rk4", "euler", "rosenbrock"])
@pytest.mark.parametrize("name", ["xarm7", "z1", "rubbing_planar2"])
def test_native_step_is_within_1e_12_of_the_python_one_with_friction(module, name, integrator):
    """With dry friction the two steps differ in the last bits: numpy's tanh is its own SIMD
    code, C++'s the C library's (they differ by an ulp on about a quarter of arguments inside
    the band; outside it both are ±1 exactly). Held to 1e-12 rad (and rad/s) per step, from the
    Python step's states, at speeds inside the tanh band where the friction is stiff
    (measured with ROS2 at h = 1 ms: about 1e-17 rad, 5e-15 rad/s)."""
    robot = _rubbing_planar2() if name == "rubbing_planar2" else nsmc.load_robot(name)
    assert np.any(robot.friction)
    python, native = Plant(robot, Scenario(), SimOptions()), NativePlant(robot, Scenario(), SimOptions(), module)
    q, v = random_state(robot, seed=3, speed=0.01)
    h = 1e-3 / auto_substeps(robot, q, 1e-3, FRICTION_SMOOTHING, integrator) if integrator != "rosenbrock" else 1e-3
    _march_side_by_side(python, native, q, v, h, integrator, seed=7)


@pytest.mark.parametrize("integrator", ["rk4", "euler", "rosenbrock"])
def test_native_step_is_within_1e_12_of_the_python_one_with_a_stribeck_term(module, integrator):
    """The realistic plant's Stribeck term (F + S e^{−(q̇/v_st)²} at the tanh) in both steps, at
    speeds around v_st where it falls: the same step to the last bits, as with plain dry friction."""
    from nsmc.sim.scenario import Friction

    robot = _rubbing_planar2()
    scenario = Scenario(friction=Friction(stribeck=0.5, stribeck_velocity=0.05))
    python = Plant(robot, scenario, SimOptions())
    native = NativePlant(robot, scenario, SimOptions(), module)
    assert python.stribeck is not None and np.allclose(python.stribeck, 0.5 * robot.friction)
    q, v = random_state(robot, seed=4, speed=0.05)
    h = 1e-3 / auto_substeps(robot, q, 1e-3, FRICTION_SMOOTHING, integrator, 0.5) if integrator != "rosenbrock" else 1e-3
    q, v, tau = _march_side_by_side(python, native, q, v, h, integrator, seed=11)
    plain = Plant(robot, Scenario(), SimOptions())
    assert np.abs(plain.step(q, v, tau, h, integrator)[1] - python.step(q, v, tau, h, integrator)[1]).max() > 0  # it acts


def _march_side_by_side(python, native, q, v, h: float, integrator: str, seed: int):
    """300 steps of h from the Python step's states, τ redrawn every 10: each native step within
    1e-12 of the Python one. Returns the last state and torque."""
    rng = np.random.default_rng(seed)
    worst_q = worst_v = 0.0
    for k in range(300):
        if k % 10 == 0:
            tau = rng.uniform(-2.0, 2.0, v.size)
        q_py, v_py = python.step(q, v, tau, h, integrator)
        q_c, v_c = native.step(q, v, tau, h, integrator)
        worst_q, worst_v = max(worst_q, np.abs(q_c - q_py).max()), max(worst_v, np.abs(v_c - v_py).max())
        q, v = q_py, v_py
    assert np.all(np.isfinite(v)) and np.abs(v).max() > 1e-4
    assert worst_q <= 1e-12 and worst_v <= 1e-12, (worst_q, worst_v)
    return q, v, tau


def _rubbing_planar2() -> nsmc.Robot:
    """planar2 with damping and dry friction on both joints (a heavy arm: not stiff)."""
    model = nsmc.load_robot("planar2").model.copy()
    model.damping[:] = 0.5
    model.upperDryFrictionLimit[:] = 0.3
    model.lowerDryFrictionLimit[:] = -0.3
    return nsmc.load_robot("planar2").copy_with_model(model)


def test_the_named_robots_cover_losses_and_continuous_joints():
    """What the test above relies on: xarm7 has URDF damping and friction (the lossy branch),
    double_pendulum_continuous has nq > nv (integrate is not q + v there)."""
    xarm, pendulum = nsmc.load_robot("xarm7"), nsmc.load_robot("double_pendulum_continuous")
    assert np.any(xarm.damping) and np.any(xarm.friction)
    assert pendulum.nq > pendulum.n


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(joints(), st.integers(0, 2**31), st.sampled_from(["rk4", "euler", "rosenbrock"]))
def test_native_step_on_random_chains(module, chain, seed, integrator):
    robot = load_chain(chain)
    q0, v0 = random_state(robot, seed)
    q_py, v_py = _march(Plant(robot, Scenario(), SimOptions()), q0, v0, integrator, 50, seed)
    q_c, v_c = _march(NativePlant(robot, Scenario(), SimOptions(), module), q0, v0, integrator, 50, seed)
    np.testing.assert_array_equal(q_c, q_py)
    np.testing.assert_array_equal(v_c, v_py)


def test_substeps_in_one_call_equal_substeps_calls(module):
    robot = nsmc.load_robot("xarm7")
    native = NativePlant(robot, Scenario(), SimOptions(), module)
    q, v = random_state(robot, seed=1)
    tau = np.full(robot.n, 0.5)
    q1, v1 = q, v
    for _ in range(7):
        q1, v1 = native.step(q1, v1, tau, 1e-4, "rk4")
    q7, v7 = native.step(q, v, tau, 1e-4, "rk4", 7)
    np.testing.assert_array_equal(q7, q1)
    np.testing.assert_array_equal(v7, v1)


@pytest.mark.parametrize("integrator", ["rk4", "rosenbrock"])
def test_payload_switch_reaches_a_step_bound_before_it(module, integrator):
    """simulate binds plant.step once; the payload must still take effect mid-run."""
    robot = nsmc.load_robot("planar2")
    scenario = Scenario(payload=Payload(mass=2.0, t_on=0.05))
    python, native = Plant(robot, scenario, SimOptions()), NativePlant(robot, scenario, SimOptions(), module)
    unloaded = NativePlant(robot, Scenario(), SimOptions(), module)
    step_py, step_c, step_free = python.step, native.step, unloaded.step
    q, v = robot.neutral() + 0.3, np.zeros(robot.n)
    states = {"py": (q, v), "c": (q, v), "free": (q, v)}
    for k in range(100):
        t = k * 1e-3
        python.switch_payload(t)
        native.switch_payload(t)
        tau = np.array([10.0, 2.0])
        states = {
            "py": step_py(*states["py"], tau, 1e-3, integrator),
            "c": step_c(*states["c"], tau, 1e-3, integrator),
            "free": step_free(*states["free"], tau, 1e-3, integrator),
        }
    np.testing.assert_array_equal(states["c"][0], states["py"][0])
    np.testing.assert_array_equal(states["c"][1], states["py"][1])
    assert np.max(np.abs(states["c"][1] - states["free"][1])) > 1e-3  # the payload did change the motion


@pytest.mark.parametrize("experiment", ["paper_theorem1", "compare_planar2_payload_midrun", "compare_ur5_payload"])
def test_whole_closed_loops_are_identical(module, experiment):
    """The default plant of simulate's Python loop (native) against the Python plant, every
    controller (the compiled loop against the Python one: tests/test_compiled_loop.py)."""
    exp = load_experiment(ROOT / "experiments" / f"{experiment}.toml")
    exp.duration = 1.0
    ref = exp.reference()
    q0, v0 = exp.initial_state(ref)
    assert exp.scenario.friction is None  # simulate would add it to the robot before its own plant
    options = dataclasses.replace(exp.sim, engine="python")
    for spec in exp.controllers:
        runs = []
        for plant in (None, Plant(exp.robot, exp.scenario, exp.sim)):
            law = controller_class(spec.name)(**spec.params)
            known = nominal_robot(exp.robot, spec.nominal)
            runs.append(
                simulate(
                    exp.robot, law, ref, q0, v0=v0, scenario=exp.scenario, options=options, controller_robot=known, plant=plant
                )
            )
        np.testing.assert_array_equal(runs[0].q, runs[1].q, err_msg=spec.label)
        np.testing.assert_array_equal(runs[0].tau, runs[1].tau, err_msg=spec.label)
        assert [run.meta["simulation"]["plant"] for run in runs] == ["NativePlant", "Plant"]  # recorded in meta.json
    assert isinstance(make_plant(exp.robot, exp.scenario, exp.sim), NativePlant)


def _start_probe(cache: Path, **env: str) -> subprocess.Popen:
    """A fresh process asking for the native module (it prints True or False) with a given
    cache and environment."""
    code = "from nsmc.sim import native_build; print(native_build.prepare() is not None)"
    environment = {**os.environ, "NSMC_CACHE_DIR": str(cache), **env}
    return subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=environment
    )


def _probe(cache: Path, **env: str) -> subprocess.CompletedProcess:
    """``_start_probe``, waited for."""
    with _start_probe(cache, **env) as proc:
        try:
            stdout, stderr = proc.communicate(timeout=600)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


@pytest.mark.parametrize(
    ("env", "reason"),
    [
        ({"CXX": "no-such-compiler-here"}, "no C++ compiler 'no-such-compiler-here' on PATH"),
        ({"CXX": "false"}, "the compiler failed"),
        ({"NSMC_NATIVE": "0"}, None),
    ],
)
def test_without_a_build_the_python_step_is_used_and_the_reason_said_once(tmp_path, env, reason):
    done = _probe(tmp_path / "cache", **env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"
    lines = [line for line in done.stderr.splitlines() if line.startswith("nsmc:") and "compiling" not in line]
    if reason is None:  # turned off on purpose: nothing to say
        assert lines == []
    else:
        assert len(lines) == 1 and reason in lines[0] and "using the Python step" in lines[0], done.stderr
    assert "Traceback" not in done.stderr


def test_a_library_call_never_compiles_it_uses_the_python_step_and_says_so_once(tmp_path):
    code = (
        "import nsmc\nfrom nsmc.sim import native_build\nfrom nsmc.sim.reference import PAPER_CIRCLE\n"
        "robot = nsmc.load_robot('planar2')\n"
        "ref = nsmc.circle(robot, duration=0.05, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)\n"
        "for _ in range(2):\n"
        "    result = nsmc.simulate(robot, nsmc.make_controller('computed_torque'), ref, ref.q[0])\n"
        "print(result.meta['simulation']['plant'], native_build.built())"
    )
    environment = {**os.environ, "NSMC_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=environment, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["Plant", "None"]
    lines = [line for line in done.stderr.splitlines() if line.startswith("nsmc:")]
    assert len(lines) == 1 and "not built yet; using the Python step" in lines[0] and "`nsmc build`" in lines[0], done.stderr
    assert not list((tmp_path / "cache").glob("native-*/*.so"))


@pytest.mark.slow  # two compiles: scripts/test.sh runs it in its slow stage, outside pytest's budget
def test_nsmc_build_and_the_command_s_first_use(tmp_path):
    """`nsmc run` builds on first use and says so (checked where no compiler is found: it then
    runs on the Python step); two runs at once on a cache whose build is damaged rebuild it
    once and both use it; `nsmc build` then reports it, `--force` rebuilds. Two compiles in
    all: each costs a minute of the suite's budget."""
    environment = {**os.environ, "NSMC_CACHE_DIR": str(tmp_path / "cache")}

    def nsmc(*args: str, **env: str) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "nsmc", *args]
        return subprocess.run(command, capture_output=True, text=True, env={**environment, **env}, cwd=tmp_path, timeout=600)

    experiment = tmp_path / "short.toml"
    experiment.write_text((ROOT / "experiments" / "paper_theorem1.toml").read_text().replace("duration = 12.0", "duration = 0.1"))
    run_args = [str(experiment), "--no-plots", "--no-html", "--quiet", "--overwrite"]
    first = nsmc("run", *run_args, CXX="no-such-compiler-here")
    assert first.returncode == 0, first.stderr
    assert "nsmc: first run here: building the native plant step" in first.stderr
    assert "no C++ compiler 'no-such-compiler-here' on PATH" in first.stderr
    meta = tmp_path / "results" / "short" / "NSMC__Theorem_1_" / "meta.json"
    assert json.loads(meta.read_text())["simulation"]["plant"] == "Plant"

    built = native_build.build()  # this process's build: the key does not depend on the folder
    damaged = tmp_path / "cache" / built.parent.name / built.name
    damaged.parent.mkdir(parents=True, exist_ok=True)
    damaged.write_bytes(b"not a shared object")
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "nsmc", "run", *run_args, "--out", f"out{i}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=environment,
            cwd=tmp_path,
        )
        for i in range(2)
    ]
    outputs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    assert sum("compiling the native plant step" in err for _, err in outputs) == 1, outputs
    assert damaged.read_bytes()[:4] == b"\x7fELF"
    assert not list((tmp_path / "cache").glob("native-*/tmp*")), "the build's scratch folder was left behind"
    for i in range(2):
        meta = tmp_path / f"out{i}" / "NSMC__Theorem_1_" / "meta.json"
        assert json.loads(meta.read_text())["simulation"]["plant"] == "NativePlant"
    again = nsmc("build")
    assert again.returncode == 0 and again.stdout.startswith("native plant step: already built, "), again
    assert "compiling" not in again.stderr
    forced = nsmc("build", "--force")
    assert forced.returncode == 0 and forced.stdout.startswith("native plant step: rebuilt, "), forced
    assert "compiling the native plant step" in forced.stderr
    off = subprocess.run(
        [sys.executable, "-m", "nsmc", "build"],
        capture_output=True,
        text=True,
        env={**environment, "NSMC_NATIVE": "0"},
        timeout=60,
    )
    assert off.returncode == 0 and off.stdout.strip() == "native plant step: off (NSMC_NATIVE=0); the Python step is used"
