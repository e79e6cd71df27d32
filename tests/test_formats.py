"""Robot file formats told apart by content, and xacro expanded in process (nsmc.robots.formats,
nsmc.robots.xacro_expand, nsmc.robots.packages): files the tests write, loaded as a user would."""

from __future__ import annotations

import csv
import os
import re
import struct
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from nsmc.errors import BadRobotFile
from nsmc.robots.formats import detect_format
from nsmc.robots.robot import load_robot

REPO = Path(__file__).resolve().parents[1]
PLANAR2 = REPO / "urdf" / "planar2.urdf"


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """Derived URDFs go to a cache folder of the test's own."""
    monkeypatch.setenv("NSMC_CACHE_DIR", str(tmp_path / "cache"))


def nsmc(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """The command as a process, with the user's cache folder (the native build is there)."""
    environment = {k: v for k, v in os.environ.items() if k != "NSMC_CACHE_DIR"}
    return subprocess.run(
        [sys.executable, "-m", "nsmc.cli", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=300, env=environment
    )


def one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    assert proc.returncode == 2, f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nsmc: error: "), proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def cube_stl(path: Path, size: float) -> None:
    """A binary STL of a closed cube of edge ``size`` [m], corner at the origin."""
    v = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    faces = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4)]
    faces += [(1, 2, 6), (1, 6, 5), (2, 3, 7), (2, 7, 6), (3, 0, 4), (3, 4, 7)]
    out = b"\0" * 80 + struct.pack("<I", len(faces))
    for face in faces:
        out += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *(c * size for c in v[i])) for i in face) + b"\0\0"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(out)


LINK_MACRO = """\
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="arm_link" params="name length">
    <link name="${name}">
      <inertial><mass value="${length * 2}"/><origin xyz="0 0 ${length / 2}"/>
        <inertia ixx="0.01" iyy="0.01" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
      <visual><geometry><mesh filename="package://my_robot_description/meshes/cube.stl"/></geometry></visual>
    </link>
  </xacro:macro>
</robot>
"""

ARM = """\
<?xml version="1.0"?>
<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="length" default="0.5"/>
  <xacro:property name="L" value="$(arg length)"/>
  <xacro:include filename="$(find parts)/link.xacro"/>
  <link name="base"/>
  <xacro:arm_link name="l1" length="${L}"/>
  <xacro:arm_link name="l2" length="${L}"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="50" velocity="${pi}"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 ${L}"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="50" velocity="${pi}"/></joint>
</robot>
"""


@pytest.fixture
def arm(tmp_path) -> Path:
    """A description package (package.xml names it my_robot_description, its folder is
    my_robot) holding a xacro that includes a macro file from a package without package.xml."""
    package = tmp_path / "ws" / "src" / "my_robot"
    (package / "urdf").mkdir(parents=True)
    (package / "package.xml").write_text("<package format='2'><name>my_robot_description</name></package>")
    cube_stl(package / "meshes" / "cube.stl", 0.1)
    parts = tmp_path / "vendor" / "parts"
    parts.mkdir(parents=True)
    (parts / "link.xacro").write_text(LINK_MACRO)
    xacro = package / "urdf" / "arm.urdf.xacro"
    xacro.write_text(ARM)
    return xacro


def test_formats_are_told_apart_by_content_not_by_suffix(tmp_path, arm):
    cases = {
        "plain.xml": "<?xml version='1.0'?>\n<!-- a comment -->\n<robot name='r'><link name='a'/></robot>",
        "macro.urdf": "<robot xmlns:xacro='http://www.ros.org/wiki/xacro'><xacro:property name='a' value='1'/></robot>",
        "expanded.urdf": "<robot name='r' xmlns:xacro='http://www.ros.org/wiki/xacro'><!-- ${old} --><link name='a'/></robot>",
        "scene.urdf": "<mujoco model='m'><worldbody/></mujoco>",
        "world.xml": "<?xml version='1.0'?><sdf version='1.6'><model name='m'/></sdf>",
    }
    kinds = {}
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        kinds[name] = detect_format(tmp_path / name)
    assert kinds == {
        "plain.xml": "urdf",
        "macro.urdf": "xacro",
        "expanded.urdf": "urdf",
        "scene.urdf": "mjcf",
        "world.xml": "sdf",
    }
    assert detect_format(arm) == "xacro"


