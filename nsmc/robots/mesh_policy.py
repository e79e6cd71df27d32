"""Which files a URDF may make nsmc read: meshes and the files meshes point to.

A URDF is data that travels (results folders point at theirs, replay.html is made to be
shared), so a mesh path is not trusted to name any file on disk. A mesh or texture is read
only from

- the URDF's own folder tree,
- its parent folder's tree (the usual ``urdf/`` beside ``meshes/`` layout),
- except a folder too broad to stand for one robot (``/``, the home folder, the temporary
  folder, the folder holding the home folders): a URDF saved straight into ``~`` or ``/tmp``
  does not get to read everything below it,
- the package folders the caller declares (``package_dirs``: the example-robot-data share,
  ``[robot] package_dirs`` / ``--package-dir``), against which alone ``package://NAME/...``
  resolves (by folder, or by a package's name: :mod:`nsmc.robots.packages`).

Paths are resolved (symlinks and ``..`` included) before the check, and the same rule holds
for the files a mesh names: a Collada file's images (``<init_from>``) and an OBJ file's
material libraries (``mtllib``). Every place that builds geometry (Pinocchio, coal and assimp
through :mod:`nsmc.robots.geometry`, the viewer and replay.html) reads meshes only through
:func:`check_mesh`.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import unquote

from nsmc.robots.packages import as_package_dirs, beside_the_file

#: Mesh formats nsmc draws; others (glTF with external buffers, ...) could name further files.
MESH_FORMATS = (".stl", ".dae", ".obj")
#: A mesh file larger than this is not read (Pinocchio and the browser would hold it whole).
MAX_MESH_BYTES = 200 * 2**20


@dataclasses.dataclass(frozen=True)
class MeshCheck:
    """What became of one mesh filename: ``path`` to read, or why not (``problem``).

    ``refused`` is True when the file lies outside the folders a URDF may read (or names a
    file that does); False with a problem when it is missing or unreadable. ``beside``: (package,
    folder) where a ``package://`` name declared nowhere was taken as a folder beside the file
    (:func:`nsmc.robots.packages.beside_the_file`), for the loader's warning.
    """

    filename: str
    path: Path | None
    problem: str | None = None
    refused: bool = False
    beside: tuple[str, Path] | None = None


def broad_folders() -> set[Path]:
    """Folders too broad to be a robot's own tree: the parent rule skips them."""
    folders = {Path("/"), Path.home(), Path(tempfile.gettempdir()), Path.home().parent}
    return {f.resolve() for f in folders}


def allowed_roots(urdf: Path, package_dirs: Sequence[Path] = ()) -> tuple[Path, ...]:
    """The resolved folders whose trees a URDF's meshes may be read from."""
    own = Path(urdf).resolve().parent
    broad = broad_folders()
    roots = [folder for folder in (own, own.parent) if folder not in broad]
    roots += [Path(d).resolve() for d in package_dirs]
    return tuple(dict.fromkeys(roots))


def inside(path: Path, roots: Sequence[Path]) -> bool:
    """Whether the resolved ``path`` lies in one of the (resolved) ``roots``' trees."""
    return any(path == root or path.is_relative_to(root) for root in roots)


def file_uri_path(name: str) -> str | None:
    """The path a ``file://`` URI names (``file:///abs/x`` absolute, ``file://meshes/x``, Gazebo's,
    relative to the file that names it), None for any other name."""
    return unquote(name[len("file://") :]) if name.startswith("file://") else None


def _reach_hint(urdf: Path, target: Path) -> str:
    """The ``--package-dir`` that would let the file read ``target``: the folder both lie in
    (dexmate-urdf's arms name their hands' meshes as ``../../hands/...``), unless that is a folder
    no robot file is let read unasked (/, the home or temporary folder); else nothing."""
    common = Path(os.path.commonpath([urdf.resolve().parent, target]))
    if any(folder.is_relative_to(common) for folder in broad_folders()):  # common is or holds one
        return ""
    return f" (--package-dir {shown(str(common))} lets nsmc read there)"


