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
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nsmc.errors import BadRobotFile, FloatingBase, close_matches
from nsmc.robots.limits import MAX_BODIES, MAX_BYTES
from nsmc.robots.mesh_policy import MeshCheck, check_mesh, shown

MOVABLE_TYPES = frozenset({"revolute", "continuous", "prismatic"})
FREE_TYPES = frozenset({"floating", "planar"})
JOINT_TYPES = MOVABLE_TYPES | FREE_TYPES | {"fixed"}
LIMITED_TYPES = frozenset({"revolute", "prismatic"})
INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
TRIANGLE_RTOL = 1e-9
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
    path: Path, package_dirs: Sequence[Path] = (), *, lock: Iterable[str] = (), max_bodies: int = MAX_BODIES
) -> list[str]:
    """Check a URDF file; return warnings (strings), raise BadRobotFile on a fatal fault.

    ``package_dirs`` resolve ``package://NAME/rest`` mesh paths as ``<dir>/NAME/rest``.
    ``lock`` names joints the caller will hold fixed (e.g. ``lock=[...]`` of a reduced
    model): they count as fixed, so a locked floating joint or one side of a mimic pair
    is accepted. Raises FloatingBase (a different subclass of NsmcError) for a floating
    or planar joint that is not locked, BadRobotFile for a lock name not in the file or
    more than ``max_bodies`` links. Every check is a bounded number of passes over the tree.
    A mesh the mesh rule refuses is a warning here (it is drawn as simple geometry);
    :func:`refused_meshes` lists them for ``nsmc check``.
    """
    path = Path(path)
    root = _parse(path)
    _check_size(path, root, max_bodies)
    links = _links(path, root)
    joints = _joints(path, root, links)
    root_link = _check_tree(path, links, joints)
    locked = _check_lock(path, joints, lock)
    _check_free_joints(path, joints, locked)
    _check_mimic(path, joints, locked)
    warnings = _check_joint_values(path, joints)
    massive = {name for name, link in links.items() if _check_link(path, name, link)}
    warnings += _check_motion(path, root_link, joints, locked, massive)
    warnings += _check_meshes(path, links, package_dirs)
    return warnings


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
    raw = path.read_bytes()
    if b"\x00" in raw:
        raise BadRobotFile(f"{path}: not a text file (NUL bytes; UTF-16/32 is not supported)")
    text = raw.decode("utf-8", errors="replace").upper()
    for marker in ("<!DOCTYPE", "<!ENTITY"):
        if marker in text:
            line = text[: text.index(marker)].count("\n") + 1
            raise BadRobotFile(
                f"{path}: line {line}: {marker} declaration refused (entity expansion is unsafe and URDF does not need it)"
            )
    try:
        parser = ET.XMLParser()
        parser.feed(raw)
        root = parser.close()
    except ET.ParseError as exc:
        line, column = exc.position
        reason = str(exc).split(":")[0]
        raise BadRobotFile(f"{path}: not valid XML: {reason} at line {line}, column {column + 1}") from None
    if root.tag != "robot":
        raise BadRobotFile(f"{path}: root element is <{root.tag}>, not <robot>; not a URDF")
    if any(el.tag.startswith(XACRO_NS) for el in root.iter() if isinstance(el.tag, str)):
        raise BadRobotFile(f"{path}: contains xacro macros; run xacro to expand it first")
    if not root.get("name"):
        raise BadRobotFile(f"{path}: <robot> has no 'name' attribute")
    return root


def _check_size(path: Path, root: ET.Element, max_bodies: int) -> None:
    """Refuse more links than ``max_bodies`` before anything is built from them."""
    count = len(root.findall("link"))
    if count > max_bodies:
        raise BadRobotFile(
            f"{path}: {count} links, over the limit of {max_bodies} bodies (Pinocchio's memory grows about cubically"
            " with them); raise it with [robot] max_bodies or --max-bodies if you mean it"
        )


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


def _check_free_joints(path: Path, joints: dict[str, Joint], locked: set[str]) -> None:
    """Raise FloatingBase for an unlocked floating or planar joint."""
    for joint in joints.values():
        if joint.type in FREE_TYPES and joint.name not in locked:
            raise FloatingBase(
                f"{path}: joint {joint.name!r} is {joint.type}, but nsmc needs a fixed base:"
                f" attach the root link to the world with a fixed joint, or pass"
                f" lock=[{joint.name!r}] to hold it"
            )


