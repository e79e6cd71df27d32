"""The sensing and actuation chain of a real arm (scenario keys and the `realistic` preset):
each effect acts as stated, and every law reads the same function of the true state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import nsmc
from nsmc.control import auto_gains
from nsmc.control.registry import controller_class
from nsmc.errors import BadParameter
from nsmc.experiment.experiment import parse_experiment
from nsmc.sim.plant import SimOptions
from nsmc.sim.scenario import PRESETS, Actuation, CurrentLoop, Scenario, Sensing, Sensor, with_preset
from nsmc.sim.simulator import simulate

PRISMATIC = Path(__file__).parent / "data" / "chain_continuous_prismatic.urdf"


def _states(robot, count: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = pin.integrate(robot.model, robot.neutral(), rng.uniform(-1.0, 1.0, robot.n))
        yield q, rng.uniform(-1.0, 1.0, robot.n)


def test_the_quantised_position_is_within_half_a_count_of_the_true_one():
    """17-bit encoders on revolute (and continuous) joints, 1 µm on the prismatic one."""
    robot = nsmc.load_robot(str(PRISMATIC))
    sensing = Sensing(counts_per_revolution=2**17, linear_resolution=1e-6)
    step = sensing.steps(robot)
    kinds = [j.shortname() for j in robot.model.joints[1:]]
    linear = [k.removeprefix("JointModel").startswith("P") for k in kinds]
    assert any(linear) and not all(linear)  # the file has a prismatic joint and revolute ones
    for joint, is_linear in zip(robot.model.joints[1:], linear):
        expected = 1e-6 if is_linear else 2 * np.pi / 2**17
        assert step[joint.idx_v] == pytest.approx(expected)
    sensor = Sensor(robot, sensing, 1e-3)
    origin = robot.neutral()
    worst = 0.0
    for q, v in _states(robot, 200):
        q_meas, _ = sensor.measure(q, v)
        error = pin.difference(robot.model, origin, q_meas) - pin.difference(robot.model, origin, q)
        assert np.all(np.abs(error) <= step / 2 * (1 + 1e-9))
        worst = max(worst, float(np.max(np.abs(error) / step)))
    assert worst > 0.4  # the quantisation acted (a uniform error reaches near half a count)


def test_the_delay_shifts_the_measured_signal_by_one_sample():
    robot = nsmc.load_robot("ur5")
    states = list(_states(robot, 20))
    at_once = Sensor(robot, Sensing(velocity="filtered"), 1e-3)
    late = Sensor(robot, Sensing(velocity="filtered", delay=1), 1e-3)
    now = [at_once.measure(q, v) for q, v in states]
    delayed = [late.measure(q, v) for q, v in states]
    np.testing.assert_array_equal(delayed[0][0], now[0][0])  # nothing older to read at the first sample
    for k in range(1, len(states)):
        np.testing.assert_array_equal(delayed[k][0], now[k - 1][0])
        np.testing.assert_array_equal(delayed[k][1], now[k - 1][1])
    assert not np.array_equal(now[1][0], now[0][0])


def test_the_filtered_velocity_is_the_backward_difference_through_a_first_order_low_pass():
    """A ramp q = c t: the difference is c from the second sample on; the filter reaches it
    with the time constant 1/(2π f_c)."""
    robot = nsmc.load_robot("planar2")
    dt, cutoff, c = 1e-4, 200.0, np.array([0.3, -0.2])
    sensor = Sensor(robot, Sensing(velocity="filtered", velocity_cutoff=cutoff), dt)
    tau_f = 1 / (2 * np.pi * cutoff)
    k_tau = int(round(tau_f / dt))
    out = [sensor.measure(c * k * dt, np.zeros(2))[1] for k in range(k_tau + 2)]
    np.testing.assert_allclose(out[0], 0.0)
    # the difference steps from 0 to c at k = 1; k_tau updates later (t ≈ τ_f) the filter holds
    # 1 − e^{−k_tau dt / τ_f} of it, and c exactly in the limit
    share = 1 - np.exp(-2 * np.pi * cutoff * dt * k_tau)
    np.testing.assert_allclose(out[k_tau], c * share, rtol=1e-9)
    assert share == pytest.approx(1 - np.exp(-1), abs=0.02)


def test_the_current_loops_step_response_has_its_time_constant():
    tau_c, h = 1e-3, 1e-5
    loop = CurrentLoop(tau_c, h, 1)
    command = np.array([2.0])
    mean = [float(loop.advance(command)[0]) for _ in range(int(round(tau_c / h)))]
    assert loop.state[0] == pytest.approx(2.0 * (1 - np.exp(-1)), rel=1e-9)  # 63.2 % at t = τ_c
    # each substep applies the exact mean of the exponential over it
    t0 = np.arange(len(mean)) * h
    exact = 2.0 * (1 - tau_c / h * (np.exp(-t0 / tau_c) - np.exp(-(t0 + h) / tau_c)))
    np.testing.assert_allclose(mean, exact, rtol=1e-9)


def test_the_current_loop_and_the_torque_noise_act_on_the_plant():
    experiment = nsmc.load_experiment("paper_theorem1")
    ref = experiment.reference()
    k = 301
    short = nsmc.Reference(ref.t[:k], ref.q[:k], ref.v[:k], ref.a[:k], ref.p[:k], ref.kind)
    q0, v0 = experiment.initial_state(short)
    spec = experiment.controllers[0]
    actuations = {"ideal": Actuation(), "lag": Actuation(current_lag=1e-3), "noise": Actuation(torque_noise=0.005)}
    for engine in ("python", "compiled"):
        runs = {}
        for name, actuation in actuations.items():
            law = controller_class(spec.name)(**spec.params)
            scenario, options = Scenario(actuation=actuation), SimOptions(engine=engine)
            runs[name] = simulate(experiment.robot, law, short, q0, v0=v0, scenario=scenario, options=options)
        for name in ("lag", "noise"):
            assert runs[name].meta["simulation"]["engine"] == engine
            assert np.abs(runs[name].q - runs["ideal"].q).max() > 1e-6, (engine, name)


def test_every_law_reads_the_same_function_of_the_true_state_and_metrics_use_the_true_state():
    """Under the realistic preset each law's measurements are what a fresh sensor makes of the
    run's logged true states, whatever the law; the logged errors are the true state's."""
    experiment = nsmc.load_experiment("paper_theorem1")
    ref = experiment.reference()
    k = 201
    short = nsmc.Reference(ref.t[:k], ref.q[:k], ref.v[:k], ref.a[:k], ref.p[:k], ref.kind)
    q0, v0 = experiment.initial_state(short)
    scenario = parse_experiment({**_doc(experiment), "scenario": {"preset": "realistic"}}, Path("x.toml")).scenario
    for name in ("neuro_sliding_mode", "computed_torque"):
        seen = []
        law = controller_class(name)()
        compute = law.compute

        def recording(t, q, v, ref_k, compute=compute, seen=seen):
            seen.append((q.copy(), v.copy()))
            return compute(t, q, v, ref_k)

        law.compute = recording  # a compute on the instance: the Python loop, whose calls are seen
        result = simulate(experiment.robot, law, short, q0, v0=v0, scenario=scenario, options=SimOptions(engine="python"))
        robot = scenario.friction.add_to(experiment.robot)
        sensor = Sensor(robot, scenario.sensing, short.dt)
        for k, (q_seen, v_seen) in enumerate(seen):
            q_meas, v_meas = sensor.measure(result.q[k], result.v[k])
            np.testing.assert_array_equal(q_seen, q_meas)
            np.testing.assert_array_equal(v_seen, v_meas)
        assert not np.array_equal(seen[5][0], result.q[5])  # the law did not read the true state
        np.testing.assert_allclose(result.e_q, np.array([pin.difference(robot.model, a, b) for a, b in zip(short.q, result.q)]))


def _doc(experiment) -> dict:
    return {
        "name": "chain",
        "robot": {"name": "planar2"},
        "reference": {"kind": "circle", "preset": "paper", "posture": [-0.5, 1.5]},
        "simulation": {"duration": 0.2, "dt": 1e-3},
        "controllers": [{"name": "computed_torque", "kp": 400.0, "kv": 40.0}],
    }


def test_a_files_keys_override_the_presets_and_an_unknown_preset_is_refused():
    merged = with_preset({"preset": "realistic", "sensing": {"delay": 2}, "actuation": {"current_lag": 0.0}})
    assert merged["sensing"]["delay"] == 2 and merged["sensing"]["velocity"] == "filtered"
    assert merged["actuation"] == {**PRESETS["realistic"]["actuation"], "current_lag": 0.0}
    assert merged["friction"] == PRESETS["realistic"]["friction"] and merged["friction"]["scale"] == 1.3
    with pytest.raises(BadParameter, match="unknown scenario preset 'realistc'.*realistic"):
        with_preset({"preset": "realistc"})


def test_the_gain_rule_is_told_the_chains_lag():
    """The preset's lag (1 ms delay, 200 Hz filter, 1 ms current loop) lowers the velocity loop's
    rate so that ρ (T/2 + lag) ≤ π/4; without a lag the rule is unchanged."""
    dt = 1e-3
    lag = Scenario(
        sensing=Sensing(velocity="filtered", velocity_cutoff=200.0, delay=1), actuation=Actuation(current_lag=1e-3)
    ).loop_lag(dt)
    assert lag == pytest.approx(1e-3 + 1 / (2 * np.pi * 200) + 1e-3)
    assert auto_gains.loop_rate(dt, 0.0) == auto_gains.RHO_T
    rho_t = auto_gains.loop_rate(dt, lag)
    assert rho_t / dt * (dt / 2 + lag) == pytest.approx(auto_gains.LAG_PHASE_MAX)
    robot = nsmc.load_robot("ur5")
    ref = nsmc.quintic(robot, robot.neutral(), robot.neutral() + 0.2, 1.0, duration=1.0, dt=dt)
    args = ("neuro_sliding_mode", robot, ref.q, ref.v, ref.a, ref.q[0], np.zeros(robot.n), dt)
    plain, told = auto_gains.resolve(*args), auto_gains.resolve(*args, lag=lag)
    np.testing.assert_allclose(np.asarray(told["kd"]) / np.asarray(plain["kd"]), rho_t / auto_gains.RHO_T)


def test_nsmc_gains_prints_the_lag_it_was_told_and_sizes_the_blocks_for_it(tmp_path):
    import subprocess
    import sys

    text = (Path(nsmc.__file__).parents[1] / "experiments" / "paper_theorem1.toml").read_text()
    plain = tmp_path / "plain.toml"
    plain.write_text(text)
    real = tmp_path / "real.toml"
    assert "[scenario" not in text
    real.write_text(text + '\n[scenario]\npreset = "realistic"\n')
    out = {}
    for name, path in (("plain", plain), ("real", real)):
        done = subprocess.run(
            [sys.executable, "-m", "nsmc.cli", "gains", str(path), "--controllers", "neuro_sliding_mode"],
            capture_output=True,
            text=True,
        )
        assert done.returncode == 0, done.stderr
        out[name] = done.stdout
    assert "add 2.8 ms of lag: the rule aims at rho T = 0.238" in out["real"] and "of lag" not in out["plain"]
    kd = {name: [float(x) for x in text.split("\nkd = [")[1].split("]")[0].split(",")] for name, text in out.items()}
    # the encoders' noise: the NSMC filters its velocity, and its loop counts that lag too
    assert "the law filters its velocity at" in out["real"] and "velocity_filter" not in out["plain"]
    cutoff = float(out["real"].split("\nvelocity_filter = [")[1].split(",")[0])
    lag = 1e-3 + 1 / (2 * np.pi * 200) + 1e-3 + 1 / (2 * np.pi * cutoff)
    np.testing.assert_allclose(np.divide(kd["real"], kd["plain"]), auto_gains.loop_rate(1e-3, lag) / 0.5, rtol=2e-5)


def test_a_default_experiment_under_a_preset_adds_the_oracle_and_tells_the_rule_its_lag():
    from nsmc.experiment.default_experiment import build_doc

    plain, real = build_doc("planar2"), build_doc("planar2", scenario="realistic")
    assert [c["label"] for c in plain["controllers"]] == ["NSMC", "CT"] and "scenario" not in plain
    assert [c["label"] for c in real["controllers"]] == ["NSMC", "CT", "CT oracle"]
    assert real["scenario"] == {"preset": "realistic"} and real["controllers"][2]["nominal"] == "plant"
    lag = parse_experiment(real, Path("x.toml")).scenario.loop_lag(1e-3)
    # the NSMC's loop also counts its own velocity filter's lag, where the rule gave it one
    cutoff = np.atleast_1d(real["controllers"][0].get("velocity_filter", 0.0))
    rho_t = auto_gains.loop_rate(1e-3, auto_gains.joint_lag(lag, cutoff))
    ratio = np.divide(real["controllers"][0]["kd"], plain["controllers"][0]["kd"])
    np.testing.assert_allclose(ratio, np.broadcast_to(rho_t / auto_gains.RHO_T, ratio.shape), rtol=1e-5)


def test_the_nsmcs_own_velocity_filter_is_a_first_order_low_pass():
    """velocity_filter f_v: after a step of the measured velocity, the law's velocity is
    1 − e^{−2π f_v k T} of it k periods on; a DOF with f_v = 0 reads the velocity as measured."""
    robot = nsmc.load_robot("planar2")
    law = controller_class("neuro_sliding_mode")(velocity_filter=[20.0, 0.0])
    ref = nsmc.quintic(robot, robot.neutral(), robot.neutral(), 1.0, duration=0.1, dt=1e-3)
    from nsmc.control.controller import RefSample

    sample = RefSample(ref.q[0], ref.v[0], ref.a[0])
    law.reset(robot, 0.0, ref.q[0], np.zeros(2), sample)
    law.compute(0.0, ref.q[0], np.zeros(2), sample)
    step = np.array([1.0, 1.0])
    for k in range(1, 11):
        law.compute(k * 1e-3, ref.q[0], step, sample)
    assert law.v_filtered[0] == pytest.approx(1 - np.exp(-2 * np.pi * 20.0 * 10e-3), rel=1e-12)
    assert law.v_filtered[1] == 1.0


def test_the_rule_filters_the_nsmcs_velocity_where_the_encoders_noise_would_chatter():
    """Told the realistic chain (17-bit encoders differenced at 1 kHz, 200 Hz filter), the rule gives
    the UR5's NSMC one velocity filter, at the highest cutoff whose predicted noise share on the
    joints that decide the status is NOISE_SHARE_MAX; without a chain it gives none, and the other
    laws' gains do not see the chain."""
    from nsmc.experiment.default_experiment import build_doc

    real, plain = build_doc("ur5", scenario="realistic"), build_doc("ur5")
    nsmc_real, nsmc_plain = real["controllers"][0], plain["controllers"][0]
    assert "velocity_filter" not in nsmc_plain
    cutoff = nsmc_real["velocity_filter"]
    assert 5.0 < cutoff < 200.0
    experiment = parse_experiment(real, Path("x.toml"))
    ref = experiment.reference()
    chain = experiment.scenario.sensing.measurement_chain(experiment.robot, 1e-3)
    cutoffs = auto_gains.velocity_filter_cutoffs(
        experiment.robot, ref.q, ref.v, ref.a, 1e-3, experiment.scenario.loop_lag(1e-3), chain
    )
    assert np.all(cutoffs == pytest.approx(cutoff, rel=1e-5))
    # every joint's loop counts the filter's lag
    lag = auto_gains.joint_lag(experiment.scenario.loop_lag(1e-3), np.array([cutoff]))[0]
    omega = auto_gains.loop_rate(1e-3, lag) / (1e-3 * auto_gains.coupling(auto_gains.joint_inertia(experiment.robot, ref.q[0])))
    assert np.allclose(nsmc_real["kd"], omega * np.diag(auto_gains.joint_inertia(experiment.robot, ref.q[0])), rtol=1e-5)
    q0, v0 = experiment.initial_state(ref)
    args = ("computed_torque", experiment.robot, ref.q, ref.v, ref.a, q0, v0, 1e-3)
    told = dict(lag=experiment.scenario.loop_lag(1e-3), delay=1)
    assert auto_gains.resolve(*args, **told, chain=chain) == auto_gains.resolve(*args, **told)


