"""Robot file formats, told apart by content: URDF, xacro, MJCF, SDF.

Every place a robot file goes (``load_robot``, ``nsmc check``, ``--robot``, ``[robot] name``)
comes through :func:`prepare_robot_file`, which looks at the root element (and, for
``<robot>``, at xacro markup), not at the file's suffix, and turns the file into what the
loader builds from:

- URDF: the file itself; or, when nsmc derives something from it (inertia from geometry), a
  derived URDF;
- xacro: the URDF xacro expands it to (:mod:`nsmc.robots.xacro_expand`);
- MJCF: the file for Pinocchio's MJCF parser (:mod:`nsmc.robots.mjcf`);
- SDF: refused, with the command that converts it.

A derived URDF is written to the cache folder (one folder per content hash) with every mesh
path made absolute, so that geometry and mass properties are read from the files the original
named; the folders the original may read from come along as package folders, so the mesh rule
(:mod:`nsmc.robots.mesh_policy`) judges the derived file by the original's folders.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nsmc.errors import BadRobotFile
from nsmc.robots.limits import MAX_BYTES
from nsmc.robots.mesh_policy import allowed_roots, broad_folders, file_uri_path
from nsmc.robots.packages import PackageDirs, beside_the_file, beside_warnings, own_package, parse_package_dirs

#: suffixes that make a robot spec a path even before the file is found
ROBOT_FILE_SUFFIXES = (".urdf", ".xacro", ".xml", ".mjcf", ".sdf")
#: the density MuJoCo and nsmc give geometry without a mass [kg/m³] (water)
DEFAULT_DENSITY = 1000.0


def looks_like_robot_file(spec: str | Path) -> bool:
    """Whether a robot spec names a file (by its suffix), not a robot of ``nsmc robots``."""
    name = str(spec).lower()
    return name.endswith(ROBOT_FILE_SUFFIXES)


def robot_file_stem(path: str | Path) -> str:
    """A robot file's name without its format suffixes (``arm.urdf.xacro`` -> ``arm``)."""
    name = Path(path).name
    for suffix in (".xacro", *ROBOT_FILE_SUFFIXES):
        if name.lower().endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
    return name


@dataclass(frozen=True)
class FileOptions:
    """What a robot file needs besides its path: ``[robot]`` keys and the flags of the same name."""

    xacro_args: Mapping[str, str] = field(default_factory=dict)  #: ``--xacro-arg NAME:=VALUE``
    xacro_env: tuple[str, ...] = ()  #: ``--xacro-env NAME``: variables ``$(env NAME)`` may read
    inertia_from_geometry: bool = False  #: ``--inertia-from-geometry``
    density: float = DEFAULT_DENSITY  #: ``--density RHO`` [kg/m³]
    total_mass: float | None = None  #: ``--total-mass M`` [kg], shared by volume

    def __post_init__(self) -> None:
        if not (self.density > 0 and self.density < float("inf")):
            raise BadRobotFile(f"--density {self.density}: must be a positive number [kg/m³]")
        if self.total_mass is not None and not (0 < self.total_mass < float("inf")):
            raise BadRobotFile(f"--total-mass {self.total_mass}: must be a positive number [kg]")
        if (self.total_mass is not None or self.density != DEFAULT_DENSITY) and not self.inertia_from_geometry:
            which = "--total-mass" if self.total_mass is not None else "--density"
            raise BadRobotFile(f"{which} sizes the mass computed from geometry: give it with --inertia-from-geometry")


#: the ``[robot]`` keys (and load_robot keywords) of FileOptions
FILE_KEYS = ("xacro_args", "xacro_env", "inertia_from_geometry", "density", "total_mass")


def file_options(table: Mapping[str, object]) -> dict[str, object]:
    """The FileOptions keys of a ``[robot]`` table as load_robot's keywords (xacro arguments as
    text: ``true``/``false`` for booleans, as xacro spells them)."""
    out = {key: table[key] for key in FILE_KEYS if key in table}
    if "xacro_args" in out:
        out["xacro_args"] = {str(k): _xacro_text(v) for k, v in dict(out["xacro_args"]).items()}  # type: ignore[call-overload]
    if "xacro_env" in out:
        out["xacro_env"] = tuple(out["xacro_env"])  # type: ignore[arg-type]
    return out


#: the ``[robot]`` keys that are load_robot's keywords as they are (the file's keys go through file_options)
LOAD_KEYS = ("lock", "ee_frame", "chain", "balance_inertia", "package_dirs", "max_bodies")


