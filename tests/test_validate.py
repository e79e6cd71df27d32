"""Tests for nsmc.robots.validate: hostile URDF fixtures, the shipped arms and example-robot-data."""

from __future__ import annotations

import importlib.metadata
import time
from pathlib import Path

import numpy as np
import pytest

from nsmc.errors import BadRobotFile, FloatingBase, NsmcError
from nsmc.robots.robot import load_robot
from nsmc.robots.validate import MAX_BYTES, check_urdf, resolve_mesh

#: No raw numpy warning reaches the user (the hostile URDF corpus).
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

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
    "bad_negative_mass": "link 'link1' has mass -7.19;",
    "bad_nan_mass": "link 'link1' <mass>: value is NaN",
    "bad_inf_inertia": "link 'link1' <inertia>: izz=inf is not finite",
    "bad_missing_mass_tag": "link 'link1': <inertial> has no <mass>",
    "bad_inertia_not_pd": "link 'link1': inertia is not positive definite (eigenvalues -0.03",
    "bad_massless": "no link carries mass",
    "bad_limits": "joint 'joint1' <limit>: lower=1 is greater than upper=-1",
    "bad_no_limit": "joint 'joint1' is revolute but has no <limit>",
    "bad_negative_effort": "joint 'joint2' <limit>: effort=-100 is negative",
    "bad_negative_velocity": "joint 'joint2' <limit>: velocity=-10 is negative",
    "bad_negative_damping": "joint 'joint2' <dynamics>: damping=-0.1",
    "bad_zero_axis": "joint 'joint2' has a zero <axis xyz>",
    "bad_no_movable_joint": "no movable joint",
}

