"""Mass properties from geometry (nsmc.robots.mass_properties, ``--inertia-from-geometry``):
primitives against their textbook values, meshes the test writes against the solids they
approximate, and a kinematic-only URDF refused without the flag and tracked with it."""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nsmc.errors import BadRobotFile
from nsmc.robots import mass_properties as mp
from nsmc.robots.robot import load_robot


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("NSMC_CACHE_DIR", str(tmp_path / "cache"))


def write_stl(path: Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    out = b"\0" * 80 + struct.pack("<I", len(faces))
    for face in faces:
        out += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *map(float, vertices[i])) for i in face) + b"\0\0"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(out)
    return path


def box_mesh(size, open_top: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A box centred at the origin, triangles wound outward (without its top face when asked)."""
    corners = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)], float)
    vertices = (corners - 0.5) * np.asarray(size, float)
    faces = [(0, 2, 1), (0, 3, 2), (0, 1, 5), (0, 5, 4), (1, 2, 6), (1, 6, 5), (2, 3, 7), (2, 7, 6), (3, 0, 4), (3, 4, 7)]
    if not open_top:
        faces += [(4, 5, 6), (4, 6, 7)]
    return vertices, np.array(faces)


def cylinder_mesh(radius: float, length: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed n-sided prism along z, centred, wound outward."""
    angles = 2 * np.pi * np.arange(n) / n
    ring = np.c_[radius * np.cos(angles), radius * np.sin(angles)]
    vertices = np.vstack(
        [np.c_[ring, -length / 2 * np.ones(n)], np.c_[ring, length / 2 * np.ones(n)], [[0, 0, -length / 2]], [[0, 0, length / 2]]]
    )
    bottom, top = 2 * n, 2 * n + 1
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i), (bottom, j, i), (top, n + i, n + j)]
    return vertices, np.array(faces)


# --- primitives: the closed forms, against the textbook formulas written out here -------------


def test_primitives_are_exact():
    x, y, z = 0.1, 0.25, 0.4
    solid = mp.box([x, y, z])
    v = x * y * z
    assert solid.volume == pytest.approx(v, rel=1e-15)
    assert np.allclose(
        solid.inertia, np.diag([v * (y**2 + z**2) / 12, v * (x**2 + z**2) / 12, v * (x**2 + y**2) / 12]), rtol=1e-15, atol=0
    )

    r, h = 0.05, 0.3
    v = math.pi * r**2 * h
    solid = mp.cylinder(r, h)
    assert solid.volume == pytest.approx(v, rel=1e-15)
    assert np.allclose(np.diag(solid.inertia), [v * (3 * r**2 + h**2) / 12] * 2 + [v * r**2 / 2], rtol=1e-15, atol=0)

    solid = mp.sphere(r)
    assert solid.volume == pytest.approx(4 / 3 * math.pi * r**3, rel=1e-15)
    assert np.allclose(solid.inertia, 2 / 5 * solid.volume * r**2 * np.eye(3), rtol=1e-15, atol=0)

    # a capsule: the cylinder plus two hemispheres (centre of mass 3r/8 from the flat face, own
    # transverse moment 83/320 m r²), moved out by h/2 + 3r/8
    solid = mp.capsule(r, h)
    vc, vh = math.pi * r**2 * h, 2 / 3 * math.pi * r**3
    d = h / 2 + 3 * r / 8
    transverse = vc * (3 * r**2 + h**2) / 12 + 2 * (83 / 320 * vh * r**2 + vh * d**2)
    assert solid.volume == pytest.approx(vc + 2 * vh, rel=1e-15)
    assert np.allclose(
        np.diag(solid.inertia), [transverse, transverse, vc * r**2 / 2 + 2 * 2 / 5 * vh * r**2], rtol=1e-14, atol=0
    )


