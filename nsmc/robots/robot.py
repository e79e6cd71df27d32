"""Robots: one loader from a URDF path, a shipped name or an example-robot-data name.

A :class:`Robot` holds the Pinocchio model used as the plant (exact rigid-body dynamics),
its geometry (loaded on demand, for the viewer), and what a controller or the simulator
needs to know about the arm: sizes, joint names, limits, damping, friction and the
end-effector frame. Floating bases are refused; joints can be locked by name to cut a
fixed-base sub-chain out of a bigger robot.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import importlib.util
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import ClassVar, cast

import numpy as np
import pinocchio as pin

from nsmc.errors import BadRobotFile, FloatingBase, UnknownRobot, close_matches
from nsmc.robots.end_effector import choose_end_effector
from nsmc.robots.formats import (
    DEFAULT_DENSITY,
    FileOptions,
    PreparedFile,
    looks_like_robot_file,
    prepare_robot_file,
    robot_file_stem,
)
from nsmc.robots.frames import frame_id, reduced_model
from nsmc.robots.geometry import build_visual_geometry
from nsmc.robots.limits import over_body_limit
from nsmc.robots.mesh_policy import broad_folders
from nsmc.robots.packages import parse_package_dirs
from nsmc.robots.validate import (
    MAX_BODIES,
    NEGATIVE_ACCEPT,
    automatic_locks,
    check_urdf,
    hold_base_hint,
    inertia_problem,
    refused_meshes,
    sub_chain,
    urdf_problems,
    urdf_source,
)


def shipped_folder(package: str) -> Path:
    """The folder of a data package installed with nsmc (``nsmc.urdf``, ``nsmc.experiments``):
    inside the installed nsmc, or the checkout's top-level folder that pyproject.toml maps to it
    (an editable install). Found through the import system, not by walking up from this file."""
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        raise ImportError(f"{package} is not installed with nsmc: reinstall it (pip install nsmc)")
    return Path(spec.origin).resolve().parent


#: Robot descriptions this project ships (``urdf/`` of the repository, ``nsmc/urdf`` installed).
URDF_DIR = shipped_folder("nsmc.urdf")


@dataclasses.dataclass(frozen=True)
class CatalogueEntry:
    """How to load one example-robot-data robot as a fixed-base arm."""

    urdf: str  #: path below example-robot-data's ``robots/`` folder
    ee_frame: str  #: end-effector frame
    lock: tuple[str, ...] = ()  #: joints locked at their neutral value (fingers, grippers)


#: example-robot-data robots that are fixed-base arms (or become one by locking joints).
#: The files are resolved from the installed package, which ships no loader of its own
#: for every version, so the table lives here.
EXAMPLE_ROBOTS: dict[str, CatalogueEntry] = {
    "double_pendulum": CatalogueEntry("double_pendulum_description/urdf/double_pendulum.urdf", "link2"),
    "double_pendulum_continuous": CatalogueEntry("double_pendulum_description/urdf/double_pendulum_continuous.urdf", "link2"),
    "kinova": CatalogueEntry("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "panda": CatalogueEntry(
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        ("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "asr_twodof": CatalogueEntry("asr_twodof_description/urdf/TwoDofs.urdf", "Tip"),
    "bravo7": CatalogueEntry("bravo7_description/urdf/bravo7_no_ee.urdf", "end_effector_ball"),
    # whole robots whose arms load with chain = "from..to" (docs/robots.md lists the chains)
    "baxter": CatalogueEntry("baxter_description/urdf/baxter.urdf", "left_wrist"),
    "talos": CatalogueEntry("talos_data/robots/talos_reduced.urdf", "arm_left_7_link"),
    "tiago": CatalogueEntry("tiago_description/robots/tiago.urdf", "arm_7_link"),
    "ur3": CatalogueEntry("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": CatalogueEntry("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": CatalogueEntry("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "xarm7": CatalogueEntry("xarm_description/urdf/xarm7.urdf", "link_eef"),
    "z1": CatalogueEntry("z1_description/urdf/z1.urdf", "link06", ("jointGripper",)),
}


def example_robot_data_share() -> Path | None:
    """The ``share`` folder holding ``example-robot-data/robots``, or None if not installed."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    return share if (share / "example-robot-data" / "robots").is_dir() else None


def shipped_robots() -> dict[str, Path]:
    """Robots in ``urdf/``, by file stem."""
    return {p.stem: p for p in sorted(URDF_DIR.glob("*.urdf"))}


def available_robots() -> dict[str, str]:
    """Every loadable name and where it comes from ('urdf/' or 'example-robot-data')."""
    names = {name: "urdf/" for name in shipped_robots()}
    if example_robot_data_share() is not None:
        names.update({name: "example-robot-data" for name in EXAMPLE_ROBOTS})
    return names


