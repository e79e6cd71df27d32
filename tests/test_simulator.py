"""The closed loop: nq ≠ nv robots end to end, saturation, payload, disturbances, sensing,
divergence, the URDF's damping and friction, and the headline computed-torque check (the
zero-order-hold floor on the paper's circle and its halving with T).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from laws import NoParams, ZeroTorque

import nsmc
from nsmc.control.controller import Controller, gain
from nsmc.errors import BadParameter, SimulationDiverged
from nsmc.experiment.experiment import load_experiment, run_experiment
from nsmc.sim.reference import PAPER_CIRCLE

REPO = Path(__file__).resolve().parents[1]
CHAIN = REPO / "tests" / "data" / "chain_continuous_prismatic.urdf"
EXPERIMENT = REPO / "experiments" / "paper_computed_torque.toml"
DT = 1e-3


# --- test-only laws ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class FeedbackParams:
    k: float | tuple[float, ...] = gain(1.0, minimum="nonnegative")


class PositiveFeedback(Controller):
    """τ = −K Δq with K = −k: a destabilising law (huge negative position gain)."""

    name = "positive_feedback"
    Params = FeedbackParams

    def _reset(self, robot, t0, q0, v0, ref0) -> None:
        self.model = robot.model

    def compute(self, t, q, v, ref) -> np.ndarray:
        return self.gains["k"] * pin.difference(self.model, ref.q, q)


class Recording(Controller):
    """Computed torque that also keeps what it was given (the measured q and q̇)."""

    name = "recording"
    Params = NoParams

    def _reset(self, robot, t0, q0, v0, ref0) -> None:
        self.inner = nsmc.make_controller("computed_torque")
        self.inner.reset(robot, t0, q0, v0, ref0)
        self.seen_q, self.seen_v = [], []

    def compute(self, t, q, v, ref) -> np.ndarray:
        self.seen_q.append(np.array(q))
        self.seen_v.append(np.array(v))
        return self.inner.compute(t, q, v, ref)


# --- fixtures ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def planar2() -> nsmc.Robot:
    return nsmc.load_robot("planar2")


@pytest.fixture(scope="module")
def circle3(planar2) -> nsmc.Reference:
    """The paper's circle, 3 s."""
    return nsmc.circle(planar2, duration=3.0, dt=DT, posture=[-0.5, 1.5], **PAPER_CIRCLE)


def offset(robot, ref, amount) -> np.ndarray:
    return pin.integrate(robot.model, ref.q[0], np.broadcast_to(np.asarray(amount, dtype=float), (robot.n,)))


def ct_run(robot, ref, q0, **kwargs) -> nsmc.Result:
    return nsmc.simulate(robot, nsmc.make_controller("computed_torque"), ref, q0, **kwargs)


def without_damping(robot: nsmc.Robot) -> nsmc.Robot:
    model = robot.model.copy()
    model.damping[:] = 0.0
    return robot.copy_with_model(model)


# --- nq ≠ nv end to end --------------------------------------------------------------------
def nq_ne_nv_cases():
    pendulum = nsmc.load_robot("double_pendulum_continuous")
    centre = pin.integrate(pendulum.model, pendulum.neutral(), np.array([3.0, -2.5]))  # near the ±π cut
    chain = nsmc.load_robot(CHAIN)
    chain_centre = np.array([np.cos(0.5), np.sin(0.5), 0.2, 0.3])
    # The pendulum keeps its URDF damping (0.05 N m s/rad): computed torque compensates it.
    return {
        "double_pendulum_continuous": (pendulum, centre, [1.0, 1.0]),
        "chain_continuous_prismatic": (chain, chain_centre, [1.0, 0.1, 0.8]),
    }