def test_parts_combine_by_the_parallel_axis_theorem():
    """Two unit cubes side by side are one 2 x 1 x 1 box."""
    left, right = (
        mp.box([1, 1, 1]).moved(np.eye(3), np.array([-0.5, 0, 0])),
        mp.box([1, 1, 1]).moved(np.eye(3), np.array([0.5, 0, 0])),
    )
    both, whole = mp.combined([left, right]), mp.box([2, 1, 1])
    assert both.volume == pytest.approx(whole.volume) and np.allclose(both.centre, 0, atol=1e-15)
    assert np.allclose(both.inertia, whole.inertia, rtol=1e-14, atol=0)


# --- meshes --------------------------------------------------------------------------------


def test_a_box_mesh_has_the_box_values(tmp_path):
    size = (0.1, 0.2, 0.3)
    path = write_stl(tmp_path / "box.stl", *box_mesh(size))
    solid, exact = mp.mesh_solid(path), mp.box(size)
    assert solid.how == "mesh"  # watertight: the volume integrals
    assert solid.volume == pytest.approx(exact.volume, rel=1e-6)  # STL stores float32
    assert np.allclose(solid.centre, 0, atol=1e-8)
    assert np.allclose(solid.inertia, exact.inertia, rtol=1e-6, atol=1e-14)


def test_a_cylinder_mesh_has_the_prism_values_and_nears_the_cylinder(tmp_path):
    r, h, n = 0.05, 0.3, 256
    solid = mp.mesh_solid(write_stl(tmp_path / "cyl.stl", *cylinder_mesh(r, h, n)))
    prism = n / 2 * r**2 * math.sin(2 * math.pi / n) * h  # the n-gon's area times the length
    assert solid.how == "mesh" and solid.volume == pytest.approx(prism, rel=1e-6)
    exact = mp.cylinder(r, h)
    assert solid.volume == pytest.approx(exact.volume, rel=2e-4)  # the polygon's share: 1 - sin(2π/n)/(2π/n) ≈ 1e-4
    assert np.allclose(np.diag(solid.inertia), np.diag(exact.inertia), rtol=4e-4)


def test_an_open_mesh_counts_by_its_convex_hull_and_a_scale_is_applied(tmp_path):
    path = write_stl(tmp_path / "open.stl", *box_mesh((1, 1, 1), open_top=True))
    assert not mp.watertight(box_mesh((1, 1, 1), open_top=True)[1])
    solid = mp.mesh_solid(path, scale=(0.1, 0.2, 0.3))
    exact = mp.box((0.1, 0.2, 0.3))
    assert solid.how == "mesh hull"
    assert solid.volume == pytest.approx(exact.volume, rel=1e-6)
    assert np.allclose(solid.inertia, exact.inertia, rtol=1e-5, atol=1e-14)


def test_an_inward_wound_mesh_has_a_positive_volume(tmp_path):
    vertices, faces = box_mesh((0.1, 0.2, 0.3))
    solid = mp.mesh_solid(write_stl(tmp_path / "inward.stl", vertices, faces[:, ::-1]))
    assert solid.volume == pytest.approx(0.006, rel=1e-6) and np.all(np.diag(solid.inertia) > 0)


# --- a kinematic-only URDF -----------------------------------------------------------------

KINEMATIC = """\
<robot name="kin">
  <link name="base"><visual><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <link name="l1">
    <collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.04" length="0.4"/></geometry></collision>
    <visual><geometry><sphere radius="1"/></geometry></visual>
  </link>
  <link name="l2">
    <visual><origin xyz="0.15 0 0" rpy="0 0 0.3"/><geometry><mesh filename="../meshes/link.stl" scale="1 0.5 0.5"/></geometry></visual>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="3"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="3"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0.3 0 0"/></joint>
</robot>
"""


@pytest.fixture
def kinematic(tmp_path) -> Path:
    write_stl(tmp_path / "robot" / "meshes" / "link.stl", *box_mesh((0.3, 0.1, 0.1)))
    path = tmp_path / "robot" / "urdf" / "kin.urdf"
    path.parent.mkdir(parents=True)
    path.write_text(KINEMATIC)
    return path