def test_a_xacro_expands_in_process_with_find_args_and_package_uris(arm, tmp_path):
    parts = tmp_path / "vendor" / "parts"
    robot = load_robot(arm, package_dirs=[f"parts={parts}"], xacro_args={"length": "0.3"})
    assert robot.name == "arm" and robot.file == arm.resolve() and robot.source == str(arm.resolve())
    assert robot.urdf_path != arm.resolve() and robot.urdf_path.is_relative_to(tmp_path / "cache")
    assert robot.masses == pytest.approx({"j1": 0.6, "j2": 0.6})  # mass = 2 L with length:=0.3
    assert robot.velocity_limit == pytest.approx([np.pi, np.pi])  # ${pi}
    # package://my_robot_description: the package holding the xacro, found by its package.xml
    assert robot.geometry_warnings == []
    assert [Path(g.meshPath) for g in robot.visual_model.geometryObjects] == [arm.parents[1] / "meshes" / "cube.stl"] * 2
    q = np.array([0.3, -0.7])
    H = pin.crba(robot.model, robot.data, q)
    assert np.all(np.linalg.eigvalsh(0.5 * (H + H.T)) > 0)


def test_find_resolves_through_a_root_by_package_xml_name_or_folder_name(arm, tmp_path):
    by_folder = load_robot(arm, package_dirs=[tmp_path / "vendor"])  # parts/ has no package.xml
    assert by_folder.masses == pytest.approx({"j1": 1.0, "j2": 1.0})  # length's default 0.5
    (tmp_path / "vendor" / "parts" / "package.xml").write_text("<package><name>the_parts</name></package>")
    text = ARM.replace("$(find parts)", "$(find the_parts)")
    arm.write_text(text)
    by_name = load_robot(arm, package_dirs=[tmp_path])  # three levels down: vendor/parts
    assert by_name.masses == pytest.approx({"j1": 1.0, "j2": 1.0})


def ros_industrial_layout(root: Path) -> Path:
    """Two description packages side by side, without package.xml (as pip packages ship them):
    the support package's xacro finds itself and its sibling's materials by $(find)."""
    (root / "abb_resources" / "urdf").mkdir(parents=True)
    (root / "abb_resources" / "urdf" / "materials.xacro").write_text(
        "<robot xmlns:xacro='http://wiki.ros.org/xacro'><material name='orange'><color rgba='1 0.4 0 1'/></material></robot>"
    )
    support = root / "abb_irb_support" / "urdf"
    support.mkdir(parents=True)
    (support / "macro.xacro").write_text(
        LINK_MACRO.replace(
            "<xacro:macro", "<xacro:include filename='$(find abb_resources)/urdf/materials.xacro'/>\n  <xacro:macro"
        )
    )
    xacro = support / "irb.xacro"
    xacro.write_text(ARM.replace("$(find parts)/link.xacro", "$(find abb_irb_support)/urdf/macro.xacro"))
    return xacro


def test_a_package_without_package_xml_finds_itself_and_names_the_folder_of_its_sibling(tmp_path):
    """$(find abb_irb_support) from abb_irb_support/urdf/irb.xacro: the file's parent folder named as
    the package (a folder it may read anyway); $(find abb_resources), a sibling: refused with the
    one --package-dir that finds it, and loaded on that one retry."""
    xacro = ros_industrial_layout(tmp_path / "site" / "robots")
    root = tmp_path / "site" / "robots"
    line = one_line_error(nsmc("check", xacro, cwd=tmp_path), "$(find abb_resources)")
    assert line.endswith(f"a folder 'abb_resources' is at {root / 'abb_resources'}: --package-dir {root}")
    robot = load_robot(xacro, package_dirs=[root])
    assert robot.masses == pytest.approx({"j1": 1.0, "j2": 1.0})
    checked = nsmc("check", xacro, "--package-dir", root, cwd=tmp_path)
    assert checked.returncode == 0, checked.stderr