def load_keywords(table: Mapping[str, Any]) -> dict[str, Any]:
    """A ``[robot]`` table's loading keys (package_dirs already absolute) as load_robot's keywords."""
    return {**{key: table[key] for key in LOAD_KEYS if key in table}, **file_options(table)}


def _xacro_text(value: object) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else str(value)


@dataclass
class PreparedFile:
    """A robot file made ready for the loader.

    Attributes:
        kind: "urdf", "xacro" or "mjcf".
        source: the file the user named (resolved).
        urdf: the URDF to build from (``source`` itself, or a derived file); None for MJCF.
        package_dirs: the package folders, with the source's own folders when ``urdf`` is derived.
        warnings: what preparing it found worth telling.
        computed_masses: link -> mass [kg] given from geometry (``--inertia-from-geometry``).
    """

    kind: str
    source: Path
    urdf: Path | None
    package_dirs: PackageDirs
    warnings: list[str] = field(default_factory=list)
    computed_masses: dict[str, float] = field(default_factory=dict)
    from_geometry: bool = False  #: built with --inertia-from-geometry
    computed_from: dict[str, str] = field(default_factory=dict)  #: link -> the geometry its mass came from
    mjcf: Path | None = None  #: MJCF: the inlined file Pinocchio's parser reads
    joint_losses: dict[str, tuple[float, float]] = field(default_factory=dict)  #: MJCF: joint -> (damping, frictionloss)
    joint_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)  #: MJCF: hinge/slide joint -> (lower, upper)
    mjcf_options: Any = None  #: MJCF: nsmc.robots.mjcf.ModelOptions (gravity, settotalmass)
    mjcf_root: ET.Element | None = None  #: MJCF: the inlined tree
    actuator_limits: dict[str, float] = field(default_factory=dict)  #: MJCF: joint -> its motors' torque bound

    @property
    def derived(self) -> bool:
        """Whether the model is built from a file nsmc wrote (expanded, inertias added, inlined)."""
        return self.mjcf is not None or (self.urdf is not None and self.urdf != self.source)

    def shown(self, message: str) -> str:
        """A message about the derived URDF as one about the user's file."""
        if not self.derived:
            return message
        label = f"{self.source} (as {'expanded by xacro' if self.kind == 'xacro' else 'nsmc derived it'})"
        if self.from_geometry:  # the refusal must not name the flag that was given
            from nsmc.robots.validate import MASSLESS_HINT  # here: validate needs numpy, `nsmc --help` must not

            message = message.replace(
                MASSLESS_HINT, " (--inertia-from-geometry found no geometry on them: no <collision> or <visual>)"
            )
        return message.replace(str(self.urdf or self.mjcf), label)


def detect_format(path: Path) -> str:
    """ "urdf", "xacro", "mjcf", "mjcf fragment" or "sdf", from the root element (``<robot>`` with
    or without xacro markup, ``<mujoco>``, ``<mujocoinclude>``, ``<sdf>``); "urdf" when the root cannot be read (the URDF
    checks then say what is wrong with the file)."""
    try:
        with open(path, "rb") as stream:
            head = stream.read(min(MAX_BYTES, 1 << 22))
    except OSError:
        return "urdf"
    root = _root_tag(head)
    if root == "mujoco":
        return "mjcf"
    if root == "mujocoinclude":
        return "mjcf fragment"
    if root == "sdf":
        return "sdf"
    if root == "robot" and _has_xacro_markup(head, path):
        return "xacro"
    return "urdf"


