"""The batch entry point: outcomes equal to single simulate calls, whatever the thread count;
never more threads than cores; diverged and refused runs are outcomes; arrays on request."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest

from nsmc.control.registry import controller_class
from nsmc.errors import BadParameter, SimulationDiverged
from nsmc.experiment.experiment import parse_experiment, run_experiment
from nsmc.results.metrics import MetricOptions, compute_metrics
from nsmc.results.status import run_status
from nsmc.robots.robot import load_robot
from nsmc.sim.reference import quintic
from nsmc.sim.scenario import Payload, Scenario, Sensing
from nsmc.sim.simulator import SimOptions, simulate
from nsmc.studies import batch
from nsmc.studies.batch import RobotLoader, RunSpec, cores, experiment_specs, run_batch, with_engine

WINDOW = MetricOptions(t_start=0.2)
NSMC = {"kd": [30.0, 1.8], "alpha": 5.0, "ki": 0.01, "gamma": 10.0, "inputs": "eq24", "bias": False}
CT = {"kp": 400.0, "kv": 40.0}


@pytest.fixture(scope="module")
def planar2():
    return load_robot("planar2")


@pytest.fixture(scope="module")
def reference(planar2):
    return quintic(planar2, [-0.5, 1.5], [0.0, 1.0], 0.3, 0.5, 1e-3)


def specs(planar2, reference) -> list[RunSpec]:
    """Laws x scenarios (nominal, a payload, sensing noise with a seed) x two starts."""
    out = []
    scenarios = {
        "nominal": Scenario(),
        "payload": Scenario(payload=Payload(mass=1.5)),
        "noise": Scenario(sensing=Sensing(q_noise=1e-4, v_noise=1e-3, seed=4)),
    }
    for offset in (0.02, 0.06):
        q0 = reference.q[0] + offset
        for name, scenario in scenarios.items():
            for law, params in (("neuro_sliding_mode", NSMC), ("computed_torque", CT)):
                label = f"{law} {name} {offset}"
                out.append(RunSpec(planar2, law, params, reference, q0, scenario=scenario, metric_options=WINDOW, label=label))
    return out


def without_timing(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in batch.TIMING_METRICS}


def test_outcomes_equal_single_simulate_calls(planar2, reference):
    items = specs(planar2, reference)
    outcomes = run_batch(items, threads=2, keep_arrays=True)
    assert [o.label for o in outcomes] == [s.label for s in items]
    for spec, outcome in zip(items, outcomes):
        alone = simulate(
            planar2, controller_class(spec.law)(**spec.params), reference, spec.q0, scenario=spec.scenario
        )  # the plain call, on the robot's own Data
        metrics = compute_metrics(alone, WINDOW)
        assert outcome.result is not None
        np.testing.assert_array_equal(outcome.result.q, alone.q)  # bit for bit
        np.testing.assert_array_equal(outcome.result.tau, alone.tau)
        np.testing.assert_array_equal(outcome.result.p, alone.p)
        assert without_timing(outcome.metrics) == without_timing(metrics)
        assert outcome.status == run_status(metrics) and outcome.error == ""
        assert outcome.engine == alone.meta["simulation"].get("engine", "python")
        assert 0 < outcome.cpu_s and 0 < outcome.wall_s


def test_the_same_outcomes_whatever_the_thread_count(planar2, reference):
    items = specs(planar2, reference)
    runs = {threads: run_batch(items, threads=threads) for threads in (1, 2, 5)}
    first = [without_timing(o.metrics) for o in runs[1]]
    assert len({o.metrics["rms_joint_error"][0] for o in runs[1]}) == len(items)  # the runs do differ
    for outcomes in runs.values():
        assert [without_timing(o.metrics) for o in outcomes] == first
        assert [o.status for o in outcomes] == [o.status for o in runs[1]]


def test_never_more_threads_than_cores(planar2, reference):
    running, seen, lock = [0], [0], threading.Lock()
    names = set()
    spec = specs(planar2, reference)[0]
    short = dataclasses.replace(spec, reference=quintic(planar2, [-0.5, 1.5], [0.0, 1.0], 0.01, 0.01, 1e-3))

    def make() -> RunSpec:  # counts the runs being prepared at once; sleeping lets the others in
        with lock:
            running[0] += 1
            seen[0] = max(seen[0], running[0])
            names.add(threading.current_thread().name)
        time.sleep(0.05)
        with lock:
            running[0] -= 1
        return short

    outcomes = run_batch([make] * 12, threads=64)
    assert all(o.status != "error" and o.metrics for o in outcomes)
    assert seen[0] == min(cores(), 12) and len(names) <= cores()
    # two batches at once share the cores: in all never more threads than cores
    seen[0] = 0
    other = threading.Thread(target=run_batch, args=([make] * 6,), kwargs={"threads": 64})
    other.start()
    run_batch([make] * 6, threads=64)
    other.join()
    assert seen[0] <= cores()
    with pytest.raises(BadParameter, match="at least one thread"):
        run_batch([spec], threads=0)


def test_diverged_and_refused_runs_are_outcomes(planar2, reference):
    spec = specs(planar2, reference)[1]  # computed torque, nominal
    unstable = dataclasses.replace(spec, params={"kp": 400.0, "kv": 5000.0}, options=SimOptions(saturate=False))
    negative = dataclasses.replace(spec, params={"kp": -1.0, "kv": 40.0}, label="bad gain")
    unknown = dataclasses.replace(spec, law="computed_torqe", label="typo")

    def broken() -> RunSpec:
        raise BadParameter("file.toml: [reference] key 'goal' needs 2 values")

    good, diverged, refused, typo, unmade = run_batch([spec, unstable, negative, unknown, broken], threads=2, keep_arrays=True)
    with pytest.raises(SimulationDiverged) as alone:
        simulate(
            planar2,
            controller_class("computed_torque")(kp=400.0, kv=5000.0),
            reference,
            spec.q0,
            options=SimOptions(saturate=False),
        )
    assert good.status == "ok"
    assert diverged.status == "diverged" and diverged.error == str(alone.value) and "diverged at t =" in diverged.error
    assert diverged.metrics["partial"] and diverged.result is not None and diverged.result.t.size < reference.t.size
    assert diverged.engine
    assert refused.status == "error" and refused.metrics is None and refused.result is None
    assert "kp" in refused.error and "\n" not in refused.error and refused.label == "bad gain"
    assert typo.status == "error" and "computed_torqe" in typo.error and "did you mean computed_torque" in typo.error
    assert unmade.status == "error" and unmade.error == "file.toml: [reference] key 'goal' needs 2 values"


def test_arrays_only_on_request(planar2, reference):
    items = specs(planar2, reference)[:3]
    assert all(o.result is None and o.metrics for o in run_batch(items))
    kept = run_batch(items, keep_arrays=True)
    assert all(o.result is not None and o.result.q.shape == (reference.t.size, 2) for o in kept)


def test_engine_option(planar2, reference):
    options = SimOptions()
    assert with_engine(options, None) is options
    if "engine" in {f.name for f in dataclasses.fields(SimOptions)}:  # the compiled loop is there
        assert dataclasses.asdict(with_engine(options, "python"))["engine"] == "python"
    else:
        assert with_engine(options, "python") is options and with_engine(options, "auto") is options
        with pytest.raises(BadParameter, match="only the Python closed loop"):
            with_engine(options, "compiled")
    (outcome,) = run_batch(specs(planar2, reference)[:1], engine="python")
    assert outcome.engine == "python" and outcome.status == "ok"


def test_robots_are_loaded_once_and_each_run_has_its_own_data():
    load = RobotLoader()
    a, b = load("planar2"), load("planar2")
    other = load("planar2", ee_frame="link1")
    assert a.model is b.model and a.data is not b.data  # one model, a Data per caller
    assert other.model is not a.model and other.ee_frame == "link1"


BASE = """
name = "base"
[robot]
name = "planar2"
[reference]
kind = "quintic"
start = [-0.5, 1.5]
goal = [0.0, 1.0]
move_time = 0.3
[simulation]
duration = 0.5
[initial]
offset = 0.05
[scenario.payload]
mass = 1.0
[metrics]
t_start = 0.2
[[controllers]]
name = "neuro_sliding_mode"
label = "NSMC"
kd = [30.0, 1.8]
alpha = 5.0
inputs = "eq24"
bias = false
[[controllers]]
name = "computed_torque"
label = "CT nominal"
nominal = { random_error = 0.3, seed = 5 }
[[controllers]]
name = "slotine_li"
label = "Slotine-Li"
"""


def test_experiment_specs_run_as_run_experiment_does(tmp_path):
    import tomllib

    experiment = parse_experiment(tomllib.loads(BASE), tmp_path / "base.toml", load=RobotLoader())
    runs = run_experiment(experiment)
    outcomes = run_batch(experiment_specs(experiment), threads=2, keep_arrays=True)
    assert [o.label for o in outcomes] == [r.label for r in runs] == ["NSMC", "CT nominal", "Slotine-Li"]
    for run, outcome in zip(runs, outcomes):
        np.testing.assert_array_equal(outcome.result.q, run.result.q)
        assert without_timing(outcome.metrics) == without_timing(run.metrics)
        for key in ("label", "experiment", "nominal", "gains_from_model"):
            assert outcome.result.meta.get(key) == run.result.meta.get(key)
    assert outcomes[2].result.meta["gains_from_model"]  # Slotine-Li gave no gain: from the model


def test_a_lossy_plant_is_freed_without_the_cyclic_collector_and_a_batch_collects_as_it_goes(planar2, reference):
    """The batch pauses the cyclic collector around its runs (simulate toggles it per run, and
    overlapping runs would restore it under each other); nothing nsmc makes per run may then
    depend on it: a Plant with joint losses once bound its own method, a cycle that kept 35 of
    40 xArm7 plants alive to the end of a batch. The batch still collects every COLLECT_EVERY runs."""
    import gc
    import weakref

    from nsmc.sim.plant import make_plant
    from nsmc.sim.scenario import Friction

    lossy_scenario = Scenario(friction=Friction(viscous=0.5))
    enabled = gc.isenabled()
    gc.disable()
    try:
        for options in (SimOptions(), SimOptions(integrator="rosenbrock")):
            plant = make_plant(lossy_scenario.friction.add_to(planar2), Scenario(), options)
            assert not plant.lossless
            alive = weakref.ref(plant)
            del plant
            assert alive() is None  # freed by reference counting alone: no cycle
    finally:
        if enabled:
            gc.enable()

    spec = specs(planar2, reference)[1]
    short = quintic(planar2, [-0.5, 1.5], [0.0, 1.0], 0.05, 0.05, 1e-3)
    lossy = dataclasses.replace(spec, reference=short, q0=short.q[0], scenario=lossy_scenario)
    found: list[int] = []

    def record(phase: str, info: dict) -> None:
        if phase == "stop" and info["generation"] == 2:
            found.append(info["collected"])

    runs = 6 * batch.COLLECT_EVERY
    gc.callbacks.append(record)
    try:
        outcomes = run_batch([lossy] * runs, threads=2)
    finally:
        gc.callbacks.remove(record)
    assert all(o.status != "error" for o in outcomes)
    assert len(found) >= runs // batch.COLLECT_EVERY - 1, found