def test_a_package_declared_nowhere_is_read_beside_the_file_with_a_warning(tmp_path):
    """rtb-data's layout: ROS-Industrial's kuka_kr10_support shipped as a folder kuka_kr10, its
    $(find) and package:// names unchanged. Where what the file asks of the package is in the
    file's folder or its parent, the package is taken as that folder, with a warning that names
    the --package-dir to choose another; where it is not, the refusal stays."""
    package = tmp_path / "site" / "kuka_description" / "kuka_kr10"
    (package / "urdf").mkdir(parents=True)
    cube_stl(package / "meshes" / "cube.stl", 0.1)
    (package / "urdf" / "macro.xacro").write_text(LINK_MACRO.replace("my_robot_description", "kuka_kr10_support"))
    xacro = package / "urdf" / "kr10.xacro"
    xacro.write_text(ARM.replace("$(find parts)/link.xacro", "$(find kuka_kr10_support)/urdf/macro.xacro"))
    robot = load_robot(xacro)
    assert robot.masses == pytest.approx({"j1": 1.0, "j2": 1.0}) and robot.geometry_warnings == []
    (said,) = [w for w in robot.warnings if "declared nowhere" in w]  # once: $(find) and package:// agree
    assert f"package 'kuka_kr10_support' is declared nowhere; what the file asks of it is in {package}" in said
    assert said.endswith("(--package-dir kuka_kr10_support=PATH to name another folder)")
    assert [Path(g.meshPath) for g in robot.visual_model.geometryObjects] == [package / "meshes" / "cube.stl"] * 2
    # a plain URDF's package:// meshes, the same way (here the folder bears the package's name: no warning)
    urdf = package / "urdf" / "kr10.urdf"
    text = PLANAR2.read_text()
    visual = '<visual><geometry><mesh filename="package://{}/meshes/cube.stl"/></geometry></visual>'
    urdf.write_text(text.replace('<link name="link1">', '<link name="link1">' + visual.format("kuka_kr10_support"), 1))
    plain = load_robot(urdf)
    assert plain.geometry_warnings == [] and any("package 'kuka_kr10_support' is declared nowhere" in w for w in plain.warnings)
    urdf.write_text(text.replace('<link name="link1">', '<link name="link1">' + visual.format("kuka_kr10"), 1))
    assert not any("declared nowhere" in w for w in load_robot(urdf).warnings) and load_robot(urdf).geometry_warnings == []
    # what it asks is not there: refused as before, naming the flag
    xacro.write_text(ARM.replace("$(find parts)/link.xacro", "$(find kuka_kr10_support)/urdf/other.xacro"))
    with pytest.raises(BadRobotFile, match=r"\$\(find kuka_kr10_support\): no package 'kuka_kr10_support'.*--package-dir"):
        load_robot(xacro)


def test_ros1_xacro_tags_without_the_prefix_are_read_with_a_warning(arm, tmp_path):
    """ROS-Industrial's KR210 macro (rtb-data) writes <property name="deg" .../>: ROS 1's xacro
    read unprefixed tags, the PyPI xacro does not ('name deg is not defined')."""
    macro = tmp_path / "vendor" / "parts" / "link.xacro"
    macro.write_text(
        LINK_MACRO.replace("<xacro:macro", '<property name="twice" value="2"/>\n  <macro', 1)
        .replace("</xacro:macro>", "</macro>")
        .replace("${length * 2}", "${length * twice}")
    )
    robot = load_robot(arm, package_dirs=[tmp_path / "vendor"])
    assert robot.masses == pytest.approx({"j1": 1.0, "j2": 1.0})
    (said,) = [w for w in robot.warnings if "without the xacro: prefix" in w]
    assert str(macro.resolve()) in said
    macro.write_text(macro.read_text().replace('xmlns:xacro="http://www.ros.org/wiki/xacro"', ""))
    with pytest.raises(BadRobotFile, match="xacro"):  # no xacro namespace: the tags are not xacro's
        load_robot(arm, package_dirs=[tmp_path / "vendor"])


