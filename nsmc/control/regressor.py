"""The linear-in-parameters form of the rigid-body dynamics that adaptive laws estimate.

π stacks each moving body's 10 dynamic parameters (Pinocchio's ``Inertia.toDynamicParameters``
order: m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz, the inertia about the joint
frame's origin), which is the column order of ``pin.computeJointTorqueRegressor``:
Y(q, q̇, q̈) π = H(q) q̈ + C(q, q̇) q̇ + g(q).

Slotine–Li needs the two-velocity regressor Y(q, q̇, w, a) π = H(q) a + C(q, q̇) w + g(q)
with C the Christoffel-consistent matrix (Ḣ − 2C skew, Pinocchio's ``computeCoriolisMatrix``).
Its entries C_ik = Σ_j Γ_ijk q̇_j with Christoffel symbols Γ_ijk symmetric in (j, k), so
C(q, v) w is a symmetric bilinear form in (v, w) and polarisation recovers it from the
one-velocity regressor: with u = (v + w)/2, d = (v − w)/2,
C(u) u − C(d) d = C(v) w. Hence

    Y(q, v, w, a) = Y(q, u, a) − Y₀(q, d, 0)

where Y₀ is the regressor of the same model without gravity (Y₀(q, d, 0) π = C(d) d: the
difference keeps g once). Two O(n) regressor passes; chosen over building C from
``computeCoriolisMatrix`` column by column because it stays in the regressor's own parameter
space, with no 10-column derivative per body to write by hand. (Before, the second pass was
Y(q, d, 0) with gravity and a third, Y(q, 0, 0), put g back: the same Y, a third more work.)
Neither Y knows the joints' armature, damping or friction: π is the bodies' inertia only.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

#: floors of the scale rule: a body's mass scale is at least this share of the robot's mass,
#: its length scale at least this many metres (massless or point-like bodies still adapt)
MASS_FLOOR_SHARE = 0.01
LENGTH_FLOOR = 0.01


def dynamic_parameters(model: pin.Model) -> np.ndarray:
    """π of a model: body j's 10 parameters for j = 1..njoints−1, stacked (regressor order)."""
    return np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])


def parameter_scales(model: pin.Model) -> np.ndarray:
    """A scale per entry of π in its own unit: m̄_j [kg], m̄_j ℓ̄_j [kg m], m̄_j ℓ̄_j² [kg m²].

    m̄_j is body j's mass in ``model`` and ℓ̄_j its radius of gyration about the joint frame's
    origin, √(tr I^O_j / (2 m_j)) (a point mass at distance r gives r), floored at
    ``MASS_FLOOR_SHARE`` of the robot's mass and ``LENGTH_FLOOR``. A diagonal adaptation gain
    Γ = γ diag(s²) is then the identity gain γ on the dimensionless parameters π_i / s_i.
    """
    bodies = [model.inertias[j] for j in range(1, model.njoints)]
    total = sum(b.mass for b in bodies)
    scales = []
    for body in bodies:
        mass = max(body.mass, MASS_FLOOR_SHARE * total)
        inertia_origin = body.toDynamicParameters()[4:]  # xx, xy, yy, xz, yz, zz
        trace = inertia_origin[0] + inertia_origin[2] + inertia_origin[5]
        length = max(np.sqrt(max(trace, 0.0) / (2.0 * mass)), LENGTH_FLOOR)
        scales.append([mass, *[mass * length] * 3, *[mass * length**2] * 6])
    return np.array(scales, dtype=float).ravel()


class ReferenceRegressor:
    """Y(q, q̇, w, a) with Y π = H(q) a + C(q, q̇) w + g(q), C Christoffel-consistent.

    Owns the Pinocchio data it needs; ``__call__`` returns a new (n, 10 (njoints − 1)) array.
    """

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        self.weightless = pin.Model(model)  # the same bodies, gravity zero: Y₀
        self.weightless.gravity = pin.Motion.Zero()
        self.weightless_data = self.weightless.createData()
        self.zero = np.zeros(model.nv)

    def __call__(self, q: np.ndarray, v: np.ndarray, w: np.ndarray, a: np.ndarray) -> np.ndarray:
        u, d = 0.5 * (v + w), 0.5 * (v - w)
        # computeJointTorqueRegressor returns data's own matrix: copy before it is written again
        Y = pin.computeJointTorqueRegressor(self.model, self.data, q, u, a).copy()  # H a + C(u) u + g
        Y -= pin.computeJointTorqueRegressor(self.weightless, self.weightless_data, q, d, self.zero)  # − C(d) d
        return Y
