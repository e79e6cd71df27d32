"""The NSMC law: one step against a hand computation, model-freeness, sizing, convergence."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from nsmc.controllers.neuro_sliding_mode import INPUT_SETS

import nsmc
from nsmc.control.controller import RefSample
from nsmc.control.tbg import TimeBaseGenerator
from nsmc.errors import BadParameter
from nsmc.sim.reference import PAPER_CIRCLE, circle


@pytest.fixture(scope="module")
def planar2():
    return nsmc.load_robot("planar2")


def _ref(q, v, a):
    return RefSample(np.asarray(q, float), np.asarray(v, float), np.asarray(a, float))


def test_one_step_matches_hand_computation_of_eqs_9_to_28(planar2):
    kd, alpha, ki, k, lam, gamma, T = np.array([30.0, 1.8]), 5.0, 0.01, 20.0, 50.0, 10.0, 1e-3
    c = nsmc.make_controller(
        "neuro_sliding_mode", kd=list(kd), alpha=alpha, ki=ki, k=k, lam=lam, gamma=gamma, inputs="eq24", bias=False
    )
    q0, v0 = np.array([0.3, 1.2]), np.array([0.1, -0.2])
    r0 = _ref([0.1, 1.0], [0.5, -0.4], [1.0, 2.0])
    c.reset(planar2, 0.0, q0, v0, r0)

    # Step 0 by hand: S(t0) = S_d(t0), so S_q = 0, σ = 0, Ŵ = 0.
    dq, dv = q0 - r0.q, v0 - r0.v
    S0 = dv + alpha * dq
    tau0 = c.compute(0.0, q0, v0, r0)
    v_r = r0.v - alpha * dq + S0
    np.testing.assert_allclose(tau0, -kd * (v0 - v_r), rtol=1e-14)
    X0 = np.concatenate([q0, v0, v_r, r0.a - alpha * dv - k * S0 - ki * np.tanh(lam * np.zeros(2))])

    # Step 1 at t = T with a new state: σ advanced by T sign(S_q(0)) = 0; Ŵ by −T Γ X0 S_r0ᵀ.
    S_r0 = v0 - v_r
    W1 = -T * gamma * np.outer(X0, S_r0)
    q1, v1 = np.array([0.31, 1.19]), np.array([0.05, -0.1])
    r1 = _ref([0.1005, 0.9996], [0.51, -0.38], [1.1, 1.9])
    dq1, dv1 = q1 - r1.q, v1 - r1.v
    S1 = dv1 + alpha * dq1
    S_d1 = S0 * np.exp(-k * T)
    S_q1 = S1 - S_d1
    sigma1 = np.zeros(2)
    v_r1 = r1.v - alpha * dq1 + S_d1 - ki * sigma1
    S_r1 = v1 - v_r1
    np.testing.assert_allclose(S_r1, S_q1 + ki * sigma1, atol=1e-15)  # eq. (13)
    a_cont1 = r1.a - alpha * dv1 - k * S_d1 - ki * np.tanh(lam * S_q1)
    X1 = np.concatenate([q1, v1, v_r1, a_cont1])
    expected = -kd * S_r1 + X1 @ W1
    np.testing.assert_allclose(c.compute(T, q1, v1, r1), expected, rtol=1e-12)
    np.testing.assert_allclose(c.adaline.weights, W1, rtol=1e-14)

    # Step 2: now σ = T sign(S_q1) is in play.
    c.compute(2 * T, q1, v1, r1)
    np.testing.assert_allclose(c.sigma, T * np.sign(S_q1), rtol=1e-14)


#: (q, q̇, reference) at t0 and t1 for the anti-windup and leakage steps: joint 1 far off at t1
TWO_STATES = (
    (np.array([0.3, 1.2]), np.array([0.1, -0.2]), _ref([0.1, 1.0], [0.5, -0.4], [1.0, 2.0])),
    (np.array([0.5, 1.19]), np.array([0.05, -0.1]), _ref([0.1005, 0.9996], [0.51, -0.38], [1.1, 1.9])),
)


def test_anti_windup_holds_sigma_and_the_neuron_of_a_saturated_joint(planar2):
    # τ = 0 at t0 (S_q(t0) = 0); at t1 joint 1's command (about 29 N m) is beyond
    # tau_max = 5 N m and joint 2's is not, so the update over [t1, t2] leaves joint 1's σ and
    # neuron at their start values and moves joint 2's as without anti-windup.
    params = dict(kd=[30.0, 1.8], alpha=5.0, ki=0.01, gamma=10.0)
    held = nsmc.make_controller("neuro_sliding_mode", anti_windup=True, tau_max=[5.0, 100.0], **params)
    free = nsmc.make_controller("neuro_sliding_mode", **params)
    (q0, v0, r0), (q1, v1, r1) = TWO_STATES
    for c in (held, free):
        c.reset(planar2, 0.0, q0, v0, r0)
        c.compute(0.0, q0, v0, r0)
        tau1 = c.compute(1e-3, q1, v1, r1)
        if c is held:
            w1, sigma1 = c.adaline.weights[:, 0].copy(), c.sigma[0]
        c.compute(2e-3, q1, v1, r1)
    assert abs(tau1[0]) > 5.0 and abs(tau1[1]) < 100.0
    np.testing.assert_array_equal(held.adaline.weights[:, 0], w1)
    assert held.sigma[0] == sigma1
    np.testing.assert_allclose(held.adaline.weights[:, 1], free.adaline.weights[:, 1], rtol=1e-14)
    np.testing.assert_allclose(held.sigma[1], free.sigma[1], rtol=1e-14)
    assert np.abs(free.adaline.weights[:, 0] - w1).max() > 1e-6


def test_leakage_decays_the_weights_by_sigma_per_second(planar2):
    # σ-modification: over each period Ŵ ← Ŵ(1 − Tσ) − TΓ X S_rᵀ; the same steps with and
    # without leakage differ by exactly the decay of the weights they had.
    params = dict(kd=[30.0, 1.8], alpha=5.0, ki=0.01, gamma=10.0)
    leaky = nsmc.make_controller("neuro_sliding_mode", leakage=50.0, **params)
    plain = nsmc.make_controller("neuro_sliding_mode", **params)
    (q0, v0, r0), (q1, v1, r1) = TWO_STATES
    for c in (leaky, plain):
        c.reset(planar2, 0.0, q0, v0, r0)
        c.compute(0.0, q0, v0, r0)
        c.compute(1e-3, q1, v1, r1)
    w1 = plain.adaline.weights.copy()  # the same in both: Ŵ(t0) = 0 decays to 0
    np.testing.assert_allclose(leaky.adaline.weights, w1, rtol=1e-14)
    for c in (leaky, plain):
        c.compute(2e-3, q1, v1, r1)
    np.testing.assert_allclose(leaky.adaline.weights, plain.adaline.weights - 1e-3 * 50.0 * w1, rtol=1e-12, atol=1e-18)
    with pytest.raises(BadParameter, match="leakage must be >= 0"):
        nsmc.make_controller("neuro_sliding_mode", leakage=-1.0).reset(planar2, 0.0, q0, v0, r0)


def test_anti_windup_defaults_to_the_urdf_effort_limits(planar2):
    c = nsmc.make_controller("neuro_sliding_mode", anti_windup=True)
    c.reset(planar2, 0.0, np.zeros(2), np.zeros(2), _ref([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]))
    np.testing.assert_array_equal(c.tau_max, planar2.effort_limit)


def test_adaline_is_sized_from_n_and_the_input_set():
    for name in ("planar2", "ur5"):
        robot = nsmc.load_robot(name)
        q, v = robot.neutral(), np.zeros(robot.n)
        ref = _ref(q, v, v)
        for inputs, blocks in INPUT_SETS.items():
            for bias in (False, True):
                c = nsmc.make_controller("neuro_sliding_mode", inputs=inputs, bias=bias)
                c.reset(robot, 0.0, q, v, ref)
                assert c.adaline.shape == (len(blocks) * robot.n + bias, robot.n)
                assert c.compute(0.0, q, v, ref).shape == (robot.n,)


def test_friction_inputs_add_n_inputs_tanh_of_the_reference_velocity(planar2):
    q, v = np.array([0.2, 1.0]), np.array([0.05, -0.3])
    ref = _ref([0.25, 0.9], [0.1, -0.2], [0.0, 0.0])
    eq24 = {"inputs": "eq24", "bias": False}
    plain = nsmc.make_controller("neuro_sliding_mode", kd=[30.0, 1.8], ki=0.01, **eq24)
    rough = nsmc.make_controller(
        "neuro_sliding_mode", kd=[30.0, 1.8], ki=0.01, friction_inputs=True, friction_velocity=0.05, **eq24
    )
    for c in (plain, rough):
        c.reset(planar2, 0.0, q, v, ref)
        c.compute(0.0, q, v, ref)
    assert rough.adaline.shape == (5 * 2, 2) and plain.adaline.shape == (4 * 2, 2)
    _, _, x_plain, _ = plain._pending
    _, _, x_rough, _ = rough._pending
    v_r = x_plain[4:6]  # the eq24 blocks are q, v, v_r, a_cont
    np.testing.assert_array_equal(x_rough[:8], x_plain)
    np.testing.assert_array_equal(x_rough[8:], np.tanh(v_r / 0.05))
    with pytest.raises(BadParameter, match="friction_velocity must be > 0"):
        nsmc.make_controller("neuro_sliding_mode", friction_inputs=True, friction_velocity=0.0).reset(planar2, 0.0, q, v, ref)


def _after_one_period(robot, params: dict, **changed):
    """Two laws, ``params`` and ``params`` with ``changed``, each reset and stepped over one
    period from the same state (Ŵ advanced once): (plain, changed)."""
    q, v = np.array([0.2, 1.0]), np.array([0.05, -0.3])
    ref = _ref([0.25, 0.9], [0.1, -0.2], [0.3, -0.1])
    laws = nsmc.make_controller("neuro_sliding_mode", **params), nsmc.make_controller("neuro_sliding_mode", **params, **changed)
    for c in laws:
        c.reset(robot, 0.0, q, v, ref)
        c.compute(0.0, q, v, ref)
        c.compute(1e-3, q, v, ref)  # advances Ŵ over the first period
    return laws


def test_friction_weights_learn_at_their_own_rate(planar2):
    """friction_gamma Γ_f,j replaces Γ_j on neuron j's weights on the friction inputs (all n of
    them), and only there; a 0 keeps Γ_j."""
    params = {"kd": [30.0, 1.8], "ki": 0.01, "gamma": [2.0, 0.5], "friction_inputs": True}
    plain, fast = _after_one_period(planar2, params, friction_gamma=[300.0, 0.0])
    rows = slice(2 * 2, 3 * 2)  # q+a_cont (2n), then the n friction inputs, then the bias
    w_plain, w_fast = plain.adaline.weights, fast.adaline.weights
    assert np.all(w_plain[rows] != 0)
    np.testing.assert_allclose(w_fast[rows, 0], w_plain[rows, 0] * 300.0 / 2.0, rtol=1e-12)
    np.testing.assert_array_equal(w_fast[rows, 1], w_plain[rows, 1])  # 0: neuron 2 keeps Γ_2
    others = np.ones(w_plain.shape[0], dtype=bool)
    others[rows] = False
    np.testing.assert_array_equal(w_fast[others], w_plain[others])


def test_a_cont_rate_scales_every_neurons_rate_on_that_joints_q_cont_input(planar2):
    """a_cont_rate_k multiplies Γ_j on input q̈_cont,k for every neuron j (0: those weights stay 0),
    beside the friction rows' own rates, and nowhere else."""
    params = {"kd": [30.0, 1.8], "ki": 0.01, "gamma": [2.0, 0.5], "friction_inputs": True, "friction_gamma": [40.0, 0.0]}
    plain, scaled = _after_one_period(planar2, params, a_cont_rate=[0.0, 0.5])
    w_plain, w_scaled = plain.adaline.weights, scaled.adaline.weights
    a_cont = slice(2, 4)  # q+a_cont: q (n), q̈_cont (n), friction (n), bias
    assert np.all(w_plain[a_cont] != 0)
    np.testing.assert_array_equal(w_scaled[2], 0.0)
    np.testing.assert_allclose(w_scaled[3], 0.5 * w_plain[3], rtol=1e-12)
    others = np.ones(w_plain.shape[0], dtype=bool)
    others[a_cont] = False
    np.testing.assert_array_equal(w_scaled[others], w_plain[others])
    np.testing.assert_array_equal(scaled.input_factors, [1, 1, 0, 0.5, 1, 1, 1])


