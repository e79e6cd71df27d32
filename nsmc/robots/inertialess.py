"""Joints that move no inertia about their own axis, whatever the posture.

A link given as a point mass (``<inertia>`` all zero) whose centre of mass sits on the axis of
the joint that turns it (lynxmotion's AL5D wrist in rtb-data) gives that joint a zero row in the
joint-space inertia H at every posture: forward dynamics divides by it, and no gain rule can size
a loop on it. Such a joint is found by sampling H over the joint ranges and is locked at neutral
by the loader, with a warning, as a joint that moves only massless links is.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from nsmc.robots.frames import reduced_model

#: H counts as singular where its smallest eigenvalue is below this share of its largest
SINGULAR_RTOL = 1e-10
#: postures sampled; the joint is singular at every one of them, not at one unlucky posture
SAMPLES = 8


def inertialess_joints(model: pin.Model, seed: int = 0) -> list[str]:
    """The joints to lock, one after another, until H is regular at some sampled posture: each
    time, the joint that carries most of H's null direction at the most samples (none when H is
    regular somewhere already)."""
    found: list[str] = []
    reduced = model
    while reduced.nv > 0:
        culprits = _null_joints(reduced, np.random.default_rng(seed))
        if not culprits:
            return found
        name = max(set(culprits), key=culprits.count)
        found.append(name)
        reduced = reduced_model(reduced, [reduced.getJointId(name)], pin.neutral(reduced))[0]  # repeated frame names too
    return found


def regular(H: np.ndarray) -> bool:
    """Whether H is positive definite to working precision."""
    moments = np.linalg.eigvalsh(H)
    return bool(np.all(np.isfinite(moments)) and moments[0] > SINGULAR_RTOL * max(moments[-1], 0.0))


def _null_joints(model: pin.Model, rng: np.random.Generator) -> list[str]:
    """Per sampled posture, the joint of H's smallest eigenvector's largest component, or [] as
    soon as H is regular at one of them."""
    data = model.createData()
    dof_joint = [model.names[j] for j in range(1, model.njoints) for _ in range(model.joints[j].nv)]
    culprits = []
    for _ in range(SAMPLES):
        H = pin.crba(model, data, _sample(model, rng))
        H = np.triu(H) + np.triu(H, 1).T
        if regular(H):
            return []
        culprits.append(dof_joint[int(np.argmax(np.abs(np.linalg.eigh(H)[1][:, 0])))])
    return culprits


def _sample(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    """A posture drawn within the joint ranges (±π about neutral where a range is open or wider
    than a turn); joints whose coordinates are not their DOF (continuous, spherical) turned by a
    random tangent step of up to π."""
    lower, upper = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    q, step = pin.neutral(model), np.zeros(model.nv)
    for joint in model.joints[1:]:
        i, v = joint.idx_q, joint.idx_v
        if joint.nq == joint.nv:
            lo, hi = lower[i : i + joint.nq], upper[i : i + joint.nq]
            with np.errstate(invalid="ignore", over="ignore"):  # ±the largest float: no limits in memory
                open_ended = ~(np.isfinite(lo) & np.isfinite(hi)) | (hi - lo > 2 * np.pi)
                mid = np.where(open_ended, q[i : i + joint.nq], (lo + hi) / 2)
                half = np.where(open_ended, np.pi, (hi - lo) / 2)
            q[i : i + joint.nq] = mid + rng.uniform(-1, 1, joint.nq) * half
        else:
            step[v : v + joint.nv] = rng.uniform(-np.pi, np.pi, joint.nv)
    return pin.integrate(model, q, step)
