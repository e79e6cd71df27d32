"""References: q_d, q̇_d, q̈_d consistent by finite differences on the manifold, the circle's
forward kinematics on the circle, and a clear error when inverse kinematics fails.

Tolerances. With u(t) the tangent coordinates of q_d (every joint here is one-dimensional, so
sums of ``pin.difference`` unwrap them), the central differences on the grid satisfy

    (q_{k+1} ⊖ q_{k−1}) / 2T − u̇(t_k) = T²/6 · u⃛(ξ),
    ((q_{k+1} ⊖ q_k) − (q_k ⊖ q_{k−1})) / T² − ü(t_k) = T²/12 · u⁗(ξ'),

so the tolerance is T²/6 · max|u⃛| (resp. T²/12 · max|u⁗|), taken with a 1.5 safety factor,
plus a rounding term (q_d is accurate to about 1e-13 in tangent coordinates, which the
differences amplify by 1/T and 4/T²). The derivative bounds are analytic for the quintic and
the multisine; for the circle they are estimated from q_d alone with wide stencils (step 10 T),
never from the q̇_d, q̈_d under test.
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

import nsmc
from nsmc.errors import BadReference
from nsmc.sim.reference import PAPER_CIRCLE, PLANES, circle_points

DT = 1e-3
Q_ROUND = 1e-13  # accuracy of q_d in tangent coordinates [rad]


def tangent_path(robot: nsmc.Robot, q: np.ndarray) -> np.ndarray:
    """u_k = Σ_{j<k} (q_{j+1} ⊖ q_j): unwrapped coordinates of the path, u_0 = 0."""
    steps = np.array([pin.difference(robot.model, a, b) for a, b in zip(q[:-1], q[1:])])
    return np.vstack([np.zeros(robot.n), np.cumsum(steps, axis=0)])


def fd_errors(robot: nsmc.Robot, ref: nsmc.Reference) -> tuple[np.ndarray, np.ndarray]:
    """|central FD − q̇_d| and |second FD − q̈_d| at the interior samples k = 1..N−1."""
    T = ref.dt
    d = np.array([pin.difference(robot.model, a, b) for a, b in zip(ref.q[:-1], ref.q[1:])])
    v_fd = (d[1:] + d[:-1]) / (2 * T)
    a_fd = (d[1:] - d[:-1]) / T**2
    return np.abs(v_fd - ref.v[1:-1]), np.abs(a_fd - ref.a[1:-1])


def tolerances(d3: np.ndarray, d4: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(velocity, acceleration) tolerances from bounds of |u⃛| and |u⁗| (see module doc)."""
    tol_v = 1.5 * T**2 / 6 * d3 + Q_ROUND / T
    tol_a = 1.5 * T**2 / 12 * d4 + 4 * Q_ROUND / T**2
    return tol_v, tol_a