def _check_mimic(path: Path, joints: dict[str, Joint], locked: set[str]) -> None:
    """Refuse ``<mimic>`` joints unless one side of the pair is locked."""
    for joint in joints.values():
        mimic = joint.element.find("mimic")
        if mimic is None:
            continue
        leader = mimic.get("joint", "")
        if joint.name not in locked and leader not in locked:
            raise BadRobotFile(
                f"{path}: joint {joint.name} mimics {leader}; mimic joints are not supported:"
                " lock one of them or remove the mimic tag"
            )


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


def _check_joint_values(path: Path, joints: dict[str, Joint]) -> list[str]:
    """Check origins, axes, limits and dynamics of every joint; return warnings."""
    warnings: list[str] = []
    for joint in joints.values():
        where = f"joint {joint.name!r}"
        _check_origin(path, where, joint.element)
        if joint.type in MOVABLE_TYPES:
            axis = _vector(path, where + " <axis>", joint.element.find("axis"), "xyz")
            if axis is not None and np.linalg.norm(axis) < 1e-12:
                raise BadRobotFile(f"{path}: {where} has a zero <axis xyz>")
        warnings += _check_limit(path, joint)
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


def _check_link(path: Path, name: str, link: ET.Element) -> bool:
    """Check a link's origins and inertial; return whether the link carries mass."""
    for part in link.findall("visual") + link.findall("collision"):
        _check_origin(path, f"link {name!r} <{part.tag}>", part)
    return _check_inertial(path, name, link)


def _check_inertial(path: Path, name: str, link: ET.Element) -> bool:
    """Check a link's ``<inertial>``; return whether the link carries mass.

    No ``<inertial>``, or mass 0 with an all-zero inertia (the usual way to write a
    massless frame, e.g. ur5's tool0), is a massless link.
    """
    inertial = link.find("inertial")
    if inertial is None:
        return False
    where = f"link {name!r}"
    _check_origin(path, where + " <inertial>", inertial)
    mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
    if mass_el is None or inertia_el is None:
        missing = "<mass>" if mass_el is None else "<inertia>"
        raise BadRobotFile(f"{path}: {where}: <inertial> has no {missing}")
    mass = _number(path, where + " <mass>", mass_el, "value")
    values = [_number(path, where + " <inertia>", inertia_el, key) for key in INERTIA_KEYS]
    if mass == 0 and not any(values):
        return False
    if not 0 < mass < math.inf:
        raise BadRobotFile(f"{path}: {where} has mass {mass:g}; it must be finite and > 0 (omit <inertial> for a massless link)")
    for key, value in zip(INERTIA_KEYS, values, strict=True):
        if not math.isfinite(value):
            raise BadRobotFile(f"{path}: {where} <inertia>: {key}={value:g} is not finite")
    _check_inertia_matrix(path, where, values)
    return True


def _check_inertia_matrix(path: Path, where: str, values: list[float]) -> None:
    """Refuse an inertia that is not positive definite or breaks the triangle inequality."""
    ixx, ixy, ixz, iyy, iyz, izz = values
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments = np.sort(np.linalg.eigvalsh(matrix))
    shown = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] <= 0:
        raise BadRobotFile(f"{path}: {where}: inertia is not positive definite (eigenvalues {shown})")
    if moments[2] > moments[0] + moments[1] + TRIANGLE_RTOL * moments[2]:
        raise BadRobotFile(
            f"{path}: {where}: inertia violates the triangle inequality (principal moments"
            f" {shown}: the largest exceeds the sum of the other two)"
        )


def _check_motion(path: Path, root: str, joints: dict[str, Joint], locked: set[str], massive: set[str]) -> list[str]:
    """Refuse a model with no movable joint or no moving mass; warn on massless joints.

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
    heavy = {link: link in massive for link in order}  # the subtree below the link carries mass
    for link in reversed(order[1:]):
        heavy[into[link].parent] = heavy[into[link].parent] or heavy[link]
    if not any(moves[link] and link in massive for link in order):
        raise BadRobotFile(
            f"{path}: no link carries mass: every link moved by a joint is massless (add <inertial> to the moving links)"
        )
    return [
        f"{path}: joint {joint.name!r} moves no mass (every link below it is massless);"
        " its mass-matrix row is zero, so forward dynamics will fail unless it is locked"
        for joint in movable
        if not heavy[joint.child]
    ]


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
    """Warn once per (link, mesh filename) that is missing, unreadable or refused."""
    return [
        f"{path}: mesh {shown(check.filename) or '(no filename)'} of link {name!r} {check.problem}; the viewer will draw simple geometry"
        for name, check in _mesh_checks(path, links, package_dirs)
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