@dataclasses.dataclass(eq=False)
class Robot:
    """A fixed-base arm: the Pinocchio model of the plant and what is known about it.

    Attributes:
        name: short name (file stem or catalogue name).
        urdf_path: the URDF the model was built from; None for a model built in memory
            (:meth:`from_model`), which meta.json records as ``"in-memory model"``.
        model: Pinocchio model (after locking joints).
        ee_frame: name of the end-effector frame.
        warnings: what the checks found worth telling but not fatal.
        given_visual: the visual geometry handed to :meth:`from_model`, if any.
    """

    name: str
    urdf_path: Path | None
    model: pin.Model
    ee_frame: str
    package_dirs: tuple[Path, ...] = ()
    locked: Mapping[str, float] = dataclasses.field(default_factory=dict)
    warnings: list[str] = dataclasses.field(default_factory=list)
    given_visual: pin.GeometryModel | None = None
    chain: str | None = None  #: ``from_link..to_link`` when the robot is a sub-chain of its file
    #: the file the user named when the model comes from another (a xacro's expansion, a URDF
    #: with inertias added, an MJCF file); None when it is ``urdf_path`` itself
    file: Path | None = None
    #: link -> mass [kg] computed from its geometry (``inertia_from_geometry``)
    computed_masses: Mapping[str, float] = dataclasses.field(default_factory=dict)
    #: link -> the geometry its computed mass came from ("collision: box + mesh", "visual: mesh hull")
    computed_from: Mapping[str, str] = dataclasses.field(default_factory=dict)
    #: MJCF: the file Pinocchio's parser read (includes inlined); the visual geometry comes from it
    mjcf_path: Path | None = None
    balance_inertia: bool = False  #: the file's inertias were repaired (``load_robot(balance_inertia=True)``)
    ee_reason: str = (
        ""  #: why ``ee_frame`` is the end effector (given, the catalogue's, or by the rule of nsmc.robots.end_effector)
    )

    #: what meta.json says in place of a URDF path for a robot built from a model in memory
    IN_MEMORY: ClassVar[str] = "in-memory model"

    @classmethod
    def from_model(
        cls,
        model: pin.Model | pin.RobotWrapper,
        ee_frame: str | None = None,
        visual_model: pin.GeometryModel | None = None,
        *,
        name: str | None = None,
    ) -> Robot:
        """A robot from a Pinocchio model held in memory, or from a ``pin.RobotWrapper`` (its
        model and visual model), e.g. ``pin.buildSampleModelManipulator()`` or
        ``pin.RobotWrapper.BuildFromURDF(...)``.

        The model is the plant as it is (copied, so the caller's model is not changed by a
        payload or a nominal error). The viewer draws ``visual_model`` when given, else simple
        geometry (a sphere per joint, a stick to each child). Sweeps need a file: their
        workers rebuild the robot from its experiment document, so a model in memory runs in
        ``simulate`` and ``run_experiment``, not in ``nsmc sweep``.

        Args:
            model: the model, or a RobotWrapper (whose ``visual_model`` is used unless one is given).
            ee_frame: end-effector frame; default: chosen by name (nsmc.robots.end_effector).
            visual_model: geometry for the viewer and replay.html.
            name: a short name for tables and meta.json (default: the model's own name, else "model").

        Raises:
            FloatingBase, BadRobotFile: a floating base, no moving joint, an unknown frame.
        """
        if not isinstance(model, pin.Model):  # a RobotWrapper, or anything holding .model
            wrapper = model
            model = getattr(wrapper, "model", None)
            if not isinstance(model, pin.Model):
                raise BadRobotFile(f"Robot.from_model needs a pin.Model or a pin.RobotWrapper, got {type(wrapper).__name__}")
            if visual_model is None:
                visual_model = getattr(wrapper, "visual_model", None)
        model = pin.Model(model)
        name = name or model.name or "model"
        where = f"{cls.IN_MEMORY} '{name}'"
        _refuse_floating_base(model, where)
        if model.nv == 0:
            raise BadRobotFile(f"{where}: no movable joint")
        frame, reason = (ee_frame, "given") if ee_frame else choose_end_effector(model)
        if not model.existFrame(frame):
            frames = [f.name for f in model.frames]
            raise BadRobotFile(f"{where}: no frame '{frame}'{close_matches(frame, frames)}")
        return cls(name, None, model, frame, given_visual=visual_model, ee_reason=reason)

    def __post_init__(self) -> None:
        self.data = self.model.createData()
        self.ee_frame_id = frame_id(self.model, self.ee_frame)  # a link and a joint may share a name: the link

    # --- sizes and names -------------------------------------------------------------
    @property
    def n(self) -> int:
        """Degrees of freedom (= nv, the tangent-space size every torque and error has)."""
        return self.model.nv

    @property
    def nq(self) -> int:
        """Configuration size (> n when there are continuous joints: cos/sin pairs)."""
        return self.model.nq

    @property
    def joint_names(self) -> list[str]:
        """Names of the moving joints, in the model's order."""
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    @property
    def dof_names(self) -> list[str]:
        """One name per velocity coordinate (a joint's name, suffixed when nv > 1)."""
        names = []
        for i in range(1, self.model.njoints):
            nv = self.model.joints[i].nv
            base = self.model.names[i]
            names += [base] if nv == 1 else [f"{base}[{k}]" for k in range(nv)]
        return names

    # --- what the URDF declares -------------------------------------------------------
    @property
    def effort_limit(self) -> np.ndarray:
        """Torque bound per DOF [N m or N]; inf where the URDF gives none (0 means none)."""
        lim = np.array(self.model.upperEffortLimit, dtype=float)
        return np.where((lim > 0) & (lim < 1e300), lim, np.inf)  # a model built in memory says "none" with the largest float

    @property
    def velocity_limit(self) -> np.ndarray:
        """Speed bound per DOF [rad/s or m/s]; inf where the URDF gives none."""
        lim = np.array(self.model.upperVelocityLimit, dtype=float)
        return np.where((lim > 0) & (lim < 1e300), lim, np.inf)

    @property
    def damping(self) -> np.ndarray:
        """Viscous damping per DOF from ``<dynamics damping>`` [N m s/rad]."""
        return np.array(self.model.damping, dtype=float)

    @property
    def friction(self) -> np.ndarray:
        """Dry (Coulomb) friction per DOF from ``<dynamics friction>`` [N m]."""
        return np.array(self.model.upperDryFrictionLimit, dtype=float)

    @property
    def prismatic(self) -> np.ndarray:
        """Per DOF, whether it is a prismatic joint's (a length [m], not an angle [rad])."""
        out = np.zeros(self.n, dtype=bool)
        for joint in self.model.joints[1:]:
            kind = joint.shortname().removeprefix("JointModel")  # PX, PY, PZ, PrismaticUnaligned
            out[joint.idx_v : joint.idx_v + joint.nv] = kind.startswith("P") and not kind.startswith("Planar")
        return out

    @property
    def masses(self) -> dict[str, float]:
        """Mass of each moving body [kg] (fixed links merged into their parent)."""
        return {self.model.names[i]: float(self.model.inertias[i].mass) for i in range(1, self.model.njoints)}

    def neutral(self) -> np.ndarray:
        """The model's neutral configuration (zero angles; cos=1, sin=0 for continuous joints)."""
        return pin.neutral(self.model)

    # --- kinematics --------------------------------------------------------------------
    def ee_position(self, q: np.ndarray) -> np.ndarray:
        """End-effector frame position in the world [m] at configuration q."""
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.ee_frame_id].translation.copy()

    # --- geometry (viewer only, so loaded on demand: meshes are slow to read) ----------
    @cached_property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry, reduced like the model when joints are locked; meshes the mesh rule
        refuses, or that cannot be read, are simple geometry (``geometry_warnings`` says which).
        For a model in memory: the geometry it was given, or simple geometry."""
        if self.given_visual is not None:
            return self.given_visual
        if self.mjcf_path is not None:
            return self._mjcf_geometry()
        if self.urdf_path is None:
            return simple_geometry(self.model)
        return self._geometry(pin.GeometryType.VISUAL)

    @property
    def source(self) -> str:
        """Where the model came from: the file the user named, or ``"in-memory model"``."""
        if self.file is not None:
            return str(self.file)
        return str(self.urdf_path) if self.urdf_path is not None else self.IN_MEMORY

    @property
    def geometry_warnings(self) -> list[str]:
        """One line per mesh drawn as simple geometry (after ``visual_model`` is built)."""
        self.visual_model  # noqa: B018 - builds it, once
        return list(getattr(self, "_geometry_warnings", []))

    def _geometry(self, kind: pin.GeometryType) -> pin.GeometryModel:
        if kind != pin.GeometryType.VISUAL:
            raise ValueError("only the visual geometry is built (collision geometry is not used)")
        if self.urdf_path is None:  # a model in memory: nothing to build from (visual_model says what it draws)
            return simple_geometry(self.model)
        full = build_urdf_model(self.urdf_path)
        geom, self._geometry_warnings = build_visual_geometry(full, self.urdf_path, self.package_dirs)
        if not self.locked:
            return geom
        ids = [full.getJointId(name) for name in self.locked]
        q_lock = _lock_configuration(full, self.locked)
        _, (reduced,) = reduced_model(full, ids, q_lock, [geom])
        return reduced

    def _mjcf_geometry(self) -> pin.GeometryModel:
        """An MJCF robot's visual geometry from Pinocchio's MJCF reader, when every mesh the file
        names passes the mesh rule (for the user's file); else simple geometry, with a warning."""
        from nsmc.robots.mesh_policy import check_mesh, shown
        from nsmc.robots.mjcf import mesh_files

        if self.mjcf_path is None:
            return
        source = self.file or self.mjcf_path
        for filename in mesh_files(self.mjcf_path):
            problem = check_mesh(filename, source, self.package_dirs).problem
            if problem is not None:
                self._geometry_warnings = [f"mesh {shown(filename)} of {source} {problem}: the robot is drawn as simple geometry"]
                return simple_geometry(self.model)
        try:
            full = pin.buildModelFromMJCF(str(self.mjcf_path))
            geom = pin.buildGeomFromMJCF(full, str(self.mjcf_path), pin.GeometryType.VISUAL)
        except Exception as exc:  # noqa: BLE001 - a mesh Pinocchio cannot read: keep the robot, draw it simply
            self._geometry_warnings = [
                f"the visual geometry of {source} cannot be built ({' '.join(str(exc).split())[:150]}): simple geometry"
            ]
            return simple_geometry(self.model)
        self._geometry_warnings = []
        import coal

        drawn = pin.GeometryModel()  # a scene's floor (a plane, an infinite half-space) is not the robot
        for obj in geom.geometryObjects:
            if not isinstance(obj.geometry, coal.Plane | coal.Halfspace):
                drawn.addGeometryObject(obj)
        geom = drawn
        if not self.locked:
            return geom
        ids = [full.getJointId(name) for name in self.locked]
        _, (reduced,) = pin.buildReducedModel(full, [geom], ids, _lock_configuration(full, self.locked))
        return reduced

    def copy_with_model(self, model: pin.Model) -> Robot:
        """The same robot with another model (e.g. a nominal model with wrong parameters)."""
        return dataclasses.replace(self, model=model, warnings=list(self.warnings))

    def summary(self) -> str:
        """A human-readable description: joints, sizes, masses, limits, end effector, warnings."""
        lines = [
            f"robot {self.name}  ({self.source})",
            f"  n = nv = {self.n}, nq = {self.nq}, end-effector frame '{self.ee_frame}'"
            + (
                f" ({self.ee_reason}{'' if self.ee_reason == 'given' else '; --ee-frame chooses another'})"
                if self.ee_reason
                else ""
            ),
            f"  total moving mass {sum(self.masses.values()):.3f} kg",
        ]
        if self.chain:
            lines.append(f"  sub-chain {self.chain}: {self.n} joints kept, {len(self.locked)} locked")
        if self.locked:
            shown = [f"{k} = {v:g}" for k, v in self.locked.items()]
            more = f" and {len(shown) - 8} more at their given value or neutral" if len(shown) > 8 else ""
            lines.append("  locked: " + ", ".join(shown[:8]) + more)
        lines.append(
            f"  {'joint':<28} {'type':<12} {'mass[kg]':>9} {'lower':>9} {'upper':>9} {'effort':>8} {'vel':>7} {'damp':>6} {'fric':>6}"
        )
        for j in range(1, self.model.njoints):
            joint = self.model.joints[j]
            iq, iv = joint.idx_q, joint.idx_v
            kind = joint.shortname().replace("JointModel", "")
            lo = self.model.lowerPositionLimit[iq] if joint.nq == joint.nv else -np.inf
            hi = self.model.upperPositionLimit[iq] if joint.nq == joint.nv else np.inf
            lines.append(
                f"  {self.model.names[j]:<28} {kind:<12} {self.model.inertias[j].mass:>9.3f} {lo:>9.3g} {hi:>9.3g}"
                f" {self.effort_limit[iv]:>8.3g} {self.velocity_limit[iv]:>7.3g} {self.damping[iv]:>6.3g} {self.friction[iv]:>6.3g}"
            )
        if self.computed_masses:
            lines.append(f"  mass computed from geometry, {len(self.computed_masses)} links or bodies:")
            lines += [
                f"    {link:<28} {mass:>9.4g} kg  ({self.computed_from.get(link, '')})"
                for link, mass in self.computed_masses.items()
            ]
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def simple_geometry(model: pin.Model, radius: float = 0.03) -> pin.GeometryModel:
    """Geometry for a model without any: a sphere at each joint and a capsule from each joint
    to each child joint, so that the arm's shape shows in the viewer."""
    import coal  # Pinocchio's collision library, installed with the pin wheel

    geom = pin.GeometryModel()
    for j in range(1, model.njoints):
        geom.addGeometryObject(pin.GeometryObject(f"joint_{model.names[j]}", j, pin.SE3.Identity(), coal.Sphere(radius)))
        children = [c for c in range(j + 1, model.njoints) if model.parents[c] == j]
        for c in children:
            offset = model.jointPlacements[c].translation
            length = float(np.linalg.norm(offset))
            if length < 1e-9:
                continue
            # coal's capsule lies along its local z axis: turn z onto the offset, centre it halfway
            rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), offset / length).matrix()
            placement = pin.SE3(rotation, 0.5 * offset)
            geom.addGeometryObject(
                pin.GeometryObject(f"link_{model.names[j]}_{model.names[c]}", j, placement, coal.Capsule(0.4 * radius, length))
            )
    for obj in geom.geometryObjects:
        obj.meshColor = np.array([0.6, 0.6, 0.65, 1.0])
    return geom