@pytest.mark.parametrize("name", ["double_pendulum_continuous", "chain_continuous_prismatic"])
def test_nq_ne_nv_robot_tracks_a_multisine(name):
    robot, centre, amp = nq_ne_nv_cases()[name]
    assert robot.nq > robot.n
    ref = nsmc.multisine(robot, centre, amp, [0.2, 0.5], 3.0, DT, seed=2)
    q0 = offset(robot, ref, 0.2)
    result = ct_run(robot, ref, q0)
    assert result.q.shape == (ref.t.size, robot.nq) and result.v.shape == result.tau.shape == (ref.t.size, robot.n)
    assert not result.partial
    result.check()
    # Errors are tangent-space differences, consistent with the logged q and q_d.
    e = np.array([pin.difference(robot.model, qd, q) for qd, q in zip(result.q_d, result.q)])
    np.testing.assert_array_equal(result.e_q, e)
    np.testing.assert_allclose(result.e_q[0], 0.2, atol=1e-12)
    np.testing.assert_allclose(result.e_v, result.v - result.v_d, atol=0)
    # Configurations stay on the manifold (unit cos/sin pairs of the continuous joint).
    np.testing.assert_allclose(np.hypot(result.q[:, 0], result.q[:, 1]), 1.0, atol=1e-12)
    late = result.t >= 1.0
    assert np.abs(result.e_q[late]).max() < 1e-3, f"{name}: error {np.abs(result.e_q[late]).max(axis=0)} after 1 s"
    np.testing.assert_allclose(result.p, [robot.ee_position(q) for q in result.q], atol=1e-14)


# --- saturation ----------------------------------------------------------------------------
def test_saturation_clips_at_the_effort_limit(planar2, circle3):
    limit = np.array([60.0, 5.0])  # lower than the URDF's 200 / 100 N m, so both joints clip
    model = planar2.model.copy()
    model.upperEffortLimit[:] = limit
    weak = planar2.copy_with_model(model)
    np.testing.assert_array_equal(weak.effort_limit, limit)
    q0 = offset(weak, circle3, [1.0, 1.5])  # a big start error: the command exceeds the limits
    result = ct_run(weak, circle3, q0)
    over = np.abs(result.tau_cmd) > limit
    assert over[:, 0].any() and over[:, 1].any()
    np.testing.assert_array_equal(result.tau, np.clip(result.tau_cmd, -limit, limit))
    assert np.all(np.abs(result.tau) <= limit)
    assert np.all(result.tau[over] == np.sign(result.tau_cmd[over]) * np.broadcast_to(limit, over.shape)[over])
    free = ct_run(weak, circle3, q0, options=nsmc.SimOptions(saturate=False))
    np.testing.assert_array_equal(free.tau, free.tau_cmd)
    assert np.all(np.abs(free.tau).max(axis=0) > limit)
    assert np.abs(free.q - result.q).max() > 1e-2  # clipping changed the motion


# --- payload and disturbance -----------------------------------------------------------------
def first_index_at(t: np.ndarray, time: float) -> int:
    return int(np.searchsorted(t, time - 1e-12))


def test_payload_model_carries_the_mass_at_its_frame(planar2):
    loaded = nsmc.Payload(mass=2.0).add_to(planar2, planar2.model)
    body = loaded.inertias[2]
    assert body.mass == pytest.approx(1.89 + 2.0)
    assert body.lever[0] == pytest.approx((1.89 * 0.12 + 2.0 * 0.35) / 3.89)  # tool at 0.35 m on link 2
    assert planar2.model.inertias[2].mass == pytest.approx(1.89)  # the plant's model is untouched
    with pytest.raises(BadParameter, match=r"payload frame 'toll' does not exist in planar2 \(did you mean tool"):
        nsmc.Payload(mass=1.0, frame="toll").add_to(planar2, planar2.model)


def test_payload_changes_the_dynamics_only_after_t_on(planar2, circle3):
    q0 = offset(planar2, circle3, 0.1)
    t_on = 1.5
    base = ct_run(planar2, circle3, q0)
    loaded = ct_run(planar2, circle3, q0, scenario=nsmc.Scenario(payload=nsmc.Payload(mass=3.0, t_on=t_on)))
    k_on = first_index_at(circle3.t, t_on)
    # Up to and including t_on the runs are identical; the payload acts from t_on on.
    np.testing.assert_array_equal(loaded.q[: k_on + 1], base.q[: k_on + 1])
    np.testing.assert_array_equal(loaded.tau[: k_on + 1], base.tau[: k_on + 1])
    assert np.abs(loaded.q[k_on + 1] - base.q[k_on + 1]).max() > 0
    # The controller does not know the load: its error grows well above the exact-model floor.
    after = circle3.t > t_on + 0.2
    assert np.abs(loaded.e_q[after]).max() > 20 * np.abs(base.e_q[after]).max()


