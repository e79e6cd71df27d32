"""The compiled closed loop (nsmc/sim/native/closed_loop.cpp) against the Python loop it replaces.

Equivalence: every law the compiled loop knows × planar2, UR5, Panda (their shipped circle
experiments: reference, start, the NSMC's gains; the other laws at their defaults on planar2,
where they were tuned, and at their matched-pole gains, ``nsmc.control.auto_gains.resolve``, on
UR5 and Panda; at planar2's matched poles Slotine–Li's loop is itself unstable, an ulp grows
tenfold every 30 ms) × nominal, a payload picked up mid-run, sensing noise,
12 s each, through both engines. Where every sign(·) and clamping decision of the law came
out the same in both, max |Δq| ≤ 1e-12 rad and max |Δτ| ≤ 1e-9 N m; where one differed (a
value at a zero crossing, an ulp either side), the runs must still agree to 1e-8 rad, and the
test says how many decisions differed. The last bits can differ at all because numpy's exp
and tanh are its own SIMD code and np.dot is BLAS's sum, not the C library's and a plain loop.

Also: the engine choice (auto, python, compiled and its refusals), meta["simulation"]["engine"],
every integrator, the scenario effects the equivalence runs do not cover (torque limits,
faults, disturbances, quantised and finite-difference sensing, extra friction), the law's
state left as the Python loop leaves it, divergence, and runs on threads.
"""

from __future__ import annotations

import dataclasses
import functools
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import nsmc
from nsmc.control.auto_gains import resolve
from nsmc.control.registry import controller_class
from nsmc.errors import BadParameter, SimulationDiverged
from nsmc.experiment.experiment import load_experiment
from nsmc.sim import compiled_loop, native_build
from nsmc.sim.nominal import nominal_robot
from nsmc.sim.plant import SimOptions
from nsmc.sim.scenario import PRESETS, Actuation, ActuatorFault, Disturbance, Friction, Payload, Scenario, Sensing
from nsmc.sim.simulator import simulate

ROBOTS = {"planar2": "paper_theorem1", "ur5": "ur5_circle", "panda": "panda_circle"}
SCENARIOS = {
    "nominal": Scenario(),
    "payload": Scenario(payload=Payload(1.0, t_on=2.0)),
    "noise": Scenario(sensing=Sensing(q_noise=1e-5, v_noise=1e-3, seed=7)),
}
#: (label, registry name, parameters beyond the matched-pole gains)
LAWS = [
    ("neuro_sliding_mode", "neuro_sliding_mode", None),  # the experiment's own gains
    ("computed_torque", "computed_torque", {}),
    ("computed_torque_integral", "computed_torque_integral", {}),
    ("pd_gravity", "pd_gravity", {}),
    ("sliding_mode", "sliding_mode", {}),
    ("sliding_mode_sign", "sliding_mode", {"phi": 0.0}),  # the sign law
    ("slotine_li", "slotine_li", {}),
]
Q_TOL, TAU_TOL, FLIPPED_Q_TOL = 1e-12, 1e-9, 1e-8


@pytest.fixture(scope="module", autouse=True)
def built():
    assert native_build.prepare() is not None, "the native build failed here (see the 'nsmc:' line on stderr)"


@functools.cache
def _case(robot_name: str):
    experiment = load_experiment(ROBOTS[robot_name])
    reference = experiment.reference()
    q0, v0 = experiment.initial_state(reference)
    return experiment, reference, q0, v0


def _law(robot_name: str, name: str, extra: dict | None):
    experiment, ref, q0, v0 = _case(robot_name)
    if extra is None:
        spec = experiment.controllers[0]
        return controller_class(spec.name)(**spec.params)
    if robot_name == "planar2":  # the laws' defaults were tuned there
        return controller_class(name)(**extra)
    params = resolve(name, experiment.robot, ref.q, ref.v, ref.a, q0, v0, experiment.dt, given=extra)
    return controller_class(name)(**params)


def _switch(law, t, q, v, ref, tau) -> np.ndarray:
    """The Python law's switching decision at this step, as the compiled loop records it."""
    if law.name == "neuro_sliding_mode":
        return law._pending[1].copy()
    if law.name == "sliding_mode" and law.params.phi == 0:
        return np.sign((v - ref.v) + law.gains["surface_rate"] * pin.difference(law.model, ref.q, q))
    if law.name == "computed_torque_integral":
        dq = pin.difference(law.model, ref.q, q)
        return ((np.abs(tau) >= law.tau_max) & (-dq * tau > 0)).astype(float)
    return np.zeros(v.size)