def check_mesh(filename: str, urdf: Path, package_dirs: Sequence[Path] = (), named_needed: bool = True) -> MeshCheck:
    """Resolve a URDF mesh filename and check it, and the files it names, against the rule.
    ``named_needed``: False for a mesh read for its shape alone (its volume, for mass properties):
    a material library or image it names that is missing does not matter, one outside the
    allowed folders still refuses it (the mesh loader would open it)."""
    urdf = Path(urdf)
    roots = allowed_roots(urdf, package_dirs)
    if not filename.strip():
        return MeshCheck(filename, None, "has no filename")
    if filename.startswith("package://"):
        # joined as text, the way Pinocchio opens it ("dir" + "/" + rest): package:///a/b is
        # dir/a/b, never the absolute /a/b that Path(dir) / "/a/b" would give
        rest = filename[len("package://") :].lstrip("/")
        candidates = as_package_dirs(package_dirs).candidates(rest)
        name, _, tail = rest.partition("/")
        beside = None if any(c.is_file() for c in candidates) else beside_the_file(urdf, tail, broad_folders())
        if beside is not None:
            return dataclasses.replace(
                check_mesh(str(beside / tail), urdf, package_dirs, named_needed), filename=filename, beside=(name, beside)
            )
        if not candidates:
            return MeshCheck(filename, None, "is a package:// path, but no package folder is declared (--package-dir)")
    elif (uri_path := file_uri_path(filename)) is not None:
        candidates = [urdf.parent / uri_path]  # relative to the file, not the cwd (an absolute one stays absolute)
    elif "://" in filename:
        return MeshCheck(filename, None, "is a URL; only files are read", refused=True)
    else:
        candidates = [urdf.parent / filename]
    resolved = [c.resolve() for c in candidates]
    allowed = [r for r in resolved if inside(r, roots)]
    if not allowed:
        return MeshCheck(
            filename,
            None,
            f"resolves to {shown(str(resolved[0]))}, outside the folders a URDF may read{_reach_hint(urdf, resolved[0])}",
            refused=True,
        )
    found = next((r for r in allowed if r.is_file()), None)
    if found is None:
        return MeshCheck(filename, None, "not found")
    if found.suffix.lower() not in MESH_FORMATS:
        return MeshCheck(filename, None, f"is a {found.suffix or 'suffix-less'} file; nsmc reads {', '.join(MESH_FORMATS)}")
    try:
        size = found.stat().st_size
        if size > MAX_MESH_BYTES:
            return MeshCheck(filename, None, f"is {size / 2**20:.0f} MB, over the {MAX_MESH_BYTES // 2**20} MB limit")
        if not os.access(found, os.R_OK):
            return MeshCheck(filename, None, "cannot be read (permission denied)")
        named = _named_files(found)
    except _Unreadable as exc:
        return MeshCheck(filename, None, f"cannot be read ({exc})")
    except OSError as exc:
        return MeshCheck(filename, None, f"cannot be read ({exc.strerror})")
    for reference, target in named:
        if not inside(target, roots):
            return MeshCheck(filename, None, f"names {shown(reference)}, outside the folders a URDF may read", refused=True)
        if not target.is_file() and named_needed:
            return MeshCheck(filename, None, f"names {shown(reference)}, which is not found")
    return MeshCheck(filename, found)


def shown(text: str, limit: int = 200) -> str:
    """A file name as a message shows it: on one line (a name may hold newlines), not too long."""
    flat = " ".join(text.split()) if any(c in text for c in "\n\r\t") else text
    return flat if len(flat) <= limit else flat[:limit] + "..."


class _Unreadable(OSError):
    """A mesh file that cannot be parsed far enough to list the files it names."""


def _named_files(mesh: Path) -> list[tuple[str, Path]]:
    """(as written, resolved path) of every file a mesh names: Collada images, OBJ material libraries."""
    suffix = mesh.suffix.lower()
    if suffix == ".dae":
        return collada_images(mesh)
    if suffix == ".obj":
        names = []
        with mesh.open("rb") as stream:
            for line in stream:
                words = line.split(maxsplit=1)
                if len(words) == 2 and words[0] == b"mtllib":
                    text = words[1].decode("utf-8", "replace").strip()
                    names.append((text, _resolve_reference(text, mesh.parent)))
        return names
    return []


def collada_images(mesh: Path) -> list[tuple[str, Path]]:
    """(as written, resolved path) of the images a Collada file's ``<library_images>`` names
    (1.4 ``init_from``, 1.5 ``ref``); raises _Unreadable (an OSError subclass) if it cannot be parsed."""
    raw = mesh.read_bytes()
    head = raw.upper()
    if b"<!DOCTYPE" in head or b"<!ENTITY" in head:
        raise _Unreadable("a DOCTYPE or ENTITY declaration")
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise _Unreadable(f"not valid XML: {exc}") from None
    texts = []
    for library in root.iter():
        if isinstance(library.tag, str) and library.tag.endswith("library_images"):
            for element in library.iter():
                tag = element.tag if isinstance(element.tag, str) else ""
                text = (element.text or "").strip()
                if (tag.endswith("init_from") or tag.endswith("}ref") or tag == "ref") and text:
                    texts.append(element.text or "")
    return [(text, _resolve_reference(text, mesh.parent)) for text in texts]


def _resolve_reference(text: str, folder: Path) -> Path:
    """A file reference inside a mesh file, resolved like the viewer's loader does (relative
    to the mesh's folder; ``file://`` URIs as paths), symlinks included."""
    name = text.strip()
    uri = file_uri_path(name)
    path = Path(name if uri is None else uri)
    # Pinocchio's Collada reader uses the text unstripped; a stripped name that resolves is the same file.
    return (path if path.is_absolute() else folder / path).resolve()
