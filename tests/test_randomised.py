"""Randomised tests (hypothesis): random robots and random experiment files.

Random serial chains (tests/random_chains.py) check the dynamics the simulator relies on:
``aba`` against H⁻¹(τ − b), RK4's energy drift in free motion, the skew symmetry of Ḣ − 2C,
and the NSMC tracking with gains scaled from the chain. Random experiment documents built
from valid and invalid pieces must either run or fail with an NsmcError, never another
exception.

The draws are derandomized (hypothesis' fixed seed per test), so that CI sees the same chains
on every run; a counterexample found while exploring (``--hypothesis-seed=N`` with
``derandomize`` off) is kept as a test of its own (tests/data/unconverged_chain.json).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from laws import ZeroTorque
from random_chains import joints, load_chain, random_state

import nsmc
from nsmc.control.registry import controller_class, controller_names
from nsmc.errors import NsmcError
from nsmc.experiment.experiment import parse_experiment, run_experiment

QUICK = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def mass_matrix(robot: nsmc.Robot, q: np.ndarray) -> np.ndarray:
    H = pin.crba(robot.model, robot.model.createData(), q)
    return np.triu(H) + np.triu(H, 1).T  # crba fills the upper triangle


def energy(robot: nsmc.Robot, q: np.ndarray, v: np.ndarray) -> float:
    data = robot.model.createData()
    return pin.computeKineticEnergy(robot.model, data, q, v) + pin.computePotentialEnergy(robot.model, data, q)


# --- random chains -----------------------------------------------------------------------------
@QUICK
@given(joints(), st.integers(0, 2**31))
def test_aba_agrees_with_the_mass_matrix_and_bias(chain, seed):
    robot = load_chain(chain)
    q, v = random_state(robot, seed)
    tau = np.random.default_rng(seed + 1).uniform(-5, 5, robot.n)
    data = robot.model.createData()
    b = pin.nonLinearEffects(robot.model, data, q, v)
    expected = np.linalg.solve(mass_matrix(robot, q), tau - b)
    np.testing.assert_allclose(pin.aba(robot.model, data, q, v, tau), expected, rtol=1e-7, atol=1e-7 * np.abs(expected).max())


@QUICK
@given(joints(), st.integers(0, 2**31))
def test_hdot_minus_2c_is_skew_symmetric(chain, seed):
    robot = load_chain(chain)
    q, v = random_state(robot, seed)
    eps = 1e-6
    H_dot = (
        mass_matrix(robot, pin.integrate(robot.model, q, eps * v)) - mass_matrix(robot, pin.integrate(robot.model, q, -eps * v))
    ) / (2 * eps)
    C = pin.computeCoriolisMatrix(robot.model, robot.model.createData(), q, v)
    N = H_dot - 2 * C
    scale = max(np.abs(H_dot).max(), np.abs(C).max(), 1e-3)
    np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6 * scale)


@SLOW
@given(joints(max_joints=6), st.integers(0, 2**31))
def test_rk4_conserves_energy_in_free_motion(chain, seed):
    robot = load_chain(chain)  # no damping, no friction in these chains
    q0, v0 = random_state(robot, seed, speed=0.5)
    ref = nsmc.quintic(robot, q0, q0, move_time=0.5, duration=0.5, dt=1e-3)
    result = nsmc.simulate(robot, ZeroTorque(), ref, q0, v0=v0, options=nsmc.SimOptions(saturate=False, substeps=4))
    e = np.array([energy(robot, q, v) for q, v in zip(result.q, result.v)])
    scale = max(abs(e[0]), np.max(np.abs(e - e[0])), 1e-2)
    kinetic = max(pin.computeKineticEnergy(robot.model, robot.model.createData(), q, v) for q, v in zip(result.q, result.v))
    assert np.abs(e - e[0]).max() <= 1e-5 * max(scale, kinetic), f"energy drift {np.abs(e - e[0]).max():.3g} J"


@SLOW
@given(joints(max_joints=5), st.integers(0, 2**31))
def test_nsmc_with_scaled_gains_tracks_a_random_chain(chain, seed):
    robot = load_chain(chain)
    centre, _ = random_state(robot, seed)
    ref = nsmc.multisine(robot, centre, 0.1, [0.3, 0.5], duration=6.0, dt=1e-3, seed=seed % 1000)
    # Gains scaled from the chain: K_d = c·diag H(q0) with c chosen so that the fastest mode of
    # the velocity loop H Ṡ_r = −K_d S_r, the largest eigenvalue of H⁻¹K_d, is 200 s⁻¹
    # (ω T = 0.2), whatever the coupling; Γ scaled alike; α = 20 s⁻¹.
    H = mass_matrix(robot, ref.q[0])
    d = np.sqrt(np.diag(H))
    coupling = np.linalg.eigvalsh((d[:, None] * np.linalg.inv(H)) * d[None, :]).max()  # λmax(D½ H⁻¹ D½) >= 1
    law = nsmc.make_controller(
        "neuro_sliding_mode", kd=200.0 / coupling, alpha=20.0, ki=0.1, gamma=10.0 / coupling, inertia_scaling=True
    )
    q0 = pin.integrate(robot.model, ref.q[0], np.full(robot.n, 0.02))
    result = nsmc.simulate(robot, law, ref, q0)
    assert np.isfinite(result.tau_cmd).all() and np.isfinite(result.q).all()
    # The Adaline learns gravity and coupling over seconds: on 80 chains of up to 5 joints the
    # worst max |Δq| was 0.25 rad in the first second and 0.07 in [5, 6] s, falling (chains with
    # λmax up to 36). Required: no growth, a bound, and a lone joint converged.
    early = np.abs(result.e_q[result.t < 1.0]).max()
    late = np.abs(result.e_q[result.t >= 5.0]).max()
    assert late <= min(early, 0.1), f"max |Δq| over the last second {late:.3g}, first second {early:.3g}"
    if robot.n == 1:
        assert late <= 0.01


@pytest.mark.xfail(
    strict=True, reason="the scaled-gain recipe leaves this 5-joint chain at 0.128 rad after 5 s (0.131 in the first second)"
)
def test_a_chain_the_scaled_gain_recipe_does_not_bring_within_0_1_rad():
    """A counterexample of the property above, found by a random draw in a full-suite run
    (seed 111; the chain as hypothesis printed it, to 8 digits): kept so that the law or its
    gain recipe is judged on it; it passes (and this strict xfail fails) once it converges."""
    found = json.loads((Path(__file__).parent / "data" / "unconverged_chain.json").read_text())
    chain = [{k: np.array(v) if isinstance(v, list) else v for k, v in joint.items()} for joint in found["chain"]]
    test_nsmc_with_scaled_gains_tracks_a_random_chain.hypothesis.inner_test(chain, found["seed"])


# --- random experiment files ---------------------------------------------------------------
# Each piece is valid most of the time (so that many documents reach the simulator) and
# otherwise drawn from values that are wrong in kind, size, sign or name.
def usually(draw, good, bad):
    # bad one time in ten; a middle value, as hypothesis favours the ends of a range
    return draw(bad) if draw(st.integers(0, 9)) == 5 else draw(good)


def vectors(lo: float, hi: float, n: int = 2):
    good = st.one_of(st.floats(lo, hi), st.lists(st.floats(lo, hi), min_size=n, max_size=n))
    return good, st.one_of(st.lists(st.floats(-10, 10), min_size=0, max_size=4), st.just(float("nan")))


def maybe(draw, table: dict, key: str, good, bad=None) -> None:
    """Half the time, set ``key`` (to a bad value one time in ten when ``bad`` is given)."""
    if draw(st.booleans()):
        table[key] = draw(good) if bad is None else usually(draw, good, bad)


@st.composite
def experiment_docs(draw) -> dict:
    kind = usually(draw, st.sampled_from(["quintic", "multisine", "circle"]), st.just("spiral"))
    reference = {"kind": kind}
    if kind == "quintic":
        maybe(
            draw, reference, "start", st.lists(st.floats(-1, 1), min_size=2, max_size=2), st.lists(st.floats(-1, 1), max_size=3)
        )
        reference["goal"] = usually(draw, st.lists(st.floats(-1, 1), min_size=2, max_size=2), st.just([0.0]))
        if draw(st.integers(0, 9)) == 5:
            del reference["goal"]
        maybe(draw, reference, "move_time", st.floats(0.01, 1.0), st.floats(-1.0, 0.0))
    elif kind == "multisine":
        maybe(draw, reference, "amplitude", *vectors(0.0, 0.5))
        maybe(
            draw,
            reference,
            "frequencies",
            st.lists(st.floats(0.1, 3), min_size=1, max_size=3),
            st.lists(st.floats(-1, 0), max_size=2),
        )
        maybe(draw, reference, "seed", st.integers(0, 5))
    elif kind == "circle":
        if draw(st.booleans()):
            reference["preset"] = usually(draw, st.just("paper"), st.just("big"))
        else:
            reference["centre"] = usually(
                draw, st.lists(st.floats(-0.6, 0.6), min_size=3, max_size=3), st.lists(st.floats(-1, 1), max_size=4)
            )
            reference["radius"] = usually(draw, st.floats(0.01, 0.3), st.floats(-0.1, 0.0))
            reference["period"] = usually(draw, st.floats(0.5, 3.0), st.floats(-1.0, 0.0))
        maybe(draw, reference, "posture", st.just([-0.5, 1.5]))
    simulation = {
        "duration": usually(draw, st.floats(0.005, 0.15), st.floats(-0.05, 0.001)),
        "dt": usually(draw, st.sampled_from([1e-3, 2e-3]), st.sampled_from([0.0, -1e-3, 0.5])),
    }
    maybe(draw, simulation, "integrator", st.sampled_from(["rk4", "euler"]), st.just("midpoint"))
    maybe(draw, simulation, "substeps", st.integers(0, 3), st.just(-1))
    maybe(draw, simulation, "saturate", st.booleans())
    scenario: dict = {}
    maybe(
        draw,
        scenario,
        "payload",
        st.fixed_dictionaries({"mass": st.floats(0.1, 3), "t_on": st.floats(0, 0.1)}),
        st.just({"mass": -1.0}),
    )
    maybe(
        draw,
        scenario,
        "friction",
        st.fixed_dictionaries({"viscous": vectors(0, 1)[0], "coulomb": vectors(0, 1)[0]}),
        st.just({"viscous": -1.0}),
    )
    maybe(draw, scenario, "torque_limit", *vectors(0.5, 50))
    fault = st.fixed_dictionaries(
        {"joint": st.sampled_from(["joint1", "joint2", 0, 1]), "t_on": st.floats(0, 0.1), "duration": st.floats(0.001, 0.1)}
    )
    maybe(
        draw,
        scenario,
        "actuator_faults",
        st.lists(fault, max_size=2),
        st.just([{"joint": "joint9", "t_on": 0.0, "duration": 0.1}]),
    )
    disturbance = st.fixed_dictionaries({"magnitude": vectors(-5, 5)[0], "kind": st.sampled_from(["step", "sine"])})
    maybe(draw, scenario, "disturbances", st.lists(disturbance, max_size=2), st.just([{"magnitude": 1.0, "kind": "ramp"}]))
    sensing = st.fixed_dictionaries(
        {
            "q_noise": st.floats(0, 1e-3),
            "resolution": st.floats(0, 1e-3),
            "velocity": st.sampled_from(["measured", "finite_difference"]),
        }
    )
    maybe(draw, scenario, "sensing", sensing, st.just({"velocity": "oracle"}))
    controllers = []
    for _ in range(usually(draw, st.integers(1, 2), st.just(0))):
        name = usually(draw, st.sampled_from(controller_names()), st.just("bogus"))
        entry = {"name": name}
        if name != "bogus":
            for field in dataclasses.fields(controller_class(name).Params):
                if draw(st.booleans()):
                    continue  # keep the default
                default = field.default
                if "gain" in field.metadata:
                    entry[field.name] = usually(draw, *vectors(0.01, 100))
                elif isinstance(default, bool):
                    entry[field.name] = draw(st.booleans())
                elif isinstance(default, float):
                    entry[field.name] = usually(draw, st.floats(0.0, 1.0), st.floats(-1, 0))
                elif isinstance(default, str):
                    entry[field.name] = usually(draw, st.just(default), st.just("nonsense"))
            nominal = st.sampled_from(["urdf", {"mass_scale": 1.2}, {"random_error": 0.3, "seed": 1}, {"payload": {"mass": 1.0}}])
            maybe(draw, entry, "nominal", nominal, st.sampled_from(["perfect", {"bogus": 1}]))
        controllers.append(entry)
    doc = {
        "robot": {"name": usually(draw, st.sampled_from(["planar2", "planar2_vertical"]), st.just("planar3"))},
        "reference": reference,
        "simulation": simulation,
        "controllers": controllers,
    }
    if scenario:
        doc["scenario"] = scenario
    maybe(draw, doc, "initial", st.fixed_dictionaries({"offset": vectors(-0.3, 0.3)[0]}), st.just({"offset": [0.1, 0.2, 0.3]}))
    maybe(draw, doc, "metrics", st.fixed_dictionaries({"t_start": st.floats(0, 0.2)}), st.just({"t_start": -1.0}))
    return doc


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(experiment_docs())
def test_a_random_experiment_runs_or_fails_with_an_nsmc_error(doc):
    try:
        experiment = parse_experiment(doc, Path("random.toml"))
        runs = run_experiment(experiment)
    except NsmcError:
        return
    for run in runs:
        assert run.metrics is not None and run.result.t.size >= 1
