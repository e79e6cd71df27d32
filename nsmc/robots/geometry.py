"""A robot's visual geometry, built only from the meshes the mesh rule lets it read.

Pinocchio (through coal and assimp) reads every mesh a URDF names, and refuses the whole
file when one is missing or corrupt. So the geometry is never built from the URDF as it is:
:func:`geometry_urdf` writes a copy in which every mesh the rule (:mod:`nsmc.robots.mesh_policy`)
accepts is an absolute path and every other one (missing, unreadable, refused) is simple
geometry: a sphere at the link and a stick to each child joint, so the arm's shape still
shows. A mesh that passes the rule but that Pinocchio still cannot load (a corrupt STL, a
text file named .dae) is found by loading the meshes one by one and drawn the same way.
Each replaced mesh is one warning.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from nsmc.robots.mesh_policy import check_mesh, shown
from nsmc.robots.validate import urdf_text


def geometry_urdf(urdf: Path, package_dirs: Sequence[Path], broken: frozenset[str] = frozenset()) -> tuple[str, list[str]]:
    """(URDF text for Pinocchio's geometry builder, warnings): visuals only, meshes checked.

    ``broken`` lists resolved mesh paths already known not to load (they become simple geometry).
    """
    root = ET.fromstring(urdf_text(urdf))  # as the model was built: trailing NULs dropped, a `world` declared
    children: dict[str, list[np.ndarray]] = {}
    for joint in root.findall("joint"):
        parent, origin = joint.find("parent"), joint.find("origin")
        xyz = _xyz(origin.get("xyz", "0 0 0")) if origin is not None else np.zeros(3)
        if parent is not None:
            children.setdefault(parent.get("link", ""), []).append(xyz)
    warnings: list[str] = []
    for link in root.findall("link"):
        replaced = False
        for visual in link.findall("visual"):
            geometry = visual.find("geometry")
            mesh = geometry.find("mesh") if geometry is not None else None
            if geometry is None or mesh is None:
                continue
            filename = mesh.get("filename", "")
            checked = check_mesh(filename, urdf, package_dirs)
            problem = checked.problem
            if checked.path is not None and str(checked.path) in broken:
                problem = "cannot be loaded (not a mesh Pinocchio can read)"
            if problem is None:
                mesh.set("filename", str(checked.path))  # the copy lives elsewhere: absolute paths
                continue
            geometry.remove(mesh)
            ET.SubElement(geometry, "sphere", radius="0.03")
            replaced = True
            warnings.append(
                f"mesh {shown(filename) or '(no filename)'} of link '{link.get('name')}' {problem}: drawn as simple geometry"
            )
        if replaced:
            for xyz in children.get(link.get("name", ""), []):
                _add_stick(link, xyz)
        for collision in link.findall("collision"):  # not drawn; keep Pinocchio from reading it
            link.remove(collision)
    return ET.tostring(root, encoding="unicode"), warnings


def build_visual_geometry(model: pin.Model, urdf: Path, package_dirs: Sequence[Path]) -> tuple[pin.GeometryModel, list[str]]:
    """The visual GeometryModel of ``model`` (built from ``urdf``) and the warnings of its meshes."""
    text, warnings = geometry_urdf(urdf, package_dirs)
    try:
        return pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL), warnings
    except (ValueError, RuntimeError):
        pass
    broken = frozenset(_unloadable_meshes(text))
    text, warnings = geometry_urdf(urdf, package_dirs, broken)
    try:
        return pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL), warnings
    except (ValueError, RuntimeError) as exc:  # not a mesh: keep the robot, draw nothing
        return pin.GeometryModel(), [*warnings, f"the visual geometry of {urdf} cannot be built ({exc}); nothing drawn"]


def _unloadable_meshes(text: str) -> list[str]:
    """The mesh files of a geometry URDF that Pinocchio fails to load, each tried alone."""
    probe = pin.Model()
    probe.addFrame(pin.Frame("probe", 0, 0, pin.SE3.Identity(), pin.FrameType.BODY))
    files = {m.get("filename", "") for m in ET.fromstring(text).iter("mesh")}
    bad = []
    for filename in sorted(files):
        one = (
            f'<robot name="probe"><link name="probe"><visual><geometry><mesh filename="{_attr(filename)}"/>'
            "</geometry></visual></link></robot>"
        )
        try:
            pin.buildGeomFromUrdfString(probe, one, pin.GeometryType.VISUAL)
        except (ValueError, RuntimeError):
            bad.append(filename)
    return bad


def _attr(text: str) -> str:
    return text.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")


def _xyz(text: str) -> np.ndarray:
    try:
        values = np.array([float(word) for word in text.split()])
    except ValueError:
        return np.zeros(3)
    return values if values.shape == (3,) else np.zeros(3)


def _add_stick(link: ET.Element, tip: np.ndarray, radius: float = 0.012) -> None:
    length = float(np.linalg.norm(tip))
    if length < 1e-3:
        return
    # A URDF cylinder lies along z: rotate z onto the link-to-joint direction.
    z = tip / length
    axis = np.cross([0.0, 0.0, 1.0], z)
    angle = float(np.arccos(np.clip(z[2], -1.0, 1.0)))
    rot = pin.AngleAxis(angle, axis / np.linalg.norm(axis)).matrix() if np.linalg.norm(axis) > 1e-9 else np.eye(3)
    if np.linalg.norm(axis) <= 1e-9 and z[2] < 0:
        rot = np.diag([1.0, -1.0, -1.0])
    rpy = pin.rpy.matrixToRpy(rot)
    visual = ET.SubElement(link, "visual")
    ET.SubElement(visual, "origin", xyz=" ".join(f"{v:.6g}" for v in tip / 2), rpy=" ".join(f"{v:.6g}" for v in rpy))
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, "cylinder", radius=f"{radius}", length=f"{length:.6g}")