def test_the_search_for_an_unknown_package_stays_near_the_file(tmp_path):
    """A folder of the package's name above NEARBY_LEVELS, or beyond a broad folder, is not offered."""
    from nsmc.robots.packages import NEARBY_LEVELS, nearby_root

    deep = tmp_path / "a" / "b" / "c" / "d" / "e" / "f" / "urdf"
    deep.mkdir(parents=True)
    (tmp_path / "a" / "wanted").mkdir()
    robot_file = deep / "r.xacro"
    assert NEARBY_LEVELS < 6 and nearby_root(robot_file, "wanted") is None  # a is 6 folders above urdf/
    (tmp_path / "a" / "b" / "c" / "d" / "wanted").mkdir()
    assert nearby_root(robot_file, "wanted") == (tmp_path / "a" / "b" / "c" / "d", tmp_path / "a" / "b" / "c" / "d" / "wanted")
    assert nearby_root(robot_file, "wanted", skip=[tmp_path / "a" / "b" / "c" / "d" / "e"]) is None


def test_what_xacro_cannot_resolve_is_one_line_naming_the_file(arm, tmp_path):
    with pytest.raises(BadRobotFile, match=r"arm\.urdf\.xacro: xacro: \$\(find parts\): no package 'parts'.*--package-dir"):
        load_robot(arm)
    arm.write_text(ARM.replace("${L}", "${undefined_name}", 1))
    with pytest.raises(BadRobotFile, match=r"arm\.urdf\.xacro: xacro cannot expand it: .*undefined_name"):
        load_robot(arm, package_dirs=[tmp_path / "vendor"])
    # an argument only the including file passes: the refusal names the flag that sets it, and with it the file loads
    arm.write_text(ARM.replace("${L}", "$(arg link_length)", 1))
    with pytest.raises(
        BadRobotFile,
        match=r"arm\.urdf\.xacro: xacro cannot expand it: Undefined substitution argument link_length: give it with"
        r" --xacro-arg link_length:=VALUE",
    ):
        load_robot(arm, package_dirs=[tmp_path / "vendor"])
    assert load_robot(arm, package_dirs=[tmp_path / "vendor"], xacro_args={"link_length": "0.3"}).n >= 1
    # an include built from arguments whose defaults name no file (hello-robot's SE4.xacro: "none"): the
    # refusal lists the file's arguments, and with them given the file loads
    arm.write_text(
        ARM.replace(
            '<xacro:arg name="length" default="0.5"/>',
            '<xacro:arg name="length" default="0.5"/><xacro:arg name="kit" default="none"/>',
        ).replace("$(find parts)/link.xacro", "$(find parts)/$(arg kit)/link.xacro")
    )
    with pytest.raises(
        BadRobotFile,
        match=r"arm\.urdf\.xacro: xacro cannot expand it: No such file or directory: .*none/link\.xacro \(the file's arguments:"
        r" length='0\.5', kit='none'; --xacro-arg NAME:=VALUE sets one\)$",
    ):
        load_robot(arm, package_dirs=[tmp_path / "vendor"])
    (tmp_path / "vendor" / "parts" / "v2").mkdir()
    (tmp_path / "vendor" / "parts" / "v2" / "link.xacro").write_text(LINK_MACRO)
    assert load_robot(arm, package_dirs=[tmp_path / "vendor"], xacro_args={"kit": "v2"}).n == 2


