"""nsmc.control.regressor: π, its unit scales and the two-velocity regressor of Slotine–Li.

Y(q, q̇, w, a) π must equal H(q) a + C(q, q̇) w + g(q) with Pinocchio's Christoffel-consistent
C (computeCoriolisMatrix) for random states and random dynamic parameters.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import nsmc
from nsmc.control.regressor import ReferenceRegressor, dynamic_parameters, parameter_scales


def _random_parameters(model: pin.Model, rng: np.random.Generator) -> pin.Model:
    """A copy of ``model`` with every body's mass, centre of mass and inertia drawn anew."""
    out = model.copy()
    for j in range(1, out.njoints):
        A = rng.normal(size=(3, 3))
        inertia = A @ A.T + 0.05 * np.eye(3)  # positive definite
        out.inertias[j] = pin.Inertia(rng.uniform(0.1, 10.0), rng.normal(scale=0.2, size=3), inertia)
    return out


@pytest.mark.parametrize("robot_name", ["planar2", "planar2_vertical", "ur5"])
def test_two_velocity_regressor_is_h_a_plus_c_w_plus_g(robot_name):
    robot = nsmc.load_robot(robot_name)
    rng = np.random.default_rng(7)
    for _ in range(3):
        model = _random_parameters(robot.model, rng)
        data = model.createData()
        Y = ReferenceRegressor(model)
        pi = dynamic_parameters(model)
        for _ in range(10):
            q = pin.randomConfiguration(model)
            v, w, a = (rng.normal(scale=2.0, size=model.nv) for _ in range(3))
            H = pin.crba(model, data, q)
            H = np.triu(H) + np.triu(H, 1).T
            C = pin.computeCoriolisMatrix(model, data, q, v).copy()
            g = pin.computeGeneralizedGravity(model, data, q)
            expected = H @ a + C @ w + g
            np.testing.assert_allclose(Y(q, v, w, a) @ pi, expected, rtol=0, atol=1e-10)
            # with w = q̇ it is the one-velocity regressor (rnea)
            np.testing.assert_allclose(Y(q, v, v, a) @ pi, pin.rnea(model, data, q, v, a), rtol=0, atol=1e-10)


def test_christoffel_matrix_makes_h_dot_minus_2c_skew():
    """The C that the regressor reproduces is the one of the passivity property."""
    robot = nsmc.load_robot("ur5")
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(3)
    q, v = pin.randomConfiguration(model), rng.normal(size=model.nv)
    pin.computeCoriolisMatrix(model, data, q, v)
    C = data.C.copy()
    h = 1e-6
    H = [
        np.triu(m) + np.triu(m, 1).T for m in (pin.crba(model, data, pin.integrate(model, q, s * h * v)).copy() for s in (1, -1))
    ]
    H_dot = (H[0] - H[1]) / (2 * h)
    N = H_dot - 2 * C
    np.testing.assert_allclose(N, -N.T, atol=1e-6)


def test_parameter_scales_are_in_each_parameters_unit():
    robot = nsmc.load_robot("planar2")
    s = parameter_scales(robot.model).reshape(-1, 10)
    for j, body in enumerate(robot.model.inertias[1:]):
        m, length = s[j, 0], s[j, 1] / s[j, 0]
        assert m == pytest.approx(body.mass)
        np.testing.assert_allclose(s[j, 1:4], m * length)
        np.testing.assert_allclose(s[j, 4:], m * length**2)
        trace = np.trace(body.inertia) + 2 * body.mass * body.lever @ body.lever  # about the joint origin
        assert length == pytest.approx(np.sqrt(trace / (2 * body.mass)))


def test_a_massless_body_still_gets_a_positive_scale():
    robot = nsmc.load_robot("planar2")
    model = robot.model.copy()
    model.inertias[2] = pin.Inertia.Zero()
    s = parameter_scales(model).reshape(-1, 10)
    assert np.all(s[1] > 0)
    assert s[1, 0] == pytest.approx(0.01 * robot.model.inertias[1].mass)