def prepare_robot_file(path: Path, package_dirs: Iterable[Path | str], options: FileOptions | None = None) -> PreparedFile:
    """Detect the format of ``path`` and make it ready for the loader (see the module's text).

    ``package_dirs``: the declared package folders (roots and ``NAME=PATH``), already absolute.

    Raises:
        BadRobotFile: an SDF file, what xacro refuses, a derived file that cannot be written.
    """
    options = options or FileOptions()
    source = Path(path).resolve()
    kind = detect_format(source)
    declared = parse_package_dirs(package_dirs)
    if kind == "sdf":
        raise BadRobotFile(
            f"{source}: an SDF file; nsmc reads URDF, xacro and MJCF: convert it with `gz sdf -p {source.name} > "
            f"{source.stem}.urdf` (Gazebo's sdformat) and load the URDF"
        )
    if kind in ("mjcf", "mjcf fragment"):
        if options.xacro_args or options.xacro_env:
            raise BadRobotFile(f"{source}: --xacro-arg/--xacro-env given, but the file is MJCF, not xacro")
        return _prepare_mjcf(source, declared, fragment=kind == "mjcf fragment")
    if kind == "urdf" and (options.xacro_args or options.xacro_env):
        raise BadRobotFile(f"{source}: --xacro-arg/--xacro-env given, but the file has no xacro markup")
    if kind == "urdf" and not options.inertia_from_geometry:
        return PreparedFile(kind, source, source, declared)

    dirs = source_package_dirs(source, declared, with_own_package=kind == "xacro")
    warnings: list[str] = []
    if kind == "xacro":
        from nsmc.robots.xacro_expand import expand_xacro

        expansion = expand_xacro(
            source,
            args=options.xacro_args,
            env=options.xacro_env,
            packages=dirs,
            read_roots=allowed_roots(source, dirs),
        )
        text = expansion.text
        warnings += expansion.warnings
    else:
        text = source.read_bytes().decode("utf-8", errors="replace").rstrip("\x00 \t\r\n")
    root = _parse_derived(source, text)
    warnings += _absolute_meshes(root, source, dirs)
    warnings = list(dict.fromkeys(warnings))  # xacro's $(find) and a mesh may say the same
    prepared = PreparedFile(kind, source, None, dirs, warnings)
    if options.inertia_from_geometry:
        from nsmc.robots.mass_properties import add_inertia_from_geometry

        masses, sources, more = add_inertia_from_geometry(root, source, dirs, options.density, options.total_mass)
        if not masses and not any(_has_mass(link) for link in root.findall("link")):
            why = f": {more[0].removeprefix(f'{source}: ')}" if more else " (no link has geometry)"
            extra = f" (and {len(more) - 1} more)" if len(more) > 1 else ""
            raise BadRobotFile(f"{source}: --inertia-from-geometry: no link's geometry gives it a mass{why}{extra}")
        prepared.computed_masses, prepared.computed_from = masses, sources
        prepared.from_geometry = True
        prepared.warnings += more
    prepared.urdf = write_derived(source, ET.tostring(root, encoding="unicode"))
    return prepared


def _prepare_mjcf(source: Path, declared: PackageDirs, *, fragment: bool) -> PreparedFile:
    """An MJCF file inlined into one (nsmc.robots.mjcf), mesh-geom inertias added; a fragment
    as a model beside it places it (nsmc.robots.mjcf_fragment)."""
    from nsmc.robots import mjcf
    from nsmc.robots.mjcf_fragment import fragment_in_context

    dirs = source_package_dirs(source, declared, with_own_package=False)
    roots = allowed_roots(source, dirs)
    try:
        if fragment:
            inlined = fragment_in_context(source, roots, "root <mujocoinclude>")
        else:
            inlined = mjcf.inline(source, roots)
    except mjcf.MjcfFragment:
        inlined = fragment_in_context(source, roots, "bodies directly under <mujoco>, no <worldbody>")
    mjcf.name_unnamed_joints(inlined.root)
    try:
        warnings = mjcf.without_fixed_joints(inlined.root, source)
        warnings += mjcf.without_loose_objects(inlined.root, source)  # before their masses are computed
        warnings += mjcf.unrepresented(inlined.root, source)
        masses = mjcf.add_mesh_inertias(inlined, source, dirs)
        losses, options = mjcf.joint_losses(inlined.root), mjcf.model_options(inlined.root)
        ranges = mjcf.joint_ranges(inlined.root)
        limits = mjcf.actuator_limits(inlined.root)
        mjcf.explicit_defaults(inlined.root)  # after every reading of the classes above: it removes them
        warnings += mjcf.without_height_fields(inlined.root, source)
        mjcf.orientations_as_quaternions(inlined.root)
    except ValueError as exc:  # a number that is not one (float("abc")), in a joint, orientation, option or compiler
        raise BadRobotFile(f"{source}: {' '.join(str(exc).split())[:200]}") from None
    prepared = PreparedFile("mjcf", source, None, dirs, [*warnings, *inlined.warnings], masses)
    prepared.computed_from = {body: "geoms, meshes included" for body in masses}
    prepared.joint_losses, prepared.mjcf_options, prepared.actuator_limits = losses, options, limits
    prepared.joint_ranges = ranges
    prepared.mjcf_root = inlined.root
    prepared.mjcf = write_derived(source, ET.tostring(inlined.root, encoding="unicode"), suffix=".xml")
    return prepared