def test_an_undefined_folder_argument_is_refused_naming_the_folder_that_holds_its_files(tmp_path):
    # hello-robot's tool files name their meshes $(arg tool_mesh_dir)/x.STL, the folder the including
    # file passes; the refusal names the folder of the file's trees that holds them, and with it the file loads
    tool = tmp_path / "tools" / "sg4"
    (tool / "meshes").mkdir(parents=True)
    cube_stl(tool / "meshes" / "finger.STL", 0.02)
    (tool / "decoy").mkdir()  # holds one of the two names: not the folder
    cube_stl(tool / "decoy" / "finger.STL", 0.02)
    visual = '<visual><geometry><mesh filename="$(arg tool_mesh_dir)/{}"/></geometry></visual>'
    urdf = tool / "sg4.urdf"
    urdf.write_text(
        textwrap.dedent(f"""\
        <robot name="sg4" xmlns:xacro="http://www.ros.org/wiki/xacro">
          <link name="mount">{visual.format("finger.STL")}</link>
          <link name="finger">
            <inertial><mass value="0.03"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
            {visual.format("tip.STL")}
          </link>
          <joint name="grip" type="revolute"><parent link="mount"/><child link="finger"/>
            <axis xyz="0 0 1"/><limit lower="0" upper="0.5" effort="2" velocity="3"/></joint>
        </robot>
        """)
    )
    with pytest.raises(
        BadRobotFile, match=r"Undefined substitution argument tool_mesh_dir: give it with --xacro-arg tool_mesh_dir:=VALUE"
    ):
        load_robot(urdf)  # no folder holds both names
    cube_stl(tool / "meshes" / "tip.STL", 0.01)
    folder = str((tool / "meshes").resolve())
    with pytest.raises(BadRobotFile, match=r"give it with --xacro-arg tool_mesh_dir:=" + re.escape(folder) + ", or load"):
        load_robot(urdf)
    assert load_robot(urdf, xacro_args={"tool_mesh_dir": folder}).n == 1


def test_env_is_refused_unless_allowed_and_optenv_takes_its_default(arm, tmp_path, monkeypatch):
    monkeypatch.setenv("ARM_LENGTH", "0.2")
    dirs = [tmp_path / "vendor"]
    arm.write_text(ARM.replace('default="0.5"', 'default="$(env ARM_LENGTH)"'))
    with pytest.raises(BadRobotFile, match=r"\$\(env ARM_LENGTH\): .*--xacro-env ARM_LENGTH"):
        load_robot(arm, package_dirs=dirs)
    assert load_robot(arm, package_dirs=dirs, xacro_env=["ARM_LENGTH"]).masses["j1"] == pytest.approx(0.4)
    arm.write_text(ARM.replace('default="0.5"', 'default="$(optenv ARM_LENGTH 0.25)"'))
    assert load_robot(arm, package_dirs=dirs).masses["j1"] == pytest.approx(0.5)  # the default, not the environment


def test_includes_and_find_targets_outside_the_allowed_folders_are_refused_symlinks_too(arm, tmp_path):
    secret = tmp_path / "elsewhere" / "secret.xacro"
    secret.parent.mkdir()
    secret.write_text(LINK_MACRO)
    arm.write_text(ARM.replace("$(find parts)/link.xacro", str(secret)))
    with pytest.raises(BadRobotFile, match=r"arm\.urdf\.xacro: xacro: reads .*secret\.xacro, outside the folders"):
        load_robot(arm)
    link = tmp_path / "vendor" / "parts" / "link.xacro"
    link.unlink()
    link.symlink_to(secret)  # inside a declared package, pointing out of it
    arm.write_text(ARM)
    with pytest.raises(BadRobotFile, match=r"reads .*elsewhere/secret\.xacro, outside the folders"):
        load_robot(arm, package_dirs=[tmp_path / "vendor"])
    arm.write_text(ARM.replace('<link name="base"/>', "<link name=\"${xacro.load_yaml('/etc/hostname')}\"/>"))
    link.unlink()
    link.write_text(LINK_MACRO)
    with pytest.raises(BadRobotFile, match=r"reads /etc/hostname, outside the folders"):
        load_robot(arm, package_dirs=[tmp_path / "vendor"])


