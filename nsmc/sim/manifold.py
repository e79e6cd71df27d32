"""Which models' configuration space is a vector space (the rule both closed loops follow for Δq).

On such a model ``pin.difference`` is q1 − q0 and ``pin.integrate`` is q + v, the same
floating-point operations as numpy's, so the loops may compute Δq for all rows at once.
"""

from __future__ import annotations

import pinocchio as pin

#: Joints whose configuration space is the real line: pin.difference is q1 − q0 and
#: pin.integrate is q + v there, the same floating-point operations as numpy's.
EUCLIDEAN_JOINTS = {f"JointModel{k}" for k in ("RX", "RY", "RZ", "RevoluteUnaligned", "PX", "PY", "PZ", "PrismaticUnaligned")}


def is_vector_space(model: pin.Model) -> bool:
    """Whether every joint of ``model`` moves on the real line (no continuous, spherical or planar joint)."""
    return all(model.joints[j].shortname() in EUCLIDEAN_JOINTS for j in range(1, model.njoints))
