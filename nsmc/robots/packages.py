"""Package folders: where ``package://NAME/...`` and xacro's ``$(find NAME)`` point.

A ROS install finds packages through its index; nsmc has none, so the user declares them:

- ``--package-dir ROOT`` (``[robot] package_dirs = ["ROOT"]``): a folder holding packages. A
  package below it (at most three levels down) is found by the ``<name>`` of its
  ``package.xml``, else by its folder's name; ``ROOT/NAME/rest`` still resolves as before.
- ``--package-dir NAME=PATH``: one package, for the many description packages on PyPI that
  ship without a ``package.xml`` or under another folder name.
- the package that holds a xacro file itself, found by walking up from the file to a
  ``package.xml``; or, without one, the file's folder or its parent named as the package
  (``pkg/urdf/robot.xacro`` finds ``$(find pkg)``: both are folders the file may read anyway).

A package none of these holds is taken as the robot file's own folder or its parent when the
path asked below it is there (``beside_the_file``), with a warning: description packages on PyPI
often rename their folders (rtb-data ships ROS-Industrial's ``abb_irb140_support`` as
``abb_irb140_description``, its ``package://`` and ``$(find)`` names unchanged), and both are
folders the file may read anyway. Else the refusal names the ``--package-dir`` that would find it:
a folder of that name up to ``NEARBY_LEVELS`` above the file (``nearby_root``, by folder names alone).

Every declared folder is also a folder a robot file may read from (``nsmc.robots.mesh_policy``).
"""

from __future__ import annotations

import functools
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from pathlib import Path

#: how far below a declared root a package is looked for (ROOT/a/b/pkg)
SEARCH_DEPTH = 3
#: ``NAME=PATH``: a package name is letters, digits, ``_``, ``-`` and ``.``
_NAMED = re.compile(r"^([A-Za-z0-9_.-]+)=(.+)$")


class PackageDirs(tuple):
    """The declared package folders: a tuple of resolved folders (every root, every named
    package's folder), which is what the mesh rule reads from, plus the named packages."""

    named: Mapping[str, Path]
    roots: tuple[Path, ...]

    def __new__(cls, roots: Iterable[Path] = (), named: Mapping[str, Path] | None = None) -> PackageDirs:
        named = dict(named or {})
        roots = tuple(dict.fromkeys(Path(r) for r in roots))
        self = super().__new__(cls, dict.fromkeys([*roots, *named.values()]))
        self.named = named
        self.roots = roots
        return self

    def find(self, name: str) -> Path | None:
        """The folder of package ``name``: a named one, else the first root that holds it
        (by package.xml name, then by folder name, nearest first), else None."""
        if name in self.named:
            return self.named[name]
        for root in self.roots:
            found = _index(root).get(name)
            if found is not None:
                return found
        return None

    def candidates(self, rest: str) -> list[Path]:
        """The files ``package://rest`` may mean, in order: a package declared by name, joined
        with the rest; ``ROOT/rest`` for each root (the plain join Pinocchio makes); when none of
        those is a file, the package found below the roots, joined with the rest."""
        name, _, tail = rest.partition("/")
        if name in self.named:  # declared by name: that folder first
            return list(dict.fromkeys([self.named[name] / tail, *(root / rest for root in self.roots)]))
        out = [root / rest for root in self.roots]
        if not any(p.is_file() for p in out):  # a root's plain join wins: no search below the roots
            found = self.find(name)
            if found is not None:
                out.append(found / tail)
        return list(dict.fromkeys(out))


def as_package_dirs(package_dirs: Iterable[Path | str]) -> PackageDirs:
    """``package_dirs`` as PackageDirs (a plain sequence of folders: roots, no names)."""
    if isinstance(package_dirs, PackageDirs):
        return package_dirs
    return PackageDirs(Path(d) for d in package_dirs)


def parse_package_dirs(entries: Iterable[Path | str], base: Path | None = None) -> PackageDirs:
    """``ROOT`` and ``NAME=PATH`` entries (relative paths against ``base``, else the working
    directory), resolved, as PackageDirs. A PackageDirs among the entries keeps its names."""
    if isinstance(entries, PackageDirs):
        return entries
    roots: list[Path] = []
    named: dict[str, Path] = {}
    for entry in entries:
        if isinstance(entry, PackageDirs):
            roots += entry.roots
            named.update(entry.named)
            continue
        text = str(entry)
        match = _NAMED.match(text) if isinstance(entry, str) else None
        if match:
            named[match.group(1)] = _absolute(match.group(2), base)
        else:
            roots.append(_absolute(text, base))
    return PackageDirs(dict.fromkeys(roots), named)


def relative_entry(entry: str, base: Path) -> str:
    """A ``package_dirs`` entry of a file in ``base`` as an absolute one (``NAME=`` kept)."""
    match = _NAMED.match(entry)
    if match:
        return f"{match.group(1)}={_absolute(match.group(2), base)}"
    return str(_absolute(entry, base))