def test_expansions_are_serialised_and_leave_xacro_as_they_found_it(arm, tmp_path):
    import xacro
    import xacro.substitution_args as substitution

    before = (substitution._eval_find, substitution._eval_dict["find"], getattr(xacro, "open", None))
    results, errors = [], []

    def load(length: str) -> None:
        try:
            robot = load_robot(arm, package_dirs=[tmp_path / "vendor"], xacro_args={"length": length})
            results.append((length, robot.masses["j1"]))
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    lengths = ["0.1", "0.2", "0.3", "0.4"]
    threads = [threading.Thread(target=load, args=(length,)) for length in lengths]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    masses = dict(results)  # each thread's own arguments, none another's: mass = 2 length
    assert sorted(masses) == lengths and [masses[x] for x in lengths] == pytest.approx([2 * float(x) for x in lengths])
    assert (substitution._eval_find, substitution._eval_dict["find"], getattr(xacro, "open", None)) == before


def test_an_sdf_file_is_refused_with_the_command_that_converts_it(tmp_path):
    (tmp_path / "robot.sdf").write_text("<?xml version='1.0'?><sdf version='1.7'><model name='m'/></sdf>")
    proc = nsmc("check", tmp_path / "robot.sdf", cwd=tmp_path)
    one_line_error(proc, "robot.sdf: an SDF file", "gz sdf -p robot.sdf > robot.urdf")