def test_step_disturbance_shows_in_the_error(planar2, circle3):
    q0 = offset(planar2, circle3, 0.0)
    d = np.array([1.0, 0.4])  # small enough for the error to stay in the linear regime
    base = ct_run(planar2, circle3, q0)
    hit = ct_run(planar2, circle3, q0, scenario=nsmc.Scenario(disturbances=(nsmc.Disturbance(tuple(d), t_on=1.0, t_off=2.0),)))
    k_on = first_index_at(circle3.t, 1.0)
    np.testing.assert_array_equal(hit.e_q[: k_on + 1], base.e_q[: k_on + 1])
    # Computed torque with the exact model makes the plant q̈ = a_cmd + H(q)⁻¹ d, so the extra
    # error obeys Δë + K_v Δė + K_p Δe = H(q(t))⁻¹ d from t_on, with Δe(t_on) = 0: integrate it.
    k_off = first_index_at(circle3.t, 2.0)
    force = []
    for q in hit.q[k_on : k_off + 1]:
        H = pin.crba(planar2.model, planar2.data, q)
        force.append(np.linalg.solve(np.triu(H) + np.triu(H, 1).T, d))
    force = np.array(force)
    kp, kv = 400.0, 40.0
    e, de = np.zeros(2), np.zeros(2)
    predicted = [e]
    for f0, f1 in zip(force[:-1], force[1:]):  # RK4 with f linear over the step
        fm = 0.5 * (f0 + f1)
        k1e, k1v = de, f0 - kv * de - kp * e
        k2e, k2v = de + 0.5 * DT * k1v, fm - kv * (de + 0.5 * DT * k1v) - kp * (e + 0.5 * DT * k1e)
        k3e, k3v = de + 0.5 * DT * k2v, fm - kv * (de + 0.5 * DT * k2v) - kp * (e + 0.5 * DT * k2e)
        k4e, k4v = de + DT * k3v, f1 - kv * (de + DT * k3v) - kp * (e + DT * k3e)
        e = e + DT / 6 * (k1e + 2 * k2e + 2 * k3e + k4e)
        de = de + DT / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        predicted.append(e)
    predicted = np.array(predicted)
    deviation = hit.e_q[k_on : k_off + 1] - base.e_q[k_on : k_off + 1]
    scale = np.abs(predicted).max(axis=0)
    assert np.all(scale > [1e-3, 1e-2])  # well above the 1e-5 rad floor of the undisturbed run
    # Off by O(T) (the zero-order hold shifts the response by ~T/2 against this model).
    assert np.all(np.abs(deviation - predicted).max(axis=0) < 0.01 * scale)
    # Removed at t_off: the error returns to the undisturbed run's.
    end = circle3.t > 2.8
    assert np.abs(hit.e_q[end] - base.e_q[end]).max() < 1e-3 * scale.max()


