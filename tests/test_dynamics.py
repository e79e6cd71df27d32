"""The plant's dynamics: Pinocchio against the analytic 2-link arm, forward dynamics against
H⁻¹(τ − b), the skew symmetry of Ḣ − 2C, and energy conservation of the simulator's integrator.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from laws import ZeroTorque

import nsmc

REPO = Path(__file__).resolve().parents[1]
CHAIN = REPO / "tests" / "data" / "chain_continuous_prismatic.urdf"

# The paper's arm (docs/method.md): I1, I2 about each link's COM, around the joint axis.
M1, M2, L1, LC1, LC2, I1, I2 = 7.19, 1.89, 0.5, 0.19, 0.12, 0.02, 0.016
G0 = 9.81


def analytic_H(q: np.ndarray) -> np.ndarray:
    c2 = np.cos(q[1])
    h11 = M1 * LC1**2 + I1 + M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * c2) + I2
    h12 = M2 * (LC2**2 + L1 * LC2 * c2) + I2
    h22 = M2 * LC2**2 + I2
    return np.array([[h11, h12], [h12, h22]])


def analytic_C(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Christoffel-symbol Coriolis matrix, h = −m2 l1 lc2 sin q2."""
    h = -M2 * L1 * LC2 * np.sin(q[1])
    return np.array([[h * v[1], h * (v[0] + v[1])], [-h * v[0], 0.0]])


def analytic_V_vertical(q: np.ndarray) -> float:
    """Potential energy of planar2_vertical (base rolled +90° about x: link direction
    (cos q1, 0, sin q1) in the world, so a positive q1 lifts the arm towards +z)."""
    return G0 * ((M1 * LC1 + M2 * L1) * np.sin(q[0]) + M2 * LC2 * np.sin(q[0] + q[1]))


def analytic_g_vertical(q: np.ndarray) -> np.ndarray:
    """∂V/∂q of :func:`analytic_V_vertical`."""
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return G0 * np.array([(M1 * LC1 + M2 * L1) * c1 + M2 * LC2 * c12, M2 * LC2 * c12])


def crba_full(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """pin.crba fills the upper triangle only: symmetrise it."""
    H = pin.crba(model, data, q).copy()
    return np.triu(H) + np.triu(H, 1).T


def random_states(robot: nsmc.Robot, count: int, seed: int):
    """Reproducible (q, q̇, τ) draws: each coordinate within its joint's limits, a continuous joint's
    angle anywhere on its circle. (pin.randomConfiguration draws from Pinocchio's own generator,
    which numpy's seed does not reach and which other tests in the same process move.)"""
    rng = np.random.default_rng(seed)
    model = robot.model
    for _ in range(count):
        u = np.empty(model.nv)
        for joint in model.joints[1:]:
            iq, iv, nq, nv = joint.idx_q, joint.idx_v, joint.nq, joint.nv
            lower, upper = model.lowerPositionLimit[iq : iq + nq], model.upperPositionLimit[iq : iq + nq]
            bounded = nq == nv and np.all(upper - lower < 1e10)  # False for ±inf or ±the largest float too
            u[iv : iv + nv] = rng.uniform(lower, upper) if bounded else rng.uniform(-np.pi, np.pi, nv)
        q = pin.integrate(model, pin.neutral(model), u)  # u itself for revolute and prismatic joints
        yield q, rng.uniform(-2.0, 2.0, robot.n), rng.uniform(-5.0, 5.0, robot.n)


@pytest.fixture(scope="module")
def planar2() -> nsmc.Robot:
    return nsmc.load_robot("planar2")


@pytest.fixture(scope="module")
def vertical() -> nsmc.Robot:
    return nsmc.load_robot("planar2_vertical")


@pytest.fixture(scope="module")
def ur5() -> nsmc.Robot:
    return nsmc.load_robot("ur5")


# --- analytic 2-link -------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["planar2", "planar2_vertical"])
def test_mass_matrix_and_coriolis_match_analytic(name):
    robot = nsmc.load_robot(name)
    model, data = robot.model, robot.data
    rng = np.random.default_rng(1)
    for _ in range(10):
        q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        H = crba_full(model, data, q)
        np.testing.assert_allclose(H, analytic_H(q), rtol=0, atol=1e-10)
        Cv = pin.nonLinearEffects(model, data, q, v) - pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(Cv, analytic_C(q, v) @ v, rtol=0, atol=1e-10)
        C = pin.computeCoriolisMatrix(model, data, q, v)
        np.testing.assert_allclose(C, analytic_C(q, v), rtol=0, atol=1e-10)


def test_horizontal_arm_has_no_gravity_torque(planar2):
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 2)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(planar2.model, planar2.data, q), 0.0, atol=1e-12)


