"""Check a URDF file before Pinocchio trusts it.

Pinocchio's URDF errors are vague ("The XML stream does not contain a valid URDF model")
and it silently accepts unphysical input (negative masses, indefinite inertias), after
which ``aba`` returns NaN. :func:`check_urdf` refuses such files with one-line messages
that name the file and the link, joint or attribute at fault, and returns the harmless
oddities (missing meshes) as warnings. (yourdfpy's cross-check is ``nsmc check``'s, in
nsmc.robots.urdf_report: loading a robot does not pay for its import.)
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nsmc.errors import BadRobotFile, FloatingBase, close_matches
from nsmc.robots.limits import MAX_BODIES, MAX_BYTES, over_body_limit
from nsmc.robots.mesh_policy import MeshCheck, check_mesh, shown
from nsmc.robots.packages import beside_warnings

#: joints nsmc simulates and tracks: planar ones (3 DOF, in the tangent space like continuous ones) too
MOVABLE_TYPES = frozenset({"revolute", "continuous", "prismatic", "planar"})
FREE_TYPES = frozenset({"floating"})
JOINT_TYPES = MOVABLE_TYPES | FREE_TYPES | {"fixed"}
LIMITED_TYPES = frozenset({"revolute", "prismatic"})
INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
#: eigenvalues of an inertia at or above -ZERO_RTOL x the largest count as zero (rounding in the file)
ZERO_RTOL = 1e-9
#: a negative eigenvalue down to -NEGATIVE_ACCEPT x the largest is a warning; beyond it the body
#: cannot be simulated honestly and is refused unless balance_inertia repairs it
NEGATIVE_ACCEPT = 1e-6
#: an inertia whose moments are all within this of 0 [kg m²] is zero (a point mass); 1e-12 is a
#: gram at 30 µm, far below any real link, far above rounding
ZERO_ATOL = 1e-12
#: a triangle-inequality excess below this fraction of the largest moment is rounding; any larger
#: one loads with a warning (camera and finger links of real files exceed by a few per cent, the
#: Allegro hand's by 28 %, Romeo's shoulder by 80 %) and balance_inertia repairs it
TRIANGLE_RTOL = 1e-9
#: the flag that repairs inertias, named by every warning and refusal about them
BALANCE_FLAG = "--balance-inertia"
XACRO_NS = "{http://www.ros.org/wiki/xacro}"


@dataclass(frozen=True)
class Joint:
    """The topology of one ``<joint>`` plus its element for the value checks."""

    name: str
    type: str
    parent: str
    child: str
    element: ET.Element


def check_urdf(
    path: Path,
    package_dirs: Sequence[Path] = (),
    *,
    lock: Iterable[str] = (),
    max_bodies: int = MAX_BODIES,
    balance_inertia: bool = False,
) -> list[str]:
    """Check a URDF file; return warnings (strings), raise BadRobotFile on a fatal fault.

    ``package_dirs`` resolve ``package://NAME/rest`` mesh paths as ``<dir>/NAME/rest``.
    ``lock`` names joints the caller will hold fixed (e.g. ``lock=[...]`` of a reduced
    model): they count as fixed, so a locked floating joint is accepted. A ``<mimic>`` joint
    of which neither side is locked is locked at neutral, with a warning, and so is a joint that
    moves only massless links (:func:`automatic_locks` lists both). With ``balance_inertia`` the
    inertias the loader repairs are not refused (the repair reports them). Raises FloatingBase
    (a different subclass of NsmcError) for a floating or planar joint that is not locked,
    BadRobotFile for a lock name not in the file or more than ``max_bodies`` links. Every
    check is a bounded number of passes over the tree. A mesh the mesh rule refuses is a
    warning here (it is drawn as simple geometry); :func:`refused_meshes` lists them for
    ``nsmc check``.
    """
    return _check(Path(path), package_dirs, lock, max_bodies, None, balance_inertia)


def urdf_problems(
    path: Path,
    package_dirs: Sequence[Path] = (),
    *,
    lock: Iterable[str] = (),
    max_bodies: int = MAX_BODIES,
    balance_inertia: bool = False,
) -> tuple[list[str], list[str]]:
    """(problems, warnings) of a URDF for ``nsmc check``: every refusal :func:`check_urdf` would
    raise, one line each, instead of the first. A file that cannot be read as one tree (XML,
    duplicate or dangling links, cycles) stops at that problem: nothing after it can be checked."""
    problems: list[str] = []
    try:
        warnings = _check(Path(path), package_dirs, lock, max_bodies, problems, balance_inertia)
    except (BadRobotFile, FloatingBase) as exc:
        return [*problems, str(exc)], []
    return problems, warnings


def _fail(problems: list[str] | None, exc: BadRobotFile | FloatingBase) -> None:
    """Raise ``exc``, or, when collecting (``nsmc check``), note it and go on."""
    if problems is None:
        raise exc
    problems.append(str(exc))


def _check(
    path: Path,
    package_dirs: Sequence[Path],
    lock: Iterable[str],
    max_bodies: int,
    problems: list[str] | None,
    balance_inertia: bool = False,
) -> list[str]:
    root = _parse(path)
    _check_size(path, root, max_bodies)
    links = _links(path, root)
    joints = _joints(path, root, links)
    root_link = _check_tree(path, links, joints)
    locked = _check_lock(path, joints, lock)
    for joint in joints.values():
        try:
            _check_free_joint(path, joint, locked)
        except FloatingBase as exc:
            _fail(problems, exc)
    known = len(problems or ())  # a free base does not stop the body checks below
    warnings = _comma_warnings(path, root) + _world_warnings(path, root, joints) + _transmission_warnings(path, root)
    warnings += _spherical_warnings(path, root) + _limit_warnings(path, root)
    warnings += _lock_mimics(path, joints, locked)
    inertials: dict[str, Inertial | None] = {}
    for joint in joints.values():
        try:
            warnings += _check_joint(path, joint)
        except BadRobotFile as exc:
            _fail(problems, exc)
    for name, link in links.items():
        try:
            inertials[name] = _check_link(path, name, link)
        except BadRobotFile as exc:
            _fail(problems, exc)
            inertials[name] = None
    if problems and len(problems) > known:  # bodies and motion need sound joints and links
        return warnings
    # locked before the bodies are checked: their links are welded into the parent's body, as Pinocchio builds it
    warnings += _lock_massless(path, joints, locked, _check_motion(path, root_link, joints, locked, inertials))
    warnings += check_bodies(path, root_link, joints, locked, inertials, problems, balance_inertia)
    warnings += _check_meshes(path, links, package_dirs)
    return warnings


def automatic_locks(path: Path, lock: Iterable[str] = ()) -> list[str]:
    """The joints :func:`check_urdf` locks at neutral by default, with a warning each: every
    ``<mimic>`` joint of which neither side is in ``lock`` (pin's aba/Minv/regressor reject mimic
    joints), then every joint that moves only massless links (its mass-matrix row is zero: forward
    dynamics divides by it). Call it after :func:`check_urdf` has accepted the file."""
    path = Path(path)
    root = _parse(path)
    links = _links(path, root)
    joints = _joints(path, root, links)
    locked = set(lock)
    _lock_mimics(path, joints, locked)
    inertials = {name: _check_inertial(path, name, link) for name, link in links.items()}
    locked |= set(_check_motion(path, _check_tree(path, links, joints), joints, locked, inertials))
    return sorted(locked - set(lock))


def _lock_massless(path: Path, joints: dict[str, Joint], locked: set[str], massless: Sequence[str]) -> list[str]:
    """Lock (add to ``locked``) the joints that move only massless links; one warning each."""
    locked.update(massless)
    return [
        f"{path}: joint {name!r} moves only massless links: it is locked at neutral (its mass-matrix row would be zero;"
        " give a link below it an <inertial> to simulate it, or lock it at a value to choose)"
        for name in massless
        if name in joints
    ]


@dataclass(frozen=True)
class SubChain:
    """The joints of ``chain = "from_link..to_link"``: the movable ones between the two links
    (kept, root to tip) and every other movable or free joint of the file (to lock)."""

    start: str
    tip: str
    kept: tuple[str, ...]
    others: tuple[str, ...]


def sub_chain(path: Path, chain: str) -> SubChain:
    """Read ``from_link..to_link`` against the file's tree; refuse unknown links and a
    ``to_link`` that is not below ``from_link``."""
    path = Path(path)
    start, sep, tip = chain.partition("..")
    start, tip = start.strip(), tip.strip()
    if not sep or not start or not tip:
        raise BadRobotFile(f"{path}: chain {chain!r} is not 'from_link..to_link'")
    root = _parse(path)
    links = _links(path, root)
    joints = _joints(path, root, links)
    for link in (start, tip):
        if link not in links:
            raise BadRobotFile(f"{path}: chain {chain!r}: no link {link!r}" + close_matches(link, links))
    into = {joint.child: joint for joint in joints.values()}
    path_joints: list[str] = []
    link = tip
    while link != start:
        if link not in into:
            raise BadRobotFile(f"{path}: chain {chain!r}: link {tip!r} is not below link {start!r}")
        joint = into[link]
        if joint.type in MOVABLE_TYPES:
            path_joints.append(joint.name)
        link = joint.parent
    if not path_joints:
        raise BadRobotFile(f"{path}: chain {chain!r}: no movable joint between {start!r} and {tip!r}")
    kept = tuple(reversed(path_joints))
    others = tuple(j.name for j in joints.values() if j.type in MOVABLE_TYPES | FREE_TYPES and j.name not in kept)
    return SubChain(start, tip, kept, others)


# --- parsing -----------------------------------------------------------------------


def _parse(path: Path) -> ET.Element:
    """Read and parse the file; refuse huge files, entity declarations and non-URDF XML."""
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise BadRobotFile(f"{path}: cannot read the file ({exc.strerror})") from None
    if size > MAX_BYTES:
        raise BadRobotFile(
            f"{path}: file is {size / 2**20:.0f} MB, over the {MAX_BYTES // 2**20} MB limit for a URDF; refusing to parse it"
        )
    raw, skipped = _text_bytes(path)
    if b"\x00" in raw:
        raise BadRobotFile(f"{path}: not a text file (NUL bytes; UTF-16/32 is not supported)")
    text = raw.decode("utf-8", errors="replace").upper()
    for marker in ("<!DOCTYPE", "<!ENTITY"):
        if marker in text:
            line = skipped + text[: text.index(marker)].count("\n") + 1
            raise BadRobotFile(
                f"{path}: line {line}: {marker} declaration refused (entity expansion is unsafe and URDF does not need it)"
            )
    try:
        root = _xml(raw)
    except ET.ParseError as exc:
        declared = _declare_prefixes(raw) if "unbound prefix" in str(exc) else None
        try:
            if declared is None:
                raise
            root = _xml(declared)  # Drake's `drake:` attributes without xmlns:drake (urdfdom ignores them too)
        except ET.ParseError:
            line, column = exc.position
            reason = str(exc).split(":")[0]
            raise BadRobotFile(f"{path}: not valid XML: {reason} at line {skipped + line}, column {column + 1}") from None
    if root.tag != "robot":
        raise BadRobotFile(f"{path}: root element is <{root.tag}>, not <robot>; not a URDF")
    if any(el.tag.startswith(XACRO_NS) for el in root.iter() if isinstance(el.tag, str)):
        raise BadRobotFile(f"{path}: contains xacro macros; run xacro to expand it first")
    if not root.get("name"):
        raise BadRobotFile(f"{path}: <robot> has no 'name' attribute")
    _declare_world(root)
    _read_commas(root)
    _mark_spherical(root)
    _complete_limits(root)
    return root


def _text_bytes(path: Path) -> tuple[bytes, int]:
    """The file's bytes as a URDF reader is given them, and how many lines were dropped before them:
    without trailing NUL bytes and whitespace (a file on PyPI ends in NUL bytes), nor leading blank
    lines (pybullet's biped2d puts three before its ``<?xml?>`` declaration, which XML allows only
    at the very start; urdfdom and pybullet read it)."""
    raw = path.read_bytes().rstrip(b"\x00 \t\r\n")
    text = raw.lstrip(b" \t\r\n")
    return text, raw[: len(raw) - len(text)].count(b"\n")


#: the prefix of the attributes with which _parse marks what it changed (for the warnings; ``urdf_text``
#: removes every one of them)
_MARK = "nsmc-"
#: marks a joint of type "spherical" (pybullet's URDF extension), written as "continuous" for the
#: parser and built as Pinocchio's spherical joint (``nsmc.robots.spherical``)
_SPHERICAL = _MARK + "spherical"


def _mark_spherical(root: ET.Element) -> None:
    """pybullet reads ``type="spherical"`` in URDF (its humanoid's chest, neck, shoulders); URDF has
    no such type and Pinocchio's URDF parser refuses it. Such a joint is written as ``continuous``
    (a placeholder the parser builds with the joint's placement and body), marked, and rebuilt as a
    spherical joint once the model is built (``urdf_source`` names them, ``nsmc.robots.spherical``)."""
    for joint in root.findall("joint"):
        if joint.get("type") == "spherical":
            joint.set("type", "continuous")
            joint.set(_SPHERICAL, "1")
            for limit in joint.findall("limit"):  # pybullet's cone limit: a Pinocchio joint has none
                joint.remove(limit)


def _spherical_warnings(path: Path, root: ET.Element) -> list[str]:
    marked = [joint.get("name", "?") for joint in root.findall("joint") if joint.get(_SPHERICAL)]
    if not marked:
        return []
    return [
        f"{path}: joint(s) {', '.join(repr(j) for j in marked)} of type 'spherical' (pybullet's extension; URDF and"
        " Pinocchio's URDF parser have no such type): built as Pinocchio's spherical joint, tracked in the tangent"
        " space; pybullet's cone limit is dropped"
    ]


#: marks a joint whose ``<limit>`` lacked effort or velocity (the attributes nsmc wrote as "0": none)
_UNBOUNDED = _MARK + "unbounded"


def _complete_limits(root: ET.Element) -> None:
    """A ``<limit>`` without ``effort`` or ``velocity`` (PartNet-Mobility's objects, which pybullet and
    other simulators read) gets "0" there, nsmc's "no bound", the joint marked so that :func:`_check`
    says so: urdfdom refuses such a limit, and URDF gives no default for either."""
    for joint in root.findall("joint"):
        limit = joint.find("limit")
        if limit is None:
            continue
        missing = [attr for attr in ("effort", "velocity") if limit.get(attr) is None]
        for attr in missing:
            limit.set(attr, "0")
        if missing:
            joint.set(_UNBOUNDED, " and ".join(missing))


def _limit_warnings(path: Path, root: ET.Element) -> list[str]:
    return [
        f"{path}: joint {joint.get('name', '?')!r} <limit> has no {joint.get(_UNBOUNDED)}: taken as no bound"
        " (urdfdom refuses such a limit; pybullet reads it)"
        for joint in root.findall("joint")
        if joint.get(_UNBOUNDED)
    ]


def _xml(raw: bytes) -> ET.Element:
    parser = ET.XMLParser()
    parser.feed(raw)
    return parser.close()


def _declare_prefixes(raw: bytes) -> bytes | None:
    """The text with every namespace prefix it uses but never declares (``drake:acceleration`` in
    Drake's URDFs) declared on the root element, or None when there is none to declare. Such
    attributes and elements are extensions URDF readers ignore; declaring them changes nothing else."""
    used = set(re.findall(rb"[\s<]([A-Za-z_][\w.-]*):[A-Za-z_][\w.-]*", raw)) - {
        b"xmlns",
        b"xml",
        b"http",
        b"https",
        b"package",
        b"file",
    }
    declared = set(re.findall(rb"xmlns:([A-Za-z_][\w.-]*)\s*=", raw))
    missing = sorted(used - declared)
    start = re.search(rb"<robot\b", raw)
    if not missing or start is None:
        return None
    names = b"".join(b" xmlns:" + p + b'="urn:nsmc:undeclared:' + p + b'"' for p in missing)
    return raw[: start.end()] + names + raw[start.end() :]


#: the attribute that marks the ``<link name="world"/>`` nsmc declares for a file that only names it
_DECLARED = _MARK + "declared"


def _declare_world(root: ET.Element) -> None:
    """Drake's URDFs attach the root link to a ``world`` link they never declare; urdfdom refuses
    that. Declare it (marked, so that :func:`_check` can say so): the fixed world frame."""
    named = {ref.get("link") for ref in root.findall("joint/parent")}
    if "world" in named and not any(link.get("name") == "world" for link in root.findall("link")):
        ET.SubElement(root, "link", {"name": "world", _DECLARED: "world"})


#: the vector attributes a URDF writes as numbers separated by spaces, and how many numbers each holds
_VECTORS = {"xyz": 3, "rpy": 3, "size": 3, "scale": 3, "rgba": 4}
_COMMAS = _MARK + "commas"  # marks an element whose vectors were written with commas


def comma_separated(text: str, count: int) -> str:
    """``text`` with commas read as spaces where that gives ``count`` numbers (armar's
    ``rpy="1.5707963, 1.3089969 1.5707963"``), else ``text`` as written: a decimal comma
    (``"0,5 0"``) or a wrong count is refused where it is read, quoting the file."""
    if "," not in text:
        return text
    words = text.replace(",", " ").split()
    try:
        [float(word) for word in words]
    except ValueError:
        return text
    return " ".join(words) if len(words) == count else text


def _read_commas(root: ET.Element) -> None:
    """Commas between a vector's numbers read as urdfdom's spaces (``comma_separated``), the
    element marked so that :func:`_comma_warnings` says so."""
    for element in root.iter():
        fixed = []
        for attr, count in _VECTORS.items():
            text = element.get(attr)
            spaced = comma_separated(text, count) if text is not None else None
            if spaced is not None and spaced != text:
                element.set(attr, spaced)
                fixed.append(f"{attr}={text!r}")
        if fixed:
            element.set(_COMMAS, "; ".join(fixed))


def _comma_warnings(path: Path, root: ET.Element) -> list[str]:
    warnings = []
    for owner in root:
        for element in owner.iter():
            if element.get(_COMMAS):
                where = f"{owner.tag} {owner.get('name', '?')!r}" + (f" <{element.tag}>" if element is not owner else "")
                warnings.append(f"{path}: {where}: {element.get(_COMMAS)} separates numbers with commas; read as spaces")
    return warnings


def _world_warnings(path: Path, root: ET.Element, joints: dict[str, Joint]) -> list[str]:
    if root.find(f"link[@{_DECLARED}]") is None:
        return []
    children = [joint.name for joint in joints.values() if joint.parent == "world"]
    return [
        f"{path}: joint {', '.join(repr(j) for j in children)} names parent link 'world', which the file does not declare:"
        " it is taken as the fixed world frame"
    ]


def _transmission_warnings(path: Path, root: ET.Element) -> list[str]:
    """One line per ``<transmission>`` whose mechanical reduction is not 1: nsmc's torques, effort
    limits and inertias are the joint's, so the gear ratio (and the motor inertia it would reflect)
    is not applied. Both spellings: ``<actuator><mechanicalReduction>`` and the older direct child."""
    warnings = []
    for index, transmission in enumerate(root.findall("transmission"), start=1):
        name = transmission.get("name") or f"number {index}"
        joints = [j.get("name", "?") for j in transmission.findall("joint")]
        for element in transmission.findall("mechanicalReduction") + transmission.findall("actuator/mechanicalReduction"):
            try:
                reduction = float((element.text or "1").strip())
            except ValueError:
                reduction = math.nan
            if reduction != 1:
                warnings.append(
                    f"{path}: transmission {name!r} (joint {', '.join(repr(j) for j in joints) or 'none named'}) has"
                    f" mechanicalReduction {(element.text or '').strip()}: ignored; torques, effort limits and inertias"
                    " are the joint's (the motor's inertia through the gear is not in the file's model)"
                )
                break
    return warnings


def urdf_text(path: Path) -> str:
    """The text Pinocchio (and any other URDF reader) is given for ``path``: the file without its
    trailing NUL bytes and whitespace and its leading blank lines, with an undeclared ``world``
    parent link declared, comma-separated vectors written with spaces, pybullet's spherical
    joints written as continuous and a limit's missing effort or velocity written as "0" (none)."""
    return urdf_source(path)[0]


def urdf_source(path: Path) -> tuple[str, list[str]]:
    """``urdf_text``'s text and the names of the pybullet spherical joints it writes as continuous
    (to be built as Pinocchio's spherical joints, ``nsmc.robots.spherical``), from one parse."""
    path = Path(path)
    root = _parse(path)
    spherical = [joint.get("name", "") for joint in root.findall("joint") if joint.get(_SPHERICAL)]
    changed = False
    for element in root.iter():  # what _parse changed carries its mark: the text is rewritten without the marks
        for key in [key for key in element.attrib if key.startswith(_MARK)]:
            del element.attrib[key]
            changed = True
    if not changed:
        return _text_bytes(path)[0].decode("utf-8", errors="replace"), spherical
    return ET.tostring(root, encoding="unicode"), spherical


def _check_size(path: Path, root: ET.Element, max_bodies: int) -> None:
    """Refuse more links than ``max_bodies`` before anything is built from them."""
    refusal = over_body_limit(path, len(root.findall("link")), "links", max_bodies)
    if refusal is not None:
        raise BadRobotFile(refusal)


def _links(path: Path, root: ET.Element) -> dict[str, ET.Element]:
    """Map link names to their elements; refuse unnamed and duplicate links."""
    links: dict[str, ET.Element] = {}
    for index, link in enumerate(root.findall("link"), start=1):
        name = link.get("name")
        if not name:
            raise BadRobotFile(f"{path}: <link> number {index} has no 'name' attribute")
        if name in links:
            raise BadRobotFile(f"{path}: link {name!r} is defined twice")
        links[name] = link
    if not links:
        raise BadRobotFile(f"{path}: no <link> elements")
    return links


def _joints(path: Path, root: ET.Element, links: dict[str, ET.Element]) -> dict[str, Joint]:
    """Map joint names to Joints; refuse bad names, types and parent/child references."""
    joints: dict[str, Joint] = {}
    for index, element in enumerate(root.findall("joint"), start=1):
        name = element.get("name")
        if not name:
            raise BadRobotFile(f"{path}: <joint> number {index} has no 'name' attribute")
        if name in joints:
            raise BadRobotFile(f"{path}: joint {name!r} is defined twice")
        kind = element.get("type")
        if kind not in JOINT_TYPES:
            raise BadRobotFile(f"{path}: joint {name!r} has type {kind!r}; expected one of {', '.join(sorted(JOINT_TYPES))}")
        parent = _link_ref(path, name, element, "parent", links)
        child = _link_ref(path, name, element, "child", links)
        joints[name] = Joint(name, kind, parent, child, element)
    return joints


def _link_ref(path: Path, joint: str, element: ET.Element, role: str, links: dict[str, ET.Element]) -> str:
    """The link named by a joint's ``<parent>`` or ``<child>``; it must exist."""
    ref = element.find(role)
    link = ref.get("link") if ref is not None else None
    if not link:
        raise BadRobotFile(f'{path}: joint {joint!r} has no <{role} link="..."/>')
    if link not in links:
        raise BadRobotFile(
            f"{path}: joint {joint!r} names {role} link {link!r}, which is not defined" + close_matches(link, links)
        )
    return link


# --- topology ----------------------------------------------------------------------


def _check_tree(path: Path, links: dict[str, ET.Element], joints: dict[str, Joint]) -> str:
    """Refuse anything but one tree; return the name of its root link."""
    parent_joint: dict[str, str] = {}
    for joint in joints.values():
        if joint.parent == joint.child:
            raise BadRobotFile(f"{path}: joint {joint.name!r} connects link {joint.child!r} to itself")
        if joint.child in parent_joint:
            raise BadRobotFile(
                f"{path}: link {joint.child!r} is the child of two joints"
                f" ({parent_joint[joint.child]!r} and {joint.name!r}); a URDF must be a tree"
            )
        parent_joint[joint.child] = joint.name
    roots = [name for name in links if name not in parent_joint]
    if not roots:
        raise BadRobotFile(f"{path}: the joints form a cycle: every link is a child, no root link")
    if len(roots) > 1:
        raise BadRobotFile(
            f"{path}: {len(roots)} root links ({', '.join(roots)}); all links but one must be the child of a joint"
        )
    reached = set(_descendants(roots[0], joints))
    lost = [name for name in links if name not in reached]
    if lost:
        raise BadRobotFile(f"{path}: the joints form a cycle through links {', '.join(lost)}")
    return roots[0]


def _descendants(link: str, joints: dict[str, Joint]) -> list[str]:
    """The link and every link below it (the graph must have one parent per link)."""
    children: dict[str, list[str]] = {}
    for joint in joints.values():
        children.setdefault(joint.parent, []).append(joint.child)
    found, stack = [], [link]
    while stack:
        current = stack.pop()
        found.append(current)
        stack.extend(children.get(current, []))
    return found


def _check_lock(path: Path, joints: dict[str, Joint], lock: Iterable[str]) -> set[str]:
    """The locked joint names; refuse names that are not joints of the file."""
    locked = set(lock)
    unknown = sorted(locked - set(joints))
    if unknown:
        raise BadRobotFile(f"{path}: cannot lock unknown joint {unknown[0]!r}" + close_matches(unknown[0], joints))
    return locked


def _check_free_joint(path: Path, joint: Joint, locked: set[str]) -> None:
    """Raise FloatingBase for an unlocked floating or planar joint."""
    if joint.type in FREE_TYPES and joint.name not in locked:
        raise FloatingBase(
            f"{path}: joint {joint.name!r} is {joint.type}, but nsmc needs a fixed base: {hold_base_hint([joint.name])}"
        )


def hold_base_hint(joints: Sequence[str], chain: bool = True) -> str:
    """How to load a file whose base floats: lock the free joints (held where the file places the
    base, as a fixed joint would), named as the command line and [robot] spell it; ``chain``: a
    URDF tree, whose one arm --chain also loads."""
    listed = ", ".join(f'"{name}"' for name in joints)
    hint = f"--lock {','.join(joints)} ([robot] lock = [{listed}]) holds the base where the file places it"
    return hint + (", or --chain FROM..TO loads one arm" if chain else "")


def _lock_mimics(path: Path, joints: dict[str, Joint], locked: set[str]) -> list[str]:
    """Lock (add to ``locked``) every ``<mimic>`` joint of which neither side is locked; one warning each."""
    warnings = []
    for joint in joints.values():
        mimic = joint.element.find("mimic")
        if mimic is None or joint.type not in MOVABLE_TYPES:  # a fixed joint's <mimic> (Talos) is moot
            continue
        leader = mimic.get("joint", "")
        if joint.name not in locked and leader not in locked:
            locked.add(joint.name)
            warnings.append(
                f"{path}: joint {joint.name!r} mimics {leader!r}; mimic joints are not simulated: it is locked at neutral"
                " (lock it or its leader at a value to choose)"
            )
    return warnings


# --- numbers -----------------------------------------------------------------------


def _number(path: Path, where: str, element: ET.Element, attr: str, default: float | None = None) -> float:
    """A float attribute; refuse a missing one (when no default) or one that is not a number."""
    text = element.get(attr)
    if text is None:
        if default is None:
            raise BadRobotFile(f"{path}: {where} has no {attr!r} attribute")
        return default
    try:
        value = float(text)
    except ValueError:
        raise BadRobotFile(f"{path}: {where}: {attr}={text!r} is not a number") from None
    if math.isnan(value):
        raise BadRobotFile(f"{path}: {where}: {attr} is NaN")
    return value


def _vector(path: Path, where: str, element: ET.Element | None, attr: str) -> np.ndarray | None:
    """A finite 3-vector attribute such as ``xyz``, or None when absent."""
    text = element.get(attr) if element is not None else None
    if text is None:
        return None
    try:
        values = np.array([float(word) for word in text.split()])
    except ValueError:
        raise BadRobotFile(f"{path}: {where}: {attr}={text!r} is not three numbers") from None
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise BadRobotFile(f"{path}: {where}: {attr}={text!r} is not three finite numbers")
    return values


def _check_origin(path: Path, where: str, element: ET.Element) -> None:
    """Refuse an ``<origin>`` child with malformed or non-finite xyz/rpy."""
    origin = element.find("origin")
    for attr in ("xyz", "rpy"):
        _vector(path, f"{where} <origin>", origin, attr)


# --- joints ------------------------------------------------------------------------


def _check_joint(path: Path, joint: Joint) -> list[str]:
    """Check a joint's origin, axis, limits and dynamics; return warnings."""
    where = f"joint {joint.name!r}"
    _check_origin(path, where, joint.element)
    if joint.type in MOVABLE_TYPES:
        axis = _vector(path, where + " <axis>", joint.element.find("axis"), "xyz")
        if axis is not None and np.linalg.norm(axis) < 1e-12:
            raise BadRobotFile(f"{path}: {where} has a zero <axis xyz>")
        if (
            joint.type == "planar"
            and axis is not None
            and np.linalg.norm(np.cross(axis, [0.0, 0.0, 1.0])) > 1e-9 * np.linalg.norm(axis)
        ):
            # Pinocchio's planar joint moves in its frame's x-y plane whatever the axis says: it would model another plane
            raise BadRobotFile(
                f'{path}: {where} is planar with <axis xyz="{_axis_text(joint)}">, but Pinocchio\'s planar'
                " joint always moves in the x-y plane of its frame (axis 0 0 1): turn the joint's <origin rpy> so that its axis is z"
            )
    warnings = _check_limit(path, joint)
    if joint.type == "planar" and joint.element.find("axis") is None:
        warnings.append(
            f"{path}: {where} is planar without an <axis>: URDF's default normal is x, Pinocchio's planar joint moves in"
            ' the x-y plane of its frame (normal z); simulated in the x-y plane (give <axis xyz="0 0 1"/> to say so)'
        )
    _check_dynamics(path, joint)
    return warnings


def _check_limit(path: Path, joint: Joint) -> list[str]:
    """Check a joint's ``<limit>``: required for revolute/prismatic, ordered, non-negative."""
    where = f"joint {joint.name!r} <limit>"
    limit = joint.element.find("limit")
    if limit is None:
        if joint.type in LIMITED_TYPES:
            # urdfdom (Pinocchio's parser) refuses the whole file in this case.
            raise BadRobotFile(
                f"{path}: joint {joint.name!r} is {joint.type} but has no <limit>; add"
                " <limit lower=... upper=... effort=... velocity=...> (Pinocchio refuses it)"
            )
        return []
    for attr in ("effort", "velocity"):
        if _number(path, where, limit, attr) < 0:
            raise BadRobotFile(f"{path}: {where}: {attr}={limit.get(attr)} is negative")
    if joint.type not in LIMITED_TYPES:
        return []
    lower = _number(path, where, limit, "lower", 0.0)
    upper = _number(path, where, limit, "upper", 0.0)
    if lower > upper:
        raise BadRobotFile(f"{path}: {where}: lower={lower:g} is greater than upper={upper:g}")
    if limit.get("lower") is None or limit.get("upper") is None:
        warning = (
            f"{path}: {where} lacks lower or upper; URDF defaults them to 0, so the position range is [{lower:g}, {upper:g}]"
        )
        return [warning]
    return []


def _check_dynamics(path: Path, joint: Joint) -> None:
    """Refuse negative or NaN damping/friction in a joint's ``<dynamics>``."""
    dynamics = joint.element.find("dynamics")
    if dynamics is None:
        return
    where = f"joint {joint.name!r} <dynamics>"
    for attr in ("damping", "friction"):
        value = _number(path, where, dynamics, attr, 0.0)
        if value < 0 or math.isinf(value):
            raise BadRobotFile(f"{path}: {where}: {attr}={dynamics.get(attr)} must be finite and >= 0")


# --- links -------------------------------------------------------------------------


@dataclass(frozen=True)
class Inertial:
    """A link's own ``<inertial>``: mass [kg], centre of mass and rotation of the inertia frame
    in the link frame, inertia matrix about the centre of mass in that frame [kg m²]."""

    mass: float
    com: np.ndarray
    rotation: np.ndarray
    inertia: np.ndarray


def _check_link(path: Path, name: str, link: ET.Element) -> Inertial | None:
    """Check a link's origins and inertial; its Inertial, or None for a massless link."""
    for part in link.findall("visual") + link.findall("collision"):
        _check_origin(path, f"link {name!r} <{part.tag}>", part)
    return _check_inertial(path, name, link)


def _check_inertial(path: Path, name: str, link: ET.Element) -> Inertial | None:
    """Read a link's ``<inertial>``; refuse what no body can have (negative, NaN or infinite mass,
    non-finite inertia). No ``<inertial>``, or mass 0 with an all-zero inertia (the usual way to
    write a massless frame, e.g. ur5's tool0), is a massless link (None). Whether the inertia
    itself is physical is decided per body (:func:`check_bodies`)."""
    inertial = link.find("inertial")
    if inertial is None:
        return None
    where = f"link {name!r}"
    _check_origin(path, where + " <inertial>", inertial)
    mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
    if mass_el is None or inertia_el is None:
        if mass_el is None:
            raise BadRobotFile(f"{path}: {where}: <inertial> has no <mass>")
        raise BadRobotFile(
            f"{path}: {where}: <inertial> has no <inertia>; --inertia-from-geometry gives it the inertia of the link's"
            " geometry at the mass the file gives"
        )
    mass = _number(path, where + " <mass>", mass_el, "value")
    values = [_number(path, where + " <inertia>", inertia_el, key) for key in INERTIA_KEYS]
    if mass == 0 and not any(values):
        return None
    if not 0 <= mass < math.inf:
        raise BadRobotFile(f"{path}: {where} has mass {mass:g}; it must be finite and > 0 (omit <inertial> for a massless link)")
    for key, value in zip(INERTIA_KEYS, values, strict=True):
        if not math.isfinite(value):
            raise BadRobotFile(f"{path}: {where} <inertia>: {key}={value:g} is not finite")
    ixx, ixy, ixz, iyy, iyz, izz = values
    origin = inertial.find("origin")
    com = _vector(path, where + " <inertial> <origin>", origin, "xyz")
    rpy = _vector(path, where + " <inertial> <origin>", origin, "rpy")
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return Inertial(mass, np.zeros(3) if com is None else com, rpy_matrix(rpy), matrix)


def rpy_matrix(rpy: np.ndarray | None) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw as a rotation matrix, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    if rpy is None:
        return np.eye(3)
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _joint_placement(path: Path, joint: Joint) -> tuple[np.ndarray, np.ndarray]:
    """(rotation, translation) of a joint's ``<origin>``: the child frame in the parent frame."""
    origin = joint.element.find("origin")
    xyz = _vector(path, f"joint {joint.name!r} <origin>", origin, "xyz")
    rpy = _vector(path, f"joint {joint.name!r} <origin>", origin, "rpy")
    return rpy_matrix(rpy), np.zeros(3) if xyz is None else xyz


def merged_inertia(parts: Sequence[tuple[np.ndarray, np.ndarray, Inertial]]) -> tuple[float, np.ndarray]:
    """Total mass and inertia about the common centre of mass of links welded together, each
    given as (rotation, translation) of its frame in the body frame and its Inertial (what
    Pinocchio does when it merges links joined by fixed joints: parallel-axis theorem)."""
    mass = sum(part.mass for _, _, part in parts)
    coms = [rotation @ part.com + translation for rotation, translation, part in parts]
    centre = sum(part.mass * c for (_, _, part), c in zip(parts, coms, strict=True)) / mass if mass > 0 else np.zeros(3)
    total = np.zeros((3, 3))
    for (rotation, _, part), com in zip(parts, coms, strict=True):
        turn = rotation @ part.rotation
        offset = com - centre
        total += turn @ part.inertia @ turn.T + part.mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))
    return mass, total


def inertia_problem(matrix: np.ndarray) -> tuple[str, float] | None:
    """What is wrong with an inertia matrix about the centre of mass: ("negative", share) for an
    eigenvalue below -ZERO_RTOL x the largest (smaller ones count as zero; share = -smallest /
    largest), ("triangle", excess) when the largest principal moment exceeds the sum of the other
    two by more than rounding (excess as a fraction of the largest), else None."""
    moments = np.sort(np.linalg.eigvalsh(matrix))
    if max(abs(moments[2]), abs(moments[0])) <= ZERO_ATOL:
        return None  # a point mass, up to rounding (iCub's frames: moments of 1e-35 and -5e-20)
    if moments[0] < -ZERO_RTOL * moments[2]:
        return "negative", float(-moments[0] / moments[2]) if moments[2] > 0 else math.inf
    excess = (moments[2] - moments[0] - moments[1]) / moments[2]
    return ("triangle", float(excess)) if excess > TRIANGLE_RTOL else None


def _moments(matrix: np.ndarray) -> str:
    return ", ".join(f"{m:.6g}" for m in np.sort(np.linalg.eigvalsh(matrix)))


def check_bodies(
    path: Path,
    root: str,
    joints: dict[str, Joint],
    locked: set[str],
    inertials: dict[str, Inertial | None],
    problems: list[str] | None = None,
    balance_inertia: bool = False,
) -> list[str]:
    """Check each body as Pinocchio builds it; return warnings, refuse what cannot be simulated.

    A body is a link moved by a joint (not locked) together with every link welded below it by
    fixed or locked joints, merged into one inertia. A moving body with mass 0 and a non-zero
    inertia is a warning (Pinocchio models it); a triangle-inequality excess of any size, and a negative eigenvalue down to
    NEGATIVE_ACCEPT of the largest moment, are one warning each naming ``--balance-inertia``; a
    larger negative eigenvalue is refused naming it. With ``balance_inertia`` the moving bodies'
    inertias are repaired by the loader, which says so itself: nothing is refused or warned here
    for them. A welded link's own inertia, or a body that does not move, only gets warnings:
    Pinocchio merges the first, and the second never enters the dynamics.
    """
    order = _descendants(root, joints)  # parents before children
    into = {joint.child: joint for joint in joints.values()}
    owner: dict[str, str] = {root: root}
    placement: dict[str, tuple[np.ndarray, np.ndarray]] = {root: (np.eye(3), np.zeros(3))}
    moves: dict[str, bool] = {root: False}
    for link in order[1:]:
        joint = into[link]
        moving = joint.type in MOVABLE_TYPES and joint.name not in locked
        moves[link] = moves[joint.parent] or moving
        if moving:
            owner[link], placement[link] = link, (np.eye(3), np.zeros(3))
        else:
            owner[link] = owner[joint.parent]
            rotation, translation = _joint_placement(path, joint)
            up_rotation, up_translation = placement[joint.parent]
            placement[link] = (up_rotation @ rotation, up_rotation @ translation + up_translation)
    warnings: list[str] = []
    bodies: dict[str, list[str]] = {}
    for link in order:
        bodies.setdefault(owner[link], []).append(link)
        inertial = inertials.get(link)
        if inertial is None or (link == owner[link] and moves[link]):
            continue
        problem = "mass 0 with a non-zero inertia" if inertial.mass == 0 else _describe(inertia_problem(inertial.inertia))
        if problem:
            why = f"welded to {owner[link]!r}, whose merged body is checked" if link != owner[link] else "it does not move"
            warnings.append(f"{path}: link {link!r}: own inertia has {problem} (moments {_moments(inertial.inertia)}); {why}")
    for body, members in bodies.items():
        if not moves[body]:
            continue
        parts = [(*placement[link], inertials[link]) for link in members if inertials.get(link) is not None]
        if not parts:
            continue
        mass, matrix = merged_inertia(parts)  # type: ignore[arg-type]
        where = f"link {body!r}" + (f" (with welded {', '.join(m for m in members if m != body)})" if len(members) > 1 else "")
        if mass == 0:
            if not np.any(matrix):
                continue
            # Pinocchio models it (a spatial inertia without mass; MuJoCo refuses it): iCub's torso_1, a rotor
            warnings.append(
                f"{path}: {where} has mass 0 and a rotational inertia (moments {_moments(matrix)}); loaded as it is,"
                " an inertia without mass that gravity does not load (give it its mass if it has one)"
            )
        found = inertia_problem(matrix)  # another name than the str ``problem`` above: mypy types both
        if found is None or balance_inertia:
            continue
        kind, size = found
        if kind == "negative":
            message = f"{where}: inertia is not positive definite (eigenvalues {_moments(matrix)}: the smallest is -{size:.2g} of the largest"
            if size > NEGATIVE_ACCEPT:
                refusal = f"{path}: {message}, beyond -{NEGATIVE_ACCEPT:g}); {BALANCE_FLAG} repairs it"
                _fail(problems, BadRobotFile(refusal))
            else:
                warnings.append(f"{path}: {message}); loaded as it is, {BALANCE_FLAG} repairs it")
            continue
        warnings.append(
            f"{path}: {where}: inertia violates the triangle inequality (principal moments {_moments(matrix)}: the largest"
            f" exceeds the sum of the other two by {100 * size:.2g} % of it); loaded as it is, {BALANCE_FLAG} repairs it"
        )
    return warnings


def _describe(problem: tuple[str, float] | None) -> str:
    if problem is None:
        return ""
    kind, excess = problem
    return "a negative eigenvalue" if kind == "negative" else f"a triangle-inequality excess of {100 * excess:.2g} %"


#: how the "no link carries mass" refusal says a file loads (PreparedFile.shown rewords it where
#: the flag was given already)
MASSLESS_HINT = (
    " (add <inertial> to the moving links, or load it with --inertia-from-geometry: mass properties from the links' geometry)"
)


def _check_motion(
    path: Path, root: str, joints: dict[str, Joint], locked: set[str], inertials: Mapping[str, Inertial | None]
) -> list[str]:
    """Refuse a model with no movable joint or no moving mass; return the movable joints that
    move no mass (every link below them is massless: their mass-matrix row is zero, so forward
    dynamics fails), which the loader locks. Massless leaf links under a joint that also moves
    mass are fine; so is a joint that moves only rotors (links of mass 0 with a rotational
    inertia: its row is not zero).

    Two passes over the tree (no walk per joint): top-down for which links move, bottom-up
    for which subtrees carry mass.
    """
    movable = [j for j in joints.values() if j.type in MOVABLE_TYPES and j.name not in locked]
    if not movable:
        raise BadRobotFile(f"{path}: no movable joint (all {len(joints)} joints are fixed or locked); nothing to simulate")
    order = _descendants(root, joints)  # parents before children
    into = {joint.child: joint for joint in joints.values()}
    moves: dict[str, bool] = {root: False}
    for link in order[1:]:
        joint = into[link]
        moves[link] = moves[joint.parent] or (joint.type in MOVABLE_TYPES and joint.name not in locked)
    massive = {name for name, inertial in inertials.items() if inertial is not None and inertial.mass > 0}
    rotors = {name for name, inertial in inertials.items() if inertial is not None and np.any(inertial.inertia)}
    heavy = {link: link in massive or link in rotors for link in order}  # the subtree below the link carries inertia
    for link in reversed(order[1:]):
        heavy[into[link].parent] = heavy[into[link].parent] or heavy[link]
    if not any(moves[link] and link in massive for link in order):
        raise BadRobotFile(f"{path}: no link carries mass: every link moved by a joint is massless{MASSLESS_HINT}")
    return [joint.name for joint in movable if not heavy[joint.child]]


# --- meshes ------------------------------------------------------------------------


def resolve_mesh(filename: str, urdf: Path, package_dirs: Sequence[Path] = ()) -> Path | None:
    """The file a URDF mesh filename points to, if it exists and the mesh rule lets it be read
    (:func:`nsmc.robots.mesh_policy.check_mesh`), else None."""
    return check_mesh(filename, urdf, package_dirs).path


def _mesh_checks(path: Path, links: dict[str, ET.Element], package_dirs: Sequence[Path]) -> list[tuple[str, MeshCheck]]:
    """(link, check) once per (link, mesh filename) of the visuals and collisions."""
    checks: list[tuple[str, MeshCheck]] = []
    seen: set[tuple[str, str]] = set()
    for name, link in links.items():
        for mesh in link.findall("visual/geometry/mesh") + link.findall("collision/geometry/mesh"):
            filename = mesh.get("filename", "")
            if (name, filename) not in seen:
                seen.add((name, filename))
                checks.append((name, check_mesh(filename, path, package_dirs)))
    return checks


def _check_meshes(path: Path, links: dict[str, ET.Element], package_dirs: Sequence[Path]) -> list[str]:
    """Warn once per (link, mesh filename) that is missing, unreadable or refused, and once per
    package declared nowhere whose meshes were found beside the file."""
    checks = _mesh_checks(path, links, package_dirs)
    beside = dict(check.beside for _, check in checks if check.beside is not None)
    return beside_warnings(path, beside) + [
        f"{path}: mesh {shown(check.filename) or '(no filename)'} of link {name!r} {check.problem}; the viewer will draw simple geometry"
        for name, check in checks
        if check.problem
    ]


def refused_meshes(path: Path, package_dirs: Sequence[Path] = ()) -> list[str]:
    """One line per mesh or texture of the URDF that the mesh rule refuses (``nsmc check`` fails on them)."""
    path = Path(path)
    links = _links(path, _parse(path))
    return [
        f"{path}: link {name!r}: mesh {shown(check.filename)} {check.problem}"
        for name, check in _mesh_checks(path, links, package_dirs)
        if check.refused
    ]


def _axis_text(joint) -> str:
    """A joint's ``<axis xyz>`` as written (empty when it has none)."""
    axis = joint.element.find("axis")
    return "" if axis is None else axis.get("xyz", "")
