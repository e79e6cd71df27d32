"""References sampled on the control grid: q_d (nq), q̇_d and q̈_d (nv), consistent.

Joint-space laws (quintic point-to-point, multi-sine) carry analytic derivatives. A
task-space circle is turned into joints by inverse kinematics solved to machine precision
at every sample (so q_d is a smooth function of time), and q̇_d, q̈_d are then taken by
fourth-order central differences in the tangent space, so the three always agree.

Every joint of a fixed-base arm is one-dimensional (revolute, prismatic or continuous), so
tangent differences add up along a path; sums of ``pin.difference`` unwrap continuous joints.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from nsmc.errors import BadParameter, BadReference
from nsmc.robots.robot import Robot

PLANES = {
    "xy": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "xz": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "yz": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
}

#: The paper's task: radius 0.1 m, one revolution per 2.5 s, centred at (0.55, 0) m.
PAPER_CIRCLE: dict[str, Any] = {"centre": (0.55, 0.0, 0.0), "radius": 0.1, "period": 2.5, "plane": "xy"}


@dataclasses.dataclass(frozen=True, eq=False)
class Reference:
    """A desired joint trajectory on the grid t_k = k T, k = 0..N.

    Attributes:
        t: sample times [s], shape (N+1,).
        q: desired configurations, shape (N+1, nq).
        v: desired velocities q̇_d [rad/s], shape (N+1, nv).
        a: desired accelerations q̈_d [rad/s²], shape (N+1, nv).
        p: desired end-effector position [m], shape (N+1, 3).
        kind: how it was built ('circle', 'quintic', 'multisine').
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    p: np.ndarray
    kind: str

    @property
    def dt(self) -> float:
        """Control period T [s]."""
        return float(self.t[1] - self.t[0])


def time_grid(duration: float, dt: float) -> np.ndarray:
    """t_k = k dt for k = 0..N, N = round(duration / dt)."""
    if not (dt > 0 and np.isfinite(dt)):
        raise BadParameter(f"control period must be positive, got {dt}")
    if not (duration > 0 and np.isfinite(duration)):
        raise BadParameter(f"duration must be positive, got {duration}")
    steps = int(round(duration / dt))
    return np.arange(steps + 1) * dt


def _ee_path(robot: Robot, q: np.ndarray) -> np.ndarray:
    return np.array([robot.ee_position(qk) for qk in q])