# --- sensing ----------------------------------------------------------------------------------
def test_sensing_noise_is_reproducible_by_seed(planar2, circle3):
    q0 = offset(planar2, circle3, 0.05)

    def noisy(seed):
        sensing = nsmc.Sensing(q_noise=1e-4, v_noise=1e-3, seed=seed)
        return ct_run(planar2, circle3, q0, scenario=nsmc.Scenario(sensing=sensing))

    a, b, c = noisy(1), noisy(1), noisy(2)
    for name in ("q", "v", "tau", "e_q"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.abs(a.tau - c.tau).max() > 1e-3
    clean = ct_run(planar2, circle3, q0)
    # Noise of 1e-4 rad through K_p = 400 on H: the torque moves by ~0.01 N m and more.
    assert np.abs(a.tau - clean.tau)[100:].std() > 1e-3


def test_finite_difference_velocity_on_the_manifold():
    robot = without_damping(nsmc.load_robot("double_pendulum_continuous"))
    centre = pin.integrate(robot.model, robot.neutral(), np.array([3.1, 0.0]))  # joint 1 crosses ±π
    ref = nsmc.multisine(robot, centre, [0.5, 0.5], [0.5], 1.0, DT, seed=0)
    law = Recording()
    scenario = nsmc.Scenario(sensing=nsmc.Sensing(velocity="finite_difference"))
    result = nsmc.simulate(robot, law, ref, ref.q[0], v0=ref.v[0], scenario=scenario)
    seen_q, seen_v = np.array(law.seen_q), np.array(law.seen_v)
    assert seen_v.shape == result.v.shape
    np.testing.assert_array_equal(seen_v[0], 0.0)  # no previous sample yet
    # Without noise the measured q is the true one up to the sensor's round trip through the
    # tangent space of the neutral configuration (~1e-13 on a continuous joint).
    np.testing.assert_allclose(seen_q, result.q, rtol=0, atol=1e-12)
    expected = np.array([pin.difference(robot.model, a, b) for a, b in zip(seen_q[:-1], seen_q[1:])]) / DT
    np.testing.assert_allclose(seen_v[1:], expected, rtol=0, atol=1e-12)
    # A backward difference lags the true velocity by T/2: its error is ≈ (T/2)·q̈ (the plant's
    # q̈, which the start transient makes larger than q̈_d).
    accel = np.abs(np.diff(result.v, axis=0)).max(axis=0) / DT
    lag = np.abs(seen_v[1:] - result.v[1:]).max(axis=0)
    assert np.all(lag <= 1.1 * DT / 2 * accel), (lag, DT / 2 * accel)
    assert np.all(lag > 0.1 * DT / 2 * accel)


def test_encoder_resolution_quantises_the_measured_angle(planar2, circle3):
    law = Recording()
    step = 1e-3
    scenario = nsmc.Scenario(sensing=nsmc.Sensing(resolution=step))
    result = nsmc.simulate(planar2, law, circle3, circle3.q[0], scenario=scenario)
    seen = np.array(law.seen_q)
    np.testing.assert_allclose(seen / step, np.round(seen / step), atol=1e-9)
    assert np.abs(seen - result.q).max() <= step / 2 + 1e-12
    assert np.abs(seen - result.q).max() > step / 4


# --- divergence --------------------------------------------------------------------------------
def test_divergence_raises_with_time_joint_and_partial_result(planar2, circle3):
    with pytest.raises(SimulationDiverged) as info:
        nsmc.simulate(planar2, PositiveFeedback(k=1e4), circle3, offset(planar2, circle3, 0.01))
    message = str(info.value)
    found = re.search(r"at t = (\d+\.\d+) s: joint '(\w+)' speed (-?[\d.e+]+) rad/s", message)
    assert found, message
    t_div, joint, speed = float(found.group(1)), found.group(2), float(found.group(3))
    assert joint in planar2.dof_names
    assert abs(speed) > 10 * planar2.velocity_limit.max()  # above divergence_factor × the URDF limit
    partial = info.value.result
    assert partial is not None and partial.partial and partial.meta["partial"] is True
    assert 1 < partial.t.size < circle3.t.size
    assert partial.t[-1] + DT == pytest.approx(t_div, abs=1e-4)  # the log stops one step before
    assert partial.meta["simulation"]["duration"] == pytest.approx(partial.t[-1])
    partial.check()  # what was logged is finite and consistent
    assert np.abs(partial.v[-1]).max() <= 10 * planar2.velocity_limit.max()


# --- damping and friction from the URDF ------------------------------------------------------
@pytest.fixture(scope="module")
def rubbing(tmp_path_factory) -> nsmc.Robot:
    """planar2 with <dynamics damping="0.5" friction="0.3"/> on both joints."""
    text = (REPO / "urdf" / "planar2.urdf").read_text()
    text, count = re.subn(r'(<limit [^>]*effort="(?:200|100)"[^>]*/>)', r'\1<dynamics damping="0.5" friction="0.3"/>', text)
    assert count == 2
    path = tmp_path_factory.mktemp("urdf") / "planar2_rubbing.urdf"
    path.write_text(text)
    robot = nsmc.load_robot(path)
    np.testing.assert_array_equal(robot.damping, [0.5, 0.5])
    np.testing.assert_array_equal(robot.friction, [0.3, 0.3])
    return robot


@pytest.mark.parametrize("v0", [[1.2, -0.7], [0.01, -0.005]], ids=["fast", "inside_the_tanh_band"])
def test_damping_and_friction_enter_one_step(rubbing, v0):
    q0, v0 = np.array([0.3, 0.8]), np.array(v0)
    ref = nsmc.quintic(rubbing, q0, q0, 0.01, 2 * DT, DT)
    law = ZeroTorque()
    result = nsmc.simulate(rubbing, law, ref, q0, v0=v0, options=nsmc.SimOptions(integrator="euler", substeps=1))
    effort = -0.5 * v0 - 0.3 * np.tanh(v0 / 0.02)
    v1 = v0 + DT * pin.aba(rubbing.model, rubbing.model.createData(), q0, v0, effort)
    np.testing.assert_allclose(result.v[1], v1, rtol=0, atol=1e-14)
    np.testing.assert_allclose(result.q[1], pin.integrate(rubbing.model, q0, DT * v1), rtol=0, atol=1e-14)
    # and aba alone (no damping, no friction) would have been different
    assert np.abs(v0 + DT * pin.aba(rubbing.model, rubbing.model.createData(), q0, v0, np.zeros(2)) - v1).max() > 1e-5


def test_damping_and_friction_dissipate_exactly_their_power(rubbing):
    """Horizontal arm, τ = 0: E(t) − E(0) = −∫ q̇ᵀ(D q̇ + F tanh(q̇ / 0.02)) dt."""
    q0, v0 = np.array([0.3, 0.8]), np.array([3.0, -2.0])
    ref = nsmc.quintic(rubbing, q0, q0, 0.5, 1.0, DT)
    opts = nsmc.SimOptions(substeps=4)
    result = nsmc.simulate(rubbing, ZeroTorque(), ref, q0, v0=v0, options=opts)
    model, data = rubbing.model, rubbing.model.createData()
    kinetic = np.array([pin.computeKineticEnergy(model, data, q, v) for q, v in zip(result.q, result.v)])
    power = np.sum(result.v * (0.5 * result.v + 0.3 * np.tanh(result.v / 0.02)), axis=1)
    # Simpson's rule on the logged grid (even number of intervals)
    dissipated = DT / 3 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())
    lost = kinetic[0] - kinetic[-1]
    assert lost > 0.5 * kinetic[0]  # a real loss, not rounding
    assert lost == pytest.approx(dissipated, rel=1e-4)
    # The same arm without damping and friction keeps its energy.
    model_free = model.copy()
    model_free.damping[:] = 0.0
    model_free.upperDryFrictionLimit[:] = 0.0
    model_free.lowerDryFrictionLimit[:] = 0.0
    free = nsmc.simulate(rubbing.copy_with_model(model_free), ZeroTorque(), ref, q0, v0=v0, options=opts)
    kinetic_free = np.array([pin.computeKineticEnergy(model_free, data, q, v) for q, v in zip(free.q, free.v)])
    assert np.abs(kinetic_free - kinetic_free[0]).max() < 1e-9 * kinetic_free[0]