FLOATING = {
    "floating_base": "joint 'base_mount' is floating",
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


#: fixtures that were refused once and now load with a warning (a mimic joint is locked with a warning)
LOADED_WITH_WARNING = {"bad_mimic", "bad_inertia_triangle"}


def test_each_hostile_file_has_its_own_message() -> None:
    assert len(set(HOSTILE.values())) == len(HOSTILE)
    assert {p.stem for p in DATA.glob("bad_*.urdf")} == set(HOSTILE) | LOADED_WITH_WARNING


def test_mimic_joint_is_locked_at_neutral_with_one_warning() -> None:
    path = DATA / "bad_mimic.urdf"
    (warning,) = check_urdf(path)
    assert warning == (
        f"{path}: joint 'joint2' mimics 'joint1'; mimic joints are not simulated: it is locked at neutral"
        " (lock it or its leader at a value to choose)"
    )
    robot = load_robot(path)
    assert robot.locked == {"joint2": 0.0} and robot.joint_names == ["joint1"]
    assert robot.warnings == [warning]


@pytest.mark.parametrize(("name", "fragment"), sorted(FLOATING.items()))
def test_free_base_raises_floating_base(name: str, fragment: str) -> None:
    path = DATA / f"{name}.urdf"
    with pytest.raises(FloatingBase) as caught:
        check_urdf(path)
    message = str(caught.value)
    assert_one_line_about(message, path)
    assert fragment in message
    assert "fixed" in message and '--lock base_mount ([robot] lock = ["base_mount"])' in message
    assert isinstance(caught.value, NsmcError)
    assert load_robot(path, lock=["base_mount"]).n == 2  # the retry the refusal names loads it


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


def test_joint_moving_no_mass_is_locked_with_a_warning(tmp_path: Path) -> None:
    text = (REPO / "urdf" / "planar2.urdf").read_text()
    start = text.index("<inertial>", text.index('<link name="link2">'))
    end = text.index("</inertial>", start) + len("</inertial>")
    path = tmp_path / "massless_tip.urdf"
    path.write_text(text[:start] + text[end:])
    (warning,) = check_urdf(path)
    assert warning.startswith(f"{path}: joint 'joint2' moves only massless links: it is locked at neutral")
    robot = load_robot(path)
    assert robot.n == 1 and robot.locked == {"joint2": 0.0} and robot.warnings == [warning]
    assert check_urdf(path, lock=["joint2"]) == []  # locked, the massless link is a leaf of link1's body


def test_a_moving_link_of_mass_0_with_a_rotational_inertia_loads_with_a_warning(tmp_path: Path) -> None:
    """iCub's torso_1: mass 0 and a rotational inertia. Pinocchio models it; the warning names the link,
    and the simulated inertia is the file's (joint 1 carries link1's 0.02 kg m² whatever its offset)."""
    import pinocchio as pin

    path = DATA / "zero_mass_rotor.urdf"
    (warning,) = check_urdf(path)
    assert warning.startswith(f"{path}: link 'link1' has mass 0 and a rotational inertia (moments 0.02, 0.02, 0.02)")
    robot = load_robot(path)
    assert robot.warnings == [warning] and robot.n == 2
    q = np.array([0.0, 0.7])
    rotor = pin.crba(robot.model, robot.model.createData(), q)
    model = robot.model.copy()
    model.inertias[1] = pin.Inertia.Zero()
    assert rotor[0, 0] - pin.crba(model, model.createData(), q)[0, 0] == pytest.approx(0.02, rel=1e-12)
    # a rotor at the tip: its joint's mass-matrix row is not zero, so it is not locked as massless
    tip = tmp_path / "rotor_tip.urdf"
    swapped = (
        path.read_text()
        .replace('<mass value="0"/>', '<mass value="7.19"/>', 1)
        .replace('<mass value="1.89"/>', '<mass value="0"/>')
    )
    tip.write_text(swapped)
    assert load_robot(tip).n == 2 and not load_robot(tip).locked


def test_commas_between_a_vectors_numbers_are_read_as_spaces_with_a_warning(tmp_path: Path) -> None:
    """armar6's rpy="1.5707963, 1.3089969 1.5707963" (urdfdom refuses the comma): the same model as with
    spaces, one warning naming the joint and the key; a word that is not a number is still refused."""
    text = (REPO / "urdf" / "planar2.urdf").read_text()
    spaced = text.replace('<origin xyz="0.5 0 0"/>', '<origin xyz="0.5 0 0" rpy="0.3 0.2 0.1"/>', 1)
    assert spaced != text
    (tmp_path / "spaced.urdf").write_text(spaced)
    path = tmp_path / "commas.urdf"
    path.write_text(spaced.replace('rpy="0.3 0.2 0.1"', 'rpy="0.3, 0.2,0.1"'))
    (warning,) = check_urdf(path)
    assert warning == f"{path}: joint 'joint2' <origin>: rpy='0.3, 0.2,0.1' separates numbers with commas; read as spaces"
    robot, reference = load_robot(path), load_robot(tmp_path / "spaced.urdf")
    assert robot.warnings == [warning]
    q = np.array([0.4, -0.9])
    assert np.array_equal(robot.ee_position(q), reference.ee_position(q))
    assert not np.allclose(robot.ee_position(q), load_robot(REPO / "urdf" / "planar2.urdf").ee_position(q))  # rpy acts
    path.write_text(spaced.replace('rpy="0.3 0.2 0.1"', 'rpy="0.3, x, 0.1"'))
    with pytest.raises(BadRobotFile, match=r"joint 'joint2' <origin>: rpy='0.3, x, 0.1' is not three numbers"):
        check_urdf(path)
    # a decimal comma, or two numbers: refused as the file writes them (never a 5 m offset read from "0,5 0")
    for written in ("0,3 0,2 0,1", "0.3, 0.2"):
        path.write_text(spaced.replace('rpy="0.3 0.2 0.1"', f'rpy="{written}"'))
        with pytest.raises(BadRobotFile, match=rf"joint 'joint2' <origin>: rpy='{written}' is not three"):
            check_urdf(path)


def test_ur5_passes_and_finds_its_meshes() -> None:
    assert check_urdf(erd_urdf("ur_description/urdf/ur5_robot.urdf"), [erd_share()]) == []


def test_panda_passes_with_fingers_locked() -> None:
    fingers = ["panda_finger_joint1", "panda_finger_joint2"]
    path = erd_urdf("panda_description/urdf/panda.urdf")
    assert check_urdf(path, [erd_share()], lock=fingers) == []


def test_panda_mimic_finger_is_locked_with_a_warning() -> None:
    warnings = check_urdf(erd_urdf("panda_description/urdf/panda.urdf"), [erd_share()])
    assert [w for w in warnings if "mimic" in w] == [
        f"{erd_urdf('panda_description/urdf/panda.urdf')}: joint 'panda_finger_joint2' mimics 'panda_finger_joint1';"
        " mimic joints are not simulated: it is locked at neutral (lock it or its leader at a value to choose)"
    ]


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
    # file:// with a relative path (gym-ignition-models' Gazebo files): relative to the URDF, not the cwd
    assert resolve_mesh("file://meshes/a.stl", tmp_path / "pkg" / "robot.urdf") == mesh
    assert resolve_mesh("file://a.stl", tmp_path / "pkg" / "robot.urdf") is None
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


def _planar2_with(tmp_path: Path, name: str, link1_inertia: str, tool_inertial: str = "") -> Path:
    """planar2 with link1's inertia replaced and, optionally, an <inertial> on the welded tool link."""
    text = (REPO / "urdf" / "planar2.urdf").read_text()
    text = text.replace('<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>', link1_inertia, 1)
    if tool_inertial:
        text = text.replace('<link name="tool">', f'<link name="tool">{tool_inertial}', 1)
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    return path


def test_negative_eigenvalue_warns_to_1e_6_of_the_largest_and_is_refused_beyond(tmp_path: Path) -> None:
    # a rod: ixx = 0 written as -2e-12 beside 0.02 (−1e-10 of the largest: rounding, not physics)
    path = _planar2_with(tmp_path, "rod", '<inertia ixx="-2e-12" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>')
    assert check_urdf(path) == []
    small = _planar2_with(tmp_path, "small", '<inertia ixx="-1e-8" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>')
    (warning,) = check_urdf(small)  # −5e-7 of the largest: loaded, said
    assert "link 'link1': inertia is not positive definite" in warning and "-5e-07 of the largest" in warning
    assert warning.endswith("loaded as it is, --balance-inertia repairs it")
    worse = _planar2_with(tmp_path, "neg", '<inertia ixx="-2e-6" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>')
    with pytest.raises(BadRobotFile, match=r"link 'link1': inertia is not positive definite .*-0.0001 of the largest, beyond"):
        check_urdf(worse)
    with pytest.raises(BadRobotFile, match=r"; --balance-inertia repairs it$"):
        load_robot(worse)
    robot = load_robot(worse, balance_inertia=True)  # raised to the floor 1e-6 x 0.02: a rod, the triangle holds
    assert np.linalg.eigvalsh(robot.model.inertias[1].inertia) == pytest.approx([2e-8, 0.02, 0.02], rel=1e-9, abs=1e-15)
    (repair,) = robot.warnings
    assert "body of joint 'joint1': principal moments -2e-06, 0.02, 0.02 -> 2e-08, 0.02, 0.02 (balance_inertia)" in repair
    # a negative moment beside two unequal ones: raised, then the triangle breaks, so the mean
    flat = _planar2_with(tmp_path, "flat", '<inertia ixx="-2e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/>')
    moments = np.linalg.eigvalsh(load_robot(flat, balance_inertia=True).model.inertias[1].inertia)
    assert moments == pytest.approx(np.full(3, (0.03 + 2e-8) / 3), rel=1e-12)


def test_triangle_excess_of_any_size_warns_and_balance_inertia_repairs_it(tmp_path: Path) -> None:
    # 0.0103 > 0.005 + 0.005 by 2.9 % of 0.0103: accepted with one line
    path = _planar2_with(tmp_path, "tri3", '<inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.0103"/>')
    (warning,) = check_urdf(path)
    assert "link 'link1': inertia violates the triangle inequality" in warning and "by 2.9 % of it" in warning
    assert warning.endswith("loaded as it is, --balance-inertia repairs it")
    assert load_robot(path).model.inertias[1].inertia[2, 2] == pytest.approx(0.0103)
    robot = load_robot(path, balance_inertia=True)
    assert robot.model.inertias[1].inertia == pytest.approx(0.0203 / 3 * np.eye(3))
    assert robot.warnings[-1].endswith(
        "principal moments 0.005, 0.005, 0.0103 -> 0.00676667, 0.00676667, 0.00676667 (balance_inertia)"
    )
    assert robot.balance_inertia and robot.model.inertias[1].mass == pytest.approx(7.19)
    # 60 % (the fixture): loaded with its warning, repaired on request
    (warning,) = check_urdf(DATA / "bad_inertia_triangle.urdf")
    assert "by 60 % of it" in warning
    assert load_robot(DATA / "bad_inertia_triangle.urdf", balance_inertia=True).warnings[-1].endswith("(balance_inertia)")
    assert check_urdf(DATA / "bad_inertia_triangle.urdf", balance_inertia=True) == []  # the repair says it, once


def test_welded_links_bad_inertia_is_a_warning_and_the_merged_body_is_checked(tmp_path: Path) -> None:
    bad = '<inertial><mass value="0.01"/><inertia ixx="-1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>'
    path = _planar2_with(tmp_path, "antenna", '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>', bad)
    (warning,) = check_urdf(path)
    assert "link 'tool': own inertia has a negative eigenvalue" in warning and "welded to 'link2'" in warning
    robot = load_robot(path)
    assert np.linalg.eigvalsh(robot.model.inertias[2].inertia).min() > 0  # Pinocchio's merged body is fine
    heavy = bad.replace('ixx="-1e-5"', 'ixx="-1"')
    with pytest.raises(BadRobotFile, match=r"link 'link2' \(with welded tool\): inertia is not positive definite"):
        check_urdf(_planar2_with(tmp_path, "heavy", '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>', heavy))


def test_merged_inertia_matches_pinocchio_on_tiago() -> None:
    import pinocchio as pin

    from nsmc.robots import validate

    path = erd_urdf("tiago_description/robots/tiago.urdf")
    root = validate._parse(path)
    links = validate._links(path, root)
    joints = validate._joints(path, root, links)
    inertials = {name: validate._check_inertial(path, name, link) for name, link in links.items()}
    model = pin.buildModelFromUrdf(str(path))
    compared = 0
    for j in range(1, model.njoints):
        body = model.frames[model.getFrameId(model.names[j])].name  # the joint's frame; its child link follows
        child = next(joint.child for joint in joints.values() if joint.name == body)
        members = [child]
        frontier = [child]
        placement = {child: (np.eye(3), np.zeros(3))}
        while frontier:
            link = frontier.pop()
            for joint in joints.values():
                if joint.parent == link and joint.type == "fixed":
                    r, t = validate._joint_placement(path, joint)
                    up_r, up_t = placement[link]
                    placement[joint.child] = (up_r @ r, up_r @ t + up_t)
                    members.append(joint.child)
                    frontier.append(joint.child)
        parts = [(*placement[m], inertials[m]) for m in members if inertials[m] is not None]
        if not parts:
            continue
        mass, matrix = validate.merged_inertia(parts)
        assert mass == pytest.approx(model.inertias[j].mass)
        assert matrix == pytest.approx(model.inertias[j].inertia, abs=1e-9)
        compared += 1
    assert compared >= 10


def test_urdf_problems_lists_every_problem_at_once(tmp_path: Path) -> None:
    from nsmc.robots.validate import urdf_problems

    text = (DATA / "bad_negative_mass.urdf").read_text()
    text = text.replace('<joint name="joint2" type="revolute">', '<joint name="joint2" type="revolute"><dynamics damping="-1"/>')
    path = tmp_path / "two_problems.urdf"
    path.write_text(text)
    problems, warnings = urdf_problems(path)
    assert len(problems) == 2 and warnings == []
    assert "joint 'joint2' <dynamics>: damping=-1" in problems[0] and "link 'link1' has mass -7.19" in problems[1]
    with pytest.raises(BadRobotFile, match="damping=-1"):  # check_urdf raises the first
        check_urdf(path)
    assert urdf_problems(REPO / "urdf" / "planar2.urdf") == ([], [])