def test_a_kinematic_only_urdf_is_refused_naming_the_flag(kinematic):
    with pytest.raises(BadRobotFile, match=r"kin\.urdf: no link carries mass.*--inertia-from-geometry"):
        load_robot(kinematic)


EMPTY_FINGERS = """<robot name="empty_fingers">
  <link name="base"><inertial><mass value="1.0"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="mount"/>
  <joint name="slide" type="prismatic"><parent link="base"/><child link="mount"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.05" effort="10" velocity="0.1"/></joint>
</robot>"""


def test_a_refusal_after_the_flag_does_not_name_the_flag_again(tmp_path):
    """airo-models' Schunk gripper: the finger mounts are empty links. With --inertia-from-geometry
    nothing can give them mass, and the refusal says so instead of naming the flag once more."""
    path = tmp_path / "empty_fingers.urdf"
    path.write_text(EMPTY_FINGERS)
    with pytest.raises(BadRobotFile, match="--inertia-from-geometry: mass properties") as plain:
        load_robot(path)
    assert "no link carries mass" in str(plain.value)
    with pytest.raises(BadRobotFile) as derived:
        load_robot(path, inertia_from_geometry=True)
    message = str(derived.value)
    assert "no link carries mass" in message and "or load it with --inertia-from-geometry" not in message
    assert "--inertia-from-geometry found no geometry on them" in message


def test_links_get_the_mass_of_their_collision_else_visual_geometry(kinematic):
    robot = load_robot(kinematic, inertia_from_geometry=True)
    assert robot.file == kinematic.resolve() and robot.urdf_path != kinematic.resolve()
    cylinder = math.pi * 0.04**2 * 0.4 * 1000  # l1's collision, not its (huge) visual sphere
    mesh = 0.3 * 0.05 * 0.05 * 1000  # l2's visual mesh, scaled
    assert robot.computed_masses == pytest.approx({"base": 4.0, "l1": cylinder, "l2": mesh}, rel=1e-6)
    assert robot.computed_from == {"base": "visual: box", "l1": "collision: cylinder", "l2": "visual: mesh"}
    assert robot.masses == pytest.approx({"j1": cylinder, "j2": mesh}, rel=1e-6)
    body = robot.model.inertias[2]  # the mesh at 0.15 m along x, turned 0.3 rad about z
    assert body.lever == pytest.approx([0.15, 0, 0], abs=1e-7)
    turn = np.array([[math.cos(0.3), -math.sin(0.3), 0], [math.sin(0.3), math.cos(0.3), 0], [0, 0, 1]])
    expected = turn @ mp.box((0.3, 0.05, 0.05)).inertia @ turn.T * 1000
    assert np.allclose(body.inertia, expected, rtol=1e-5, atol=1e-12)

    heavier = load_robot(kinematic, inertia_from_geometry=True, density=2700)
    assert heavier.computed_masses["l1"] == pytest.approx(2.7 * cylinder)
    shared = load_robot(kinematic, inertia_from_geometry=True, total_mass=10.0)
    assert sum(shared.computed_masses.values()) == pytest.approx(10.0)
    assert shared.computed_masses["l1"] / shared.computed_masses["l2"] == pytest.approx(cylinder / mesh, rel=1e-6)


def test_a_link_with_its_own_inertial_keeps_it(kinematic):
    text = KINEMATIC.replace(
        '<link name="l1">',
        '<link name="l1"><inertial><mass value="0.5"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>',
    )
    kinematic.write_text(text)
    robot = load_robot(kinematic, inertia_from_geometry=True)
    assert "l1" not in robot.computed_masses and robot.masses["j1"] == pytest.approx(0.5)


