"""The default end-effector frame of a robot file nobody configured, and why it was chosen.

The Cartesian error measures this frame, and the default experiment's circle is drawn with it,
so on an arm with a gripper it must not be a finger (the deepest frame of such a file usually
is). The rule: among the frames on the arm (not on a finger: a frame, link or joint named finger,
knuckle or thumb, or anything below such a joint), prefer one whose name says what it is (tcp,
then tool, then end_effector / ee / eef, then flange; the deepest of the best kind, so a TCP under
a hand wins over the flange it hangs from); else the deepest frame of the arm.
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin

#: name words of an end-effector frame, best first
KINDS = (
    ("tcp", re.compile(r"(^|[^a-z])tcp([^a-z]|$)")),
    ("tool", re.compile(r"(^|[^a-z])tool\d*([^a-z]|$)")),  # ROS-Industrial's tool0 (the UR's ee_link is beside it)
    ("end effector", re.compile(r"end_?effector|(^|[^a-z])(ee|eef)([^a-z]|$)")),
    ("flange", re.compile(r"flange")),
)
#: name words of a finger: its frames, and every frame below a joint so named, are never the end effector
FINGER = re.compile(r"finger|knuckle|thumb")
_FRAMES = (pin.FrameType.BODY, pin.FrameType.FIXED_JOINT, pin.FrameType.OP_FRAME)


def choose_end_effector(model: pin.Model) -> tuple[str, str]:
    """(frame name, why) for ``model``: the rule of the module docstring."""
    finger_joint = np.zeros(model.njoints, dtype=bool)
    depth = np.zeros(model.njoints, dtype=int)
    for j in range(1, model.njoints):
        parent = model.parents[j]
        finger_joint[j] = finger_joint[parent] or bool(FINGER.search(model.names[j].lower()))
        depth[j] = depth[parent] + 1
    frame_depth = np.zeros(len(model.frames), dtype=int)  # frames hang from frames: a TCP below the hand is deeper
    on_finger = np.zeros(len(model.frames), dtype=bool)
    for i, frame in enumerate(model.frames):
        parent = frame.parentFrame if 0 <= frame.parentFrame < i else None
        frame_depth[i] = 1 + (frame_depth[parent] if parent is not None else 0)
        on_finger[i] = (
            finger_joint[frame.parentJoint]
            or bool(FINGER.search(frame.name.lower()))
            or (parent is not None and on_finger[parent] and frame.parentJoint == model.frames[parent].parentJoint)
        )
    arm = [i for i, f in enumerate(model.frames) if f.type in _FRAMES and not on_finger[i] and f.parentJoint > 0]
    for kind, pattern in KINDS:
        named = [i for i in arm if pattern.search(model.frames[i].name.lower())]
        if named:
            best = max(named, key=lambda i: _deepest(model, depth, frame_depth, i))
            return model.frames[best].name, f"its name says {kind}"
    if not arm:  # every moving frame is a finger's (a hand): its deepest frame after all
        arm = [i for i, f in enumerate(model.frames) if f.type in _FRAMES] or [len(model.frames) - 1]
        why = "the deepest frame; every frame is on a finger"
    else:
        why = "the deepest frame of the chain, not on a finger (no frame named tcp, end_effector, ee, tool or flange)"
    best = max(arm, key=lambda i: _deepest(model, depth, frame_depth, i))
    return model.frames[best].name, why


def _deepest(model: pin.Model, depth: np.ndarray, frame_depth: np.ndarray, i: int) -> tuple[int, int, int, int]:
    """Sort key: the deepest joint (the first such joint of a tree with several limbs), then the
    deepest frame on it, then the last declared."""
    joint = model.frames[i].parentJoint
    return int(depth[joint]), -joint, int(frame_depth[i]), i