def test_vertical_arm_gravity_is_the_gradient_of_potential_energy(vertical):
    """The sign of g(q) comes from a finite difference of Pinocchio's own potential energy."""
    model, data = vertical.model, vertical.data
    rng = np.random.default_rng(3)
    eps = 1e-6
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 2)
        V = pin.computePotentialEnergy(model, data, q)
        assert V == pytest.approx(analytic_V_vertical(q), abs=1e-10)
        grad = np.array(
            [
                (pin.computePotentialEnergy(model, data, q + eps * e) - pin.computePotentialEnergy(model, data, q - eps * e))
                / (2 * eps)
                for e in np.eye(2)
            ]
        )
        g = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(g, analytic_g_vertical(q), rtol=0, atol=1e-10)
        np.testing.assert_allclose(grad, g, rtol=0, atol=1e-7)  # O(eps²) + roundoff ~1e-9
        np.testing.assert_allclose(pin.rnea(model, data, q, np.zeros(2), np.zeros(2)), g, atol=1e-10)
    # Arm stretched along +x (q = 0): gravity pulls it down, which is a negative rotation
    # about -y, so the torque holding it, g1 = g0 ((m1 lc1 + m2 l1) + m2 lc2), is positive.
    g_flat = pin.computeGeneralizedGravity(model, data, np.zeros(2))
    assert g_flat[0] == pytest.approx(G0 * (M1 * LC1 + M2 * L1 + M2 * LC2), abs=1e-10) and g_flat[0] > 0


# --- forward dynamics ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["planar2", "ur5", "panda", "double_pendulum_continuous", str(CHAIN)])
def test_aba_is_inverse_of_mass_matrix(name):
    robot = nsmc.load_robot(name)
    model, data = robot.model, robot.data
    if name == str(CHAIN) or name == "double_pendulum_continuous":
        assert robot.nq > robot.n
    for q, v, tau in random_states(robot, 8, seed=4):
        H = crba_full(model, data, q)
        b = pin.nonLinearEffects(model, data, q, v)
        expected = np.linalg.solve(H, tau - b)
        a = pin.aba(model, data, q, v, tau)
        np.testing.assert_allclose(a, expected, rtol=1e-9, atol=1e-9 * (1 + np.abs(expected).max()))
        # and back: rnea(q, v, aba(q, v, τ)) = τ
        np.testing.assert_allclose(pin.rnea(model, data, q, v, a), tau, atol=1e-9)


# --- skew symmetry ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["planar2", "ur5"])
def test_Hdot_minus_2C_is_skew_symmetric(name):
    robot = nsmc.load_robot(name)
    model, data = robot.model, robot.data
    eps = 1e-6
    for q, v, _ in random_states(robot, 8, seed=5):
        # Ḣ along the motion: central difference of H(q ⊕ ε q̇) in time.
        H_plus = crba_full(model, data, pin.integrate(model, q, eps * v))
        H_minus = crba_full(model, data, pin.integrate(model, q, -eps * v))
        H_dot = (H_plus - H_minus) / (2 * eps)
        C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        N = H_dot - 2 * C
        scale = np.abs(H_dot).max() + np.abs(C).max()
        # the central difference's own rounding, about ε|H|/eps, beside the identity's 1e-7 of scale
        rounding = 10 * np.finfo(float).eps * np.abs(H_plus).max() / eps
        assert np.abs(N + N.T).max() < 1e-7 * scale + rounding, f"{name}: Ḣ − 2C is not skew at q = {q}"
        # The same C reproduces the bias: C q̇ + g = nonLinearEffects.
        b = pin.nonLinearEffects(model, data, q, v)
        np.testing.assert_allclose(C @ v + pin.computeGeneralizedGravity(model, data, q), b, atol=1e-10)


# --- energy conservation of the integrator ---------------------------------------------------
def free_motion(robot: nsmc.Robot, q0, v0, integrator: str, duration: float = 2.0, dt: float = 1e-3):
    """(energy drift / max kinetic energy, result) of a zero-torque run without damping/friction."""
    model = robot.model.copy()
    model.damping[:] = 0.0
    model.upperDryFrictionLimit[:] = 0.0
    model.lowerDryFrictionLimit[:] = 0.0
    conservative = robot.copy_with_model(model)
    assert not np.any(conservative.damping) and not np.any(conservative.friction)
    q0 = np.asarray(q0, dtype=float)
    ref = nsmc.quintic(conservative, q0, q0, duration / 2, duration, dt)  # unused by the law
    result = nsmc.simulate(
        conservative, ZeroTorque(), ref, q0, v0=np.asarray(v0, float), options=nsmc.SimOptions(integrator, substeps=1)
    )
    data = model.createData()
    kinetic = np.array([pin.computeKineticEnergy(model, data, q, v) for q, v in zip(result.q, result.v)])
    potential = np.array([pin.computePotentialEnergy(model, data, q) for q in result.q])
    energy = kinetic + potential
    # Normalise by the energy actually exchanged (the potential's zero is arbitrary).
    return np.abs(energy - energy[0]).max() / kinetic.max(), result


ENERGY_CASES = {
    "planar2_vertical": ([0.3, -0.5], [1.0, -2.0]),
    "ur5": ([0.3, -1.0, 1.2, -0.5, 0.7, 0.2], [0.5, -0.3, 0.4, 1.0, -0.8, 0.6]),
}


@pytest.mark.parametrize("name", list(ENERGY_CASES))
def test_rk4_conserves_energy(name):
    robot = nsmc.load_robot(name)
    q0, v0 = ENERGY_CASES[name]
    drift_rk4, result = free_motion(robot, q0, v0, "rk4")
    assert not result.partial and result.t[-1] == pytest.approx(2.0)
    assert np.abs(result.v).max() > 5.0  # the arm really falls/swings: a non-trivial test
    assert drift_rk4 < 1e-6, f"{name}: RK4 energy drift {drift_rk4:.2e}"
    drift_euler, _ = free_motion(robot, q0, v0, "euler")
    assert drift_euler > 10 * drift_rk4, f"{name}: semi-implicit Euler drift {drift_euler:.2e} vs RK4 {drift_rk4:.2e}"