def test_an_inertial_with_a_mass_and_no_inertia_gets_its_geometrys_at_that_mass(kinematic):
    """airo-models' grippers write <inertial><mass/></inertial>: refused as shipped (urdfdom
    refuses it too), naming the flag; with it, the file's mass and centre stay and the rotational
    inertia is the geometry's at that mass, in the inertial's own axes."""
    text = KINEMATIC.replace(
        '<link name="l1">', '<link name="l1"><inertial><origin xyz="0 0 0.25" rpy="0.4 0 0"/><mass value="0.5"/></inertial>'
    )
    kinematic.write_text(text)
    with pytest.raises(BadRobotFile, match=r"link 'l1': <inertial> has no <inertia>; --inertia-from-geometry gives it"):
        load_robot(kinematic)
    robot = load_robot(kinematic, inertia_from_geometry=True)
    assert robot.masses["j1"] == pytest.approx(0.5) and robot.computed_masses["l1"] == pytest.approx(0.5)
    assert "the mass and centre as the file gives them" in robot.computed_from["l1"]
    body = robot.model.inertias[1]
    assert body.mass == pytest.approx(0.5) and body.lever == pytest.approx([0, 0, 0.25])
    cylinder = mp.cylinder(0.04, 0.4)  # l1's collision in the link's axes, whatever axes the inertial has
    np.testing.assert_allclose(body.inertia, 0.5 / cylinder.volume * cylinder.inertia, rtol=1e-9, atol=1e-15)


def test_a_mass_only_inertial_without_geometry_is_refused_by_what_it_lacks_and_mass_0_is_massless(kinematic):
    kinematic.write_text(
        KINEMATIC.replace('<link name="tool"/>', '<link name="tool"><inertial><mass value="0.2"/></inertial></link>')
    )
    with pytest.raises(
        BadRobotFile,
        match=r"link 'tool': <inertial> has a mass but no <inertia>, and the link has no collision or visual geometry",
    ):
        load_robot(kinematic, inertia_from_geometry=True)
    kinematic.write_text(
        KINEMATIC.replace('<link name="tool"/>', '<link name="tool"><inertial><mass value="0"/></inertial></link>')
    )
    robot = load_robot(kinematic, inertia_from_geometry=True)
    assert "tool" not in robot.computed_masses and robot.masses["j2"] == pytest.approx(0.3 * 0.05 * 0.05 * 1000)


def test_a_mesh_outside_the_allowed_folders_gives_no_mass_and_says_so(kinematic, tmp_path):
    outside = write_stl(tmp_path / "elsewhere" / "link.stl", *box_mesh((0.3, 0.1, 0.1)))
    text = KINEMATIC.replace("../meshes/link.stl", str(outside))
    text = text.replace(
        '<link name="tool"/>', '<link name="tool"><visual><geometry><sphere radius="0.02"/></geometry></visual></link>'
    )
    kinematic.write_text(text)  # the tool's sphere keeps j2 moving a mass
    robot = load_robot(kinematic, inertia_from_geometry=True)
    assert "l2" not in robot.computed_masses and "tool" in robot.computed_masses
    assert any("link 'l2'" in w and "outside the folders" in w and "no mass from it" in w for w in robot.warnings)


def test_an_obj_mesh_whose_material_library_is_missing_still_gives_its_mass(kinematic, tmp_path):
    """robosuite's ur5e base: OBJ files naming .mtl files it does not ship. The shape is all the
    mass needs; a material library outside the allowed folders still refuses the mesh."""
    vertices, faces = box_mesh((0.3, 0.1, 0.1))
    obj = tmp_path / "robot" / "meshes" / "link.obj"

    def write_obj(mtllib: str) -> None:
        lines = [f"mtllib {mtllib}", *(f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices)]
        obj.write_text("\n".join(lines + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]) + "\n")

    write_obj("Black.001.mtl")
    kinematic.write_text(KINEMATIC.replace("../meshes/link.stl", "../meshes/link.obj"))
    robot = load_robot(kinematic, inertia_from_geometry=True)
    assert robot.computed_masses["l2"] == pytest.approx(0.3 * 0.05 * 0.05 * 1000, rel=1e-6)
    assert not any("no mass from it" in w for w in robot.warnings)
    write_obj(str(tmp_path / "elsewhere" / "secret.mtl"))
    robot = load_robot(kinematic, inertia_from_geometry=True)
    assert "l2" not in robot.computed_masses
    assert any("link 'l2'" in w and "outside the folders" in w and "no mass from it" in w for w in robot.warnings)