def _lock_configuration(model: pin.Model, locked: Mapping[str, float]) -> np.ndarray:
    """Neutral configuration with the locked joints set to their given values."""
    q = pin.neutral(model)
    for name, value in locked.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 1:
            q[joint.idx_q] = value
    return q


def _resolve(spec: str | Path) -> tuple[str, Path, tuple[Path, ...], CatalogueEntry | None]:
    """(name, urdf path, package dirs, catalogue entry) for a path or a robot name."""
    path = Path(spec).expanduser()
    share = example_robot_data_share()
    package_dirs = (share,) if share is not None else ()
    if looks_like_robot_file(path) or path.is_file():  # a folder named like a robot is not a robot file
        if not path.is_file():
            raise UnknownRobot(f"{spec}: no such file")
        own = path.resolve().parent  # package:// also resolves beside the file, unless that is ~ or /tmp
        return robot_file_stem(path), path.resolve(), (*([own] if own not in broad_folders() else []), *package_dirs), None
    name = str(spec)
    shipped = shipped_robots()
    if name in shipped:
        return name, shipped[name], (URDF_DIR, *package_dirs), None
    if name in EXAMPLE_ROBOTS:
        if share is None:
            raise UnknownRobot(f"robot '{name}' needs example-robot-data: pip install 'example-robot-data>=4.3,<5'")
        entry = EXAMPLE_ROBOTS[name]
        urdf = share / "example-robot-data" / "robots" / entry.urdf
        return name, urdf, package_dirs, entry
    choices = sorted(set(shipped) | set(EXAMPLE_ROBOTS))
    if path.is_dir():
        raise UnknownRobot(f"{spec}: a folder, not a robot file; known robots: {', '.join(choices)}")
    raise UnknownRobot(f"unknown robot '{name}'{close_matches(name, choices)}; known robots: {', '.join(choices)}")


