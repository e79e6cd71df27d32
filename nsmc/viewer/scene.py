"""The browser 3D viewer's scene: robots, ghosts, the desired path and the trails, on meshcat.

A :class:`Scene` draws on any ``meshcat.Visualizer`` — one connected to a live server
(``nsmc view``, ``nsmc run --view``) or to the recorder that writes ``replay.html``
(:mod:`nsmc.viewer.replay`). It shows

- each run's robot with its own visual meshes from the URDF (``package://`` resolved), or,
  when several runs are compared, one translucent ghost per run in the colour the overlay
  figures give it; a missing mesh becomes a sphere and sticks to the child joints (warned);
- the desired end-effector path as a black line, and each run's actual end-effector
  trail in its colour, drawn as time goes on.

Meshcat node layout: ``/nsmc/<run>/<joint>/<geometry>`` (a joint node carries the joint's
world placement, a geometry node its fixed placement on the joint), ``/nsmc/<run>/trail``,
``/nsmc/reference``.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from nsmc.errors import BadResults, NsmcError
from nsmc.results.output import slug
from nsmc.results.result import Result
from nsmc.robots.mesh_policy import MeshCheck, check_mesh, collada_images
from nsmc.robots.robot import Robot, load_robot

#: Ghost colours: matplotlib's default cycle, the colours the overlay figures give the runs.
GHOST_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf")
GHOST_OPACITY = 0.7
#: Trail of a single robot shown in its own colours.
TRAIL_COLOUR = "#d62728"
REFERENCE_COLOUR = "#000000"
#: A light grey sky instead of meshcat's blue, so blue links and ghosts stand out.
SKY = ((0.98, 0.98, 0.98), (0.80, 0.80, 0.82))
#: Frames per second of the live replay and of the HTML animation.
FPS = 25.0
ROOT = "nsmc"


def hex_rgb(colour: str) -> tuple[float, float, float]:
    value = int(colour.lstrip("#"), 16)
    return ((value >> 16) / 255.0, ((value >> 8) & 255) / 255.0, (value & 255) / 255.0)


def _hex_int(colour: str) -> int:
    return int(colour.lstrip("#"), 16)


# --- what to show -------------------------------------------------------------------------


@dataclasses.dataclass(eq=False)
class Track:
    """One run on screen: its label, robot, samples and colour (None: the robot's own).

    Attributes:
        t: sample times [s]; q: configurations (nq per row); p: end-effector positions [m];
        p_d: desired end-effector positions [m] (the reference line).
    """

    label: str
    robot: Robot
    t: np.ndarray
    q: np.ndarray
    p: np.ndarray
    p_d: np.ndarray
    colour: str | None = None

    @classmethod
    def of(cls, label: str, robot: Robot, result: Result, colour: str | None = None) -> Track:
        return cls(label, robot, result.t, result.q, result.p, result.p_d, colour)

    @property
    def node(self) -> str:
        return f"/{ROOT}/{slug(self.label)}"


def tracks_for(results: Sequence[tuple[str, Result]], robots: Sequence[Robot]) -> list[Track]:
    """One Track per run: own colours for a single run, ghost colours for several."""
    if len(results) == 1:
        (label, result), robot = results[0], robots[0]
        return [Track.of(label, robot, result, None)]
    return [
        Track.of(label, robot, result, GHOST_COLOURS[i % len(GHOST_COLOURS)])
        for i, ((label, result), robot) in enumerate(zip(results, robots))
    ]


def robot_of(result: Result, cache: dict | None = None) -> Robot:
    """The robot a saved run was simulated on, from its meta.json (URDF path, else name)."""
    spec = result.meta.get("robot")
    if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
        raise BadResults("meta.json has no robot description (robot.name / robot.urdf)")
    urdf, ee_frame, locked = spec.get("urdf"), spec.get("ee_frame"), spec.get("locked", {})
    if not (isinstance(urdf, str | None) and isinstance(ee_frame, str | None) and isinstance(locked, dict)):
        raise BadResults("meta.json: robot.urdf and robot.ee_frame must be text, robot.locked a table of numbers")
    if urdf == Robot.IN_MEMORY:  # Robot.from_model: nothing on disk to rebuild it from
        raise BadResults(
            f"the run's robot '{spec['name']}' was a model in memory (Robot.from_model); "
            "replay it from Python (nsmc.viewer.replay.write_replay with that robot) or save its URDF"
        )
    source = urdf if urdf and Path(urdf).is_file() else spec["name"]
    try:
        lock = {str(k): float(v) for k, v in locked.items()}
    except (TypeError, ValueError):
        raise BadResults(f"meta.json: robot.locked must map joint names to numbers, got {locked!r}"[:300]) from None
    balance = spec.get("balance_inertia") is True  # the run's inertias were repaired: reload them so
    key = (str(source), json.dumps(lock, sort_keys=True), ee_frame, balance)
    if cache is not None and key in cache:
        robot = cache[key]
    else:
        try:
            robot = load_robot(source, lock=lock, ee_frame=ee_frame, balance_inertia=balance)
        except NsmcError as exc:
            raise BadResults(f"cannot reload the run's robot: {exc}") from None
        if cache is not None:
            cache[key] = robot
    if result.q.shape[1:] != (robot.nq,):
        raise BadResults(f"the run's q has {result.q.shape[1:]} columns, its robot {robot.name} has nq = {robot.nq}")
    return robot


# --- visual geometry -------------------------------------------------------------------------


def visual_model(robot: Robot) -> tuple[pin.GeometryModel, list[str]]:
    """The robot's visual geometry and warnings: meshes the mesh rule refuses or that cannot be
    read are simple geometry (:mod:`nsmc.robots.geometry`), one warning each."""
    return robot.visual_model, robot.geometry_warnings


def _material(colour: str | None, rgba: np.ndarray, ghost: bool):
    import meshcat.geometry as mg

    if ghost and colour is not None:  # a ghost always has its run's colour (tracks_for)
        # depthWrite off: overlapping ghosts blend instead of striping each other (z-fighting).
        return mg.MeshPhongMaterial(color=_hex_int(colour), opacity=GHOST_OPACITY, transparent=True, depthWrite=False)
    r, g, b, a = (float(x) for x in rgba)
    material = mg.MeshPhongMaterial(color=int(r * 255) << 16 | int(g * 255) << 8 | int(b * 255))
    if a < 1.0:
        material.opacity, material.transparent = a, True
    return material


def _meshcat_object(obj: pin.GeometryObject, colour: str | None, robot: Robot, warnings: list[str]):
    """(meshcat object, whether the URDF scale still applies) for one visual; (None, False) if none.

    Mesh files are read again here (the browser gets their bytes), so each is checked against
    the mesh rule again; a file that fails is drawn from the triangles Pinocchio loaded."""
    import coal
    import meshcat.geometry as mg

    ghost = colour is not None
    geom = obj.geometry
    material = _material(colour, obj.meshColor, ghost)
    if isinstance(geom, coal.Box):
        return mg.Mesh(mg.Box(2.0 * np.asarray(geom.halfSide)), material), True
    if isinstance(geom, coal.Sphere):
        return mg.Mesh(mg.Sphere(geom.radius), material), True
    if isinstance(geom, coal.Cylinder | coal.Capsule):
        return mg.Mesh(_z_cylinder(2.0 * geom.halfLength, geom.radius), material), True
    if isinstance(geom, coal.BVHModelBase):
        suffix = Path(obj.meshPath).suffix.lower()
        try:
            if not ghost and suffix == ".dae":
                dae = _collada(Path(obj.meshPath), robot)  # keeps the file's own materials and textures
                if obj.overrideMaterial:
                    dae.material = material
                return dae, True
            if not ghost and suffix in (".stl", ".obj"):
                _checked(Path(obj.meshPath), robot)
                loader = mg.StlMeshGeometry if suffix == ".stl" else mg.ObjMeshGeometry
                return mg.Mesh(loader.from_file(obj.meshPath), material), True
        except (OSError, ValueError, NsmcError) as exc:  # e.g. a texture gone since the check
            warnings.append(f"mesh {obj.meshPath} of {robot.name} cannot be drawn as it is ({exc}): drawn from its triangles")
        # Ghosts: the triangles Pinocchio already loaded (scaled), compact and recoloured.
        vertices = np.asarray(geom.vertices(), dtype=np.float32)
        faces = np.array([[t[0], t[1], t[2]] for t in (geom.tri_indices(i) for i in range(geom.num_tris))], dtype=np.uint32)
        return mg.Mesh(mg.TriangularMeshGeometry(vertices, faces), material), False
    return None, False


def _checked(path: Path, robot: Robot) -> MeshCheck:
    source = robot.urdf_path or robot.file  # an MJCF robot: its meshes are judged by the user's file
    if source is None:  # a model handed over in memory: the mesh rule has no folder to check against
        raise NsmcError(f"{robot.name} has no robot file to check the mesh against")
    checked = check_mesh(str(path), source, robot.package_dirs)
    if checked.path is None:
        raise NsmcError(checked.problem)
    return checked


def _collada(path: Path, robot: Robot):
    """Pinocchio's DaeMeshGeometry (the Collada text plus its images as data: URLs), with only
    the images the mesh rule accepts (its own reader would inline any file an ``<init_from>`` names)."""
    import base64

    import meshcat.geometry as mg
    from pinocchio.visualize.meshcat_visualizer import DaeMeshGeometry

    _checked(path, robot)
    dae = DaeMeshGeometry.__new__(DaeMeshGeometry)
    mg.ReferenceSceneElement.__init__(dae)
    dae.path, dae.material, dae.intrinsic_transform = None, None, mg.tf.identity_matrix()
    dae.dae_raw = path.read_text(encoding="utf-8", errors="replace")
    dae.img_resources = {}
    for text, image in collada_images(path):
        data = base64.b64encode(image.read_bytes()).decode("ascii")
        for key in dict.fromkeys((str(Path(text)), str(Path(text.strip())))):  # as the loader may ask for it
            dae.img_resources[key] = f"data:image/png;base64,{data}"
    return dae


def _z_cylinder(height: float, radius: float):
    """A meshcat cylinder along z (URDF, coal) rather than y (three.js)."""
    import meshcat.geometry as mg

    rot = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
    shape = mg.Cylinder(height, radius)
    shape.intrinsic_transform = lambda: rot
    return shape


def stage(vis) -> None:
    """The empty stage every scene is drawn on: a light grey sky, meshcat's grid, no axes triad."""
    vis["/Background"].set_property("top_color", list(SKY[0]))
    vis["/Background"].set_property("bottom_color", list(SKY[1]))
    vis["/Axes"].set_property("visible", False)


# --- the scene -------------------------------------------------------------------------------


class Scene:
    """Robots (or ghosts), the reference line and trails of a set of runs, on one visualizer."""

    def __init__(self, vis, tracks: Sequence[Track], fps: float = FPS) -> None:
        self.vis = vis
        self.tracks = list(tracks)
        self.fps = fps
        self.warnings: list[str] = []
        self._data = {id(t): t.robot.model.createData() for t in self.tracks}
        self._joints: dict[int, list[int]] = {}

    # building
    def build(self) -> Scene:
        """Send the sky, camera, robots, reference line; every robot at its first sample."""
        vis = self.vis
        vis[f"/{ROOT}"].delete()
        stage(vis)
        self._aim_camera()  # first: a browser that connects while meshes load sees them in place
        for track in self.tracks:
            self._add_robot(track)
        self._add_reference()
        for track in self.tracks:
            self.pose(track, 0)
        return self

    def _add_robot(self, track: Track) -> None:
        geom_model, warnings = visual_model(track.robot)
        self.warnings += [w for w in warnings if w not in self.warnings]
        used = sorted({int(g.parentJoint) for g in geom_model.geometryObjects})
        self._joints[id(track)] = [j for j in used if j > 0]
        model = track.robot.model
        for g in geom_model.geometryObjects:
            obj, scaled = _meshcat_object(g, track.colour, track.robot, self.warnings)
            if obj is None:
                self.warnings.append(f"geometry '{g.name}' of {track.robot.name} is of a kind the viewer cannot draw")
                continue
            node = self.vis[f"{track.node}/{model.names[g.parentJoint]}/{g.name}"]
            if hasattr(obj, "dae_raw"):  # pinocchio's DaeMeshGeometry sends itself
                obj.path = node.path
                node.window.send(obj)
            else:
                node.set_object(obj)
            placement = g.placement.homogeneous
            if scaled:
                placement = placement @ np.diag([*np.asarray(g.meshScale, dtype=float), 1.0])
            node.set_transform(placement)

    def _add_reference(self) -> None:
        import meshcat.geometry as mg

        p_d = self.tracks[0].p_d
        points = p_d[:: max(1, len(p_d) // 3000)]
        line = mg.Line(mg.PointsGeometry(points.T.astype(np.float32)), mg.LineBasicMaterial(color=_hex_int(REFERENCE_COLOUR)))
        self.vis[f"/{ROOT}/reference"].set_object(line)

    def trail_colour(self, track: Track) -> str:
        return track.colour or TRAIL_COLOUR

    def _aim_camera(self) -> None:
        """Look at the runs' workspace from the front, right and above."""
        points = [self.tracks[0].p_d]
        for track in self.tracks:
            data = self._data[id(track)]
            model = track.robot.model
            for k in np.linspace(0, len(track.t) - 1, 12).astype(int):
                pin.forwardKinematics(model, data, track.q[k])
                points.append(np.array([data.oMi[j].translation for j in range(model.njoints)]))
        cloud = np.vstack(points)
        lo, hi = cloud.min(axis=0), cloud.max(axis=0)
        centre = (lo + hi) / 2.0
        radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 0.2)
        direction = np.array([0.8, -1.2, 1.6])
        offset = 2.0 * radius * direction / np.linalg.norm(direction)
        # meshcat's orbit controls always look at the world origin (this meshcat has no
        # set-target command): shift the scene and its grid so the workspace centre is there.
        shift = pin.SE3(np.eye(3), -centre).homogeneous
        self.vis[f"/{ROOT}"].set_transform(shift)
        self.vis["/Grid"].set_transform(shift)
        # The camera sits in meshcat's y-up frame: world (x, y, z) is (x, z, -y) there.
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [offset[0], offset[2], -offset[1]])

    # moving
    def joint_placements(self, track: Track, k: int) -> list[tuple[str, np.ndarray]]:
        """(node path, world placement) of each joint that carries geometry, at sample k."""
        model, data = track.robot.model, self._data[id(track)]
        pin.forwardKinematics(model, data, track.q[k])
        return [(f"{track.node}/{model.names[j]}", data.oMi[j].homogeneous) for j in self._joints[id(track)]]

    def pose(self, track: Track, k: int, q: np.ndarray | None = None) -> None:
        """Place ``track``'s robot at sample k (or at configuration q)."""
        model, data = track.robot.model, self._data[id(track)]
        pin.forwardKinematics(model, data, track.q[k] if q is None else q)
        for j in self._joints[id(track)]:
            self.vis[f"{track.node}/{model.names[j]}"].set_transform(data.oMi[j].homogeneous)

    def draw_trail(self, track: Track, points: np.ndarray) -> None:
        """Replace ``track``'s trail with the polyline through ``points`` (m, 3)."""
        import meshcat.geometry as mg

        node = self.vis[f"{track.node}/trail"]
        if len(points) < 2:
            node.delete()
            return
        colour = _hex_int(self.trail_colour(track))
        node.set_object(mg.Line(mg.PointsGeometry(np.asarray(points, dtype=np.float32).T), mg.LineBasicMaterial(color=colour)))

    # animation (replay.html)
    def animation(self, duration: float | None = None):
        """A meshcat Animation of every run at ``fps``: robots moving, trails growing.

        Trails are cut into short segments, each shown from the frame its last point is
        reached, so the trail is drawn as the end effector goes (meshcat animates node
        properties, not geometry).
        """
        import meshcat.animation as ma
        import meshcat.geometry as mg

        end = duration if duration is not None else max(float(t.t[-1]) for t in self.tracks)
        frames = int(np.floor(end * self.fps + 1e-9)) + 1
        anim = ma.Animation(default_framerate=self.fps)
        per_segment = 2  # frames per trail segment
        for track in self.tracks:
            t = track.t
            ks = np.minimum(np.searchsorted(t, np.arange(frames) / self.fps - 1e-9), len(t) - 1)
            for f, k in enumerate(ks):
                with anim.at_frame(self.vis, f) as frame:
                    for path, placement in self.joint_placements(track, int(k)):
                        frame[path].set_transform(placement)
            colour = _hex_int(self.trail_colour(track))
            tips = track.p[ks]
            for s, start in enumerate(range(0, frames - 1, per_segment)):
                stop = min(start + per_segment, frames - 1)
                node = f"{track.node}/trail/{s:04d}"
                segment = tips[start : stop + 1].T.astype(np.float32)
                self.vis[node].set_object(mg.Line(mg.PointsGeometry(segment), mg.LineBasicMaterial(color=colour)))
                with anim.at_frame(self.vis, 0) as frame:
                    frame[node].set_property("visible", "boolean", stop == 0)
                with anim.at_frame(self.vis, stop) as frame:
                    frame[node].set_property("visible", "boolean", True)
                with anim.at_frame(self.vis, frames - 1) as frame:
                    frame[node].set_property("visible", "boolean", True)
        return anim

    def legend(self) -> list[tuple[str, str, str]]:
        """(label, robot colour or '' for its own colours, trail colour) per run."""
        return [(t.label, t.colour or "", self.trail_colour(t)) for t in self.tracks]