def _python_run(robot, law, ref, q0, v0, scenario, options):
    """The Python loop's Result and the law's decision per step."""
    seen: list[np.ndarray] = []
    compute = law.compute

    def recording(t, q, v, r):
        tau = compute(t, q, v, r)
        seen.append(_switch(law, t, q, v, r, tau))
        return tau

    law.compute = recording
    result = _simulate(robot, law, ref, q0, v0, scenario, dataclasses.replace(options, engine="python"))
    return result, np.array(seen)


def _compiled_run(robot, law, ref, q0, v0, scenario, options):
    with compiled_loop.recording_switches() as runs:
        result = _simulate(robot, law, ref, q0, v0, scenario, dataclasses.replace(options, engine="compiled"))
    return result, runs[0]


def _simulate(robot, law, ref, q0, v0, scenario, options):
    try:
        return simulate(robot, law, ref, q0, v0=v0, scenario=scenario, options=options)
    except SimulationDiverged as exc:  # both engines must diverge alike: compare what was simulated
        return exc.result


def _compare(a: nsmc.Result, b: nsmc.Result, flips: int, q_tol: float = Q_TOL, tau_tol: float = TAU_TOL) -> tuple[float, float]:
    assert a.t.size == b.t.size, f"one engine stopped at {a.t.size} rows, the other at {b.t.size}"
    dq, dtau = float(np.max(np.abs(a.q - b.q))), float(np.max(np.abs(a.tau - b.tau)))
    if flips:
        assert dq <= FLIPPED_Q_TOL, f"{flips} sign decisions differed and max |Δq| = {dq:.3g} rad > {FLIPPED_Q_TOL:g}"
    else:
        assert dq <= q_tol, f"max |Δq| = {dq:.3g} rad > {q_tol:g}"
        assert dtau <= tau_tol, f"max |Δτ| = {dtau:.3g} N m > {tau_tol:g}"
    for name in ("v", "tau_cmd", "e_q", "e_v", "p"):  # the rest of the Result, to the same order
        assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= (1e-6 if flips else 1e-9), name
    for name in ("t", "q_d", "v_d", "a_d", "p_d"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    return dq, dtau


@pytest.mark.parametrize("scenario", list(SCENARIOS))
@pytest.mark.parametrize("robot_name", list(ROBOTS))
@pytest.mark.parametrize("label, name, extra", LAWS, ids=[law[0] for law in LAWS])
def test_both_engines_agree_for_12_s(label, name, extra, robot_name, scenario, record_property):
    experiment, ref, q0, v0 = _case(robot_name)
    assert ref.t[-1] == pytest.approx(12.0)
    robot, scen = experiment.robot, SCENARIOS[scenario]
    a, seen_py = _python_run(robot, _law(robot_name, name, extra), ref, q0, v0, scen, experiment.sim)
    b, seen_c = _compiled_run(robot, _law(robot_name, name, extra), ref, q0, v0, scen, experiment.sim)
    assert a.meta["simulation"]["engine"] == "python" and b.meta["simulation"]["engine"] == "compiled"
    rows = min(len(seen_py), len(seen_c))
    flips = int(np.sum(seen_py[:rows] != seen_c[:rows]))
    dq, dtau = _compare(a, b, flips)
    record_property("sign_flips_differing", flips)
    print(f"{label} {robot_name} {scenario}: max |Δq| {dq:.2g} rad, max |Δτ| {dtau:.2g} N m, {flips} decisions differed")


# --- engine choice -----------------------------------------------------------------------------
def _short(robot_name: str = "planar2", duration: float = 0.5):
    experiment, ref, q0, v0 = _case(robot_name)
    k = int(round(duration / ref.dt)) + 1
    short = nsmc.Reference(ref.t[:k], ref.q[:k], ref.v[:k], ref.a[:k], ref.p[:k], ref.kind)
    return experiment, short, q0, v0


def test_auto_takes_the_compiled_loop_for_a_built_in_law_and_python_otherwise():
    experiment, ref, q0, v0 = _short()
    law = controller_class("neuro_sliding_mode")(**experiment.controllers[0].params)
    assert simulate(experiment.robot, law, ref, q0, v0=v0).meta["simulation"]["engine"] == "compiled"
    assert (
        simulate(experiment.robot, law, ref, q0, v0=v0, options=SimOptions(engine="python")).meta["simulation"]["engine"]
        == "python"
    )
    simplified = controller_class("slotine_li_simplified")()  # no compiled law: Python, as before
    assert simulate(experiment.robot, simplified, ref, q0, v0=v0).meta["simulation"]["engine"] == "python"


def test_the_observer_and_progress_are_called_as_the_python_loop_calls_them():
    experiment, ref, q0, v0 = _short("planar2", 1.2)
    spec = experiment.controllers[0]
    calls: dict[str, tuple[list, list]] = {}
    results = {}
    for engine in ("python", "compiled"):
        seen: list = []
        ticks: list = []
        law = controller_class(spec.name)(**spec.params)
        results[engine] = simulate(
            experiment.robot, law, ref, q0, v0=v0, options=SimOptions(engine=engine),
            observer=lambda k, t, q, seen=seen: seen.append((k, t, q.copy())), progress=lambda k, n, ticks=ticks: ticks.append((k, n)),
        )  # fmt: skip
        calls[engine] = (seen, ticks)
    assert results["compiled"].meta["simulation"]["engine"] == "compiled"
    (seen_py, ticks_py), (seen_c, ticks_c) = calls["python"], calls["compiled"]
    assert ticks_c == ticks_py == [(0, 1200), (500, 1200), (1000, 1200), (1200, 1200)]
    assert [k for k, _, _ in seen_c] == [k for k, _, _ in seen_py] == list(range(ref.t.size))
    for (_, t_py, q_py), (_, t_c, q_c) in zip(seen_py, seen_c):
        assert t_c == t_py and np.max(np.abs(q_c - q_py)) <= Q_TOL


def test_an_observer_s_exception_stops_the_compiled_run():
    experiment, ref, q0, v0 = _short("planar2", 0.5)

    def observer(k, t, q):
        if k == 100:
            raise KeyboardInterrupt

    law = controller_class("computed_torque")()
    with pytest.raises(KeyboardInterrupt):
        simulate(experiment.robot, law, ref, q0, v0=v0, options=SimOptions(engine="compiled"), observer=observer)


def test_engine_compiled_refuses_what_it_cannot_run_with_the_reason():
    experiment, ref, q0, v0 = _short()
    with pytest.raises(BadParameter, match="no law 'slotine_li_simplified'"):
        simulate(
            experiment.robot, controller_class("slotine_li_simplified")(), ref, q0, v0=v0, options=SimOptions(engine="compiled")
        )
    law = controller_class("computed_torque")()
    law.compute = law.compute  # replaced on the instance (a test's probe): the compiled loop would not call it
    with pytest.raises(BadParameter, match="compute replaced"):
        simulate(experiment.robot, law, ref, q0, v0=v0, options=SimOptions(engine="compiled"))
    with pytest.raises(BadParameter, match="unknown engine 'fast'"):
        SimOptions(engine="fast")


def test_without_a_build_auto_is_the_python_loop(monkeypatch):
    experiment, ref, q0, v0 = _short()
    monkeypatch.setattr(native_build, "plant_module", lambda: None)
    result = simulate(experiment.robot, controller_class("computed_torque")(), ref, q0, v0=v0)
    assert result.meta["simulation"]["engine"] == "python" and result.meta["simulation"]["plant"] == "Plant"


# --- what the 12 s runs do not cover -------------------------------------------------------------
def _both(robot, law_maker, ref, q0, v0, scenario, options, q_tol=Q_TOL, tau_tol=TAU_TOL):
    a, seen_py = _python_run(robot, law_maker(), ref, q0, v0, scenario, options)
    b, seen_c = _compiled_run(robot, law_maker(), ref, q0, v0, scenario, options)
    flips = int(np.sum(seen_py[: len(seen_c)] != seen_c[: len(seen_py)]))
    _compare(a, b, flips, q_tol, tau_tol)
    return a, b


EFFECTS = {
    "limits_faults_disturbances_quantised_fd": dict(
        payload=Payload(2.0, t_on=0.3),
        torque_limit=20.0,
        actuator_faults=(ActuatorFault(joint=1, t_on=0.6, duration=0.2, gain=0.3),),
        disturbances=(Disturbance(1.5, "sine", t_on=0.2, frequency=3.0), Disturbance(0.5, t_on=0.9, t_off=1.2)),
        sensing=Sensing(q_noise=1e-5, resolution=1e-5, velocity="finite_difference", seed=4),
    ),
    # Extra friction apart from the torque limit: the two together make this loop stick and slip
    # under saturation, where it is sensitive to the last bit of anything (measured: two Python
    # runs whose q0 differ by one ulp end 1.2e-8 rad apart; with the quantised finite-difference
    # sensing above as well, a few mrad), so no engine comparison can be tighter than that there.
    "friction_payload_noise": dict(
        payload=Payload(2.0, t_on=0.3), friction=Friction(viscous=0.5, coulomb=0.2), sensing=Sensing(v_noise=1e-3, seed=5)
    ),
    # the realistic plant's Stribeck term: static friction 1.5x the Coulomb's, falling above 0.05 rad/s
    "stribeck": dict(friction=Friction(scale=1.3, coulomb=0.2, stribeck=0.5, stribeck_velocity=0.05)),
}


#: (q, τ) tolerances where the law reads a differenced velocity: the engines' last-bit differences
#: (the NSMC's Xᵀ Ŵ sums in another order) reach the velocity × 1/T = 1000 and the loop carries
#: them (measured: 2e-11 rad on the UR5 over 3 s); an encoder count is 4.8e-5 rad
CHAIN_TOL = (1e-9, 1e-6)
REALISTIC = Scenario(
    sensing=Sensing(**PRESETS["realistic"]["sensing"]),
    actuation=Actuation(**PRESETS["realistic"]["actuation"]),
    friction=Friction(**PRESETS["realistic"]["friction"]),
)


@pytest.mark.parametrize("robot_name", ["planar2", "ur5"])
@pytest.mark.parametrize("label, name, extra", LAWS, ids=[law[0] for law in LAWS])
def test_both_engines_agree_under_the_realistic_chain(label, name, extra, robot_name):
    """The realistic preset (per-joint encoders, filtered velocity, one-period delay, torque noise,
    current loop, 1.3× friction) in both loops, every built-in law: the same run."""
    experiment, ref, q0, v0 = _short(robot_name, 3.0)
    options = SimOptions(integrator="rk4")
    a, b = _both(experiment.robot, lambda: _law(robot_name, name, extra), ref, q0, v0, REALISTIC, options, *CHAIN_TOL)
    assert a.meta["simulation"]["engine"] == "python" and b.meta["simulation"]["engine"] == "compiled"
    ideal = simulate(experiment.robot, _law(robot_name, name, extra), ref, q0, v0=v0, options=SimOptions(integrator="rk4"))
    assert np.abs(ideal.q - a.q).max() > 1e-6  # the chain acted


@pytest.mark.parametrize("sensing, actuation", [
    (Sensing(counts_per_revolution=2**17, linear_resolution=1e-6), Actuation()),
    (Sensing(velocity="filtered", velocity_cutoff=300.0, delay=1, seed=3, q_noise=1e-6), Actuation()),
    (Sensing(), Actuation(torque_noise=0.01, seed=2)),
    (Sensing(), Actuation(current_lag=2e-3)),
], ids=["encoders", "filter_delay_noise", "torque_noise", "current_loop"])  # fmt: skip
def test_both_engines_agree_on_each_effect_of_the_chain(sensing, actuation):
    experiment, ref, q0, v0 = _short("ur5", 1.5)
    spec = experiment.controllers[0]
    scenario = Scenario(sensing=sensing, actuation=actuation, disturbances=(Disturbance(0.5, "sine", frequency=2.0),))
    options = SimOptions(integrator="rk4", substeps=3)
    _both(experiment.robot, lambda: controller_class(spec.name)(**spec.params), ref, q0, v0, scenario, options, *CHAIN_TOL)


@pytest.mark.parametrize("effects", list(EFFECTS))
@pytest.mark.parametrize("integrator, substeps", [("rk4", 3), ("euler", 2), ("rosenbrock", 1)])
def test_every_integrator_and_effect(integrator, substeps, effects):
    experiment, ref, q0, v0 = _short("ur5", 1.5)
    scenario = Scenario(**EFFECTS[effects])
    options = SimOptions(integrator=integrator, substeps=substeps)
    spec = experiment.controllers[0]
    a, b = _both(experiment.robot, lambda: controller_class(spec.name)(**spec.params), ref, q0, v0, scenario, options)
    if scenario.torque_limit is not None:
        assert np.any(np.abs(a.tau_cmd) > 20.0), "the torque limit never acted: the saturation went untested"
    assert b.meta["simulation"]["integrator_used"] == integrator and b.meta["simulation"]["substeps_used"] == substeps


@pytest.mark.parametrize(
    "params",
    [
        {"inputs": "eq24", "bias": False},
        {"inputs": "state", "friction_inputs": True, "friction_velocity": 0.1},
        {"friction_inputs": True, "friction_gamma": [40.0, 0.0]},  # own rate on neuron 1, Γ_2 on neuron 2
        {"tbg_time": 1.5, "tbg_delta": 1e-3, "alpha_floor": 2.0, "kd": [15.0, 1.5], "alpha": 3.0},
        {"inertia_scaling": True, "kd": 30.0, "gamma": 10.0, "leakage": 0.5},
        {"anti_windup": True, "tau_max": [5.0, 1.0], "inputs": "reference"},
        {"velocity_filter": [30.0, 0.0]},  # the law's own low-pass on joint 1, joint 2 as measured
        {"a_cont_rate": [0.0, 1.0], "friction_inputs": True, "friction_gamma": [40.0, 0.0]},  # both rate matrices
    ],
    ids=[
        "eq24",
        "friction_inputs",
        "friction_gamma",
        "tbg",
        "inertia_scaling_leakage",
        "anti_windup",
        "velocity_filter",
        "a_cont_rate",
    ],
)
def test_every_nsmc_option(params):
    experiment, ref, q0, v0 = _short("planar2", 3.0)
    base = experiment.controllers[0].params
    a, b = _both(
        experiment.robot,
        lambda: controller_class("neuro_sliding_mode")(**{**base, **params}),
        ref,
        q0,
        v0,
        Scenario(),
        SimOptions(),
    )


def test_model_based_laws_with_a_wrong_model_and_continuous_joints():
    """A nominal model that is not the plant's (20 % heavier), and a robot whose continuous
    joints make ⊖ and ⊕ more than − and + (nq = 4 > nv = 2)."""
    robot = nsmc.load_robot("double_pendulum_continuous")  # light (H ≈ 0.01 kg m²): gains to match
    start = pin.integrate(robot.model, robot.neutral(), np.array([0.3, 1.2]))
    goal = pin.integrate(robot.model, start, np.array([0.5, -0.4]))
    ref = nsmc.quintic(robot, start, goal, 0.8, duration=1.0, dt=1e-3)
    q0 = pin.integrate(robot.model, ref.q[0], np.array([0.05, -0.05]))
    known = nominal_robot(robot, {"mass_scale": 1.2})
    for name, params in [
        ("computed_torque", {}),
        ("computed_torque_integral", {"tau_max": 0.05}),  # the clamping acts
        ("pd_gravity", {"kp": [1.0, 0.3], "kv": [0.1, 0.03]}),
        ("sliding_mode", {"model_term": True, "kd": [0.3, 0.1], "switching_gain": 0.01}),
        ("slotine_li", {"gamma": 5.0, "bound": 0.5, "kd": [0.3, 0.1]}),
        ("neuro_sliding_mode", {"kd": [0.3, 0.1], "gamma": 1.0, "inputs": "eq24"}),
    ]:
        results = {}
        for engine in ("python", "compiled"):
            options = SimOptions(engine=engine)
            results[engine] = simulate(robot, controller_class(name)(**params), ref, q0, options=options, controller_robot=known)
        a, b = results["python"], results["compiled"]
        assert a.q.shape[1] == 4 and b.meta["simulation"]["engine"] == "compiled", name
        assert np.abs(a.e_q).max() > 1e-3, name  # the run moved off the reference
        _compare(a, b, 0)


def test_the_law_is_left_in_the_state_the_python_loop_leaves_it():
    experiment, ref, q0, v0 = _short("planar2", 1.0)
    spec = experiment.controllers[0]
    laws = {}
    for engine in ("python", "compiled"):
        laws[engine] = law = controller_class(spec.name)(**spec.params)
        simulate(experiment.robot, law, ref, q0, v0=v0, options=SimOptions(engine=engine))
    assert np.abs(laws["compiled"].adaline.weights).max() > 0  # it learnt something
    np.testing.assert_allclose(laws["compiled"].adaline.weights, laws["python"].adaline.weights, rtol=0, atol=1e-12)
    np.testing.assert_allclose(laws["compiled"].sigma, laws["python"].sigma, rtol=0, atol=1e-12)


def test_divergence_is_the_same_error_with_the_same_partial_result():
    experiment, ref, q0, v0 = _short("planar2", 0.5)
    errors = {}
    for engine in ("python", "compiled"):
        law = controller_class("computed_torque")(kp=1e9, kv=1.0)
        with pytest.raises(SimulationDiverged) as caught:
            simulate(experiment.robot, law, ref, q0 + 0.1, options=SimOptions(saturate=False, engine=engine))
        errors[engine] = caught.value
    assert str(errors["python"]) == str(errors["compiled"])
    a, b = errors["python"].result, errors["compiled"].result
    assert a.partial and b.partial and a.t.size == b.t.size < ref.t.size
    np.testing.assert_array_equal(a.q, b.q)


def test_runs_on_threads_give_the_results_of_runs_one_by_one():
    """The loop runs without the GIL (the batch runner's threads rely on it); whatever the
    interleaving, each run's numbers are its own."""
    experiment, ref, q0, v0 = _short("ur5", 1.0)
    spec = experiment.controllers[0]

    def one(i: int) -> nsmc.Result:
        scenario = Scenario(sensing=Sensing(q_noise=1e-5, seed=i))
        return simulate(experiment.robot, controller_class(spec.name)(**spec.params), ref, q0, v0=v0, scenario=scenario)

    alone = [one(i) for i in range(4)]
    together: dict[int, nsmc.Result] = {}
    threads = [threading.Thread(target=lambda i=i: together.__setitem__(i, one(i))) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for i in range(4):
        np.testing.assert_array_equal(together[i].q, alone[i].q)
        np.testing.assert_array_equal(together[i].tau, alone[i].tau)


def test_ctrl_c_stops_a_long_compiled_run_within_milliseconds(tmp_path):
    """The loop looks at Python's signals every 1000 steps, so Ctrl-C does not wait for the
    run's end (here 1500 s with 4 RK4 substeps per period: 6e6 aba, more than 10 s of loop)."""
    code = (
        "import sys, time, numpy as np, nsmc\n"
        "from nsmc.sim.plant import SimOptions\n"
        "robot = nsmc.load_robot('planar2')\n"
        "ref = nsmc.multisine(robot, np.array([-0.5, 1.5]), 0.1, [0.2], duration=1500.0, dt=1e-3)\n"
        "law = nsmc.make_controller('computed_torque')\n"
        "print('start', flush=True)\n"
        "tic = time.perf_counter()\n"
        "try:\n"
        "    nsmc.simulate(robot, law, ref, ref.q[0], options=SimOptions(engine='compiled', substeps=4))\n"
        "except KeyboardInterrupt:\n"
        "    print(f'interrupted after {time.perf_counter() - tic:.2f} s', flush=True)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "start"
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert "interrupted after" in out, err
    assert float(out.split()[-2]) < 3.0  # signalled after 1 s


def test_an_experiment_file_chooses_the_engine(tmp_path):
    from nsmc.experiment.experiment import run_experiment

    text = (Path(__file__).resolve().parents[1] / "experiments" / "paper_theorem1.toml").read_text()
    text = text.replace("duration = 12.0", "duration = 0.2")
    engines = {}
    for engine in ("python", "compiled", "auto"):
        path = tmp_path / f"{engine}.toml"
        path.write_text(text.replace("[simulation]\n", f'[simulation]\nengine = "{engine}"\n', 1))
        (run,) = run_experiment(load_experiment(path))
        engines[engine] = run.result.meta["simulation"]["engine"]
    assert engines == {"python": "python", "compiled": "compiled", "auto": "compiled"}
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[simulation]\n", '[simulation]\nengine = "fast"\n', 1))
    with pytest.raises(nsmc.NsmcError, match=r"\[simulation\] unknown engine 'fast'"):
        load_experiment(bad)