def test_v_r_gamma_replaces_gamma_on_the_v_r_inputs(planar2):
    """Input set q+v_r+a_cont: v_r_gamma Γ_v,j replaces Γ_j on neuron j's weights on the v_r block,
    and only there; where every neuron has one, those inputs leave Γ_j's input size."""
    params = {"kd": [30.0, 1.8], "ki": 0.01, "gamma": [2.0, 0.5], "inputs": "q+v_r+a_cont"}
    plain, own = _after_one_period(planar2, params, v_r_gamma=[300.0, 50.0])
    rows = slice(2, 4)  # q (n), v_r (n), q̈_cont (n), bias
    w_plain, w_own = plain.adaline.weights, own.adaline.weights
    assert np.all(w_plain[rows] != 0)
    np.testing.assert_allclose(w_own[rows], w_plain[rows] * np.array([300.0 / 2.0, 50.0 / 0.5]), rtol=1e-12)
    others = np.ones(w_plain.shape[0], dtype=bool)
    others[rows] = False
    np.testing.assert_array_equal(w_own[others], w_plain[others])
    np.testing.assert_array_equal(own.input_factors, [1, 1, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(plain.input_factors, np.ones(7))


def test_q_gamma_replaces_gamma_on_the_q_inputs_and_the_bias(planar2):
    """q_gamma Γ_q,j replaces Γ_j on neuron j's weights on the q block and the bias, and only
    there; where every neuron has one, those inputs leave Γ_j's input size."""
    params = {"kd": [30.0, 1.8], "ki": 0.01, "gamma": [2.0, 0.5]}
    plain, own = _after_one_period(planar2, params, q_gamma=[300.0, 50.0])
    rows = [0, 1, 4]  # q+a_cont: q (n), q̈_cont (n), bias
    w_plain, w_own = plain.adaline.weights, own.adaline.weights
    assert np.all(w_plain[rows] != 0)
    np.testing.assert_allclose(w_own[rows], w_plain[rows] * np.array([300.0 / 2.0, 50.0 / 0.5]), rtol=1e-12)
    np.testing.assert_array_equal(w_own[2:4], w_plain[2:4])
    np.testing.assert_array_equal(own.input_factors, [0, 0, 1, 1, 0])
    assert (
        own.has_posture_inputs()
        and not nsmc.make_controller("neuro_sliding_mode", inputs="reference", bias=False).has_posture_inputs()
    )


def test_law_does_not_read_the_model_dynamics(planar2):
    """Scrambling every inertial parameter of the model given to reset changes nothing."""
    ref = circle(planar2, duration=0.3, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    wrong = planar2.model.copy()
    for j in range(1, wrong.njoints):
        wrong.inertias[j] = pin.Inertia(7.0 * j, np.array([0.3, -0.2, 0.1]), np.diag([1.0, 2.0, 2.5]))
    wrong.gravity.linear = np.array([3.0, -4.0, 9.0])
    runs = []
    for model in (planar2, planar2.copy_with_model(wrong)):
        c = nsmc.make_controller("neuro_sliding_mode", kd=[30, 1.8], alpha=5, ki=0.01, gamma=10)
        runs.append(nsmc.simulate(planar2, c, ref, ref.q[0] + 0.3, controller_robot=model))
    np.testing.assert_array_equal(runs[0].tau, runs[1].tau)


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        ("kd", -1.0, "gain 'kd' must be positive"),
        ("alpha", [1.0, 2.0, 3.0], "gain 'alpha' needs 1 or 2 values"),
        ("ki", 0.0, "gain 'ki' must be positive"),
        ("gamma", [1.0, -1.0], "gain 'gamma' must be positive"),
    ],
)
def test_invalid_gains_name_the_gain(planar2, key, value, fragment):
    c = nsmc.make_controller("neuro_sliding_mode", **{key: value})
    q, v = planar2.neutral(), np.zeros(2)
    with pytest.raises(BadParameter, match=fragment):
        c.reset(planar2, 0.0, q, v, _ref(q, v, v))


def test_unknown_parameter_and_input_set_are_errors(planar2):
    with pytest.raises(BadParameter, match="did you mean kd"):
        nsmc.make_controller("neuro_sliding_mode", kdd=3.0)
    c = nsmc.make_controller("neuro_sliding_mode", inputs="bogus")
    q, v = planar2.neutral(), np.zeros(2)
    with pytest.raises(BadParameter, match="unknown input set 'bogus'"):
        c.reset(planar2, 0.0, q, v, _ref(q, v, v))


def test_scalar_gains_broadcast(planar2):
    c = nsmc.make_controller("neuro_sliding_mode", kd=7.0)
    q, v = planar2.neutral(), np.zeros(2)
    c.reset(planar2, 0.0, q, v, _ref(q, v, v))
    np.testing.assert_array_equal(c.kd, [7.0, 7.0])


def test_time_base_generator_reaches_its_bound():
    """With α_c = 0, ẏ = −α(t) y leaves (δ/(1+δ))^α0 of y at t_g (docs/method.md)."""
    alpha0, delta, t_g = 3.0, 1e-3, 1.5
    tbg = TimeBaseGenerator(t_g, np.array([alpha0]), np.array([0.0]), delta)
    t = np.linspace(0.0, t_g, 200001)
    alphas = np.array([tbg.alpha(ti)[0][0] for ti in t])
    log_ratio = -np.trapezoid(alphas, t)
    assert log_ratio == pytest.approx(alpha0 * np.log(delta / (1 + delta)), rel=1e-4)
    # α̇ is the derivative of α
    h = 1e-6
    for ti in (0.2, 0.7, 1.2):
        numeric = (tbg.alpha(ti + h)[0] - tbg.alpha(ti - h)[0]) / (2 * h)
        np.testing.assert_allclose(tbg.alpha(ti)[1], numeric, rtol=1e-5)
    assert tbg.alpha(2.0)[0][0] == 0.0 and tbg.alpha(2.0)[1][0] == 0.0


CASES = {
    # robot: (circle plane, centre, posture, gains) — gains of the experiment files
    "planar2": ("xy", (0.55, 0.0, 0.0), [-0.5, 1.5], dict(kd=[30.0, 1.8], alpha=5.0, ki=0.01, gamma=10.0)),
    "planar2_vertical": ("xz", (0.55, 0.0, 0.0), [-0.5, 1.5], dict(kd=[30.0, 1.8], alpha=5.0, ki=0.1, gamma=10.0)),
    "ur5": (
        "xy",
        (0.5039, 0.1092, 0.2437),
        [0.0, -1.2, 1.6, -1.9, -1.57, 0.0],
        dict(kd=[57.6, 90.5, 29.8, 8.44, 8.86, 0.60], alpha=5.0, ki=0.1, gamma=10.0),
    ),
    "panda": (
        "xy",
        (0.3840, 0.0, 0.4126),
        [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785],
        dict(kd=[33.9, 66.2, 43.4, 35.5, 1.11, 1.90, 0.234], alpha=5.0, ki=0.1, gamma=10.0),
    ),
}


@pytest.fixture(scope="module")
def circles():
    built = {}
    for name, (plane, centre, posture, _) in CASES.items():
        robot = nsmc.load_robot(name)
        built[name] = (robot, circle(robot, centre, 0.1, 2.5, 6.0, 1e-3, plane=plane, posture=posture))
    return built


# Measured shortfall, kept visible: with the 2n `state` set and no bias the vertical arm's
# error stays ultimately bounded near 2e-2 rad instead of converging (docs/method.md, the
# ablation table); a bias input, on by default, removes it.
KNOWN_SHORTFALLS = {("planar2_vertical", "state", False)}


@pytest.mark.parametrize(("inputs", "bias"), [("eq24", False), ("reference", False), ("state", False), ("q+a_cont", True)])
@pytest.mark.parametrize("name", list(CASES))
def test_tracking_converges_with_bounded_torque(circles, name, inputs, bias, request):
    if (name, inputs, bias) in KNOWN_SHORTFALLS:
        request.applymarker(pytest.mark.xfail(strict=True, reason="state inputs cannot learn gravity here (ablation)"))
    robot, ref = circles[name]
    gains = CASES[name][3]
    c = nsmc.make_controller("neuro_sliding_mode", inputs=inputs, bias=bias, **gains)
    q0 = pin.integrate(robot.model, ref.q[0], np.full(robot.n, 0.1))
    res = nsmc.simulate(robot, c, ref, q0)
    start = np.abs(res.e_q[0]).max()
    last_second = np.abs(res.e_q[res.t >= res.t[-1] - 1.0]).max()
    assert last_second < 0.2 * start, f"{name}/{inputs}: error {last_second:.3g} rad in the last second, {start:.3g} at the start"
    assert np.all(np.isfinite(res.tau_cmd))
    # bounded: the commanded torque never runs far past what the arm can deliver
    limit = np.where(np.isfinite(robot.effort_limit), robot.effort_limit, 100.0)
    assert np.all(np.abs(res.tau_cmd[res.t >= 1.0]) <= 2 * limit)