def test_check_and_run_take_the_xacro_flags_and_save_the_expanded_urdf(arm, tmp_path):
    flags = ["--package-dir", f"parts={tmp_path / 'vendor' / 'parts'}", "--xacro-arg", "length:=0.3"]
    one_line_error(nsmc("check", arm, cwd=tmp_path), "arm.urdf.xacro: xacro: $(find parts)", "--package-dir")
    one_line_error(
        nsmc("check", arm, "--xacro-arg", "length=0.3", cwd=tmp_path), "--xacro-arg 'length=0.3': expected NAME:=VALUE"
    )
    checked = nsmc("check", arm, *flags, cwd=tmp_path)
    assert checked.returncode == 0, checked.stderr
    assert f"robot arm  ({arm.resolve()})" in checked.stdout and "total moving mass 1.200 kg" in checked.stdout
    written = tmp_path / "arm.toml"
    run = nsmc(
        "run", "--robot", arm, *flags, "--out", tmp_path / "out", "--no-plots", "--no-html", "--quiet",
        "--write-experiment", written, cwd=tmp_path,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    expanded = (tmp_path / "out" / "robot.urdf").read_text()
    assert "xacro:" not in expanded.replace("xmlns:xacro", "") and 'value="0.6"' in expanded
    text = written.read_text()
    assert 'xacro_args = {"length" = "0.3"}' in text and "parts=" in text
    again = nsmc("run", written, "--out", tmp_path / "again", "--no-plots", "--no-html", "--quiet", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert errors_of(tmp_path / "again") == errors_of(tmp_path / "out")  # the written file runs what was run


def errors_of(folder: Path) -> list[dict[str, str]]:
    """metrics.csv's tracking columns (not the timings)."""
    with open(folder / "metrics.csv") as stream:
        rows = list(csv.DictReader(stream))
    return [{k: v for k, v in row.items() if "error" in k or k in ("run", "status")} for row in rows]


def test_drive_takes_a_xacro_with_the_same_flags(arm, tmp_path):
    """nsmc drive --urdf loads the robot before it looks for the robot's address: the file's
    flags are those of run and check."""
    one_line_error(nsmc("drive", "--urdf", arm, cwd=tmp_path), "arm.urdf.xacro: xacro: $(find parts)")
    flags = ["--package-dir", f"parts={tmp_path / 'vendor' / 'parts'}", "--xacro-arg", "length:=0.3"]
    one_line_error(nsmc("drive", "--urdf", arm, *flags, cwd=tmp_path), "nsmc drive needs the robot's address")


def test_an_experiment_file_names_a_xacro_relative_to_itself(arm, tmp_path):
    from nsmc.experiment.experiment import load_experiment

    folder = tmp_path / "ws"
    experiment = folder / "arm.toml"
    experiment.write_text(
        textwrap.dedent(
            """\
            name = "arm"
            [robot]
            name = "src/my_robot/urdf/arm.urdf.xacro"
            package_dirs = ["parts=../vendor/parts"]
            xacro_args = { length = 0.3 }
            [reference]
            kind = "multisine"
            [[controllers]]
            name = "computed_torque"
            kp = 100.0
            kv = 20.0
            """
        )
    )
    loaded = load_experiment(experiment)
    assert loaded.robot.file == arm.resolve() and loaded.robot.masses["j1"] == pytest.approx(0.6)


def test_a_plain_urdf_is_loaded_as_it_is(tmp_path):
    robot = load_robot(PLANAR2)
    assert robot.urdf_path == PLANAR2.resolve() and robot.file is None


def test_a_plain_urdf_finds_package_uris_through_a_named_package(tmp_path):
    """``--package-dir NAME=PATH`` for a package whose folder has another name and no package.xml."""
    cube_stl(tmp_path / "vendor" / "arm_files" / "meshes" / "cube.stl", 0.1)
    urdf = tmp_path / "robot" / "arm.urdf"
    urdf.parent.mkdir()
    text = PLANAR2.read_text()
    visual = '<visual><geometry><mesh filename="package://arm_description/meshes/cube.stl"/></geometry></visual>'
    urdf.write_text(text.replace('<link name="link1">', f'<link name="link1">{visual}', 1))
    assert "package://arm_description" in urdf.read_text()
    unnamed = load_robot(urdf)
    assert any("package://arm_description/meshes/cube.stl" in w for w in unnamed.geometry_warnings)
    named = load_robot(urdf, package_dirs=[f"arm_description={tmp_path / 'vendor' / 'arm_files'}"])
    assert named.urdf_path == urdf.resolve() and named.geometry_warnings == []
    meshes = [Path(g.meshPath) for g in named.visual_model.geometryObjects if g.meshPath.endswith(".stl")]
    assert meshes == [tmp_path / "vendor" / "arm_files" / "meshes" / "cube.stl"]


def test_what_xacro_warns_about_is_a_warning_naming_the_file(arm, tmp_path, capfd):
    arm.write_text(ARM.replace('<link name="base"/>', '<link name="base"/><xacro:include filename="nomatch_*.xacro"/>'))
    robot = load_robot(arm, package_dirs=[tmp_path / "vendor"])
    (line,) = [w for w in robot.warnings if "xacro:" in w]
    assert line.startswith(f"{arm.resolve()}: xacro: ") and "matched no files" in line
    assert "matched no files" not in capfd.readouterr().err  # told once, as nsmc's warning


def test_python_files_in_the_working_folder_do_not_run_when_a_xacro_expands(arm, tmp_path, monkeypatch):
    """The expansion's child process started with ``python -m``, which puts the working folder
    first on sys.path: a ``json.py`` or ``yaml.py`` there (a downloaded robot folder's script)
    ran as code, and the load failed ("exit status 3")."""
    folder = tmp_path / "work"
    folder.mkdir()
    marker = tmp_path / "ran"
    for module in ("json", "yaml", "xacro"):
        (folder / f"{module}.py").write_text(f"open({str(marker)!r}, 'w').write({module!r})\nraise SystemExit(3)\n")
    monkeypatch.chdir(folder)
    robot = load_robot(arm, package_dirs=[f"parts={tmp_path / 'vendor' / 'parts'}"], xacro_args={"length": "0.3"})
    assert robot.n == 2 and not marker.exists()