def load_robot(
    spec: str | Path,
    lock: Sequence[str] | Mapping[str, float] | None = None,
    ee_frame: str | None = None,
    *,
    package_dirs: Sequence[Path | str] = (),
    max_bodies: int = MAX_BODIES,
    balance_inertia: bool = False,
    chain: str | None = None,
    xacro_args: Mapping[str, str] | None = None,
    xacro_env: Sequence[str] = (),
    inertia_from_geometry: bool = False,
    density: float = DEFAULT_DENSITY,
    total_mass: float | None = None,
) -> Robot:
    """Load a fixed-base robot for exact-dynamics simulation.

    Args:
        spec: a robot file (URDF, xacro or MJCF, told apart by content: nsmc.robots.formats),
            a name in ``urdf/`` (e.g. ``planar2``) or an example-robot-data name (e.g. ``ur5``).
        lock: joints to lock (names, held at 0, or a mapping name -> value [rad or m]);
            None uses the catalogue's default (e.g. Panda's fingers), ``[]`` locks nothing.
        ee_frame: end-effector frame; default: the catalogue's, the chain's tip, else chosen by name,
            never a finger (nsmc.robots.end_effector); ``Robot.ee_reason`` says which.
        package_dirs: more folders ``package://NAME/...`` and xacro's ``$(find NAME)`` resolve
            against and meshes may be read from: roots holding packages, or ``"NAME=PATH"``
            for one package (the URDF's folder and the example-robot-data share always count).
        max_bodies: refuse a URDF with more links, an MJCF file with more bodies, before Pinocchio builds anything.
        balance_inertia: repair the moving bodies' inertias (``repair_inertia``): negative
            principal moments raised to a floor, then the moments of a body that breaks the
            triangle inequality set to their mean, like MuJoCo's ``balanceinertia``; a warning
            per body gives its moments before and after. Without it such bodies load with a
            warning, except a negative moment beyond -1e-6 of the largest, which is refused.
        chain: ``"from_link..to_link"``: keep only the movable joints between the two links
            (an arm of a humanoid or a mobile manipulator); every other joint is locked at
            neutral, or at its value in ``lock`` (a mapping), a floating base in place; the
            end-effector frame defaults to ``to_link``.
        xacro_args: a xacro file's arguments (``NAME:=VALUE`` on xacro's command line).
        xacro_env: environment variables a xacro file's ``$(env NAME)`` may read.
        inertia_from_geometry: give each link without ``<inertial>`` the mass, centre of mass
            and inertia of its collision geometry, else its visual geometry
            (nsmc.robots.mass_properties); ``computed_masses`` says which and how much.
        density: of that geometry [kg/m³].
        total_mass: instead of a density: this mass [kg] shared among those links by volume.

    Raises:
        UnknownRobot, BadRobotFile, FloatingBase: with the file, joint or frame at fault.
    """
    options = FileOptions(dict(xacro_args or {}), tuple(xacro_env), inertia_from_geometry, density, total_mass)
    name, urdf, package_dirs, entry, locked, tip, prepared = _prepare(spec, lock, chain, package_dirs, options)
    if prepared.kind == "mjcf":
        return _load_mjcf(name, prepared, locked, ee_frame, balance_inertia, max_bodies)
    try:
        # not MJCF: prepare gave a URDF to build from
        robot = _load(name, cast(Path, urdf), package_dirs, entry, locked, tip, ee_frame, max_bodies, balance_inertia, chain)
    except (BadRobotFile, FloatingBase) as exc:
        raise type(exc)(prepared.shown(str(exc))) from None
    robot.warnings[:0] = prepared.warnings
    robot.warnings[:] = [prepared.shown(w) for w in robot.warnings]
    if prepared.derived:
        robot.file = prepared.source
    robot.computed_masses = dict(prepared.computed_masses)
    robot.computed_from = dict(prepared.computed_from)
    return robot