def test_a_relative_file_uri_and_commas_read_the_same_under_inertia_from_geometry(kinematic):
    """gym-ignition-models' file://meshes/... and armar's comma vectors, in the file nsmc derives:
    the mesh is found from the derived file too (no "not found"), the box's size read as spaces."""
    text = KINEMATIC.replace("../meshes/link.stl", "file://../meshes/link.stl").replace(
        'size="0.2 0.2 0.1"', 'size="0.2,0.2,0.1"'
    )
    kinematic.write_text(text)
    robot = load_robot(kinematic, inertia_from_geometry=True)
    assert robot.computed_masses == pytest.approx({"base": 4.0, "l1": math.pi * 0.04**2 * 0.4 * 1000, "l2": 0.75}, rel=1e-6)
    assert not any("not found" in w or "no mass from it" in w for w in robot.warnings)
    assert any("size='0.2,0.2,0.1' separates numbers with commas" in w for w in robot.warnings)


def test_check_prints_each_computed_mass_and_run_tracks_the_arm(kinematic, tmp_path):
    environment = {k: v for k, v in os.environ.items() if k != "NSMC_CACHE_DIR"}  # the native build's cache

    def nsmc(*args) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "nsmc.cli", *map(str, args)]
        return subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300, env=environment)

    refused = nsmc("check", kinematic)
    assert refused.returncode == 2 and "--inertia-from-geometry" in refused.stderr and "Traceback" not in refused.stderr
    checked = nsmc("check", kinematic, "--inertia-from-geometry")
    assert checked.returncode == 0, checked.stderr
    assert "mass computed from geometry, 3 links or bodies:" in checked.stdout
    assert "l1" in checked.stdout and "2.011 kg  (collision: cylinder)" in checked.stdout
    run = nsmc("run", "--robot", kinematic, "--inertia-from-geometry", "--out", "out", "--no-plots", "--no-html", "--quiet")
    assert run.returncode == 0, run.stderr
    meta = json.loads(next((tmp_path / "out").glob("*/meta.json")).read_text())
    assert meta["robot"]["file"] == str(kinematic.resolve())
    statuses = [line.split(",")[1] for line in (tmp_path / "out" / "metrics.csv").read_text().splitlines()[1:]]
    assert statuses and all(s == "ok" for s in statuses), statuses
    assert "<inertial>" in (tmp_path / "out" / "robot.urdf").read_text()


def test_geometry_with_words_for_numbers_gives_no_mass_and_says_which_key(kinematic):
    """A collision origin of words raised a bare ValueError out of load_robot (a traceback on the
    command line): it is a warning naming the link and the key, as other unreadable geometry is."""
    kinematic.write_text(
        KINEMATIC.replace('<origin xyz="0 0 0.2"/>', '<origin xyz="a b c"/>').replace('radius="1"', 'radius="big"')
    )
    with pytest.raises(BadRobotFile, match=r"kin\.urdf.*origin.*'a b c'"):
        load_robot(kinematic, inertia_from_geometry=True)  # the URDF check refuses the origin, by name
    from nsmc.robots.formats import FileOptions, prepare_robot_file

    prepared = prepare_robot_file(kinematic, [], FileOptions(inertia_from_geometry=True))
    said = [w for w in prepared.warnings if "link 'l1'" in w]
    assert said == [
        f"{kinematic.resolve()}: link 'l1': collision cylinder has origin xyz='a b c' where 3 numbers belong: no mass from it",
        f"{kinematic.resolve()}: link 'l1': visual sphere has radius='big' where 1 number belongs: no mass from it",
    ]
