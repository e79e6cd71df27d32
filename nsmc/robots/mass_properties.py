"""Mass, centre of mass and inertia of a link from its geometry (``--inertia-from-geometry``).

A quarter of the robot files found in pip packages carry no ``<inertial>`` at all. MuJoCo
simulates such files by giving each geom the mass of its volume at a density; nsmc does the
same for every link without ``<inertial>``, from its collision geometry, else its visual
geometry (MuJoCo's URDF import gives a visual-only link no mass):

- primitives (box, cylinder, sphere, capsule) exactly, by their closed forms;
- a watertight mesh (every edge shared by exactly two triangles, in opposite directions) by
  its volume integrals (coal's ``computeVolume``/``computeCOM``/``computeMomentofInertia``,
  the divergence theorem over its triangles);
- any other mesh by its convex hull (qhull through coal's ``buildConvexHull``), as MuJoCo
  does for a mesh of ``inertia="convex"`` (its default, "legacy", integrates over the
  triangles as they are).

Density 1000 kg/m³ (water, MuJoCo's default), or a total mass shared among the computed links
in proportion to their volumes. Meshes are read only where the mesh rule allows
(:mod:`nsmc.robots.mesh_policy`).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np

from nsmc.errors import BadRobotFile
from nsmc.robots.mesh_policy import check_mesh, shown
from nsmc.robots.validate import comma_separated


@dataclass(frozen=True)
class Solid:
    """The mass properties of a body of unit density: volume [m³], centre [m] and inertia
    about the centre [m⁵] (multiply by a density for kg and kg m²), and how they were found."""

    volume: float
    centre: np.ndarray
    inertia: np.ndarray
    how: str

    def moved(self, rotation: np.ndarray, offset: np.ndarray) -> Solid:
        """The same body placed by (rotation, offset) in another frame."""
        return Solid(self.volume, rotation @ self.centre + offset, rotation @ self.inertia @ rotation.T, self.how)


def box(size: Sequence[float] | np.ndarray) -> Solid:
    x, y, z = (float(s) for s in size)
    v = x * y * z
    return Solid(v, np.zeros(3), v / 12 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y]), "box")


def cylinder(radius: float, length: float) -> Solid:
    """A cylinder along z, centred."""
    r, h = float(radius), float(length)
    v = math.pi * r * r * h
    side = v * (3 * r * r + h * h) / 12
    return Solid(v, np.zeros(3), np.diag([side, side, v * r * r / 2]), "cylinder")


def sphere(radius: float) -> Solid:
    r = float(radius)
    v = 4 / 3 * math.pi * r**3
    return Solid(v, np.zeros(3), np.eye(3) * 0.4 * v * r * r, "sphere")


def capsule(radius: float, length: float) -> Solid:
    """A cylinder of ``length`` along z with two hemispherical caps, centred."""
    r, h = float(radius), float(length)
    vc, vs = math.pi * r * r * h, 4 / 3 * math.pi * r**3
    # each cap, of volume vs/2: 2/5 (vs/2) r² about the flat face's centre, about either axis; its
    # centre of mass lies 3r/8 beyond that face, h/2 + 3r/8 from the middle:
    # 2/5 r² - (3r/8)² + (h/2 + 3r/8)² = 2/5 r² + h²/4 + 3hr/8, times the cap's volume, about a transverse axis
    axial = vc * r * r / 2 + vs * 0.4 * r * r
    side = vc * (3 * r * r + h * h) / 12 + vs * (0.4 * r * r + h * h / 4 + 3 * h * r / 8)
    return Solid(vc + vs, np.zeros(3), np.diag([side, side, axial]), "capsule")


def mesh_solid(path: Path, scale: Sequence[float] | np.ndarray = (1.0, 1.0, 1.0), mode: str = "auto") -> Solid:
    """A mesh file's body: by its volume integrals when it is watertight, else its convex hull
    (``mode`` "auto"); "exact": the volume integrals whatever the surface (MJCF's
    ``inertia="exact"``), "convex": the hull (``inertia="convex"``).

    Raises:
        ValueError: the mesh cannot be read or has no volume.
    """
    import coal  # Pinocchio's collision library, installed with the pin wheel

    _check_stl(Path(path))
    try:
        model = coal.MeshLoader().load(str(path), np.asarray(scale, dtype=float))
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"cannot be read ({' '.join(str(exc).split())[:120]})") from None
    if model.num_vertices and not np.all(np.isfinite(np.asarray(model.vertices()))):
        raise ValueError("has a vertex that is not a finite number")  # before coal's hull and integrals crash on it
    triangles = np.array([[t[0], t[1], t[2]] for t in (model.tri_indices(i) for i in range(model.num_tris))], dtype=np.int64)
    if mode == "exact" or (mode == "auto" and watertight(triangles)):
        volume = float(model.computeVolume())
        sign = 1.0 if volume > 0 else -1.0  # triangles wound inward: the integrals change sign
        if abs(volume) > 0:
            centre = np.asarray(model.computeCOM(), dtype=float)
            inertia = sign * np.asarray(model.computeMomentofInertiaRelatedToCOM(), dtype=float)
            return Solid(abs(volume), centre, inertia, "mesh")
        if mode == "exact":
            raise ValueError("has no volume")
    if model.num_vertices < 4:
        raise ValueError("has no volume (fewer than four points)")
    model.buildConvexHull(True, "Qt")  # its return value is False for hulls that are fine (coal 3.0): look at the hull
    if model.convex is None:
        raise ValueError("has no convex hull (its points lie in a plane)")
    hull = model.convex
    volume = float(hull.computeVolume())
    if not volume > 0:
        raise ValueError("has no volume (its points lie in a plane)")
    centre = np.asarray(hull.computeCOM(), dtype=float)
    return Solid(volume, centre, np.asarray(hull.computeMomentofInertiaRelatedToCOM(), dtype=float), "mesh hull")


def _check_stl(path: Path) -> None:
    """An STL file's own consistency, before coal reads it: a binary one holds the faces its
    header claims, and every coordinate is a finite number (coal's hull and its eigen solver
    are not made for NaN: they crashed on it, after printing to the process's stderr)."""
    if path.suffix.lower() != ".stl":
        return
    data = path.read_bytes()
    if len(data) >= 84 and not data[:5].lower() == b"solid":
        faces = int.from_bytes(data[80:84], "little")
        if len(data) < 84 + 50 * faces:  # longer is tolerated: some exporters pad
            raise ValueError(f"is a binary STL whose header claims {faces} faces, but the file holds {(len(data) - 84) // 50}")
        rows = np.frombuffer(data, dtype=np.dtype([("f", "<f4", 12), ("a", "<u2")]), count=faces, offset=84)["f"]
    else:
        numbers = re.findall(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", data)
        try:
            rows = np.array(numbers, dtype=float)
        except ValueError:
            raise ValueError("is an ASCII STL with a vertex that is not three numbers") from None
    if not np.all(np.isfinite(rows)):
        raise ValueError("has a vertex that is not a finite number")


def watertight(triangles: np.ndarray) -> bool:
    """Every directed edge once and its reverse once: a closed, consistently wound surface."""
    if len(triangles) < 4:
        return False
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    if np.any(edges[:, 0] == edges[:, 1]):
        return False
    n = int(triangles.max()) + 1
    codes = edges[:, 0] * n + edges[:, 1]
    if len(np.unique(codes)) != len(codes):
        return False
    return bool(np.all(np.isin(edges[:, 1] * n + edges[:, 0], codes)))


def combined(parts: Sequence[Solid]) -> Solid:
    """Several bodies of one density as one: total volume, common centre, inertia about it."""
    volume = sum(p.volume for p in parts)
    centre = np.sum([p.volume * p.centre for p in parts], axis=0) / volume
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.centre - centre
        inertia += p.inertia + p.volume * (d @ d * np.eye(3) - np.outer(d, d))
    return Solid(volume, centre, inertia, " + ".join(sorted({p.how for p in parts})))


def add_inertia_from_geometry(
    root: ET.Element, source: Path, package_dirs: Sequence[Path], density: float, total_mass: float | None
) -> tuple[dict[str, float], dict[str, str], list[str]]:
    """Give every link of the URDF tree ``root`` that has no ``<inertial>`` one computed from its
    collision geometry, else its visual geometry (in place); a link whose ``<inertial>`` gives a
    mass but no ``<inertia>`` keeps its mass and centre of mass and gets the rotational inertia of
    that geometry at that mass. Mesh filenames are read as the mesh rule allows them for ``source``.

    Returns:
        (link -> mass [kg], link -> what it was computed from, warnings: geometry that gave no volume).
    """
    solids: dict[str, Solid] = {}
    sources: dict[str, str] = {}
    warnings: list[str] = []
    masses = {}
    for link in root.findall("link"):
        inertial = link.find("inertial")
        partial = inertial is not None and inertial.find("mass") is not None and inertial.find("inertia") is None
        if inertial is not None and not partial:
            continue
        name = link.get("name", "")
        if partial and _given_mass(cast(ET.Element, inertial)) == 0.0:
            _write_inertia(cast(ET.Element, inertial), np.zeros((3, 3)))  # <mass value="0"/> alone: a massless link
            continue
        solid, how = _link_solid(link, source, package_dirs, name, warnings)
        if solid is None:
            if partial:
                raise BadRobotFile(
                    f"{source}: link '{name}': <inertial> has a mass but no <inertia>, and the link has no collision or"
                    " visual geometry to compute it from"
                )
            continue
        if partial:
            assert inertial is not None
            mass = _given_mass(inertial)
            if mass is not None:
                _write_inertia(inertial, mass / solid.volume * solid.inertia)
                masses[name], sources[name] = mass, f"{how} (the inertia; the mass and centre as the file gives them)"
            continue
        solids[name], sources[name] = solid, how
    total_volume = sum(s.volume for s in solids.values())
    rho = total_mass / total_volume if total_mass is not None and total_volume > 0 else density
    for name, solid in solids.items():
        link = next(link for link in root.findall("link") if link.get("name") == name)
        masses[name] = rho * solid.volume
        _write_inertial(link, rho * solid.volume, solid.centre, rho * solid.inertia)
    if total_mass is not None and not solids:
        warnings.append(f"{source}: --total-mass {total_mass:g}: no link without <inertial> has geometry to share it")
    return masses, sources, warnings


def _link_solid(
    link: ET.Element, source: Path, package_dirs: Sequence[Path], name: str, warnings: list[str]
) -> tuple[Solid | None, str]:
    """The solid of a link's collision geometry, else its visual geometry, and which it was."""
    for kind in ("collision", "visual"):
        parts = [s for e in link.findall(kind) if (s := _element_solid(e, source, package_dirs, name, warnings)) is not None]
        if parts:
            solid = combined(parts)
            return solid, f"{kind}: {solid.how}"
    return None, ""


def _given_mass(inertial: ET.Element) -> float | None:
    """The ``<mass value>`` of an inertial when it is a finite number >= 0 (else the file's check
    refuses it by name)."""
    try:
        mass = float(cast(ET.Element, inertial.find("mass")).get("value", ""))
    except ValueError:
        return None
    return mass if 0 <= mass < math.inf else None


def _write_inertia(inertial: ET.Element, inertia: np.ndarray) -> None:
    """An ``<inertia>`` for an inertial that has none: ``inertia`` (about the centre, in the base
    axes of the link) turned into the inertial's own frame (its origin's rpy)."""
    origin = inertial.find("origin")
    try:
        rpy = _floats(origin.get("rpy", "0 0 0"), 3, "rpy") if origin is not None else np.zeros(3)
    except ValueError:
        return  # the file's check refuses the origin by name
    turn = _rpy_matrix(rpy)
    local = turn.T @ inertia @ turn
    keys = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}
    ET.SubElement(inertial, "inertia", {k: repr(float(local[i, j])) for k, (i, j) in keys.items()})


def _element_solid(
    element: ET.Element, source: Path, package_dirs: Sequence[Path], link: str, warnings: list[str]
) -> Solid | None:
    geometry = element.find("geometry")
    if geometry is None or len(geometry) == 0:
        return None
    shape = geometry[0]
    try:
        if shape.tag == "box":
            solid = box(_floats(shape.get("size", ""), 3, "size"))
        elif shape.tag in ("cylinder", "capsule"):
            r, h = (_floats(shape.get(key, ""), 1, key)[0] for key in ("radius", "length"))
            solid = cylinder(r, h) if shape.tag == "cylinder" else capsule(r, h)
        elif shape.tag == "sphere":
            solid = sphere(_floats(shape.get("radius", ""), 1, "radius")[0])
        elif shape.tag == "mesh":
            filename = shape.get("filename", "")
            checked = check_mesh(filename, source, package_dirs, named_needed=False)  # its shape alone
            if checked.path is None:
                warnings.append(f"{source}: link '{link}': mesh {shown(filename)} {checked.problem}: no mass from it")
                return None
            scale = _floats(shape.get("scale", "1 1 1"), 3, "scale")
            solid = mesh_solid(checked.path, scale)
        else:
            return None
        origin = element.find("origin")
        xyz = _floats(origin.get("xyz", "0 0 0"), 3, "origin xyz") if origin is not None else np.zeros(3)
        rpy = _floats(origin.get("rpy", "0 0 0"), 3, "origin rpy") if origin is not None else np.zeros(3)
    except ValueError as exc:
        warnings.append(f"{source}: link '{link}': {element.tag} {shape.tag} {exc}: no mass from it")
        return None
    if not (solid.volume > 0 and math.isfinite(solid.volume)):
        warnings.append(f"{source}: link '{link}': {element.tag} {shape.tag} has no volume: no mass from it")
        return None
    return solid.moved(_rpy_matrix(rpy), xyz)


def _floats(text: str, n: int, key: str) -> np.ndarray:
    try:
        values = np.array([float(v) for v in comma_separated(text, n).split()], dtype=float)
    except ValueError:
        values = np.array([math.nan])
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise ValueError(f"has {key}={text!r} where {n} number{'s belong' if n > 1 else ' belongs'}")
    return values


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _write_inertial(link: ET.Element, mass: float, centre: np.ndarray, inertia: np.ndarray) -> None:
    inertial = ET.Element("inertial")
    ET.SubElement(inertial, "origin", xyz=" ".join(repr(float(c)) for c in centre), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(mass)))
    keys = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}
    ET.SubElement(inertial, "inertia", {k: repr(float(inertia[i, j])) for k, (i, j) in keys.items()})
    link.insert(0, inertial)