def _load_mjcf(
    name: str, prepared: PreparedFile, locked: dict[str, float], ee_frame: str | None, balance_inertia: bool, max_bodies: int
) -> Robot:
    """A robot from an MJCF file (nsmc.robots.mjcf prepared it): Pinocchio's parser on the
    inlined file, then the losses of multi-DOF joints, locks, and the checks of any model."""
    source = prepared.source
    from nsmc.robots.mjcf import ROOT_BODY

    bodies = sum(1 for body in cast(ET.Element, prepared.mjcf_root).iter("body") if body.get("name") != ROOT_BODY)
    refusal = over_body_limit(source, bodies, "bodies", max_bodies)  # as the URDF check's: before Pinocchio builds
    if refusal is not None:
        raise BadRobotFile(refusal)
    try:
        model = pin.buildModelFromMJCF(str(prepared.mjcf))
    except Exception as exc:  # noqa: BLE001 - ValueError, RuntimeError, IndexError (a map lookup): its message names its own source first
        detail = [line for line in str(exc).splitlines() if line.strip()][-1:] or [type(exc).__name__]
        raise BadRobotFile(f"{source}: Pinocchio cannot build a model from the MJCF file: {detail[0][:200]}") from None
    from nsmc.robots.mjcf import left_out

    left = left_out(cast(ET.Element, prepared.mjcf_root), [model.names[j] for j in range(1, model.njoints)], source)
    damping, upper, lower = np.array(model.damping), np.array(model.upperDryFrictionLimit), np.array(model.lowerDryFrictionLimit)
    for j in range(1, model.njoints):  # pin carries damping and frictionloss on one-DOF joints only
        joint, losses = model.joints[j], prepared.joint_losses.get(model.names[j])
        if losses is not None and joint.nv > 1:
            rows = slice(joint.idx_v, joint.idx_v + joint.nv)
            damping[rows], upper[rows], lower[rows] = losses[0], losses[1], -losses[1]
    model.damping, model.upperDryFrictionLimit, model.lowerDryFrictionLimit = damping, upper, lower
    model.lowerPositionLimit, model.upperPositionLimit = _mjcf_position_limits(model, prepared)
    effort = np.array(model.upperEffortLimit)
    for joint_name, bound in prepared.actuator_limits.items():  # a motor's gear x range bounds its joint
        if model.existJointName(joint_name) and model.joints[model.getJointId(joint_name)].nv == 1:
            iv = model.joints[model.getJointId(joint_name)].idx_v
            effort[iv] = min(effort[iv], bound) if np.isfinite(effort[iv]) and effort[iv] > 0 else bound
    model.upperEffortLimit, model.lowerEffortLimit = effort, -effort
    options = prepared.mjcf_options
    model.gravity = pin.Motion(np.asarray(options.gravity, dtype=float), np.zeros(3))
    if options.total_mass is not None:  # MuJoCo scales every body's mass and inertia by one factor
        total = sum(model.inertias[j].mass for j in range(model.njoints))
        if total > 0:
            factor = options.total_mass / total
            for j in range(model.njoints):
                inertia = model.inertias[j]
                model.inertias[j] = pin.Inertia(factor * inertia.mass, inertia.lever, factor * inertia.inertia)
    from nsmc.robots.mjcf import loop_closed_joints

    closed = {
        j: kind
        for j, kind in loop_closed_joints(cast(ET.Element, prepared.mjcf_root)).items()
        if model.existJointName(j) and j not in locked
    }
    massless = _massless_joints(model, {**locked, **dict.fromkeys(closed, 0.0)})
    locked = {**locked, **{joint: 0.0 for joint in (*closed, *massless)}}
    if locked:
        model = _lock_joints(model, locked, source)
    _refuse_floating_base(model, source, chain=False)  # --chain needs a URDF tree
    if model.nv == 0:
        raise BadRobotFile(f"{source}: no movable joint (locked: {', '.join(locked) or 'none'})")
    masses = np.array([model.inertias[j].mass for j in range(1, model.njoints)])
    if not np.all(np.isfinite(masses)) or np.any(masses < 0):
        bad = model.names[1 + int(np.argmax(~np.isfinite(masses) | (masses < 0)))]
        raise BadRobotFile(f"{source}: the body of joint '{bad}' has mass {masses.min():g}; it must be finite and >= 0")
    if not masses.sum() > 0:
        raise BadRobotFile(f"{source}: no body moved by a joint has mass (give the bodies <inertial> or geoms with a density)")
    model, inertialess = _lock_inertialess(model, locked, source)
    warnings = [*prepared.warnings, *left, *inertialess]
    from nsmc.robots.mjcf import undriven_joints

    undriven = [name for name in undriven_joints(cast(ET.Element, prepared.mjcf_root)) if name in model.names]
    if undriven:  # said, not silent: MuJoCo itself would move them only by applied forces (qfrc_applied), unbounded too
        listed = ", ".join(repr(j) for j in undriven[:6]) + (f" and {len(undriven) - 6} more" if len(undriven) > 6 else "")
        warnings.append(
            f"{source}: no actuator drives joint{'s' if len(undriven) > 1 else ''} {listed}:"
            f" the laws drive {'them' if len(undriven) > 1 else 'it'} as applied joint torques, with no effort limit"
            f" (--lock holds {'them' if len(undriven) > 1 else 'it'})"
        )
    if closed:
        kinds = "/".join(sorted(set(closed.values())))
        warnings.append(
            f"{source}: joint{'s' if len(closed) > 1 else ''} {', '.join(repr(j) for j in closed)}, which no actuator drives,"
            f" {'are' if len(closed) > 1 else 'is'} tied to the others by an <equality> ({kinds}) that Pinocchio's tree"
            " does not keep: locked at neutral, as mimic joints are"
        )
    warnings += [
        f"{source}: joint '{joint}' moves only massless bodies: it is locked at neutral (its mass-matrix row would be"
        " zero; give a body below it mass to simulate it, or lock it at a value to choose)"
        for joint in massless
    ]
    if balance_inertia:
        warnings += _balance_inertias(model, source)
    frame, reason = (ee_frame, "given") if ee_frame else choose_end_effector(model)
    if not model.existFrame(frame):
        raise BadRobotFile(f"{source}: no frame '{frame}'{close_matches(frame, [f.name for f in model.frames])}")
    robot = Robot(
        name,
        None,
        model,
        frame,
        prepared.package_dirs,
        locked,
        warnings,
        file=source,
        balance_inertia=balance_inertia,
        ee_reason=reason,
        mjcf_path=prepared.mjcf,
    )
    robot.computed_masses, robot.computed_from = dict(prepared.computed_masses), dict(prepared.computed_from)
    return robot