# --- the headline: computed torque with the exact model on the paper's circle ----------------
@pytest.fixture(scope="module")
def headline():
    """Joint RMS error over [3, 12] s at T = 1 ms (the experiment file) and T = 0.5 ms."""
    experiment = load_experiment(EXPERIMENT)
    assert experiment.dt == 1e-3 and experiment.duration == 12.0
    (run_1ms,) = run_experiment(experiment)
    (run_half,) = run_experiment(dataclasses.replace(experiment, dt=5e-4))
    return run_1ms, run_half


def zoh_floor(result: nsmc.Result, kp: float, t_start: float) -> np.ndarray:
    """RMS of (T/2)·q⃛_d / K_p: the acceleration the held torque misses, through K_p."""
    jerk = np.gradient(result.a_d, result.dt, axis=0)
    window = result.t >= t_start
    return np.sqrt(np.mean((0.5 * result.dt * jerk[window] / kp) ** 2, axis=0))


def test_computed_torque_exact_model_floor_and_its_halving(headline):
    run_1ms, run_half = headline
    for run in headline:
        assert run.error is None and not run.metrics["partial"]
        assert run.metrics["window"] == [pytest.approx(3.0), pytest.approx(12.0)]
        # The start is 0.3 rad off on both joints, at rest.
        np.testing.assert_allclose(run.result.e_q[0], 0.3, atol=1e-12)
    rms_1ms = np.array(run_1ms.metrics["rms_joint_error"])
    rms_half = np.array(run_half.metrics["rms_joint_error"])
    assert np.all(rms_1ms < 1e-3), rms_1ms
    ratio = rms_1ms / rms_half
    assert np.all(np.abs(ratio - 2.0) <= 0.4), f"RMS 1 ms {rms_1ms}, 0.5 ms {rms_half}, ratio {ratio}"
    # What is left is the zero-order-hold floor, not something else: within 50 % of its estimate.
    for run, rms in ((run_1ms, rms_1ms), (run_half, rms_half)):
        floor = zoh_floor(run.result, 400.0, 3.0)
        assert np.all((rms > 0.5 * floor) & (rms < 1.5 * floor)), f"RMS {rms} vs ZOH estimate {floor}"


