"""Tests for nsmc.robots.validate: hostile URDF fixtures, the shipped arms and example-robot-data."""

from __future__ import annotations

import importlib.metadata
import time
from pathlib import Path

import pytest

from nsmc.errors import BadRobotFile, FloatingBase, NsmcError
from nsmc.robots.validate import MAX_BYTES, check_urdf, resolve_mesh

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"
CHAIN = DATA / "chain_continuous_prismatic.urdf"
GOOD = [REPO / "urdf" / "planar2.urdf", REPO / "urdf" / "planar2_vertical.urdf", CHAIN]

# fixture file -> a fragment its BadRobotFile message must contain
HOSTILE = {
    "bad_not_xml": "not valid XML: mismatched tag at line 5",
    "bad_not_robot": "root element is <sdf>, not <robot>",
    "bad_entities": "line 3: <!DOCTYPE declaration refused",
    "bad_xacro": "contains xacro macros",
    "bad_missing_link": "joint 'joint2' names child link 'link_2', which is not defined",
    "bad_no_parent": "joint 'joint2' has no <parent",
    "bad_duplicate_link": "link 'link1' is defined twice",
    "bad_duplicate_joint": "joint 'joint1' is defined twice",
    "bad_joint_type": "joint 'joint2' has type 'hinge'",
    "bad_two_roots": "2 root links (world, camera)",
    "bad_cycle": "the joints form a cycle",
    "bad_two_parents": "link 'tool' is the child of two joints ('tool_joint' and 'extra')",
    "bad_zero_mass": "link 'link1' has mass 0;",
    "bad_negative_mass": "link 'link1' has mass -7.19;",
    "bad_nan_mass": "link 'link1' <mass>: value is NaN",
    "bad_inf_inertia": "link 'link1' <inertia>: izz=inf is not finite",
    "bad_missing_mass_tag": "link 'link1': <inertial> has no <mass>",
    "bad_inertia_not_pd": "link 'link1': inertia is not positive definite (eigenvalues -0.03",
    "bad_inertia_triangle": "link 'link1': inertia violates the triangle inequality",
    "bad_massless": "no link carries mass",
    "bad_limits": "joint 'joint1' <limit>: lower=1 is greater than upper=-1",
    "bad_no_limit": "joint 'joint1' is revolute but has no <limit>",
    "bad_negative_effort": "joint 'joint2' <limit>: effort=-100 is negative",
    "bad_negative_velocity": "joint 'joint2' <limit>: velocity=-10 is negative",
    "bad_negative_damping": "joint 'joint2' <dynamics>: damping=-0.1",
    "bad_zero_axis": "joint 'joint2' has a zero <axis xyz>",
    "bad_mimic": ("joint joint2 mimics joint1; mimic joints are not supported: lock one of them or remove the mimic tag"),
    "bad_no_movable_joint": "no movable joint",
}

FLOATING = {
    "floating_base": "joint 'base_mount' is floating",
    "planar_base": "joint 'base_mount' is planar",
}


