"""The baselines of docs/method.md: PD + gravity, first-order sliding mode, Slotine–Li adaptive
(the law and its simplified variant), computed torque with integral action.

Each law against a hand computation of one step, then closed loop on the paper circle on
planar2 and planar2_vertical from a 0.3 rad offset: the error converges and τ stays finite.
Slotine–Li's Lyapunov function is checked along a closed-loop run.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from nsmc.controllers.computed_torque_integral import ComputedTorqueIntegral
from nsmc.controllers.pd_gravity import PDGravity
from nsmc.controllers.sliding_mode import SlidingMode
from nsmc.controllers.slotine_li import SlotineLi
from nsmc.controllers.slotine_li_simplified import SlotineLiSimplified

import nsmc
from nsmc.control.controller import RefSample
from nsmc.control.regressor import dynamic_parameters
from nsmc.errors import BadParameter
from nsmc.sim.nominal import nominal_robot
from nsmc.sim.reference import PAPER_CIRCLE
from nsmc.sim.scenario import Payload, Scenario
from nsmc.sim.simulator import SimOptions

ROBOTS = ("planar2", "planar2_vertical")
BASELINES = {
    "pd_gravity": PDGravity,
    "sliding_mode": SlidingMode,
    "sliding_mode_model_term": lambda: SlidingMode(model_term=True),
    "slotine_li": SlotineLi,
    "slotine_li_simplified": SlotineLiSimplified,
    "computed_torque_integral": ComputedTorqueIntegral,
}


@pytest.fixture(scope="module")
def robots():
    return {name: nsmc.load_robot(name) for name in ROBOTS}


def _circle(robot):
    kwargs = PAPER_CIRCLE if robot.name == "planar2" else {**PAPER_CIRCLE, "plane": "xz"}
    return nsmc.circle(robot, duration=6.0, dt=1e-3, posture=[-0.5, 1.5], **kwargs)


def _run(robot, controller, controller_robot=None):
    ref = _circle(robot)
    return nsmc.simulate(robot, controller, ref, ref.q[0] + 0.3, controller_robot=controller_robot)


def _assert_converges(result):
    assert np.isfinite(result.tau).all()
    e0 = np.abs(result.e_q[0]).max()
    last = np.abs(result.e_q[result.t >= result.t[-1] - 1.0 - 1e-12]).max()
    assert last < 0.1 * e0, f"max |e_q| over the last second {last:.3g} vs initial {e0:.3g}"


def _sample(q, v, a):
    return RefSample(np.asarray(q, float), np.asarray(v, float), np.asarray(a, float))


STATE = (np.array([0.3, 1.2]), np.array([0.1, -0.2]))
REF = _sample([0.1, 1.0], [0.5, -0.4], [1.0, 2.0])


def test_pd_gravity_one_step_by_hand(robots):
    robot = robots["planar2_vertical"]
    c = PDGravity(kp=[100.0, 10.0], kv=[5.0, 1.0])
    q, v = STATE
    c.reset(robot, 0.0, q, v, REF)
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    expected = -np.array([100.0, 10.0]) * (q - REF.q) - np.array([5.0, 1.0]) * (v - REF.v) + g
    np.testing.assert_allclose(c.compute(0.0, q, v, REF), expected, rtol=1e-14)


@pytest.mark.parametrize("phi", [0.0, 0.5, 10.0])
def test_sliding_mode_one_step_by_hand(robots, phi):
    robot = robots["planar2_vertical"]
    lam, kd, k = 3.0, np.array([4.0, 2.0]), np.array([6.0, 1.0])
    q, v = STATE
    for model_term in (False, True):
        c = SlidingMode(surface_rate=lam, kd=list(kd), switching_gain=list(k), phi=phi, model_term=model_term)
        c.reset(robot, 0.0, q, v, REF)
        dq, dv = q - REF.q, v - REF.v
        s = dv + lam * dq
        switch = np.sign(s) if phi == 0 else np.clip(s / phi, -1, 1)
        expected = -kd * s - k * switch
        if model_term:
            data = robot.model.createData()
            H = pin.crba(robot.model, data, q)
            H = np.triu(H) + np.triu(H, 1).T
            expected += H @ (REF.a - lam * dv) + pin.nonLinearEffects(robot.model, data, q, v)
        np.testing.assert_allclose(c.compute(0.0, q, v, REF), expected, rtol=1e-12)


def test_old_parameter_names_still_work_with_one_notice(capfd, monkeypatch):
    monkeypatch.setattr("nsmc.errors._SAID", set())  # as in a fresh process
    old = SlidingMode(lam=3.0, k=[6.0, 1.0])
    assert old.params == SlidingMode(surface_rate=3.0, switching_gain=[6.0, 1.0]).params
    SlidingMode(lam=3.0)  # the same notice again: said once per process
    err = capfd.readouterr().err.splitlines()
    assert err == [
        "nsmc: warning: SlidingMode: sliding_mode parameter 'lam' is deprecated; write 'surface_rate'",
        "nsmc: warning: SlidingMode: sliding_mode parameter 'k' is deprecated; write 'switching_gain'",
    ]
    assert SlotineLi(lam=2.0).params.surface_rate == 2.0
    assert nsmc.make_controller("slotine_li_simplified", lam=2.0).params.surface_rate == 2.0


def test_nominal_exact_is_the_urdf_model_with_one_notice(robots, capfd, monkeypatch):
    monkeypatch.setattr("nsmc.errors._SAID", set())
    robot = robots["planar2"]
    old, new = nominal_robot(robot, "exact"), nominal_robot(robot, "urdf")
    assert old.model is not robot.model and old.model == new.model == robot.model
    err = capfd.readouterr().err.splitlines()
    assert err == ['nsmc: warning: nominal_robot: nominal "exact" is deprecated; write "urdf"']


def test_old_and_new_parameter_name_together_is_an_error():
    with pytest.raises(BadParameter, match="'lam' is the old name of 'surface_rate'; give only 'surface_rate'"):
        SlidingMode(lam=3.0, surface_rate=3.0)


def test_sliding_mode_rejects_negative_phi(robots):
    c = SlidingMode(phi=-0.1)
    with pytest.raises(BadParameter, match="phi"):
        c.reset(robots["planar2"], 0.0, *STATE, REF)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_regressor_columns_match_dynamic_parameters(robots, robot_name):
    model = robots[robot_name].model
    data = model.createData()
    pi = dynamic_parameters(model)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, v, a = pin.randomConfiguration(model), rng.normal(size=model.nv), rng.normal(size=model.nv)
        Y = pin.computeJointTorqueRegressor(model, data, q, v, a)
        np.testing.assert_allclose(Y @ pi, pin.rnea(model, data, q, v, a), atol=1e-10)


def _symmetric(H):
    return np.triu(H) + np.triu(H, 1).T  # whichever triangles the binding fills


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_slotine_li_simplified_starts_at_the_exact_inverse_dynamics(robots, robot_name):
    robot = robots[robot_name]
    c = SlotineLiSimplified()
    q, v = STATE
    c.reset(robot, 0.0, q, v, REF)
    Y_r, S_r = c.regressor(q, v, REF)
    lam = c.gains["surface_rate"]
    a_r = REF.a - lam * (v - REF.v)
    rnea = pin.rnea(robot.model, robot.model.createData(), q, v, a_r)  # C(q, q̇) q̇: q̇ in both slots
    np.testing.assert_allclose(Y_r @ c.pi_hat, rnea, atol=1e-10)
    np.testing.assert_allclose(c.compute(0.0, q, v, REF), rnea - c.gains["kd"] * S_r, atol=1e-10)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_slotine_li_starts_at_the_two_velocity_inverse_dynamics(robots, robot_name):
    robot = robots[robot_name]
    c = SlotineLi(surface_rate=3.0, kd=[20.0, 2.0])
    q, v = STATE
    c.reset(robot, 0.0, q, v, REF)
    Y_r, S_r = c.regressor(q, v, REF)
    dq, dv = q - REF.q, v - REF.v
    v_r, a_r = REF.v - 3.0 * dq, REF.a - 3.0 * dv
    model, data = robot.model, robot.model.createData()
    H = _symmetric(pin.crba(model, data, q))
    C = pin.computeCoriolisMatrix(model, data, q, v).copy()
    g = pin.computeGeneralizedGravity(model, data, q)
    expected = H @ a_r + C @ v_r + g  # C(q, q̇) q̇_r, not C(q, q̇) q̇
    np.testing.assert_allclose(S_r, v - v_r, rtol=1e-14)
    np.testing.assert_allclose(Y_r @ c.pi_hat, expected, atol=1e-10)
    np.testing.assert_allclose(c.compute(0.0, q, v, REF), expected - np.array([20.0, 2.0]) * S_r, atol=1e-10)
    # it differs from the simplified law by C(q, q̇) S_r
    assert np.abs(C @ S_r).max() > 1e-3


def test_slotine_li_gamma_is_scaled_per_parameter_unit(robots):
    robot = robots["planar2"]
    c = SlotineLi(gamma=2.0)
    c.reset(robot, 0.0, *STATE, REF)
    m2 = robot.model.inertias[2].mass
    body2 = c.Gamma[10:20]
    assert body2[0] == pytest.approx(2.0 * m2**2)  # mass: [kg]
    length = np.sqrt(body2[1] / body2[0])  # first moments: (m ℓ)²
    assert body2[4] == pytest.approx(2.0 * (m2 * length**2) ** 2)  # inertias: (m ℓ²)²
    assert 0.05 < length < 0.35  # the radius of gyration of a 0.35 m link


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("baseline", BASELINES)
def test_baseline_tracks_the_paper_circle(robots, robot_name, baseline):
    _assert_converges(_run(robots[robot_name], BASELINES[baseline]()))


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_slotine_li_tracks_with_masses_30_percent_off(robots, robot_name):
    robot = robots[robot_name]
    wrong = nominal_robot(robot, {"mass_scale": 1.3})
    c = SlotineLi()
    _assert_converges(_run(robot, c, controller_robot=wrong))
    assert not np.allclose(c.pi_hat, c.pi0)  # it did adapt


def test_sign_law_chatters_and_the_boundary_layer_does_not(robots):
    robot = robots["planar2"]
    hf = {}
    for phi in (0.0, 0.1):
        result = _run(robot, SlidingMode(phi=phi))
        _assert_converges(result)
        hf[phi] = np.array(nsmc.compute_metrics(result)["torque_hf_fraction"])
    # Observed: ≈ 0.999 with φ = 0 against ≈ 1e-12 with φ = 0.1 (no power above 25 Hz).
    assert (hf[0.0] > 0.5).all()
    assert (hf[0.0] > 1e6 * hf[0.1]).all(), hf


class _RecordingSlotineLi(SlotineLi):
    """Slotine–Li that keeps (q, S_r, π̂) at every control instant, for the Lyapunov check."""

    def _reset(self, robot, t0, q0, v0, ref0) -> None:
        super()._reset(robot, t0, q0, v0, ref0)
        self.trace = []

    def compute(self, t, q, v, ref):
        tau = super().compute(t, q, v, ref)  # π̂ has just been advanced to t
        self.trace.append((q.copy(), self._pending[2].copy(), self.pi_hat.copy()))
        return tau


@pytest.mark.parametrize("gamma, bound", [(10.0, 0.0), (100.0, 6.0)])
def test_slotine_li_lyapunov_function_does_not_increase(robots, gamma, bound):
    """V = ½ S_rᵀ H S_r + ½ π̃ᵀ Γ⁻¹ π̃ along a run: no damping or friction (planar2 has none), a
    2 kg payload at the tip (inside the parameter space: body 2's inertia changes; inside the
    box of bound 6 too), T = 0.1 ms."""
    robot = robots["planar2"]
    assert not np.any(robot.damping) and not np.any(robot.friction)
    payload = Payload(mass=2.0)
    plant_model = payload.add_to(robot, robot.model)
    pi_true = dynamic_parameters(plant_model)
    ref = nsmc.circle(robot, duration=1.5, dt=1e-4, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    c = _RecordingSlotineLi(surface_rate=20.0, kd=[298.0, 29.82], gamma=gamma, bound=bound)
    nsmc.simulate(robot, c, ref, ref.q[0] + 0.1, scenario=Scenario(payload=payload), options=SimOptions(integrator="rk4"))
    if bound:
        box = bound * np.sqrt(c.Gamma / gamma)
        assert np.all(np.abs(pi_true - c.pi0) <= box)  # the projection's premise
        on_box = [np.any(np.isclose(np.abs(pi - c.pi0), box)) for _, _, pi in c.trace]
        assert sum(on_box) > 10  # the projection acted (observed: 94 steps)
    data = plant_model.createData()
    V = np.array(
        [
            0.5 * S_r @ _symmetric(pin.crba(plant_model, data, q)) @ S_r + 0.5 * np.sum((pi - pi_true) ** 2 / c.Gamma)
            for q, S_r, pi in c.trace
        ]
    )
    rise = np.diff(V) / V[:-1]
    # Observed: V falls 6.2 -> 2.5 (γ = 10) and 3.9 -> 0.30 (γ = 100, bound 6) and falls at
    # every step (largest relative change -6e-8, -7e-7). At γ = 1000 the sampled law does
    # rise (3e-4 in one step, T γ |Y|² no longer small against K_d), and with the true π
    # outside the box (bound 1) by 1.7e-7: neither is the law's continuous-time property.
    assert V[-1] < 0.5 * V[0]
    assert rise.max() <= 1e-9, f"largest relative rise {rise.max():.3g} at step {int(np.argmax(rise))}"


def test_computed_torque_integral_one_step_by_hand(robots):
    robot = robots["planar2_vertical"]
    kp, kv, ki = np.array([300.0, 200.0]), np.array([30.0, 20.0]), np.array([1000.0, 500.0])
    c = ComputedTorqueIntegral(kp=list(kp), kv=list(kv), ki=list(ki))
    q, v = STATE
    c.reset(robot, 0.0, q, v, REF)
    data = robot.model.createData()
    dq, dv = q - REF.q, v - REF.v
    first = c.compute(0.0, q, v, REF)  # z = 0
    np.testing.assert_allclose(first, pin.rnea(robot.model, data, q, v, REF.a - kv * dv - kp * dq), rtol=1e-12)
    second = c.compute(2e-3, q, v, REF)  # z = T Δq
    a_cmd = REF.a - kv * dv - kp * dq - ki * 2e-3 * dq
    np.testing.assert_allclose(second, pin.rnea(robot.model, data, q, v, a_cmd), rtol=1e-12)


def test_computed_torque_integral_clamps_at_the_effort_limits(robots):
    robot = robots["planar2"]
    q, v = STATE
    c = ComputedTorqueIntegral(kp=1e6, kv=1.0, ki=10.0, tau_max=[1.0, 1e6])
    c.reset(robot, 0.0, q, v, REF)
    tau = c.compute(0.0, q, v, REF)
    assert abs(tau[0]) >= 1.0 and -(q - REF.q)[0] * tau[0] > 0  # joint 1 at its limit, error pushing on
    c.compute(1e-3, q, v, REF)
    assert c.z[0] == 0.0  # held
    assert c.z[1] == pytest.approx(1e-3 * (q - REF.q)[1])  # joint 2 below its limit integrates


def test_computed_torque_integral_removes_the_payload_error_of_the_nominal_model(robots):
    """An unknown 2 kg payload: plain computed torque keeps an error, the integral shrinks it."""
    robot = robots["planar2"]
    ref = _circle(robot)
    scenario = Scenario(payload=Payload(mass=2.0))
    alpha, omega = np.full(2, 20.0), np.array([360.0, 690.0])
    rms = {}
    for law in (ControllerLaws.ct, ControllerLaws.cti):
        c = law(alpha, omega)
        result = nsmc.simulate(robot, c, ref, ref.q[0] + 0.3, scenario=scenario)
        late = result.t >= 3.0
        rms[law.__name__] = np.sqrt(np.mean(result.e_q[late] ** 2, axis=0))
    # Observed: about 8x smaller on both joints
    assert np.all(rms["cti"] < 0.25 * rms["ct"]), rms


class ControllerLaws:
    """Computed torque with and without the integral at the same matched poles."""

    @staticmethod
    def ct(alpha, omega):
        from controllers.computed_torque import ComputedTorque

        return ComputedTorque(**{k: list(v) for k, v in ComputedTorque.matched_gains(alpha, omega, None).items()})

    @staticmethod
    def cti(alpha, omega):
        return ComputedTorqueIntegral(**{k: list(v) for k, v in ComputedTorqueIntegral.matched_gains(alpha, omega, None).items()})


def test_slotine_li_bound_projects_onto_the_box(robots):
    robot = robots["planar2"]
    q, v = STATE
    c = SlotineLi(gamma=1e6, bound=0.5)
    c.reset(robot, 0.0, q, v, REF)
    c.compute(0.0, q, v, REF)
    c.compute(1e-3, q, v, REF)  # a huge step: clipped
    scales = np.sqrt(c.Gamma / 1e6)
    moved = np.abs(c.pi_hat - c.pi0)
    assert np.all(moved <= 0.5 * scales * (1 + 1e-12))
    assert np.any(np.isclose(moved, 0.5 * scales))  # some parameters sit on the box
    with pytest.raises(BadParameter, match="bound"):
        SlotineLi(bound=-1.0).reset(robot, 0.0, q, v, REF)


def test_a_law_handed_the_plants_own_losses_is_labelled_oracle(tmp_path):
    """nominal = "plant": computed torque gets the URDF's losses plus the scenario's extra friction
    (what the plant runs), and its label says oracle; nominal = "urdf" keeps the URDF's alone."""
    from nsmc.experiment.experiment import law_setup, parse_experiment

    doc = {
        "name": "oracle",
        "robot": {"name": "planar2"},
        "reference": {"kind": "circle", "preset": "paper", "posture": [-0.5, 1.5]},
        "simulation": {"duration": 0.2, "dt": 1e-3},
        "scenario": {"friction": {"viscous": 0.4, "coulomb": 0.2}},
        "controllers": [
            {"name": "computed_torque", "label": "CT", "kp": 400.0, "kv": 40.0},
            {"name": "computed_torque", "label": "CT", "kp": 400.0, "kv": 40.0, "nominal": "plant"},
        ],
    }
    experiment = parse_experiment(doc, tmp_path / "oracle.toml")
    assert [spec.label for spec in experiment.controllers] == ["CT", "CT oracle"]
    ref = experiment.reference()
    q0, v0 = experiment.initial_state(ref)
    urdf, plant = (law_setup(experiment, spec, ref, q0, v0)[0] for spec in experiment.controllers)
    robot = experiment.robot
    np.testing.assert_allclose(urdf.damping, robot.damping)
    np.testing.assert_allclose(plant.damping, robot.damping + 0.4)
    np.testing.assert_allclose(plant.friction, robot.friction + 0.2)