def test_scenario_friction_reaches_the_plant_and_not_the_controller(planar2):
    # Free motion from a spin: the plant's extra viscous friction slows the arm exactly as a
    # URDF damping would, while the controller's model keeps the URDF's zero damping.
    seen = {}

    class Spy(ZeroTorque):
        def _reset(self, robot, t0, q0, v0, ref0):
            seen["damping"] = robot.damping.copy()
            super()._reset(robot, t0, q0, v0, ref0)

    ref = nsmc.quintic(planar2, [0.0, 0.5], [0.0, 0.5], move_time=0.5, duration=0.5, dt=1e-3)
    spin = np.array([2.0, -1.0])
    friction = nsmc.Friction(viscous=[0.3, 0.05], coulomb=0.0)
    slowed = nsmc.simulate(planar2, Spy(), ref, ref.q[0], v0=spin, scenario=nsmc.Scenario(friction=friction))
    damped = friction.add_to(planar2)
    same = nsmc.simulate(damped, ZeroTorque(), ref, ref.q[0], v0=spin)
    np.testing.assert_allclose(slowed.q, same.q, atol=1e-12)
    np.testing.assert_array_equal(seen["damping"], planar2.damping)
    free = nsmc.simulate(planar2, ZeroTorque(), ref, ref.q[0], v0=spin)
    assert np.abs(slowed.v[-1]).sum() < np.abs(free.v[-1]).sum()


def test_a_dead_actuator_delivers_no_torque_in_its_window(planar2, circle3):
    fault = nsmc.ActuatorFault(joint="joint2", t_on=1.0, duration=0.05)
    result = ct_run(planar2, circle3, offset(planar2, circle3, 0.0), scenario=nsmc.Scenario(actuator_faults=(fault,)))
    window = (result.t >= 1.0 - 1e-12) & (result.t < 1.05 - 1e-12)
    assert window.sum() == 50
    np.testing.assert_array_equal(result.tau[window, 1], 0.0)
    assert np.all(result.tau_cmd[window, 1] != 0.0)  # the controller kept commanding
    np.testing.assert_array_equal(result.tau[~window], result.tau_cmd[~window])
    with pytest.raises(BadParameter, match="unknown joint 'joint3'"):
        nsmc.ActuatorFault(joint="joint3", t_on=0.0, duration=1.0).dof(planar2)


def test_weak_actuators_saturate_below_the_effort_limits(planar2, circle3):
    result = ct_run(planar2, circle3, offset(planar2, circle3, 0.3), scenario=nsmc.Scenario(torque_limit=(3.0, 0.5)))
    np.testing.assert_allclose(np.abs(result.tau).max(axis=0), [3.0, 0.5])
    assert np.abs(result.tau_cmd).max(axis=0)[0] > 3.0


# --- the integrator: "auto", ROS2 and what meta.json records ------------------------------------
@pytest.fixture(scope="module")
def xarm7() -> nsmc.Robot:
    return nsmc.load_robot("xarm7")


def _hold(robot: nsmc.Robot, periods: int) -> nsmc.Reference:
    q = robot.neutral()
    return nsmc.quintic(robot, q, q, 0.01, periods * DT, DT)


