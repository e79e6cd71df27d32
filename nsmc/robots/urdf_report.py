"""``nsmc check``'s second reading of a URDF, by yourdfpy: what Pinocchio's model leaves out.

Pinocchio's model keeps the dynamics; the file also says how each link looks (mesh files and
their scale, primitive shapes, named materials with colours and textures), which the viewer
and replay.html draw. yourdfpy parses that independently of Pinocchio, and its validator is
a cross-check of the file. It is only imported here (trimesh makes it slow to import: about
0.5 s), so loading a robot or running an experiment never pays for it.
"""

from __future__ import annotations

import logging
from pathlib import Path


def urdf_report(path: Path) -> tuple[list[str], list[str]]:
    """(lines, warnings) for ``nsmc check``: one line per link with visuals (geometry and
    material), and yourdfpy's complaints about the file, each a one-line warning naming it."""
    from nsmc.errors import uninterrupted_import

    with uninterrupted_import():  # trimesh, imported by yourdfpy, swallows a Ctrl-C that lands in it
        import yourdfpy

    complaints: list[str] = []

    def collect(errors: list[Exception]) -> bool:
        complaints.extend(str(error) for error in errors)
        return not errors

    quiet = logging.getLogger("yourdfpy")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    lines: list[str] = []
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
        urdf.validate(validation_fn=collect)
        lines = _looks(urdf.robot)
    except Exception as exc:  # noqa: BLE001 - a second opinion must never stop the check
        complaints.append(f"could not load the file: {type(exc).__name__}: {exc}")
    finally:
        quiet.setLevel(level)
    return lines, [f"{path}: yourdfpy: {' '.join(c.split())}" for c in complaints]


def _looks(robot) -> list[str]:
    """``link: geometry, material`` for each link that has visuals."""
    named = {m.name: m for m in robot.materials if m.name}
    lines = []
    for link in robot.links:
        parts = []
        for visual in link.visuals:
            parts.append(f"{_geometry(visual.geometry)}{_material(visual.material, named)}")
        if parts:
            lines.append(f"{link.name}: {'; '.join(parts)}")
    return lines


def _geometry(geometry) -> str:
    if geometry is None:
        return "no geometry"
    if geometry.mesh is not None:
        scale = geometry.mesh.scale
        shown = "" if scale is None else f" (scale {' '.join(f'{s:g}' for s in _as_tuple(scale))})"
        return f"mesh {geometry.mesh.filename}{shown}"
    for kind in ("box", "cylinder", "sphere"):
        shape = getattr(geometry, kind, None)
        if shape is not None:
            sizes = {"box": lambda s: f"size {' '.join(f'{x:g}' for x in s.size)}"}.get(
                kind, lambda s: " ".join(f"{k} {getattr(s, k):g}" for k in ("radius", "length") if hasattr(s, k))
            )
            return f"{kind} {sizes(shape)}"
    return "geometry of an unknown kind"


def _material(material, named: dict) -> str:
    if material is None:
        return ", no material"
    full = named.get(material.name, material) if material.color is None and material.texture is None else material
    text = f", material '{material.name}'" if material.name else ", material"
    if full.color is not None and full.color.rgba is not None:
        text += " rgba " + " ".join(f"{x:g}" for x in full.color.rgba)
    if full.texture is not None and full.texture.filename:
        text += f" texture {full.texture.filename}"
    return text


def _as_tuple(scale) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in scale)
    except TypeError:
        return (float(scale),)