def _mjcf_position_limits(model: pin.Model, prepared: PreparedFile) -> tuple[np.ndarray, np.ndarray]:
    """The model's position limits with every hinge and slide joint's range as MuJoCo reads it
    (nsmc.robots.mjcf.joint_ranges), a body's joints inside Pinocchio's composite joint too."""
    from nsmc.robots.mjcf import file_joints

    lower, upper = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
    groups = {group[0]: group for group in file_joints(cast(ET.Element, prepared.mjcf_root))}
    for j in range(1, model.njoints):
        name, joint = model.names[j], model.joints[j]
        if name.startswith("Composite_") and name.removeprefix("Composite_") in groups:
            parts = list(zip(groups[name.removeprefix("Composite_")], joint.extract().joints, strict=False))
        else:
            parts = [(name, joint)]
        for part_name, part in parts:
            if part_name in prepared.joint_ranges and part.nq == 1:
                lower[part.idx_q], upper[part.idx_q] = prepared.joint_ranges[part_name]
    return lower, upper


def _massless_joints(model: pin.Model, locked: Mapping[str, float]) -> list[str]:
    """The joints not in ``locked`` whose whole subtree has no mass, in a model that has mass
    somewhere (an MJCF target marker on slide joints): locked like the URDF check's
    (nsmc.robots.validate.automatic_locks), since their mass-matrix rows are zero."""
    # mass, or a rotational inertia alone (a rotor of mass 0: its joint's row is not zero)
    subtree = np.array([model.inertias[j].mass + np.trace(model.inertias[j].inertia) for j in range(model.njoints)])
    for j in range(model.njoints - 1, 0, -1):  # children come after their parents
        subtree[model.parents[j]] += subtree[j]
    if not sum(model.inertias[j].mass for j in range(model.njoints)) > 0:
        return []  # no mass at all: the caller refuses the file
    return [model.names[j] for j in range(1, model.njoints) if subtree[j] <= 0 and model.names[j] not in locked]


