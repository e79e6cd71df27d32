"""Frames looked up by name and type, and models reduced where frame names repeat.

A URDF may give a link and a joint the same name (``<joint name="l2">`` into ``<link name="l2">``):
Pinocchio then holds a JOINT frame and a BODY frame both called ``l2``. ``getFrameId(name)``
without a type picks one silently, and ``buildReducedModel`` (locking joints, ``--chain``)
fails inside with "Several frames match the filter". Here a name means the BODY frame first
(the link), then a fixed joint's, then any; reduction runs on unique names and gives the
original names back.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

#: the frame a name means when several share it: the link first
_PREFERENCE = (pin.FrameType.BODY, pin.FrameType.FIXED_JOINT, pin.FrameType.JOINT, pin.FrameType.OP_FRAME, pin.FrameType.SENSOR)
#: joins a repeated name and the frame's index while a model is reduced (no URDF name holds it)
_MARK = "\x1f"


def frame_id(model: pin.Model, name: str) -> int:
    """The index of the frame ``name``: of several with that name, the BODY frame, else a fixed
    joint's, else the first. Raises KeyError for a name no frame has."""
    same = [i for i, frame in enumerate(model.frames) if frame.name == name]
    if not same:
        raise KeyError(name)
    return min(same, key=lambda i: (_rank(model.frames[i].type), i))


def _rank(kind: pin.FrameType) -> int:
    return _PREFERENCE.index(kind) if kind in _PREFERENCE else len(_PREFERENCE)


def reduced_model(
    model: pin.Model, joint_ids: Sequence[int], q: np.ndarray, geometries: Sequence[pin.GeometryModel] = ()
) -> tuple[pin.Model, list[pin.GeometryModel]]:
    """``pin.buildReducedModel`` (the joints ``joint_ids`` locked at ``q``, geometry models reduced
    alike) that survives repeated frame names: a repeated name's frames other than JOINT frames
    (which the reduction finds by their joint's name) are renamed for the call, then named back."""
    counts = Counter(frame.name for frame in model.frames)
    unique = pin.Model(model)
    marked = False
    for i, frame in enumerate(unique.frames):
        if counts[frame.name] > 1 and frame.type != pin.FrameType.JOINT:
            frame.name = f"{frame.name}{_MARK}{i}"
            unique.frames[i] = frame
            marked = True
    if geometries:
        reduced, out = pin.buildReducedModel(unique, list(geometries), list(joint_ids), q)
        out = list(out)
    else:
        reduced, out = pin.buildReducedModel(unique, list(joint_ids), q), []
    if marked:
        for i, frame in enumerate(reduced.frames):
            if _MARK in frame.name:
                frame.name = frame.name.split(_MARK)[0]
                reduced.frames[i] = frame
    return reduced, out