def erd_share() -> Path:
    """The folder package://example-robot-data/... paths resolve against."""
    return Path(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share"))


def erd_urdf(relative: str) -> Path:
    """A URDF shipped by example-robot-data."""
    return erd_share() / "example-robot-data" / "robots" / relative


def assert_one_line_about(message: str, path: Path) -> None:
    """Every refusal is one line and starts with the file name."""
    assert "\n" not in message
    assert message.startswith(f"{path}: ")


@pytest.mark.parametrize(("name", "fragment"), sorted(HOSTILE.items()))
def test_hostile_file_is_refused(name: str, fragment: str) -> None:
    path = DATA / f"{name}.urdf"
    with pytest.raises(BadRobotFile) as caught:
        check_urdf(path)
    message = str(caught.value)
    assert_one_line_about(message, path)
    assert fragment in message


def test_each_hostile_file_has_its_own_message() -> None:
    assert len(set(HOSTILE.values())) == len(HOSTILE)
    assert {p.stem for p in DATA.glob("bad_*.urdf")} == set(HOSTILE)


@pytest.mark.parametrize(("name", "fragment"), sorted(FLOATING.items()))
def test_free_base_raises_floating_base(name: str, fragment: str) -> None:
    path = DATA / f"{name}.urdf"
    with pytest.raises(FloatingBase) as caught:
        check_urdf(path)
    message = str(caught.value)
    assert_one_line_about(message, path)
    assert fragment in message
    assert "fixed" in message and "lock=['base_mount']" in message
    assert isinstance(caught.value, NsmcError)


@pytest.mark.parametrize("path", GOOD, ids=lambda p: p.name)
def test_good_files_pass_without_warnings(path: Path) -> None:
    assert check_urdf(path) == []


def test_missing_mesh_is_a_warning() -> None:
    path = DATA / "missing_mesh.urdf"
    warnings = check_urdf(path)
    expected = f"{path}: mesh meshes/link1.stl of link 'link1' not found; the viewer will draw simple geometry"
    assert warnings == [expected]


def test_lock_accepts_mimic_and_floating_joints() -> None:
    assert check_urdf(DATA / "bad_mimic.urdf", lock=["joint2"]) == []
    assert check_urdf(DATA / "floating_base.urdf", lock=["base_mount"]) == []


def test_lock_of_unknown_joint_is_refused() -> None:
    with pytest.raises(BadRobotFile, match=r"cannot lock unknown joint 'joint9' \(did you mean"):
        check_urdf(DATA / "bad_mimic.urdf", lock=["joint9"])


def test_locking_every_joint_leaves_nothing_movable() -> None:
    with pytest.raises(BadRobotFile, match="no movable joint"):
        check_urdf(CHAIN, lock=["joint1", "joint2", "joint3"])


def test_joint_moving_no_mass_is_a_warning(tmp_path: Path) -> None:
    text = (REPO / "urdf" / "planar2.urdf").read_text()
    start = text.index("<inertial>", text.index('<link name="link2">'))
    end = text.index("</inertial>", start) + len("</inertial>")
    path = tmp_path / "massless_tip.urdf"
    path.write_text(text[:start] + text[end:])
    (warning,) = check_urdf(path)
    assert "joint 'joint2' moves no mass" in warning


def test_ur5_passes_and_finds_its_meshes() -> None:
    assert check_urdf(erd_urdf("ur_description/urdf/ur5_robot.urdf"), [erd_share()]) == []


def test_panda_passes_with_fingers_locked() -> None:
    fingers = ["panda_finger_joint1", "panda_finger_joint2"]
    path = erd_urdf("panda_description/urdf/panda.urdf")
    assert check_urdf(path, [erd_share()], lock=fingers) == []


def test_panda_mimic_fingers_are_refused_unlocked() -> None:
    with pytest.raises(BadRobotFile, match="panda_finger_joint2 mimics panda_finger_joint1"):
        check_urdf(erd_urdf("panda_description/urdf/panda.urdf"), [erd_share()])


def test_panda_without_package_dirs_warns_about_meshes() -> None:
    path = erd_urdf("panda_description/urdf/panda.urdf")
    warnings = check_urdf(path, lock=["panda_finger_joint2"])
    assert warnings
    assert all("package:// path, but no package folder is declared" in w and "draw simple geometry" in w for w in warnings)
    assert any("of link 'panda_link0'" in w for w in warnings)


def test_resolve_mesh_schemes(tmp_path: Path) -> None:
    """resolve_mesh answers only inside the folders a URDF may read (the URDF's tree, its
    parent's tree, the package dirs): file:// and absolute paths elsewhere are refused."""
    mesh = tmp_path / "pkg" / "meshes" / "a.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_text("solid a\nendsolid a\n")
    elsewhere = Path("/nowhere/robot.urdf")
    assert resolve_mesh("package://pkg/meshes/a.stl", elsewhere, [Path("/x"), tmp_path]) == mesh
    assert resolve_mesh("package://pkg/meshes/a.stl", elsewhere) is None
    assert resolve_mesh(f"file://{mesh}", tmp_path / "pkg" / "robot.urdf") == mesh
    assert resolve_mesh(f"file://{mesh}", elsewhere) is None  # outside the allowed folders
    assert resolve_mesh(str(mesh), elsewhere) is None
    assert resolve_mesh("meshes/a.stl", tmp_path / "pkg" / "robot.urdf") == mesh
    assert resolve_mesh("../meshes/a.stl", tmp_path / "pkg" / "urdf" / "robot.urdf") == mesh  # parent's tree
    assert resolve_mesh("http://example.com/a.stl", tmp_path / "robot.urdf") is None


def test_huge_file_is_refused_quickly(tmp_path: Path) -> None:
    path = tmp_path / "huge.urdf"
    with path.open("wb") as handle:
        handle.write(b'<?xml version="1.0"?>\n<robot name="huge">\n')
        handle.seek(60 * 2**20)
        handle.write(b"</robot>\n")
    assert path.stat().st_size > MAX_BYTES
    start = time.perf_counter()
    with pytest.raises(BadRobotFile, match="over the 50 MB limit") as caught:
        check_urdf(path)
    assert time.perf_counter() - start < 1.0
    assert_one_line_about(str(caught.value), path)


def test_missing_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "absent.urdf"
    with pytest.raises(BadRobotFile, match="cannot read the file"):
        check_urdf(path)


def test_a_revolute_limit_without_range_is_a_warning(tmp_path: Path) -> None:
    # A revolute limit without lower/upper is legal URDF (both default to 0): a warning.
    # (yourdfpy's view of the same file: tests/test_urdf_report.py.)
    text = (REPO / "urdf" / "planar2.urdf").read_text()
    path = tmp_path / "no_range.urdf"
    path.write_text(text.replace('lower="-6.2832" upper="6.2832" effort="100"', 'effort="100"'))
    warnings = check_urdf(path)
    assert any("lacks lower or upper" in w for w in warnings)
    assert all("\n" not in w for w in warnings)