def test_the_noise_rule_reads_the_status_thresholds():
    """measurement_noise (the gain rule's wing) keeps copies of the status's thresholds: the same values."""
    from nsmc.control import measurement_noise
    from nsmc.results import status

    assert measurement_noise.CHATTERING_SHARE == status.CHATTERING_SHARE
    assert measurement_noise.DECIDING_TORQUE_SHARE == status.DECIDING_TORQUE_SHARE


def test_the_stribeck_term_raises_the_dry_friction_at_rest_and_falls_to_coulomb_above_its_velocity():
    """Friction(stribeck=s, stribeck_velocity=v_st): the plant's dry friction is (1 + s) F just
    above the tanh band and F well above v_st; the realistic preset has one (s = 0.5, 0.05 rad/s)."""
    from nsmc.sim.joint_losses import joint_losses
    from nsmc.sim.scenario import Friction

    F, D = np.array([2.0]), np.array([0.0])
    share, v_st = 0.5, 0.05
    S = Friction(stribeck=share, stribeck_velocity=v_st).stribeck_term(nsmc.load_robot("xarm7"))
    assert S is not None and np.allclose(S, share * nsmc.load_robot("xarm7").friction)
    slow, fast = np.array([0.2 * v_st]), np.array([10 * v_st])
    at_slow = joint_losses(D, F, slow, 1e-4, share * F, v_st)
    assert at_slow[0] == pytest.approx((F + share * F * np.exp(-0.04))[0], rel=1e-12)
    assert joint_losses(D, F, fast, 1e-4, share * F, v_st)[0] == pytest.approx(F[0], rel=1e-12)
    assert Friction(**PRESETS["realistic"]["friction"]).stribeck == share
    assert Friction().stribeck_term(nsmc.load_robot("xarm7")) is None
    with pytest.raises(BadParameter, match="stribeck"):
        Friction(stribeck=-1.0)
