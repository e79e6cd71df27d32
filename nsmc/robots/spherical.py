"""pybullet's URDF ``spherical`` joints as Pinocchio's spherical joints.

URDF has no ball joint; pybullet reads ``type="spherical"`` (its humanoid's chest, neck, hips and
shoulders) and Pinocchio's URDF parser refuses it. The loader writes such a joint as a
``continuous`` one for the parser (``nsmc.robots.validate``) and then rebuilds the model with
``pin.JointModelSpherical`` in its place: same parent, placement, name and body, so that the
frames, the geometry built from the URDF and every joint index stay what the parser made. The
laws track it in the tangent space (errors by ``pin.difference``, the Adaline over v), as an MJCF
ball joint. pybullet's cone limit (``lower``, ``upper``, ``twist``) has no counterpart in a
Pinocchio joint: dropped, and the warning says so.
"""

from __future__ import annotations

from collections.abc import Collection

import numpy as np
import pinocchio as pin


def with_spherical_joints(model: pin.Model, names: Collection[str]) -> pin.Model:
    """``model`` with each joint named in ``names`` replaced by a spherical joint (no effort or
    velocity bound, no losses: URDF gives none for it); the others, the bodies and the frames as
    they are."""
    names = set(names) & {model.names[j] for j in range(1, model.njoints)}
    if not names:
        return model
    built = pin.Model()
    built.name, built.gravity = model.name, model.gravity
    armature = np.zeros(model.nv + 2 * len(names))  # each spherical joint: 3 DOF for 1
    for j in range(1, model.njoints):
        joint = model.joints[j]
        name = model.names[j]
        if name in names:
            replaced = pin.JointModelSpherical()
            nv, nq = replaced.nv, replaced.nq
            bounds = [np.full(nv, -np.inf), np.full(nv, np.inf), np.full(nv, -np.inf), np.full(nv, np.inf)]
            config = [np.full(nq, -1.0), np.full(nq, 1.0)]  # a unit quaternion's coordinates
            losses = [np.zeros(nv), np.zeros(nv), np.zeros(nv)]
        else:
            replaced = joint
            v, q = slice(joint.idx_v, joint.idx_v + joint.nv), slice(joint.idx_q, joint.idx_q + joint.nq)
            bounds = [
                model.lowerEffortLimit[v],
                model.upperEffortLimit[v],
                model.lowerVelocityLimit[v],
                model.upperVelocityLimit[v],
            ]
            config = [model.lowerPositionLimit[q], model.upperPositionLimit[q]]
            losses = [model.lowerDryFrictionLimit[v], model.upperDryFrictionLimit[v], model.damping[v]]
        index = built.addJoint(
            model.parents[j], replaced, model.jointPlacements[j], name, *bounds[:2], *bounds[2:], *config, *losses[:2], losses[2]
        )
        built.appendBodyToJoint(index, model.inertias[j], pin.SE3.Identity())
        if name not in names:  # URDF gives no armature; a model in memory may carry one
            start = built.joints[index].idx_v
            armature[start : start + joint.nv] = model.armature[joint.idx_v : joint.idx_v + joint.nv]
    built.armature = armature
    for frame in list(model.frames)[1:]:  # the universe frame is the new model's own first
        built.addFrame(pin.Frame(frame.name, frame.parentJoint, frame.parentFrame, frame.placement, frame.type, frame.inertia))
    return built