def source_package_dirs(source: Path, declared: PackageDirs, *, with_own_package: bool) -> PackageDirs:
    """The declared package folders plus the source's own folder and its parent (unless too
    broad), where a derived URDF's meshes may be read, and (for xacro) the package holding it."""
    own = source.parent
    broad = broad_folders()
    roots = [*declared.roots, *(f for f in (own, own.parent) if f not in broad)]
    named = dict(declared.named)
    if with_own_package:
        found = own_package(source)
        if found is not None and found[1] not in broad:
            named.setdefault(found[0], found[1])
    return PackageDirs(dict.fromkeys(roots), named)


def derived_folder() -> Path:
    """Where derived URDFs are kept: the nsmc cache folder (``NSMC_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/nsmc``, else ``~/.cache/nsmc``), ``robot-files/``."""
    if os.environ.get("NSMC_CACHE_DIR"):
        base = Path(os.environ["NSMC_CACHE_DIR"])
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "nsmc"
    return base / "robot-files"


def write_derived(source: Path, text: str, suffix: str = ".urdf") -> Path:
    """Write a derived URDF once per content (its own folder, named by a hash of the source's
    path and the text), atomically; its path."""
    digest = hashlib.sha256(f"{source}\0{text}".encode()).hexdigest()[:16]
    target = derived_folder() / digest / f"{robot_file_stem(source)}{suffix}"
    if target.is_file() and target.read_text(errors="replace") == text:
        return target
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=target.parent, suffix=".tmp", delete=False) as tmp:
            tmp.write(text)
        os.replace(tmp.name, target)
    except OSError as exc:
        raise BadRobotFile(f"{source}: cannot write the derived URDF to {target.parent} ({exc.strerror or exc})") from None
    return target


def _parse_derived(source: Path, text: str) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as exc:
        raise BadRobotFile(f"{source}: the expanded file is not valid XML ({exc})") from None


def _absolute_meshes(root: ET.Element, source: Path, dirs: PackageDirs) -> list[str]:
    """Make every mesh path of the URDF absolute (it moves to the cache folder): a relative one
    against the source's folder (a relative ``file://`` too), ``package://`` through the package
    folders, else beside the source (``beside_the_file``: one warning per such package), the first
    file that exists; left as it is when none does, so the mesh rule says what is wrong. The warnings."""
    beside: dict[str, Path] = {}
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename.startswith("package://"):
            rest = filename[len("package://") :].lstrip("/")
            found = next((c for c in dirs.candidates(rest) if c.is_file()), None)
            if found is None:
                name, _, tail = rest.partition("/")
                folder = beside_the_file(source, tail, broad_folders())
                if folder is not None and (folder / tail).is_file():
                    found = folder / tail
                    beside.setdefault(name, folder)
            if found is not None:
                mesh.set("filename", str(found))
        elif (named := file_uri_path(filename)) is not None and not os.path.isabs(named):
            mesh.set("filename", str(source.parent / named))  # Gazebo's file://meshes/...
        elif filename and "://" not in filename and not os.path.isabs(filename):
            mesh.set("filename", str(source.parent / filename))
    return beside_warnings(source, beside)


_COMMENT = re.compile(rb"<!--.*?-->", re.S)
_INSTRUCTION = re.compile(rb"<\?.*?\?>", re.S)
_FIRST_TAG = re.compile(rb"<\s*([A-Za-z_][\w.\-]*:)?([A-Za-z_][\w.\-]*)")


def _root_tag(head: bytes) -> str | None:
    """The root element's local name, read from the file's start (comments, processing
    instructions and a DOCTYPE skipped)."""
    text = _INSTRUCTION.sub(b"", _COMMENT.sub(b"", head.lstrip(b"\xef\xbb\xbf")))
    text = re.sub(rb"<!DOCTYPE[^>]*>", b"", text, flags=re.I)
    match = _FIRST_TAG.search(text)
    return match.group(2).decode("ascii", "replace").lower() if match else None


def _has_xacro_markup(head: bytes, path: Path) -> bool:
    """xacro markup: a ``xacro:`` element, ``${...}`` or ``$(...)`` substitutions outside
    comments, or a ``.xacro`` suffix (an expanded file keeps xacro's namespace declaration: not markup)."""
    if str(path).lower().endswith(".xacro"):
        return True
    text = _COMMENT.sub(b"", head)  # expanded files keep the macros they came from in comments
    return b"<xacro:" in text or b"${" in text or b"$(" in text


def _has_mass(link: ET.Element) -> bool:
    """Whether a URDF link declares a positive mass of its own."""
    mass = link.find("inertial/mass")
    try:
        return mass is not None and float(mass.get("value", "0")) > 0
    except ValueError:
        return False