def estimated_bounds(robot: nsmc.Robot, ref: nsmc.Reference, stride: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """max |u⃛|, |u⁗| per DOF from q_d alone (central stencils with step H = stride·T)."""
    u = tangent_path(robot, ref.q)[::stride]
    H = stride * ref.dt
    d3 = (u[4:] - 2 * u[3:-1] + 2 * u[1:-3] - u[:-4]) / (2 * H**3)
    d4 = (u[4:] - 4 * u[3:-1] + 6 * u[2:-2] - 4 * u[1:-3] + u[:-4]) / H**4
    return np.abs(d3).max(axis=0), np.abs(d4).max(axis=0)


def assert_consistent(robot, ref, d3, d4, skip=()):
    """FD residuals within the tolerances at every interior sample but those in ``skip``."""
    err_v, err_a = fd_errors(robot, ref)
    keep = np.ones(ref.t.size, dtype=bool)
    keep[list(skip)] = False
    res_v, res_a = err_v[keep[1:-1]].max(axis=0), err_a[keep[1:-1]].max(axis=0)
    tol_v, tol_a = tolerances(d3, d4, ref.dt)
    assert np.all(res_v <= tol_v), f"q̇_d off its finite difference by {res_v} (tolerance {tol_v})"
    assert np.all(res_a <= tol_a), f"q̈_d off its finite difference by {res_a} (tolerance {tol_a})"
    # The tolerance must be tight compared to what a one-sample shift or a wrong scale gives.
    assert tol_v.max() < 1e-3 * np.abs(ref.v).max()
    assert tol_a.max() < 1e-3 * np.abs(ref.a).max()


# --- joint-space laws ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def planar2() -> nsmc.Robot:
    return nsmc.load_robot("planar2")


@pytest.fixture(scope="module")
def pendulum() -> nsmc.Robot:
    robot = nsmc.load_robot("double_pendulum_continuous")
    assert (robot.nq, robot.n) == (4, 2)
    return robot


def test_quintic_is_consistent_and_rest_to_rest(planar2):
    q0, q1, move = np.array([0.2, -0.4]), np.array([1.5, 0.9]), 1.5
    ref = nsmc.quintic(planar2, q0, q1, move, 2.0, DT)
    delta = np.abs(q1 - q0)
    # s''' is largest at r = 0 (60 / M³), s'''' at r = 0 or 1 (360 / M⁴).
    k_end = int(round(move / DT))
    assert_consistent(planar2, ref, 60 / move**3 * delta, 360 / move**4 * delta, skip=[k_end])
    # At t = M the jerk jumps from 60 Δ/M³ to 0: there the second difference is only first
    # order, off by T/6 · jump (Taylor expansion on each side).
    _, err_a = fd_errors(planar2, ref)
    jump = 60 / move**3 * delta
    assert np.all(err_a[k_end - 1] <= 1.01 * DT / 6 * jump + 4 * Q_ROUND / DT**2)
    np.testing.assert_allclose(ref.q[0], q0, atol=1e-15)
    np.testing.assert_allclose(ref.q[-1], q1, atol=1e-12)
    np.testing.assert_allclose(ref.v[[0, -1]], 0.0, atol=1e-15)
    hold = ref.t >= move
    np.testing.assert_allclose(ref.q[hold], np.broadcast_to(q1, (hold.sum(), 2)), atol=1e-12)
    # Peak speed of the quintic law: 15/8 · Δ / M at mid-move.
    np.testing.assert_allclose(np.abs(ref.v).max(axis=0), 15 / 8 * delta / move, rtol=1e-5)
    np.testing.assert_allclose(ref.p, [planar2.ee_position(q) for q in ref.q], atol=1e-15)


def multisine_bounds(amplitude, frequencies) -> tuple[np.ndarray, np.ndarray]:
    w = 2 * np.pi * np.asarray(frequencies)
    a = np.asarray(amplitude) / w.size
    return a * np.sum(w**3), a * np.sum(w**4)


def test_multisine_is_consistent(planar2):
    amp, freqs = np.array([0.4, 0.7]), [0.3, 0.8, 1.7]
    ref = nsmc.multisine(planar2, [0.1, 0.5], amp, freqs, 3.0, DT, seed=3)
    assert_consistent(planar2, ref, *multisine_bounds(amp, freqs))
    # Same seed, same phases; another seed, other phases.
    again = nsmc.multisine(planar2, [0.1, 0.5], amp, freqs, 3.0, DT, seed=3)
    other = nsmc.multisine(planar2, [0.1, 0.5], amp, freqs, 3.0, DT, seed=4)
    np.testing.assert_array_equal(again.q, ref.q)
    assert np.abs(other.q - ref.q).max() > 0.05


def test_multisine_on_continuous_joints_wraps_on_the_manifold(pendulum):
    """Centre near ±π with 1.5 rad amplitude: the angles cross the cos/sin cut many times."""
    centre = pin.integrate(pendulum.model, pendulum.neutral(), np.array([3.0, -3.0]))
    amp, freqs = 1.5, [0.4, 1.1]
    ref = nsmc.multisine(pendulum, centre, amp, freqs, 3.0, DT, seed=1)
    assert ref.q.shape == (ref.t.size, 4) and ref.v.shape == ref.a.shape == (ref.t.size, 2)
    # Every sample is on the manifold: (cos θ, sin θ) of unit norm for both joints.
    np.testing.assert_allclose(np.hypot(ref.q[:, 0], ref.q[:, 1]), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(ref.q[:, 2], ref.q[:, 3]), 1.0, atol=1e-12)
    angle = np.arctan2(ref.q[:, 1], ref.q[:, 0])
    assert np.any(np.abs(np.diff(angle)) > np.pi), "the test must cross the ±π cut"
    assert_consistent(pendulum, ref, *multisine_bounds(np.full(2, amp), freqs))


# --- task-space circle -----------------------------------------------------------------------
def check_circle(robot, ref, centre, radius, period, plane):
    points = circle_points(centre, radius, period, plane, ref.t)
    fk = np.array([robot.ee_position(q) for q in ref.q])
    assert np.abs(fk - points).max() < 1e-9, "forward kinematics of q_d leaves the circle"
    np.testing.assert_allclose(ref.p, points, atol=1e-15)
    assert_consistent(robot, ref, *estimated_bounds(robot, ref))
    check_cartesian_rates(robot, ref, radius, period, plane)


def check_cartesian_rates(robot, ref, radius, period, plane):
    """J q̇_d = ṗ_d and J q̈_d + J̇ q̇_d = p̈_d against the circle's analytic rates.

    q̇_d, q̈_d come from 4th-order differences of q_d: truncation T⁴/30·|q⁽⁵⁾| and T⁴/90·|q⁽⁶⁾|
    (~1e-11 here) and rounding (~ε/T for q̇, ~16ε/T² ≈ 1e-9 for q̈, ε ~ 1e-16 the accuracy of q_d).
    A 2nd-order difference would leave T²/6·r ω³ ≈ 1e-7 m/s and T²/12·r ω⁴ ≈ 3e-7 m/s²,
    above these tolerances.
    """
    u, w = (np.array(x) for x in PLANES[plane])
    omega = 2 * np.pi / period
    theta = omega * ref.t
    p_dot = radius * omega * (-np.sin(theta)[:, None] * u + np.cos(theta)[:, None] * w)
    p_ddot = -radius * omega**2 * (np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * w)
    model, data, frame = robot.model, robot.model.createData(), robot.ee_frame_id
    vel, acc = np.empty_like(p_dot), np.empty_like(p_ddot)
    for k in range(ref.t.size):
        pin.forwardKinematics(model, data, ref.q[k], ref.v[k], ref.a[k])
        vel[k] = pin.getFrameVelocity(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
        acc[k] = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear
    assert np.abs(vel - p_dot).max() < 1e-10, np.abs(vel - p_dot).max()
    assert np.abs(acc - p_ddot).max() < 1e-8, np.abs(acc - p_ddot).max()


def test_paper_circle_on_planar2(planar2):
    ref = nsmc.circle(planar2, duration=3.0, dt=DT, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    check_circle(planar2, ref, PAPER_CIRCLE["centre"], PAPER_CIRCLE["radius"], PAPER_CIRCLE["period"], "xy")
    # The posture picks the branch: the elbow stays on the positive side the whole time.
    assert np.all(ref.q[:, 1] > 0)
    # Periodic: one revolution later the joints are back (2.5 s = 2500 samples).
    np.testing.assert_allclose(ref.q[2500], ref.q[0], atol=1e-9)


ARMS = {
    # robot: (comfortable posture, plane of the circle)
    "ur5": ([0.0, -1.2, 1.5, -1.9, -1.57, 0.0], "yz"),
    "panda": ([0.0, -0.5, 0.0, -2.2, 0.0, 1.9, 0.8], "xz"),
}


@pytest.mark.parametrize("name", list(ARMS))
def test_circle_on_an_arm(name):
    robot = nsmc.load_robot(name)
    posture, plane = ARMS[name]
    radius, period = 0.08, 2.0
    start = robot.ee_position(np.array(posture, dtype=float))
    centre = start - radius * np.array(PLANES[plane][0])  # the circle starts at the posture's EE
    ref = nsmc.circle(robot, centre, radius, period, duration=1.5, dt=DT, plane=plane, posture=posture)
    assert np.abs(pin.difference(robot.model, np.array(posture, float), ref.q[0])).max() < 1e-6
    check_circle(robot, ref, centre, radius, period, plane)


def test_circle_outside_the_workspace_names_time_and_point(planar2):
    """Centre (0, 0.6), radius 0.3: starts inside the 0.85 m reach, leaves it near t ≈ 0.34 s."""
    centre, radius, period = (0.0, 0.6, 0.0), 0.3, 2.5
    with pytest.raises(BadReference) as info:
        nsmc.circle(planar2, centre, radius, period, duration=2.0, dt=DT, posture=[-0.5, 1.5])
    message = str(info.value)
    assert "planar2" in message and "'tool'" in message
    found = re.search(r"t = (-?\d+\.\d+) s, point \((-?\d+\.\d+), (-?\d+\.\d+), (-?\d+\.\d+)\) m", message)
    assert found, message
    t_fail = float(found.group(1))
    point = np.array([float(x) for x in found.group(2, 3, 4)])
    # The point named is the circle's point at the time named, and it is (almost) out of reach.
    np.testing.assert_allclose(point, circle_points(centre, radius, period, "xy", np.array([t_fail]))[0], atol=2e-3)
    assert 0.2 < t_fail < 0.4
    assert np.linalg.norm(point) > 0.84


def test_ik_failure_says_whether_the_jacobian_is_near_singular(planar2):
    """Beyond the 0.85 m reach the closest the solver gets is the arm stretched out: singular.
    Within reach but on a bad branch it is not: the message says which."""
    with pytest.raises(BadReference) as info:
        nsmc.circle(planar2, (0.85, 0.0, 0.0), 0.1, 2.5, duration=0.05, dt=DT, posture=[0.3, 1.2])
    message = str(info.value)
    assert "the Jacobian is near singular at the closest point the solver reached" in message
    found = re.search(r"\(([\d.]+) mm short; smallest/largest singular value in the circle's plane ([\d.e-]+)\)", message)
    assert found, message
    assert 90 < float(found.group(1)) < 110  # 0.95 m asked, 0.85 m reached
    assert float(found.group(2)) < 0.05