def test_auto_records_its_choice_and_substeps_in_meta(xarm7, planar2):
    stiff = nsmc.simulate(xarm7, ZeroTorque(), _hold(xarm7, 20), xarm7.neutral())
    sim = stiff.meta["simulation"]
    assert (sim["integrator"], sim["integrator_used"], sim["substeps_used"]) == ("auto", "rosenbrock", 1)
    ref = _hold(planar2, 20)
    light = nsmc.simulate(planar2, ZeroTorque(), ref, planar2.neutral())
    assert (light.meta["simulation"]["integrator_used"], light.meta["simulation"]["substeps_used"]) == ("rk4", 1)
    # an explicit "rk4" is today's step: the same numbers as before "auto" existed
    explicit = nsmc.simulate(planar2, ZeroTorque(), ref, planar2.neutral(), options=nsmc.SimOptions(integrator="rk4"))
    np.testing.assert_array_equal(explicit.q, light.q)
    rk4 = nsmc.simulate(xarm7, ZeroTorque(), _hold(xarm7, 2), xarm7.neutral(), options=nsmc.SimOptions(integrator="rk4"))
    assert rk4.meta["simulation"]["integrator_used"] == "rk4" and rk4.meta["simulation"]["substeps_used"] > 100


def test_auto_substeps_count_where_the_reference_goes_not_only_the_start(planar2):
    """gymnasium's kitchen Franka: h·ρ 1.76 at its start, 3.33 at q_d(0); one RK4 step per period
    blew up at 0.16 s under both laws. planar2 damped so that stretched (q2 = 0) one RK4 step is
    past its limit and folded (q2 = 1.77, the start here) it is not: the run takes the path's count."""
    model = planar2.model.copy()
    model.damping = np.array([66.0, 66.0])
    damped = planar2.copy_with_model(model)
    stretched, folded = np.array([0.0, 0.0]), np.array([0.0, 1.77])
    assert nsmc.sim.plant.auto_substeps(damped, folded, DT, 0.02, "rk4") == 1
    assert nsmc.sim.plant.auto_substeps(damped, folded, DT, 0.02, "rk4", postures=[stretched]) == 2
    ref = nsmc.quintic(damped, stretched, stretched, 0.01, 20 * DT, DT)
    run = nsmc.simulate(damped, ZeroTorque(), ref, folded, options=nsmc.SimOptions(integrator="rk4"))
    assert run.meta["simulation"]["substeps_used"] == 2


def test_a_run_of_over_1000_substeps_says_so_before_it_starts(xarm7, capsys):
    options = nsmc.SimOptions(integrator="rk4", friction_smoothing=0.001)  # 20× steeper friction: ~2700 substeps
    result = nsmc.simulate(xarm7, ZeroTorque(), _hold(xarm7, 1), xarm7.neutral(), options=options)
    err = capsys.readouterr().err
    used = result.meta["simulation"]["substeps_used"]
    assert used > 1000
    assert err.startswith(f"nsmc: xarm7: {used} rk4 substeps per 1 ms period, a slow run (stiff joint losses;")
    assert len(err.splitlines()) == 1
    nsmc.simulate(xarm7, ZeroTorque(), _hold(xarm7, 1), xarm7.neutral())  # auto: ROS2, nothing said
    assert capsys.readouterr().err == ""


def test_rosenbrock_runs_detect_divergence(planar2, circle3):
    with pytest.raises(SimulationDiverged, match="simulation diverged at t = "):
        nsmc.simulate(
            planar2,
            PositiveFeedback(k=1e4),
            circle3,
            offset(planar2, circle3, 0.01),
            options=nsmc.SimOptions(integrator="rosenbrock"),
        )


def test_rosenbrock_runs_saturate_and_track(planar2, circle3):
    limit = np.array([60.0, 5.0])
    model = planar2.model.copy()
    model.upperEffortLimit[:] = limit
    weak = planar2.copy_with_model(model)
    q0 = offset(weak, circle3, [1.0, 1.5])
    options = nsmc.SimOptions(integrator="rosenbrock")
    result = ct_run(weak, circle3, q0, options=options)
    assert result.meta["simulation"]["integrator_used"] == "rosenbrock"
    over = np.abs(result.tau_cmd) > limit
    assert over[:, 0].any() and over[:, 1].any()
    np.testing.assert_array_equal(result.tau, np.clip(result.tau_cmd, -limit, limit))
    rk4 = ct_run(weak, circle3, q0, options=nsmc.SimOptions(integrator="rk4"))
    assert np.abs(result.q - rk4.q).max() < 1e-3  # second order at 1 ms on a heavy arm: close to RK4