def _on_manifold(robot: Robot, q0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """q0 ⊕ u_k for every row of the tangent displacements u."""
    return np.array([pin.integrate(robot.model, q0, uk) for uk in u])


def _rates(robot: Robot, q0: np.ndarray, u: np.ndarray, du: np.ndarray, ddu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q̇_d, q̈_d) of q_d = q0 ⊕ u(t) from u's rates. For revolute, prismatic and continuous joints
    they are u̇ and ü. A planar or spherical joint's group does not commute, so its velocity is
    J(u) u̇ with J = ∂(q0 ⊕ u)/∂u (``pin.dIntegrate``, in the tangent space at q_d) and its
    acceleration J ü + J̇ u̇, J̇ = ∂J/∂u · u̇ by a central difference along u̇ (step 1e-4 [s]: error
    ~1e-8 of it)."""
    model = robot.model
    if all(j.nq == j.nv or (j.nq == 2 and j.nv == 1) for j in model.joints[1:]):
        return du, ddu

    def jacobian(x: np.ndarray) -> np.ndarray:
        return pin.dIntegrate(model, q0, x, pin.ArgumentPosition.ARG1)

    h = 1e-4
    v, a = np.empty_like(du), np.empty_like(ddu)
    for k, (uk, duk, dduk) in enumerate(zip(u, du, ddu, strict=True)):
        J = jacobian(uk)
        J_dot = (jacobian(uk + h * duk) - jacobian(uk - h * duk)) / (2 * h)
        v[k], a[k] = J @ duk, J @ dduk + J_dot @ duk
    return v, a


def _vector(value, n: int, what: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 else np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise BadParameter(f"{what} needs {n} values (one per DOF), got {arr.size}")
    return np.array(arr)


def _configuration(robot: Robot, q, what: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape != (robot.nq,):
        raise BadParameter(f"{what} needs {robot.nq} values (nq of {robot.name}), got {q.size}")
    return q


def quintic(robot: Robot, q_start, q_goal, move_time: float, duration: float, dt: float) -> Reference:
    """Point-to-point move with a quintic time law (rest to rest), held at the goal after.

    q_d(t) = q_start ⊕ s(t)·(q_goal ⊖ q_start), s = 10r³ − 15r⁴ + 6r⁵, r = t / move_time.
    """
    t = time_grid(duration, dt)
    q0 = _configuration(robot, q_start, "quintic start")
    q1 = _configuration(robot, q_goal, "quintic goal")
    if move_time <= 0:
        raise BadParameter(f"quintic move_time must be positive, got {move_time}")
    r = np.clip(t / move_time, 0.0, 1.0)[:, None]
    inside = (t < move_time)[:, None]
    s = 10 * r**3 - 15 * r**4 + 6 * r**5
    ds = np.where(inside, (30 * r**2 - 60 * r**3 + 30 * r**4) / move_time, 0.0)
    dds = np.where(inside, (60 * r - 180 * r**2 + 120 * r**3) / move_time**2, 0.0)
    delta = pin.difference(robot.model, q0, q1)
    q = _on_manifold(robot, q0, s * delta)
    v, a = _rates(robot, q0, s * delta, ds * delta, dds * delta)
    return Reference(t, q, v, a, _ee_path(robot, q), "quintic")


def multisine(
    robot: Robot,
    q_centre,
    amplitude,
    frequencies: Sequence[float],
    duration: float,
    dt: float,
    seed: int = 0,
) -> Reference:
    """Per joint, q_d = q_c ⊕ A/m Σ_j sin(2π f_j t + φ_ij), phases φ drawn with ``seed``."""
    t = time_grid(duration, dt)
    qc = _configuration(robot, q_centre, "multisine centre")
    amp = _vector(amplitude, robot.n, "multisine amplitude")
    freqs = np.asarray(frequencies, dtype=float)
    if freqs.ndim != 1 or freqs.size == 0 or np.any(freqs <= 0):
        raise BadParameter("multisine frequencies must be a non-empty list of positive numbers [Hz]")
    phases = np.random.default_rng(seed).uniform(0, 2 * np.pi, size=(robot.n, freqs.size))
    w = 2 * np.pi * freqs
    arg = w[None, None, :] * t[:, None, None] + phases[None, :, :]  # (N+1, n, m)
    scale = amp / freqs.size
    u = scale * np.sin(arg).sum(axis=2)
    du = scale * (w * np.cos(arg)).sum(axis=2)
    ddu = -scale * (w**2 * np.sin(arg)).sum(axis=2)
    q = _on_manifold(robot, qc, u)
    v, a = _rates(robot, qc, u, du, ddu)
    return Reference(t, q, v, a, _ee_path(robot, q), "multisine")


def circle_points(centre, radius: float, period: float, plane, t: np.ndarray) -> np.ndarray:
    """Points of a circle traversed counter-clockwise in its plane, from centre + r·u at t = 0."""
    if radius <= 0 or period <= 0:
        raise BadParameter(f"circle radius and period must be positive, got {radius} and {period}")
    centre = np.asarray(centre, dtype=float)
    if centre.shape != (3,) or not np.all(np.isfinite(centre)):
        raise BadParameter(f"circle centre needs 3 finite coordinates (x, y, z) [m], got {centre.tolist()}")
    if isinstance(plane, str):
        if plane not in PLANES:
            raise BadParameter(f"unknown circle plane '{plane}'; choose from {', '.join(PLANES)}")
        u, w = (np.array(x) for x in PLANES[plane])
    else:
        vectors = [np.asarray(x, dtype=float) for x in plane]
        if len(vectors) != 2 or any(x.shape != (3,) or not np.linalg.norm(x) > 0 for x in vectors):
            raise BadParameter(f"circle plane needs 'xy', 'xz', 'yz' or two non-zero 3-vectors, got {plane}")
        u, w = (x / np.linalg.norm(x) for x in vectors)
    theta = 2 * np.pi * t / period
    return centre + radius * (np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * w)


def solve_ik(robot: Robot, target: np.ndarray, q_guess: np.ndarray, posture: np.ndarray, tol: float = 1e-12) -> np.ndarray | None:
    """Configuration putting the end-effector frame at ``target`` [m], closest to ``posture``.

    Gauss-Newton on the position with the posture pulled in the Jacobian's null space; at the
    fixed point the residual is zero and the posture error is orthogonal to the null space,
    i.e. the KKT point of min ‖q ⊖ posture‖² s.t. p(q) = target, a smooth function of the target.
    Damped least squares (λ shrinking to 0) keeps the first steps bounded near singularities.
    Returns None when it does not converge.
    """
    q, converged = _ik(robot, target, q_guess, posture, tol)
    return q if converged else None


#: below this ratio of the smallest to the largest singular value (in the circle's plane) the
#: Jacobian counts as near singular in an IK failure's message
NEAR_SINGULAR = 0.05


def _ik(robot: Robot, target: np.ndarray, q_guess: np.ndarray, posture: np.ndarray, tol: float) -> tuple[np.ndarray, bool]:
    """solve_ik's iteration: (the converged configuration, True), or (the closest one it met, False)."""
    model, data, frame = robot.model, robot.data, robot.ee_frame_id
    q = q_guess.copy()
    damping = 1e-3
    closest, gap = q, float(np.inf)
    for _ in range(200):
        pin.framesForwardKinematics(model, data, q)
        err = target - data.oMf[frame].translation
        if np.linalg.norm(err) < gap:
            closest, gap = q, float(np.linalg.norm(err))
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        J_pinv = np.linalg.pinv(J, rcond=1e-10) if damping == 0 else J.T @ np.linalg.inv(J @ J.T + damping**2 * np.eye(3))
        null = np.eye(robot.n) - J_pinv @ J
        step = J_pinv @ err - null @ pin.difference(model, posture, q)
        q = pin.integrate(model, q, step)
        if np.linalg.norm(step) < tol:
            pin.framesForwardKinematics(model, data, q)
            residual = np.linalg.norm(target - data.oMf[frame].translation)
            if residual < 1e-9:
                return q, True
            return closest, False
        damping = 0.0 if np.linalg.norm(err) < 1e-4 else damping
    return closest, False


def _ik_failure(robot: Robot, target: np.ndarray, guess: np.ndarray, rest: np.ndarray, basis: np.ndarray) -> str:
    """Why the IK stopped short of ``target``: the conditioning of the Jacobian, in the circle's
    plane (rows ``basis``), where the iteration stopped, and how far off it was."""
    q, _ = _ik(robot, target, guess, rest, 1e-12)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    short = np.linalg.norm(target - robot.data.oMf[robot.ee_frame_id].translation)
    J = pin.computeFrameJacobian(robot.model, robot.data, q, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    sigma = np.linalg.svd(basis @ J, compute_uv=False)
    ratio = float(sigma.min() / sigma.max()) if sigma.max() > 0 else 0.0
    where = f"at the closest point the solver reached ({1e3 * short:.3g} mm short; smallest/largest singular value in the circle's plane {ratio:.2g})"
    if ratio < NEAR_SINGULAR:
        return (
            f"the Jacobian is near singular {where}: the circle leaves the workspace, or the posture sits at a singularity"
            " (arm stretched out or folded): move the centre, lower the radius or change the posture"
        )
    return f"the circle leaves the workspace or the posture picks a bad branch (the Jacobian is well conditioned {where})"


def circle(
    robot: Robot,
    centre,
    radius: float,
    period: float,
    duration: float,
    dt: float,
    plane="xy",
    posture=None,
) -> Reference:
    """End effector on a circle, converted to joints by inverse kinematics at every sample.

    Args:
        centre: circle centre in the world [m]; radius [m]; period: one revolution [s].
        plane: 'xy', 'xz', 'yz' or two spanning vectors (u, w).
        posture: IK seed and rest configuration (nq); picks the branch (elbow up/down) and,
            for redundant arms, the null-space posture. Default: the neutral configuration.
    """
    t = time_grid(duration, dt)
    pad = 3  # samples beyond both ends so the central differences need no one-sided stencils
    t_ext = np.arange(-pad, t.size + pad) * dt
    points = circle_points(centre, radius, period, plane, t_ext)
    rest = robot.neutral() if posture is None else _configuration(robot, posture, "circle posture")
    q_ext = np.empty((t_ext.size, robot.nq))
    guess = rest
    # Solve from the start point outwards in both directions, each from its neighbour.
    order = list(range(pad, t_ext.size)) + list(range(pad - 1, -1, -1))
    for k in order:
        if k == pad - 1:
            guess = q_ext[pad]
        q_k = solve_ik(robot, points[k], guess, rest)
        if q_k is None:
            x, y, z = points[k]
            basis = np.linalg.svd(points - points.mean(axis=0))[2][:2]  # the circle's plane
            raise BadReference(
                f"inverse kinematics fails for frame '{robot.ee_frame}' of {robot.name} at t = {t_ext[k]:.3f} s, "
                f"point ({x:.3f}, {y:.3f}, {z:.3f}) m: {_ik_failure(robot, points[k], guess, rest, basis)}"
            )
        q_ext[k] = guess = q_k
    u = np.vstack(
        [np.zeros(robot.n), np.cumsum([pin.difference(robot.model, a, b) for a, b in zip(q_ext[:-1], q_ext[1:])], axis=0)]
    )

    def shift(k: int) -> np.ndarray:  # u at t_j + k dt for every j on the grid
        return u[pad + k : u.shape[0] - pad + k]

    v = (8 * (shift(1) - shift(-1)) - (shift(2) - shift(-2))) / (12 * dt)
    a = (-shift(2) + 16 * shift(1) - 30 * shift(0) + 16 * shift(-1) - shift(-2)) / (12 * dt**2)
    return Reference(t, q_ext[pad:-pad], v, a, points[pad:-pad], "circle")
