"""An MJCF fragment loaded as the model beside it places it.

Robots in MuJoCo task suites are often written as fragments: ``<mujocoinclude>`` files, or
bodies directly under ``<mujoco>``, that a scene pulls into its ``<worldbody>`` with
``<include>`` (gym-aloha's ``vx300s_left.xml``, gymnasium-robotics' ``fetch/robot.xml``). Alone
such a file is no model: its meshes, default classes and compiler settings live in the file that
includes it. Given one, nsmc looks in the fragment's folder and its parent's (the folders it may
read) for a model that includes it, takes that model's assets, defaults, compiler and options,
and keeps of its ``<worldbody>`` only what the fragment brought: the scene's other bodies (a
table, a cube on a free joint, the other arm) are dropped, and so is whatever refers to them
(actuators, sensors, tendons, equalities, contact pairs; keyframes always, their sizes are the
scene's). One warning names the model used.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path

from nsmc.errors import BadRobotFile
from nsmc.robots import mjcf
from nsmc.robots.limits import MAX_BYTES
from nsmc.robots.mesh_policy import inside

#: sections whose entries name bodies, joints, sites, geoms, tendons or actuators of the model,
#: in an order where each names only what comes before it
_REFERRING = ("tendon", "equality", "contact", "actuator", "sensor")
#: the attributes by which they do
_REFERENCES = frozenset(
    "joint joint1 joint2 jointinparent body body1 body2 site site1 site2 geom geom1 geom2 tendon tendon1 tendon2"
    " objname refname cranksite slidersite actuator".split()
)


def fragment_in_context(source: Path, read_roots: Sequence[Path], what: str) -> mjcf.InlinedMjcf:
    """``source``, a fragment, inlined in a model of its folder or its parent's that includes it
    with a body of it in ``<worldbody>``, reduced to what the fragment brought. Of several such
    models, the one that leaves the fragment the most actuators (its effort limits), then the
    smallest file. ``what`` says what kind of fragment it is, for the refusal.

    Raises:
        BadRobotFile: no such model (the refusal says so), or what the reduced model lacks.
    """
    target = source.resolve()
    best: tuple[int, int, Path, ET.Element] | None = None
    for size, model in _includers(target, read_roots):
        try:
            root, origins = mjcf.read_inlined(model, source, read_roots)
        except BadRobotFile:
            continue  # a model that cannot be read: another may
        worldbody = root.find("worldbody")
        brought = [child for child in worldbody if origins.get(id(child)) == target] if worldbody is not None else []
        if worldbody is None or not any(child.tag == "body" for child in brought):
            continue  # included elsewhere (inside a body, or only its assets)
        _reduce(root, worldbody, brought)
        actuators = sum(len(section) for section in root.findall("actuator"))
        if best is None or (-actuators, size) < best[:2]:
            best = (-actuators, size, model, root)
    if best is None:
        raise BadRobotFile(
            f"{source}: an MJCF fragment ({what}) that a model pulls in with <include>, and no model in its folder or"
            " its parent's includes it in its <worldbody>: load the model file that includes it"
        )
    model, root = best[2], best[3]
    inlined = mjcf.finished(root, source, model)
    inlined.warnings.append(
        f"{source}: an MJCF fragment ({what}): loaded as {model.name} places it (its assets, defaults and"
        " compiler), without that file's other bodies and what refers to them"
    )
    return inlined


def _includers(target: Path, read_roots: Sequence[Path]) -> Iterator[tuple[int, Path]]:
    """The files of ``target``'s folder and its parent's that name it in an include, with their sizes."""
    for folder in (target.parent, target.parent.parent):
        if not inside(folder, read_roots):
            continue
        for path in sorted(folder.glob("*.xml")):
            try:
                if path.resolve() == target or not path.is_file() or path.stat().st_size > MAX_BYTES:
                    continue
                text = path.read_bytes()
            except OSError:
                continue
            if target.name.encode() in text and b"<include" in text:
                yield len(text), path


def _reduce(root: ET.Element, worldbody: ET.Element, brought: list[ET.Element]) -> None:
    """Keep of ``worldbody`` only ``brought``, and of the referring sections only what names kept
    elements; drop keyframes."""
    kept = {id(child) for child in brought}
    for child in list(worldbody):
        if id(child) not in kept:
            worldbody.remove(child)
    names = {element.get("name") for element in worldbody.iter()}
    for keyframe in root.findall("keyframe"):
        root.remove(keyframe)
    for tag in _REFERRING:
        for section in root.findall(tag):
            for entry in list(section):
                named = [v for element in entry.iter() for k, v in element.attrib.items() if k in _REFERENCES]
                if any(name not in names for name in named):
                    section.remove(entry)
            names |= {entry.get("name") for entry in section}  # a tendon an actuator pulls, an actuator a sensor reads