def build_urdf_model(urdf: Path) -> pin.Model:
    """Pinocchio's model of a URDF file as nsmc reads it (``urdf_text``), pybullet's spherical
    joints built as Pinocchio's (``nsmc.robots.spherical``)."""
    from nsmc.robots.spherical import with_spherical_joints

    text, spherical = urdf_source(urdf)
    return with_spherical_joints(pin.buildModelFromXML(text), spherical)


def _load(
    name: str,
    urdf: Path,
    package_dirs: tuple[Path, ...],
    entry: CatalogueEntry | None,
    locked: dict[str, float],
    tip: str | None,
    ee_frame: str | None,
    max_bodies: int,
    balance_inertia: bool,
    chain: str | None,
) -> Robot:
    reason = "given" if ee_frame else "the tip of the chain"
    ee_frame = ee_frame or tip
    warnings = check_urdf(urdf, package_dirs, lock=tuple(locked), max_bodies=max_bodies, balance_inertia=balance_inertia)
    locked.update({joint: 0.0 for joint in automatic_locks(urdf, locked)})  # check_urdf warned about each
    try:
        model = build_urdf_model(urdf)
    except (ValueError, RuntimeError) as exc:  # Pinocchio's message is vague; keep it as the detail
        raise BadRobotFile(f"{urdf}: Pinocchio cannot build a model: {exc}") from None
    if locked:
        model = _lock_joints(model, locked, urdf)
    _refuse_floating_base(model, urdf)
    if model.nv == 0:
        raise BadRobotFile(f"{urdf}: no movable joint left (locked: {', '.join(locked) or 'none'})")
    model, more = _lock_inertialess(model, locked, urdf)
    warnings += more
    if balance_inertia:
        warnings += _balance_inertias(model, urdf)

    if ee_frame:
        frame = ee_frame
    elif entry:
        frame, reason = entry.ee_frame, "the catalogue's"
    else:
        frame, reason = choose_end_effector(model)
    if not model.existFrame(frame):
        frames = [f.name for f in model.frames]
        raise BadRobotFile(f"{urdf}: no frame '{frame}'{close_matches(frame, frames)}")
    robot = Robot(name, urdf, model, frame, package_dirs, locked, warnings, chain=chain or None, balance_inertia=balance_inertia)
    robot.ee_reason = reason
    return robot


def _prepare(
    spec: str | Path,
    lock: Sequence[str] | Mapping[str, float] | None,
    chain: str | None,
    package_dirs: Sequence[Path | str],
    options: FileOptions | None = None,
) -> tuple[str, Path | None, tuple[Path, ...], CatalogueEntry | None, dict[str, float], str | None, PreparedFile]:
    """(name, urdf, package dirs, catalogue entry, joints to lock -> value, the chain's tip link,
    the prepared file: nsmc.robots.formats)."""
    name, path, found_dirs, entry = _resolve(spec)
    prepared = prepare_robot_file(path, parse_package_dirs([*found_dirs, *package_dirs]), options)
    urdf, dirs = prepared.urdf, prepared.package_dirs
    if lock is None:
        lock = entry.lock if entry else ()
    locked = dict(lock) if isinstance(lock, Mapping) else {j: 0.0 for j in lock}
    tip = None
    if chain and urdf is None:
        raise BadRobotFile(
            f"{prepared.source}: chain {chain!r} needs a URDF tree; for an MJCF file lock the other joints (--lock)"
        )
    if chain:
        try:
            part = sub_chain(cast(Path, urdf), chain)  # a URDF tree: checked above
        except BadRobotFile as exc:
            raise BadRobotFile(prepared.shown(str(exc))) from None
        locked = {**{joint: 0.0 for joint in part.others}, **locked}
        tip = part.tip
    return name, urdf, dirs, entry, locked, tip, prepared