def own_package(path: Path) -> tuple[str, Path] | None:
    """(name, folder) of the package holding ``path``: the nearest folder above it with a
    package.xml (its ``<name>``, else the folder's name), or None."""
    for folder in Path(path).resolve().parents:
        manifest = folder / "package.xml"
        if manifest.is_file():
            return (_manifest_name(manifest) or folder.name), folder
        if folder == folder.parent:
            break
    return None


def _absolute(text: str, base: Path | None) -> Path:
    path = Path(text).expanduser()
    if not path.is_absolute() and base is not None:
        path = base / path
    return path.resolve()


def _manifest_name(manifest: Path) -> str | None:
    try:
        if manifest.stat().st_size > 1 << 20:
            return None
        name = ET.fromstring(manifest.read_bytes()).findtext("name")
    except (OSError, ET.ParseError):
        return None
    return name.strip() if name and name.strip() else None


@functools.lru_cache(maxsize=64)
def _index(root: Path) -> dict[str, Path]:
    """Package name -> folder for the packages at most SEARCH_DEPTH levels below ``root`` (and
    ``root`` itself): package.xml names first, then folder names; nearer ones win."""
    by_manifest: dict[str, Path] = {}
    by_folder: dict[str, Path] = {}
    level = [root]
    for depth in range(SEARCH_DEPTH + 1):
        following: list[Path] = []
        for folder in level:
            if depth > 0:
                by_folder.setdefault(folder.name, folder)
            manifest = folder / "package.xml"
            if manifest.is_file():
                name = _manifest_name(manifest)
                if name:
                    by_manifest.setdefault(name, folder)
            if depth == SEARCH_DEPTH:
                continue
            try:
                with os.scandir(folder) as entries:
                    following += sorted(
                        Path(e.path) for e in entries if e.is_dir() and not e.name.startswith(".") and e.name != "__pycache__"
                    )
            except OSError:
                continue
        level = following
    by_folder.setdefault(root.name, root)  # the root itself, named as the package: the last resort
    return {**by_folder, **by_manifest}


def beside_the_file(source: Path, tail: str, skip: Iterable[Path] = ()) -> Path | None:
    """The folder a package declared nowhere is taken as: the robot file's own folder, else its
    parent (none of ``skip``: folders too broad to be one robot's), the first in which ``tail``,
    the path asked below the package, exists; None when neither holds it or ``tail`` is empty."""
    tail = tail.strip().lstrip("/")
    if not tail:
        return None
    skipped = {Path(f) for f in skip}
    own = Path(source).resolve().parent
    for folder in (own, own.parent):
        if folder not in skipped and (folder / tail).exists():
            return folder
    return None


def beside_warnings(source: Path | str, found: Mapping[str, Path]) -> list[str]:
    """One warning per package ``beside_the_file`` found (package -> folder), except one whose
    folder bears its name: that is how a package is found anyway (``pkg/urdf/robot.urdf``)."""
    return [
        f"{source}: package {name!r} is declared nowhere; what the file asks of it is in {folder}, beside the"
        f" file: read from there (--package-dir {name}=PATH to name another folder)"
        for name, folder in found.items()
        if folder.name != name
    ]


#: how many folders above a robot file's own the refusal of an unknown package looks for it
NEARBY_LEVELS = 4
#: at most this many folders listed in that search (a hint must not walk a whole disk)
NEARBY_BUDGET = 5000


def nearby_root(path: Path, name: str, skip: Iterable[Path] = ()) -> tuple[Path, Path] | None:
    """(ROOT, folder) for a refusal to name: the nearest folder above ``path``'s own, at most
    NEARBY_LEVELS up and none of ``skip``, that holds a folder called ``name`` at most SEARCH_DEPTH
    below it (so that ``--package-dir ROOT`` finds it), or None. Folder names only: no file is read."""
    skipped = {Path(f) for f in skip}
    budget = NEARBY_BUDGET
    searched: Path | None = None  # the folder below, whose tree the level before went through deeper
    for root in list(Path(path).resolve().parents)[1 : 1 + NEARBY_LEVELS]:
        if root in skipped:
            break  # above a broad folder (home, the temporary folder, /) lies no robot's package tree
        level = [root]
        for _ in range(SEARCH_DEPTH):
            following: list[Path] = []
            for folder in level:
                try:
                    with os.scandir(folder) as entries:
                        children = sorted(
                            Path(e.path)
                            for e in entries
                            if e.is_dir() and not e.name.startswith(".") and Path(e.path) != searched
                        )
                except OSError:
                    continue
                budget -= len(children)
                for child in children:
                    if child.name == name:
                        return root, child
                if budget <= 0:
                    return None
                following += children
            level = following
        searched = root
    return None