def robot_problems(
    spec: str | Path,
    lock: Sequence[str] | Mapping[str, float] | None = None,
    *,
    chain: str | None = None,
    package_dirs: Sequence[Path | str] = (),
    max_bodies: int = MAX_BODIES,
    xacro_args: Mapping[str, str] | None = None,
    xacro_env: Sequence[str] = (),
    inertia_from_geometry: bool = False,
    density: float = DEFAULT_DENSITY,
    total_mass: float | None = None,
    balance_inertia: bool = False,
) -> list[str]:
    """Every problem :func:`load_robot` would refuse the robot's URDF for, one line each (its
    first would be raised), and every mesh the mesh rule refuses; [] when the file is sound."""
    options = FileOptions(dict(xacro_args or {}), tuple(xacro_env), inertia_from_geometry, density, total_mass)
    _, urdf, dirs, _, locked, _, prepared = _prepare(spec, lock, chain, package_dirs, options)
    if urdf is None:  # MJCF: Pinocchio's parser says what is wrong, load_robot's first problem stands
        return []
    problems, _ = urdf_problems(urdf, dirs, lock=tuple(locked), max_bodies=max_bodies, balance_inertia=balance_inertia)
    if not problems:
        problems = refused_meshes(urdf, dirs)
    return [prepared.shown(p) for p in problems]


def _balance_inertias(model: pin.Model, urdf: Path) -> list[str]:
    """``repair_inertia`` on every moving body that needs it; one line each, moments before and after."""
    changed = []
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        repaired = repair_inertia(inertia.inertia)
        if repaired is None:
            continue
        before, after = (", ".join(f"{m:.6g}" for m in np.linalg.eigvalsh(matrix)) for matrix in (inertia.inertia, repaired))
        model.inertias[j] = pin.Inertia(inertia.mass, inertia.lever, repaired)
        changed.append(f"{urdf}: body of joint '{model.names[j]}': principal moments {before} -> {after} (balance_inertia)")
    return changed


def repair_inertia(matrix: np.ndarray) -> np.ndarray | None:
    """The inertia about the centre of mass made physical, or None when it already is (up to
    rounding). Beyond MuJoCo, a negative principal moment is first raised to NEGATIVE_ACCEPT x the
    largest (the principal axes kept); then, as MuJoCo's ``balanceinertia`` does, moments breaking
    the triangle inequality are all set to their mean (trace kept: the body becomes isotropic
    about its centre of mass; mass and centre of mass are not touched)."""
    if inertia_problem(matrix) is None:
        return None
    moments, axes = np.linalg.eigh(matrix)
    moments = np.maximum(moments, NEGATIVE_ACCEPT * moments[-1])
    fixed = (axes * moments) @ axes.T
    if inertia_problem(fixed) is not None:  # the triangle inequality (a raised moment is tiny: it usually breaks it)
        fixed = float(np.mean(moments)) * np.eye(3)
    return (fixed + fixed.T) / 2


def _refuse_floating_base(model: pin.Model, urdf: Path | str, chain: bool = True) -> None:
    """A free-flyer joint is a floating base (nsmc simulates no contacts). Planar and spherical
    joints, at the root too (a base moving in a plane, a ball joint fixed in the world), are joints
    Pinocchio models exactly: they are simulated and tracked in the tangent space."""
    free = [model.names[j] for j in range(1, model.njoints) if model.joints[j].shortname() == "JointModelFreeFlyer"]
    if free:
        raise FloatingBase(
            f"{urdf}: joint '{free[0]}' (JointModelFreeFlyer) is a floating base; nsmc simulates fixed-base arms:"
            f" {hold_base_hint(free, chain)}"
        )


def _lock_inertialess(model: pin.Model, locked: dict[str, float], source: Path) -> tuple[pin.Model, list[str]]:
    """The model with every joint that moves no inertia about its axis at any posture
    (nsmc.robots.inertialess) locked at neutral, added to ``locked``; a warning each. Refused
    when no joint would be left."""
    from nsmc.robots.inertialess import inertialess_joints

    joints = inertialess_joints(model)
    if not joints:
        return model, []
    if sum(model.joints[model.getJointId(joint)].nv for joint in joints) == model.nv:
        raise BadRobotFile(
            f"{source}: no joint moves any inertia about its axis (point masses on every axis); nothing to simulate"
        )
    locked.update({joint: 0.0 for joint in joints})
    model = _lock_joints(model, {joint: 0.0 for joint in joints}, source)
    return model, [
        f"{source}: joint {joint!r} moves no inertia about its axis at any posture (its links are point masses on it):"
        " it is locked at neutral (its mass-matrix row is zero; give those links an <inertia> to simulate it)"
        for joint in joints
    ]


def _lock_joints(model: pin.Model, locked: Mapping[str, float], urdf: Path) -> pin.Model:
    names = [model.names[i] for i in range(1, model.njoints)]
    for joint in locked:
        if not model.existJointName(joint):
            raise BadRobotFile(f"{urdf}: cannot lock unknown joint '{joint}'{close_matches(joint, names)}")
    ids = [model.getJointId(j) for j in locked]
    return reduced_model(model, ids, _lock_configuration(model, locked))[0]
