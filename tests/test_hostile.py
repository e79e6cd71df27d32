"""Hostile input, class by class (issue 18), each input checked against the error shape of
the project's decisions: a refused input exits 2 with the problem named on the first line of
at most three, no traceback, nothing written; a fallback warns and succeeds; Ctrl-C exits 130
with the finished runs kept.

Classes: 1 files a URDF may read (a planted secret never reaches an output); 2 size limits;
3 no results lost after the simulation; 4 writes only where they belong; 5 one clear error
instead of a traceback; 6 property tests (random bytes and TOML to the experiment loader,
random arrays to Result.load).

Most commands run in this process (``nsmc.cli.main``: a traceback would fail the test as an
exception); those that need a process of their own (signals, two writers, peak memory) run
as one.
"""

from __future__ import annotations

import base64
import contextlib
import gc
import gzip
import io
import json
import operator
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import weakref
import zipfile
from pathlib import Path
from urllib.parse import quote

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nsmc.cli import main
from nsmc.errors import BadExperimentFile, BadResults, NsmcError, interrupt_requested, raise_if_interrupted, sticky_interrupts

#: No raw numpy warning reaches the user: in this process and in the commands it starts.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

REPO = Path(__file__).resolve().parents[1]
PLANAR2 = REPO / "urdf" / "planar2.urdf"
SECRET = b"NSMC-PLANTED-SECRET-6f1c0e9a"


# --- running nsmc and judging what it did ----------------------------------------------------------
@contextlib.contextmanager
def inside(folder: Path):
    old = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(old)


def cli(*argv, cwd: Path) -> tuple[int, str, str]:
    """``nsmc ARGV`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with inside(cwd), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def nsmc_process(*argv, cwd: Path, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-W", "error::RuntimeWarning", "-m", "nsmc.cli", *map(str, argv)],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def files(folder: Path) -> dict[str, int]:
    """Every path under ``folder`` and its size (folders: -1): what a command wrote."""
    return {str(p.relative_to(folder)): (p.lstat().st_size if not p.is_dir() else -1) for p in sorted(folder.rglob("*"))}


def refused(outcome: tuple[int, str, str], *fragments: str) -> str:
    """The error shape of a refused input; returns its first line."""
    code, out, err = outcome
    assert "Traceback" not in out + err
    assert code == 2, f"exit {code}\nstdout: {out}\nstderr: {err}"
    lines = err.strip().splitlines()
    assert 1 <= len(lines) <= 3, err
    assert lines[0].startswith("nsmc: error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], f"{fragment!r} not in {lines[0]!r}"
    return lines[0]


def refused_without_writing(argv: tuple, cwd: Path, *fragments: str) -> str:
    before = files(cwd)
    line = refused(cli(*argv, cwd=cwd), *fragments)
    assert files(cwd) == before, "a refused input must write nothing"
    return line


def experiment(robot: str = "planar2", *, duration: float = 0.3, extra: str = "", controllers: str | None = None) -> str:
    """A small experiment file (computed torque on the paper's circle unless told otherwise)."""
    controllers = controllers or '[[controllers]]\nname = "computed_torque"\nlabel = "CT"\nkp = 400.0\nkv = 40.0\n'
    return (
        f'name = "hostile"\n[robot]\nname = "{robot}"\n{extra_robot(extra)}'
        '[reference]\nkind = "circle"\npreset = "paper"\nposture = [-0.5, 1.5]\n'
        f"[simulation]\nduration = {duration}\ndt = 0.001\n"
        "[initial]\noffset = 0.1\n"
        f"{controllers}"
        "[metrics]\nt_start = 0.1\n"
        f"{extra_rest(extra)}"
    )


def extra_robot(extra: str) -> str:
    """Lines ``robot.KEY = ...`` of ``extra`` go into [robot]; the others at the end of the file."""
    return "".join(line[len("robot.") :] + "\n" for line in extra.splitlines() if line.startswith("robot."))


def extra_rest(extra: str) -> str:
    return "".join(line + "\n" for line in extra.splitlines() if not line.startswith("robot."))


def write(folder: Path, name: str, text: str | bytes) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


# --- class 1: files a URDF may read ---------------------------------------------------------------
STL = b"solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.05 0 0\nvertex 0 0.05 0\nendloop\nendfacet\nendsolid s\n"
DAE_IMAGE = """<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="{version}">
<asset><unit meter="1"/><up_axis>Z_UP</up_axis></asset>
<library_images><image id="tex" name="tex">{image}</image></library_images>
<library_geometries><geometry id="g"><mesh>
<source id="p"><float_array id="pa" count="9">0 0 0 0.05 0 0 0 0.05 0</float_array>
<technique_common><accessor source="#pa" count="3" stride="3"><param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/></accessor></technique_common></source>
<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
<triangles count="1"><input semantic="VERTEX" source="#v" offset="0"/><p>0 1 2</p></triangles>
</mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#g"/></node></visual_scene></library_visual_scenes>
<scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"""


def dae(image: str, version: str = "1.4.1") -> str:
    return DAE_IMAGE.format(version=version, image=image)


def secret_tree(tmp: Path) -> dict[str, Path]:
    """A secret outside the robot's folders, and the robot's folders: tmp/robot/{urdf,meshes}."""
    secret = tmp / "secret"
    secret.mkdir()
    paths = {
        "stl": write(secret, "secret.stl", STL.replace(b"solid s", b"solid " + SECRET)),  # a mesh the viewer would send whole
        "png": write(secret, "secret.png", SECRET * 4),
        "mtl": write(secret, "secret.mtl", b"newmtl " + SECRET + b"\n"),
        "dir": secret,
        "robot": tmp / "robot",
        "meshes": tmp / "robot" / "meshes",
    }
    (tmp / "robot" / "urdf").mkdir(parents=True)
    paths["meshes"].mkdir()
    write(paths["meshes"], "good.stl", STL)
    return paths


def _leaks(tree: dict[str, Path]) -> dict[str, str]:
    """Mesh filenames (as a URDF in tmp/robot/urdf writes them) that would read the secret; sets up what they need."""
    m, s = tree["meshes"], tree["dir"]
    os.symlink(tree["stl"], m / "linked.stl")
    os.symlink(s, m / "linked_dir")
    os.symlink(tree["png"], m / "linked.png")
    write(m, "rel.dae", dae("<init_from>../../secret/secret.png</init_from>"))
    write(m, "abs.dae", dae(f"<init_from>{tree['png']}</init_from>"))
    write(m, "uri.dae", dae(f"<init_from>file://{tree['png']}</init_from>"))
    write(m, "symtex.dae", dae("<init_from>linked.png</init_from>"))
    write(m, "ref15.dae", dae("<init_from><ref>../../secret/secret.png</ref></init_from>", "1.5.0"))
    write(m, "spaced.dae", dae("<init_from>\n   ../../secret/secret.png   \n</init_from>"))
    write(m, "mtl.obj", b"mtllib ../../secret/secret.mtl\nv 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n")
    escaped = quote(str(tree["robot"] / "urdf" / ".." / ".." / "secret" / "secret.stl"))
    return {
        "absolute": str(tree["stl"]),
        "dotdot": "../../secret/secret.stl",
        "file_uri": f"file://{tree['stl']}",
        "file_uri_escaped": "file://" + escaped.replace("..", "%2e%2e"),
        "package_escape": "package://urdf/../../../secret/secret.stl",
        "symlink_file": "../meshes/linked.stl",
        "symlink_dir": "../meshes/linked_dir/secret.stl",
        "url": "http://127.0.0.1:9/secret.stl",
        "dae_relative_image": "../meshes/rel.dae",
        "dae_absolute_image": "../meshes/abs.dae",
        "dae_uri_image": "../meshes/uri.dae",
        "dae_symlinked_image": "../meshes/symtex.dae",
        "dae_1_5_ref": "../meshes/ref15.dae",
        "dae_spaced_image": "../meshes/spaced.dae",
        "obj_mtllib": "../meshes/mtl.obj",
    }


def _unreadable(tree: dict[str, Path]) -> dict[str, str]:
    """Mesh filenames inside the robot's folders that exist (or not) but cannot be drawn."""
    m = tree["meshes"]
    write(m, "corrupt.stl", bytes(range(256)) * 3)
    write(m, "empty.stl", b"")
    write(m, "text.dae", "hello, not a Collada file\n")
    write(m, "notex.dae", dae("<init_from>missing.png</init_from>"))
    write(m, "entity.dae", '<?xml version="1.0"?><!DOCTYPE c [<!ENTITY a "aaaa">]><COLLADA>&a;</COLLADA>')
    write(m, "notes.txt", "not a mesh format\n")
    (m / "folder.stl").mkdir()
    return {
        "corrupt_stl": "../meshes/corrupt.stl",
        "empty_stl": "../meshes/empty.stl",
        "text_as_dae": "../meshes/text.dae",
        "dae_missing_texture": "../meshes/notex.dae",
        "dae_entity": "../meshes/entity.dae",
        "unsupported_format": "../meshes/notes.txt",
        "folder_as_mesh": "../meshes/folder.stl",
        "missing": "../meshes/nowhere.stl",
    }


def robot_with_meshes(tree: dict[str, Path], meshes: dict[str, str], name: str = "arm") -> Path:
    """planar2 with one extra fixed link on link1 per mesh (named ``deco_<key>``), in tmp/robot/urdf."""
    text = PLANAR2.read_text()
    extra = "".join(
        f'<joint name="fix_{key}" type="fixed"><parent link="link1"/><child link="deco_{key}"/>'
        f'<origin xyz="0.1 0 0"/></joint>\n<link name="deco_{key}"><visual><geometry>'
        f'<mesh filename="{filename.replace("&", "&amp;")}"/></geometry></visual></link>\n'
        for key, filename in meshes.items()
    )
    good = '<link name="deco_good"><visual><geometry><mesh filename="../meshes/good.stl"/></geometry></visual></link>'
    good = f'<joint name="fix_good" type="fixed"><parent link="link1"/><child link="deco_good"/></joint>\n{good}\n'
    path = tree["robot"] / "urdf" / f"{name}.urdf"
    path.write_text(text.replace("</robot>", extra + good + "</robot>"))
    return path


def decoded_outputs(folder: Path) -> bytes:
    """Every byte a results folder holds, with replay.html's scene unpacked (base64, gzip) and
    every base64 run in it decoded too (textures travel as data: URLs)."""
    chunks = []
    for path in folder.rglob("*"):
        if path.is_file():
            chunks.append(path.read_bytes())
    replay = (folder / "replay.html").read_text()
    scene = gzip.decompress(base64.b64decode(re.search(r'var scene = "([A-Za-z0-9+/=]*)"', replay).group(1)))
    chunks.append(scene)
    chunks += [_b64(run) for run in re.findall(rb"[A-Za-z0-9+/]{16,}={0,2}", scene)]
    return b"\n".join(chunks)


def _b64(run: bytes) -> bytes:
    out = []
    for shift in range(4):  # a base64 run cut out of its context may start off its 4-character grid
        part = run[shift:]
        part = part[: len(part) - len(part) % 4]
        with contextlib.suppress(ValueError):
            out.append(base64.b64decode(part))
    return b"\n".join(out)


class CapturingWindow:
    """A meshcat window that keeps every message the scene sends (what a live viewer's browser gets)."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def send(self, command) -> None:
        import umsgpack

        self.sent.append(umsgpack.packb(command.lower()))


def sent_by_scene(robot, result, ghosts: bool) -> bytes:
    import meshcat

    from nsmc.viewer.scene import Scene, tracks_for

    window = CapturingWindow()
    runs = [("a", result), ("b", result)] if ghosts else [("a", result)]
    Scene(meshcat.Visualizer(window=window), tracks_for(runs, [robot] * len(runs))).build()
    data = b"\n".join(window.sent)
    return data + b"\n" + b"\n".join(_b64(run) for run in re.findall(rb"[A-Za-z0-9+/]{16,}={0,2}", data))


LEAK_KEYS = (
    "absolute",
    "dotdot",
    "file_uri",
    "file_uri_escaped",
    "package_escape",
    "symlink_file",
    "symlink_dir",
    "url",
    "dae_relative_image",
    "dae_absolute_image",
    "dae_uri_image",
    "dae_symlinked_image",
    "dae_1_5_ref",
    "dae_spaced_image",
    "obj_mtllib",
)


@pytest.mark.parametrize("key", LEAK_KEYS)
def test_check_refuses_a_mesh_that_reads_outside_the_robot(key, tmp_path):
    tree = secret_tree(tmp_path)
    urdf = robot_with_meshes(tree, {key: _leaks(tree)[key]})
    line = refused_without_writing(("check", urdf), tmp_path, str(urdf), f"link 'deco_{key}'")
    assert "outside the folders a URDF may read" in line or "is a URL" in line
    assert SECRET.decode() not in line


def test_check_lists_every_refused_mesh_one_per_line(tmp_path):
    tree = secret_tree(tmp_path)
    leaks = _leaks(tree)
    code, out, err = cli("check", robot_with_meshes(tree, leaks), cwd=tmp_path)
    assert code == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == len(leaks)  # nsmc check is a report: every problem, one per line
    assert [re.search(r"link 'deco_(\w+)'", line).group(1) for line in lines] == list(leaks)


def test_no_planted_secret_reaches_any_output(tmp_path):
    """Every leaking and every unreadable mesh in one robot: the run succeeds, warns once per
    mesh, and neither the results folder (replay.html decoded) nor the viewer's messages (single
    robot and ghosts) nor the meta.json route of ``nsmc view`` carries the secret."""
    from nsmc.results.result import Result
    from nsmc.robots.robot import load_robot
    from nsmc.viewer.scene import robot_of

    tree = secret_tree(tmp_path)
    meshes = {**_leaks(tree), **_unreadable(tree)}
    urdf = robot_with_meshes(tree, meshes)
    path = write(tmp_path, "leak.toml", experiment(str(urdf), extra='robot.ee_frame = "tool"'))
    code, out, err = cli("run", path, "--out", tmp_path / "out", "--no-plots", cwd=tmp_path)
    assert code == 0, err
    warned = [line for line in out.splitlines() if "viewer warning" in line]
    for key in meshes:
        assert sum(f"of link 'deco_{key}'" in line for line in warned) == 1, (key, warned)
    assert not any("deco_good" in line for line in warned)
    assert SECRET not in decoded_outputs(tmp_path / "out")

    robot = load_robot(urdf, ee_frame="tool")
    result = Result.load(tmp_path / "out" / "CT")
    for ghosts in (False, True):
        assert SECRET not in sent_by_scene(robot, result, ghosts)
    assert any(g.name.startswith("deco_good") for g in robot.visual_model.geometryObjects)  # the good mesh is drawn

    # A results folder whose meta.json points nsmc view at the hostile URDF: same rule.
    meta = json.loads((tmp_path / "out" / "CT" / "meta.json").read_text())
    meta["robot"]["urdf"] = str(urdf)
    (tmp_path / "out" / "CT" / "meta.json").write_text(json.dumps(meta))
    again = Result.load(tmp_path / "out" / "CT")
    assert SECRET not in sent_by_scene(robot_of(again), again, ghosts=False)


def test_a_urdf_saved_straight_into_home_reads_nothing_of_it(tmp_path, monkeypatch):
    """The URDF's own tree and its parent's do not count when they are the home folder (or /, or
    the temporary folder): ~/robot.urdf cannot name ~/.ssh/id_rsa."""
    home = tmp_path / "home"
    monkeypatch.setenv("HOME", str(home))
    write(home, ".ssh/id.stl", STL.replace(b"solid s", b"solid " + SECRET))
    urdf = write(home, "robot.urdf", PLANAR2.read_text().replace('<box size="0.5 0.05 0.05"/>', '<mesh filename=".ssh/id.stl"/>'))
    line = refused_without_writing(
        ("check", urdf), tmp_path, "link 'link1'", ".ssh/id.stl", "outside the folders a URDF may read"
    )
    assert SECRET.decode() not in line


def test_a_results_folder_with_an_unreadable_experiment_toml_still_loads(tmp_path):
    from nsmc.results.folder import load_results_folder

    saved_run(tmp_path / "compare" if (tmp_path / "compare").mkdir() is None else tmp_path)
    write(tmp_path / "compare", "experiment.toml", b"\xff\xfe not UTF-8 [[[")
    ((label, _),) = load_results_folder(tmp_path / "compare")
    assert label == "run"


def declared_package(tmp_path: Path) -> Path:
    """tmp/elsewhere, a folder to declare with --package-dir, holding mypkg/meshes/part.stl."""
    pkg = tmp_path / "elsewhere" / "mypkg" / "meshes"
    pkg.mkdir(parents=True)
    write(pkg, "part.stl", STL)
    return tmp_path / "elsewhere"


def test_meshes_beside_the_urdf_and_in_package_dirs_are_read(tmp_path):
    """The rule lets the usual layouts through: meshes/ beside urdf/, and a declared package dir."""
    from nsmc.robots.robot import load_robot

    tree = secret_tree(tmp_path)
    declared_package(tmp_path)
    urdf = robot_with_meshes(tree, {"pkg": "package://mypkg/meshes/part.stl"})
    code, out, err = cli("check", urdf, "--package-dir", tmp_path / "elsewhere", cwd=tmp_path)
    assert code == 0 and out.strip().endswith("ok"), err
    robot = load_robot(urdf, package_dirs=[tmp_path / "elsewhere"])
    assert robot.geometry_warnings == []
    names = [g.name for g in robot.visual_model.geometryObjects]
    assert any(n.startswith("deco_pkg") for n in names) and any(n.startswith("deco_good") for n in names)
    without = load_robot(urdf)  # not declared: a warning and simple geometry, not a refusal
    assert len(without.geometry_warnings) == 1 and "package://mypkg" in without.geometry_warnings[0]


def test_a_package_path_with_an_empty_name_stays_inside_the_package_dirs(tmp_path):
    """package:///a/b is read the way Pinocchio opens it, as package_dir/a/b (talos_full_v2 of
    example-robot-data writes its meshes so): a mesh there is found, and an absolute path
    behind the empty name never reaches the file it names."""
    from nsmc.robots.mesh_policy import check_mesh

    tree = secret_tree(tmp_path)
    declared_package(tmp_path)
    urdf = robot_with_meshes(tree, {"empty_name": "package:///mypkg/meshes/part.stl"})
    code, out, err = cli("check", urdf, "--package-dir", tmp_path / "elsewhere", cwd=tmp_path)
    assert code == 0 and out.strip().endswith("ok"), err
    found = check_mesh(f"package://{tree['stl']}", urdf, [tmp_path / "elsewhere"])
    assert found.path is None and "not found" in found.problem
    code, out, err = cli("check", robot_with_meshes(tree, {"abs": f"package://{tree['stl']}"}), cwd=tmp_path)
    assert SECRET.decode() not in out + err


# --- class 2: size limits, before anything large is built -------------------------------------------
def long_chain(n: int) -> str:
    parts = ['<robot name="long"><link name="l0"/>']
    for i in range(1, n + 1):
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/><origin xyz="0 0 0.05"/>'
            f'<axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>'
            f'<link name="l{i}"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>'
            "</inertial></link>"
        )
    return "".join(parts) + "</robot>"


def test_a_1000_link_urdf_is_refused_before_pinocchio_in_its_own_process(tmp_path):
    """The 340 KB file that drove the process to 22 GB: refused, the child's peak memory small."""
    path = write(tmp_path, "chain1000.urdf", long_chain(1000))
    probe = (
        "import re, sys\nfrom nsmc.cli import main\ncode = main(sys.argv[1:])\n"  # VmHWM: ru_maxrss would keep pytest's from before exec
        "hwm = re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1)\n"
        "print('peak_kb', hwm, file=sys.stderr)\nsys.exit(code)\n"
    )
    proc = subprocess.run([sys.executable, "-c", probe, "check", str(path)], capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("nsmc: error: ") and "1001 links, over the limit of 256 bodies" in lines[0]
    peak_mb = int(lines[-1].split()[1]) / 1024
    assert peak_mb < 300, f"peak {peak_mb:.0f} MB"


def test_a_200_link_urdf_is_still_checked_and_loaded(tmp_path):
    from nsmc.robots.robot import load_robot

    path = write(tmp_path, "chain200.urdf", long_chain(200))
    assert load_robot(path).n == 200


def test_body_limit_is_settable_on_the_command_line_and_in_robot(tmp_path):
    write(tmp_path, "chain8.urdf", long_chain(8))
    refused_without_writing(("check", "chain8.urdf", "--max-bodies", "5"), tmp_path, "9 links, over the limit of 5 bodies")
    assert cli("check", "chain8.urdf", "--max-bodies", "9", cwd=tmp_path)[0] == 0
    path = write(tmp_path, "few.toml", experiment(extra="robot.max_bodies = 3"))
    refused_without_writing(("run", path, "--out", "out"), tmp_path, "few.toml: [robot]", "over the limit of 3 bodies")
    path = write(tmp_path, "ok.toml", experiment())
    refused_without_writing(("run", path, "--out", "out", "--max-bodies", "4"), tmp_path, "over the limit of 4 bodies")


def test_the_urdf_checks_make_a_bounded_number_of_passes(tmp_path):
    """A per-joint subtree walk made 10,000 links cost 281 s; the two-pass checks are linear,
    so 4,000 links (the limit raised) take about as long per link as 400 do."""
    from nsmc.robots.validate import check_urdf

    costs = []
    for n in (400, 4000):
        path = write(tmp_path, f"c{n}.urdf", long_chain(n))
        start = time.process_time()
        check_urdf(path, max_bodies=n + 1)
        costs.append((time.process_time() - start) / n)
    assert costs[1] < 4 * costs[0], costs  # quadratic checks would make it about 10 times


@pytest.mark.parametrize(
    ("edit", "fragments"),
    [
        ("duration = 0.3", ("duration = 1e9", "[simulation]", "GiB", "over the 4 GiB limit")),
        ("dt = 0.001", ("dt = 1e-9", "[simulation]", "over the 4 GiB limit")),
        ("dt = 0.001", ("dt = 0.001\nsubsteps = 100000000", "[simulation]", "substeps must be an integer from 0")),
        ("dt = 0.001", ("dt = 0.001\nsubsteps = 10001", "[simulation]", "substeps must be an integer from 0")),
        ("duration = 0.3", ("duration = inf", "[simulation]", "must be finite")),
    ],
    ids=["duration_1e9", "dt_1e-9", "substeps_1e8", "substeps_10001", "duration_inf"],
)
def test_run_sizes_are_refused_before_anything_is_allocated(edit, fragments, tmp_path):
    new, *expected = fragments
    path = write(tmp_path, "big.toml", experiment().replace(edit, new, 1))
    refused_without_writing(("run", path, "--out", "out"), tmp_path, "big.toml", *expected)


MULTISINE = '[reference]\nkind = "multisine"\nfrequencies = {}\n'
CIRCLE = '[reference]\nkind = "circle"\npreset = "paper"\nposture = [-0.5, 1.5]\n'


@pytest.mark.parametrize(
    ("edit", "fragments"),
    [
        ((CIRCLE, MULTISINE.format([0.5] * 101)), ("multisine frequencies: at most 100, got 101",)),
        ((CIRCLE, MULTISINE.format([0.5] * 100)), ("multisine of 100 frequencies", "over the 4 GiB limit")),
        (("[metrics]", "[[scenario.disturbances]]\nmagnitude = 1.0\n" * 101 + "[metrics]"), ("lists 101 entries",)),
    ],
    ids=["multisine_101", "multisine_memory", "disturbances_101"],
)
def test_reference_and_scenario_sizes_are_refused(edit, fragments, tmp_path):
    text = experiment(duration=600.0).replace(*edit, 1)
    path = write(
        tmp_path, "big.toml", text.replace("duration = 600.0", "duration = 600.0\ndt = 0.0005").replace("dt = 0.001\n", "")
    )
    refused_without_writing(("run", path, "--out", "out"), tmp_path, "big.toml", *fragments)


def npz_member(name: str, shape: tuple, descr: str = "<f8", extra: bytes = b"") -> bytes:
    """An .npy member with a header declaring ``shape`` and (almost) no data."""
    header = repr({"descr": descr, "fortran_order": False, "shape": shape}).encode()
    header += b" " * (63 - (len(header) + 10) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + extra


_SAVED: dict[str, Path] = {}


def saved_run(tmp: Path) -> Path:
    """A copy of a real results folder of one short run (51 samples; simulated once per session)."""
    import shutil
    import tempfile

    import nsmc

    if "run" not in _SAVED:
        robot = nsmc.load_robot("planar2")
        ref = nsmc.quintic(robot, [0.0, 0.0], [0.2, 0.1], 0.1, duration=0.05, dt=1e-3)
        result = nsmc.simulate(robot, nsmc.make_controller("computed_torque", kp=100.0, kv=20.0), ref, ref.q[0])
        result.meta["label"] = "run"
        _SAVED["run"] = Path(tempfile.mkdtemp(prefix="nsmc-hostile-")) / "run"
        result.save(_SAVED["run"])
    shutil.copytree(_SAVED["run"], tmp / "run")
    return tmp / "run"


def replace_arrays(folder: Path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(folder / "arrays.npz") as old:
        kept = {name: old.read(name) for name in old.namelist() if name[:-4] not in members}
    with zipfile.ZipFile(folder / "arrays.npz", "w") as new:
        for name, data in kept.items():
            new.writestr(name, data)
        for name, data in members.items():
            if data is not None:
                new.writestr(f"{name}.npy", data)


@pytest.mark.parametrize(
    ("members", "fragment"),
    [
        ({"t": npz_member("t", (100_000_000, 2))}, "array 't' has shape (100000000, 2)"),
        ({"q": npz_member("q", (3_000_000_000, 2))}, "GiB, over the 4 GiB limit"),
        ({"q": npz_member("q", (51, 2, 2))}, "array 'q' has shape (51, 2, 2)"),
        ({"tau": npz_member("tau", (50, 2))}, "array 'tau' has shape (50, 2), expected (51, 2)"),
        ({"p": npz_member("p", (51, 2))}, "array 'p' has shape (51, 2), expected (51, 3)"),
        ({"t": npz_member("t", (0,)), "q": npz_member("q", (0, 2))}, "array 't' has shape (0,)"),
        ({"v": npz_member("v", (51, 2), "|O")}, "array 'v' has dtype object"),
        ({"e_q": npz_member("e_q", (51, 2), "<U8")}, "array 'e_q' has dtype <U8, not numbers"),
        ({"ctrl_time": None}, "array 'ctrl_time' is missing"),
        ({"a_d": b"\x93NUMPY\x01\x00\xff\xffgarbage"}, "array 'a_d' has a corrupted header"),
    ],
    ids=["t_1e8x2", "q_48GB", "q_3d", "tau_short", "p_2_columns", "zero_rows", "object", "strings", "missing", "bad_header"],
)
def test_view_refuses_a_broken_results_file_from_its_header(members, fragment, tmp_path):
    import tracemalloc

    folder = saved_run(tmp_path)
    replace_arrays(folder, members)
    tracemalloc.start()
    try:
        refused(cli("view", folder, "--loops", "1", cwd=tmp_path), str(folder / "arrays.npz"), fragment)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2**20, f"{peak / 2**20:.0f} MB allocated before the refusal"


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (bytes(range(256)), "meta.json: corrupted"),
        (b"[" * 100_000 + b"]" * 100_000, "meta.json: corrupted"),
        (b'{"format_version": 1, "robot": "planar2"}', "no robot description"),
        (b'{"format_version": 1, "robot": {"name": "planar2", "locked": {"joint1": "x"}}}', "robot.locked must map"),
        (b'{"format_version": 1, "robot": {"name": "planar2", "ee_frame": 7}}', "robot.ee_frame must be text"),
        (b'{"format_version": 1, "robot": {"name": "ur5"}}', "its robot ur5 has nq = 6"),
    ],
    ids=["binary", "deep", "robot_text", "locked_text", "ee_frame_number", "wrong_robot"],
)
def test_view_refuses_a_broken_meta_json(content, fragment, tmp_path):
    folder = saved_run(tmp_path)
    (folder / "meta.json").write_bytes(content)
    refused(cli("view", folder, "--loops", "1", cwd=tmp_path), fragment)


# --- class 3: nothing simulated is lost --------------------------------------------------------------
@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        ("offset = 0.1", ("q = [nan, 0.0]", "key 'q' in [initial] is NaN")),
        ("offset = 0.1", ("offset = 0.1\nv = [inf, 0.0]", "key 'v' in [initial] must be finite, got inf")),
        ("offset = 0.1", ("offset = nan", "key 'offset' in [initial] is NaN")),
        ("offset = 0.1", ('q = ["a", 0.0]', "[initial] q must be a number or a list of 2 numbers")),
        ("offset = 0.1", ("offset = [[0.1], [0.2]]", "[initial] offset needs 1 or 2 values")),
    ],
    ids=["q_nan", "v_inf", "offset_nan", "q_text", "offset_nested"],
)
def test_initial_state_must_be_finite_numbers(edit, fragment, tmp_path):
    new, *expected = fragment
    path = write(tmp_path, "init.toml", experiment().replace(edit, new, 1))
    refused_without_writing(("run", path, "--out", "out"), tmp_path, "init.toml", *expected)


@pytest.mark.parametrize(
    ("edit", "appended"),
    [
        (("kp = 400.0", "kp = 1e300"), "SATURATE_OFF"),
    ],
    ids=["kp_1e300"],
)
def test_a_run_that_diverges_on_its_first_step_is_a_diverged_row(edit, appended, tmp_path):
    """A sibling of the hypothesis find of the suite (kp = 1 with a subnormal resolution, now
    refused as no encoder): one sample, a 'diverged' row, the folder written, exit 0."""
    text = experiment().replace(*edit, 1)
    if appended == "SATURATE_OFF":  # the effort limits would tame kp = 1e300
        text, appended = text.replace("dt = 0.001", "dt = 0.001\nsaturate = false"), ""
    path = write(tmp_path, "first.toml", text + appended)
    code, out, err = cli("run", path, "--out", "out", "--no-plots", "--no-html", cwd=tmp_path)
    assert code == 0 and "Traceback" not in err, err
    assert re.search(r"status\s+diverged", out), out
    rows = (tmp_path / "out" / "metrics.csv").read_text().splitlines()
    assert len(rows) == 2 and ",diverged," in rows[1]
    from nsmc.results.folder import load_results_folder

    ((label, result),) = load_results_folder(tmp_path / "out")  # nsmc view can read it back
    assert label == "CT" and result.partial and result.t.shape[0] >= 1


PAPER_CIRCLE_TABLE = '[reference]\nkind = "circle"\npreset = "paper"\nposture = [-0.5, 1.5]'


@pytest.mark.parametrize(
    ("edit", "fragments"),
    [
        (("offset = 0.1", "offset = 0.1\nv = [1e200, 0.0]"), ("[initial] v: 1e+200 on joint joint1", "above its velocity limit")),
        (("offset = 0.1", "offset = 0.1\nv = [0.0, 101.0]"), ("[initial] v: 101 on joint joint2", "no declared limit, 100")),
        (
            (PAPER_CIRCLE_TABLE, '[reference]\nkind = "multisine"\nfrequencies = [0.2, 1e300]'),
            ("[reference] frequencies: 1e+300 Hz is above the Nyquist frequency 500 Hz", "dt = 0.001 s"),
        ),
        (
            (PAPER_CIRCLE_TABLE, '[reference]\nkind = "multisine"\nfrequencies = [501.0]'),
            ("[reference] frequencies: 501 Hz is above the Nyquist frequency 500 Hz",),
        ),
        (
            (PAPER_CIRCLE_TABLE, '[reference]\nkind = "circle"\ncentre = [1.0, 0.5]\nradius = 0.1\nperiod = 0.0015'),
            ("[reference] period = 0.0015 s: 666.667 Hz is above the Nyquist frequency 500 Hz",),
        ),
        (
            ("[metrics]", '[[scenario.disturbances]]\nkind = "sine"\nmagnitude = 1.0\nfrequency = 600.0\n[metrics]'),
            ("[[scenario.disturbances]] entry 1 frequency: 600 Hz is above the Nyquist frequency 500 Hz",),
        ),
        (
            ("[metrics]", "[scenario.sensing]\nresolution = 2.2e-313\n[metrics]"),
            ("resolution = 2.2e-313 is finer than any encoder",),
        ),
    ],
    ids=[
        "v_1e200",
        "v_undeclared_101",
        "multisine_1e300",
        "multisine_501",
        "circle_period",
        "sine_disturbance",
        "resolution_subnormal",
    ],
)
def test_a_value_that_makes_the_run_meaningless_is_refused(edit, fragments, tmp_path):
    """A start faster than the joint may move, or a signal above the loop's Nyquist frequency."""
    text = experiment().replace(*edit, 1)
    if "101.0" in edit[1]:  # the paper's arm with joint2's velocity limit left out (velocity = 0: none)
        urdf = PLANAR2.read_text().replace('effort="100" velocity="10"', 'effort="100" velocity="0"')
        write(tmp_path, "arm.urdf", urdf)
        text = text.replace('name = "planar2"', 'name = "arm.urdf"')
    path = write(tmp_path, "meaningless.toml", text)
    refused_without_writing(("run", path, "--out", "out"), tmp_path, "meaningless.toml", *fragments)


def test_an_unwritable_output_is_refused_before_the_simulation(tmp_path):
    write(tmp_path, "blocker", "a file where a folder would go\n")
    path = write(tmp_path, "ok.toml", experiment(duration=2.0))
    start = time.perf_counter()
    refused_without_writing(("run", path, "--out", "blocker/out"), tmp_path, "blocker/out", "is not a folder")
    assert time.perf_counter() - start < 30  # found at once, not after the runs


def test_a_file_size_limit_hit_while_writing_is_one_error_and_leaves_no_partial_folder(tmp_path):
    """The disk cannot take the folder (here RLIMIT_FSIZE: replay.html is over 1 MB): one error
    naming the folder, no traceback, no .partial left behind."""
    import resource

    path = write(tmp_path, "ok.toml", experiment(duration=0.05))

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (256 * 1024, 256 * 1024))

    proc = nsmc_process("run", path, "--out", "out", "--no-plots", "--quiet", cwd=tmp_path, preexec_fn=limit)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "out: cannot write the results folder (File too large)" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.toml"]


def sigint_after(proc: subprocess.Popen, seconds: float) -> tuple[int, str, str]:
    time.sleep(seconds)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, out, err


#: nsmc's command with its modules imported, announcing "ready" just before main() starts: a
#: Ctrl-C sent after that lands in the command itself (the URDF check, yourdfpy's import of
#: trimesh, the reference), at a known offset.
READY = "import sys\nimport nsmc.cli\nprint('ready', file=sys.stderr, flush=True)\nsys.exit(nsmc.cli.main(sys.argv[1:]))\n"


def started(*argv, cwd: Path) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-c", READY, *map(str, argv)], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stderr.readline().strip() == "ready"
    return proc


@pytest.mark.parametrize("delay", [0.05, 0.25, 0.45])  # planar2's check takes about 0.65 s here
def test_ctrl_c_is_honoured_in_the_first_second_of_check(delay, tmp_path):
    """The URDF check imported yourdfpy, whose trimesh swallows a KeyboardInterrupt raised in
    its imports: the command ran on and exited 0."""
    code, out, err = sigint_after(started("check", PLANAR2, cwd=tmp_path), delay)
    assert code == 130 and "Traceback" not in err, (code, out, err)


@pytest.mark.parametrize("delay", [0.1, 0.6])
def test_ctrl_c_in_the_first_second_of_run_exits_130_and_writes_nothing(delay, tmp_path):
    # the Python loop over 120 s: seconds of simulation, so that on a quiet machine too the
    # Ctrl-C lands before the run is done (a compiled 30 s run was writing its folder by 0.6 s)
    text = experiment(duration=120.0).replace("[simulation]\n", '[simulation]\nengine = "python"\n', 1)
    assert 'engine = "python"' in text
    path = write(tmp_path, "long.toml", text)
    code, out, err = sigint_after(started("run", path, "--out", "out", cwd=tmp_path), delay)
    assert code == 130 and "Traceback" not in err, (code, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.toml"]


#: nsmc run with a parse_experiment that catches everything around its own first steps, as some
#: libraries do around their imports (importlib's module-lock callback swallows a Ctrl-C too,
#: printing "Exception ignored": found under load, 2 runs in 150)
SWALLOWING = """
import os, signal, sys
import nsmc.cli
import nsmc.experiment.experiment as ex
parse = ex.parse_experiment
def swallowing(*args, **kwargs):
    try:
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(100000):
            pass
    except BaseException:
        print("swallowed", file=sys.stderr, flush=True)
    return parse(*args, **kwargs)
ex.parse_experiment = swallowing
sys.exit(nsmc.cli.main(sys.argv[1:]))
"""


def test_a_ctrl_c_a_library_swallows_still_stops_the_run_before_it_simulates(tmp_path):
    path = write(tmp_path, "long.toml", experiment(duration=30.0))
    proc = subprocess.run(
        [sys.executable, "-c", SWALLOWING, "run", str(path), "--out", "out"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "swallowed" in proc.stderr and proc.returncode == 130 and "Traceback" not in proc.stderr, (
        proc.returncode,
        proc.stderr,
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.toml"]


def test_sticky_interrupts_remember_a_swallowed_ctrl_c_and_forget_it_after():
    before = signal.getsignal(signal.SIGINT)
    with sticky_interrupts():
        raise_if_interrupted()  # nothing came yet
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            pass  # swallowed
        assert interrupt_requested()
        with pytest.raises(KeyboardInterrupt):
            raise_if_interrupted()
    assert not interrupt_requested() and signal.getsignal(signal.SIGINT) is before
    raise_if_interrupted()  # outside the block: forgotten


def test_an_ignored_ctrl_c_stays_ignored():
    """A job started in the background (`nsmc sweep ... &` from a script) inherits SIGINT ignored."""
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with sticky_interrupts():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)


class Dropped:
    """An object whose finaliser runs in a weakref callback, where exceptions are 'ignored'."""


def test_a_ctrl_c_ignored_in_a_callback_prints_no_traceback_and_other_ignored_errors_still_do():
    ignored: list = []
    hook, sys.unraisablehook = sys.unraisablehook, ignored.append  # what the block's hook hands on
    try:
        with sticky_interrupts():
            weakref.finalize(Dropped(), signal.raise_signal, signal.SIGINT)  # importlib's module lock, in small
            gc.collect()
            assert interrupt_requested()
            weakref.finalize(Dropped(), operator.truediv, 1, 0)
            gc.collect()
        assert sys.unraisablehook == ignored.append  # the block's own hook is gone
    finally:
        sys.unraisablehook = hook
    assert [type(i.exc_value) for i in ignored] == [ZeroDivisionError]


#: what the ``nsmc`` console script does, announcing "ready" once its entry point is imported
#: and before the command line is: a Ctrl-C sent on "ready" lands in the import of nsmc's
#: modules or in the command's first steps
BEFORE_IMPORT = "import sys\nfrom nsmc.command import run\nprint('ready', file=sys.stderr, flush=True)\nsys.exit(run())\n"


def test_ctrl_c_while_the_package_is_imported_exits_130(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-c", BEFORE_IMPORT, "check", str(PLANAR2)],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr.readline().strip() == "ready"  # not before: Python's own start-up cannot be interrupted cleanly
    code, out, err = sigint_after(proc, 0.0)
    assert code == 130 and "Traceback" not in err, (code, err)


TWO_CONTROLLERS = (
    '[[controllers]]\nname = "computed_torque"\nlabel = "fast"\nkp = 400.0\nkv = 40.0\n'
    '[[controllers]]\nname = "computed_torque"\nlabel = "slow"\nkp = 400.0\nkv = 40.0\n'
)


def test_ctrl_c_mid_study_keeps_the_finished_run(tmp_path):
    quintic = '[reference]\nkind = "quintic"\ngoal = [0.3, 0.2]\nmove_time = 1.0\n'
    circle = '[reference]\nkind = "circle"\npreset = "paper"\nposture = [-0.5, 1.5]\n'
    text = experiment(duration=120.0, controllers=TWO_CONTROLLERS).replace(circle, quintic)
    # the Python loop: a compiled 120 s run ends within the half second below, before the signal
    text = text.replace("[simulation]\n", '[simulation]\nengine = "python"\n', 1)
    path = write(tmp_path, "two.toml", text)  # no IK: the runs themselves take the time
    proc = nsmc_process("run", path, "--out", "out", "--no-plots", "--no-html", cwd=tmp_path)
    seen = proc.stderr.readline()
    while "fast: simulated" not in seen:
        assert seen, "the run ended before the first run finished"
        seen = proc.stderr.readline()
    time.sleep(0.5)  # past the first run's metrics, inside the second run
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    kept = tmp_path / "out.interrupted"
    assert (kept / "fast" / "arrays.npz").is_file() and not (kept / "slow").exists()


def test_ctrl_c_while_the_folder_is_written_keeps_every_run(tmp_path):
    """A Ctrl-C once every run is simulated (figures and replay.html still to write): the
    runs are saved, the rest skipped, exit 130."""
    path = write(tmp_path, "two.toml", experiment(duration=1.0, controllers=TWO_CONTROLLERS))
    proc = nsmc_process("run", path, "--out", "out", cwd=tmp_path)
    seen = proc.stderr.readline()
    while "slow: simulated" not in seen:
        assert seen, "the run ended before the last run finished"
        seen = proc.stderr.readline()
    time.sleep(0.3)  # past the last run's metrics, in the figures (which take seconds)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    for label in ("fast", "slow"):
        assert (tmp_path / "out" / label / "arrays.npz").is_file()
    assert (tmp_path / "out" / "metrics.csv").is_file()


# --- class 4: writes only where they belong -------------------------------------------------------
def labelled(*labels: str) -> str:
    return "".join(
        f'[[controllers]]\nname = "computed_torque"\nlabel = {json.dumps(label)}\nkp = 400.0\nkv = 40.0\n' for label in labels
    )


@pytest.mark.parametrize(
    ("labels", "folders"),
    [
        ((".."), ["__"]),
        (("."), ["_"]),
        ((""), ["_"]),
        (("../../escape"), ["___.._escape"]),
        ((".hidden"), ["_hidden"]),
        (("x" * 300), ["x" * 60]),
    ],
    ids=["dotdot", "dot", "empty", "traversal", "hidden", "long"],
)
def test_labels_become_safe_folder_names(labels, folders, tmp_path):
    path = write(tmp_path, "labels.toml", experiment(duration=0.05, controllers=labelled(labels)))
    (tmp_path / "work").mkdir()
    code, out, err = cli("run", path, "--out", "work/out", "--no-plots", "--no-html", cwd=tmp_path)
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == ["out"]  # nothing beside the folder
    subfolders = sorted(p.name for p in (tmp_path / "work" / "out").iterdir() if p.is_dir())
    assert subfolders == folders


@pytest.mark.parametrize(
    ("labels", "fragment"),
    [
        (("NSMC a", "NSMC_a"), "labels 'NSMC a' and 'NSMC_a' would share the folder 'NSMC_a'"),
        (("Fast", "fast"), "labels 'Fast' and 'fast' would share the folder 'fast'"),
        (("a/b", "a?b"), "would share the folder 'a_b'"),
        (("metrics.csv",), "a name the results folder uses"),
        (("replay.html",), "a name the results folder uses"),
    ],
    ids=["space_underscore", "case", "punctuation", "metrics_csv", "replay_html"],
)
def test_labels_that_collide_as_folders_are_refused(labels, fragment, tmp_path):
    path = write(tmp_path, "labels.toml", experiment(controllers=labelled(*labels)))
    refused_without_writing(("run", path, "--out", "out"), tmp_path, "labels.toml", fragment)


def test_overwrite_replaces_only_results_folders(tmp_path):
    path = write(tmp_path, "ok.toml", experiment(duration=0.05))
    precious = write(tmp_path, "src/code.py", "print('keep me')\n").parent
    refused_without_writing(("run", path, "--out", "src", "--overwrite"), tmp_path, "src", "not a results folder")
    assert (precious / "code.py").read_text() == "print('keep me')\n"
    write(tmp_path, "afile", "x")
    refused_without_writing(("run", path, "--out", "afile", "--overwrite"), tmp_path, "afile", "is not a folder")
    os.symlink(precious, tmp_path / "link")
    refused_without_writing(("run", path, "--out", "link", "--overwrite"), tmp_path, "link", "is not a folder")
    # a folder written before the marker (meta.json) may be replaced; one with the marker too
    write(tmp_path, "old/meta.json", "{}")
    assert cli("run", path, "--out", "old", "--overwrite", "--no-plots", "--no-html", cwd=tmp_path)[0] == 0
    assert (tmp_path / "old" / ".nsmc-results").is_file() and not (tmp_path / "old" / "meta.json").exists()
    assert cli("run", path, "--out", "old", "--overwrite", "--no-plots", "--no-html", cwd=tmp_path)[0] == 0


def test_out_dot_overwrite_is_refused_without_a_partial_folder(tmp_path):
    path = write(tmp_path, "ok.toml", experiment(duration=0.05))
    write(tmp_path, "metrics.csv", "a results folder by the old rule\n")  # even so: it is the working directory
    line = refused_without_writing(("run", path, "--out", ".", "--overwrite"), tmp_path, "is the working directory")
    assert "--out a sub-folder" in line
    assert not list(tmp_path.parent.glob("*.partial"))


def test_two_runs_into_one_folder_cannot_both_succeed(tmp_path):
    path = write(tmp_path, "ok.toml", experiment(duration=8.0))
    first = nsmc_process("run", path, "--out", "same", "--no-plots", "--no-html", cwd=tmp_path)
    time.sleep(0.1)
    second = nsmc_process("run", path, "--out", "same", "--no-plots", "--no-html", cwd=tmp_path)
    results = [(p.wait(timeout=180), p.stderr.read()) for p in (first, second)]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    loser = next(err for code, err in results if code == 2)
    assert "Traceback" not in loser and ("another nsmc is writing" in loser or "results folder exists" in loser)


@pytest.mark.parametrize("folder", ["../outside", "/tmp/nsmc-hostile-absolute"], ids=["parent", "absolute"])
def test_an_output_folder_outside_the_working_directory_needs_a_flag(folder, tmp_path):
    (tmp_path / "work").mkdir()
    path = write(tmp_path / "work", "away.toml", experiment(duration=0.05, extra=f'[output]\nfolder = "{folder}"'))
    refused_without_writing(("run", path), tmp_path / "work", "away.toml", "is outside the working directory", "--allow-outside")
    assert not Path(folder).exists() and not (tmp_path / "outside").exists()


def test_an_output_folder_outside_with_the_flag_is_written(tmp_path):
    (tmp_path / "work").mkdir()
    path = write(tmp_path / "work", "away.toml", experiment(duration=0.05, extra='[output]\nfolder = "../outside"'))
    assert cli("run", path, "--allow-outside", "--no-plots", "--no-html", cwd=tmp_path / "work")[0] == 0
    assert (tmp_path / "outside" / "CT" / "arrays.npz").is_file()


def test_a_sweep_name_cannot_place_its_figures_outside_its_folder(tmp_path):
    (tmp_path / "work").mkdir()
    write(tmp_path / "work", "base.toml", experiment(duration=0.05))
    sweep = write(tmp_path / "work", "sweep.toml", SWEEP.replace('name = "hostile_sweep"', 'name = "../../escape"'))
    code, out, err = cli("sweep", sweep, "--out", "out", "--workers", "1", "--dashboard", "none", cwd=tmp_path / "work")
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == ["base.toml", "out", "sweep.toml"]
    assert (tmp_path / "work" / "out" / "___.._escape_vs_kp.png").is_file()


def test_results_folders_follow_the_umask(tmp_path):
    path = write(tmp_path, "ok.toml", experiment(duration=0.05))
    old = os.umask(0o027)
    try:
        assert cli("run", path, "--out", "out", "--no-plots", "--no-html", cwd=tmp_path)[0] == 0
    finally:
        os.umask(old)
    modes = {p.name: p.stat().st_mode & 0o777 for p in [tmp_path / "out", tmp_path / "out" / "CT"]}
    assert modes == {"out": 0o750, "CT": 0o750}


# --- class 5: one clear error, never a traceback ----------------------------------------------------
@pytest.mark.parametrize(
    ("content", "fragments"),
    [
        (b"name = 'x'\n" + b"\xff\xfe\x00bad", ("not UTF-8 text", "line 2")),
        (b"a = " + b"[" * 5000 + b"]" * 5000, ("nested too deeply",)),
        (b"a = " + b"[" * 40 + b"1" + b"]" * 40, ("key 'a' is nested more than 32 levels deep",)),
        (b"a = " + b"{b = " * 40 + b"1" + b"}" * 40, ("is nested more than 32 levels deep",)),
        ("\ufeffname = 'bom'\n".encode("utf-16"), ("not UTF-8 text",)),
        (b"\x00\x00\x00", ("not valid TOML",)),
    ],
    ids=["latin1", "deep_arrays", "deep_41_arrays", "deep_tables", "utf16", "nul_bytes"],
)
def test_unreadable_experiment_files_are_one_error(content, fragments, tmp_path):
    path = write(tmp_path, "bad.toml", content)
    refused_without_writing(("run", path, "--out", "out"), tmp_path, "bad.toml", *fragments)


def test_an_experiment_file_that_is_a_folder_is_one_error(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    refused_without_writing(("run", "dir.toml"), tmp_path, "dir.toml", "cannot read")


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (("--port", "99999"), "--port must be from 1 to 65535, got 99999"),
        (("--port", "0"), "--port must be from 1 to 65535"),
        (("--loops", "-1"), "--loops must be 0"),
        (("--rate", "nan"), "--rate must be positive"),
        (("--rate", "inf"), "--rate must be positive"),
    ],
    ids=["port_99999", "port_0", "loops_negative", "rate_nan", "rate_inf"],
)
def test_view_options_are_checked(argv, fragment, tmp_path):
    folder = saved_run(tmp_path)
    refused(cli("view", folder, *argv, cwd=tmp_path), fragment)


def test_view_of_a_folder_without_runs_is_one_error(tmp_path):
    (tmp_path / "empty").mkdir()
    refused(cli("view", "empty", cwd=tmp_path), "not a results folder")


SWEEP = """name = "hostile_sweep"
base = "base.toml"
[grid]
"controllers.CT.kp" = [300.0, 400.0]
"""


def sweep_files(tmp: Path) -> Path:
    write(tmp, "base.toml", experiment(duration=0.05))
    return write(tmp, "sweep.toml", SWEEP)


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (("--scheduler", "tcp://nowhere"), "--scheduler 'tcp://nowhere': expected HOST:PORT"),
        (("--scheduler", "tcp://127.0.0.1:99999"), "expected HOST:PORT with a port from 0 to 65535"),
        (("--scheduler", "udp://127.0.0.1:8786"), "only tcp://HOST:PORT"),
        (("--dashboard", "0.0.0.0:8787"), "0.0.0.0 is not a loopback address"),
        (("--dashboard", "localhost"), "--dashboard 'localhost': expected HOST:PORT"),
        (("--dashboard", "127.0.0.1:port"), "expected HOST:PORT"),
    ],
    ids=[
        "scheduler_no_port",
        "scheduler_port_range",
        "scheduler_udp",
        "dashboard_any",
        "dashboard_no_port",
        "dashboard_bad_port",
    ],
)
def test_sweep_addresses_are_checked_before_dask(argv, fragment, tmp_path):
    sweep = sweep_files(tmp_path)
    refused_without_writing(("sweep", sweep, "--out", "out", *argv), tmp_path, fragment)


def test_the_printed_dashboard_link_names_the_host_it_binds():
    """Dask's link says 127.0.0.1 even for a dashboard bound to 0.0.0.0 (--dashboard-public)."""
    from nsmc.studies.sweep.addresses import bound_link, check_dashboard

    assert check_dashboard("0.0.0.0:8787", public=True) == "0.0.0.0:8787"
    assert bound_link("http://127.0.0.1:8790/status", "0.0.0.0:8787") == "http://0.0.0.0:8790/status"
    assert bound_link("http://127.0.0.1:8787/status", "::1:8787") == "http://[::1]:8787/status"


def test_a_scheduler_port_where_something_else_listens_is_one_error(tmp_path, monkeypatch):
    """A listener that accepts and says nothing (Dask used to wait on it for ever)."""
    from nsmc.studies.sweep import addresses

    monkeypatch.setattr(addresses, "HANDSHAKE_SECONDS", 0.5)
    sweep = sweep_files(tmp_path)
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        accepted = []
        thread = threading.Thread(target=lambda: accepted.append(server.accept()), daemon=True)
        thread.start()
        line = refused_without_writing(("sweep", sweep, "--out", "out", "--scheduler", f"tcp://127.0.0.1:{port}"), tmp_path)
        assert "says nothing" in line and "not a Dask scheduler" in line
        for conn, _ in accepted:
            conn.close()
    with socket.socket() as closed:
        closed.bind(("127.0.0.1", 0))
        port = closed.getsockname()[1]  # bound, not listening: connection refused
    line = refused_without_writing(("sweep", sweep, "--out", "out", "--scheduler", f"127.0.0.1:{port}"), tmp_path)
    assert f"cannot reach the Dask scheduler at 127.0.0.1:{port}" in line


@pytest.mark.parametrize(
    ("axes", "fragment"),
    [
        ('[random]\ndraws = 1000000000000\n"initial.offset" = { uniform = [0.0, 0.1] }\n', "draws = N (1 <= N <= 100000)"),
        ('[grid]\n"initial.offset" = { start = 0.0, stop = 1.0, num = 1000000000000 }\n', "num must be from 1 to 100000"),
        ('[grid]\n"initial.offset" = { start = 0.0, stop = 1.0, step = 1e-12 }\n', "over the limit of 100000"),
        (
            '[grid]\n"initial.offset" = { start = 0.0, stop = 1.0, num = 1000 }\n'
            '"controllers.CT.kp" = { start = 100.0, stop = 400.0, num = 1000 }\n',
            "the sweep makes up to 1e+06 points, over the limit of 100000",
        ),
    ],
    ids=["draws_1e12", "num_1e12", "step_1e-12", "product_1e6"],
)
def test_sweep_sizes_are_refused_before_the_points_are_made(axes, fragment, tmp_path):
    write(tmp_path, "base.toml", experiment(duration=0.05))
    sweep = write(tmp_path, "big.toml", 'name = "big"\nbase = "base.toml"\n' + axes)
    refused_without_writing(("sweep", sweep, "--out", "out"), tmp_path, "big.toml", fragment)


@pytest.mark.parametrize(
    "content",
    ["[1, 2, 3]", '"text"', '{"status": "ok"}', '{"hash": "other", "status": "ok"}', '{"hash": "HASH", "status": 3}'],
    ids=["list", "string", "no_hash", "wrong_hash", "status_number"],
)
def test_sweep_point_files_that_are_not_rows_are_one_error(content, tmp_path):
    from nsmc.studies.sweep.store import PointStore

    store = PointStore(tmp_path / "sweep")
    write(store.points, "HASH.json", content)
    with pytest.raises(BadResults, match=r"HASH\.json: not a sweep point"):
        store.done()


def test_t_start_past_the_run_warns_and_a_negative_one_is_refused(tmp_path):
    path = write(tmp_path, "late.toml", experiment(duration=0.05).replace("t_start = 0.1", "t_start = 5.0"))
    code, out, err = cli("run", path, "--out", "out", "--no-plots", "--no-html", cwd=tmp_path)
    assert code == 0 and "t_start = 5 s leaves no window in a 0.05 s run" in out
    path = write(tmp_path, "early.toml", experiment().replace("t_start = 0.1", "t_start = -1.0"))
    refused_without_writing(("run", path, "--out", "out2"), tmp_path, "early.toml", "'t_start' in [metrics]")


# --- class 6: property tests --------------------------------------------------------------------------
PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@PROPERTY
@given(st.binary(max_size=400))
def test_random_bytes_are_an_experiment_or_one_nsmc_error(tmp_path_factory, data):
    from nsmc.experiment.experiment import load_experiment

    path = tmp_path_factory.mktemp("bytes") / "random.toml"
    path.write_bytes(data)
    with contextlib.suppress(NsmcError):
        load_experiment(path)


TOML_KEYS = ("name", "robot", "reference", "simulation", "initial", "controllers", "metrics", "output", "kind", "dt", "duration")
toml_scalars = st.one_of(
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=12),
)
toml_values = st.recursive(
    toml_scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(TOML_KEYS), inner, max_size=4),
    max_leaves=20,
)


def toml_text(doc: dict, prefix: str = "") -> str:
    """A TOML rendering of a random document (inline tables for nested ones)."""

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if v != v else ("inf" if v == float("inf") else "-inf" if v == float("-inf") else repr(v))
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"

    return "".join(f"{key} = {value(v)}\n" for key, v in doc.items())


@PROPERTY
@given(st.dictionaries(st.sampled_from(TOML_KEYS), toml_values, max_size=6))
def test_random_toml_is_an_experiment_or_one_nsmc_error(tmp_path_factory, doc):
    from nsmc.experiment.experiment import load_experiment

    path = tmp_path_factory.mktemp("toml") / "random.toml"
    path.write_text(toml_text(doc))
    with contextlib.suppress(NsmcError):
        load_experiment(path)


@PROPERTY
@given(st.dictionaries(st.sampled_from(TOML_KEYS), toml_values, max_size=4), st.sampled_from(TOML_KEYS[1:8]))
def test_random_values_in_a_valid_file_are_an_experiment_or_one_nsmc_error(tmp_path_factory, doc, table):
    """A valid file with one of its tables updated by random keys and values."""
    import tomllib

    from nsmc.experiment.experiment import load_experiment

    base = tomllib.loads(experiment(duration=0.05))
    if isinstance(base.get(table), dict):
        base[table] = {**base[table], **doc}
    else:
        base[table] = doc
    path = tmp_path_factory.mktemp("toml") / "random.toml"
    path.write_text(toml_text(base))
    with contextlib.suppress(NsmcError):
        load_experiment(path)


array_shapes = st.lists(st.integers(0, 4), min_size=0, max_size=3).map(tuple)
dtypes = st.sampled_from(["<f8", "<f4", "<i8", "|u1", "<c16", "|b1", "<U3", "|O"])


@PROPERTY
@given(
    st.dictionaries(st.sampled_from(["t", "q", "v", "tau", "p", "ctrl_time", "e_q"]), st.tuples(array_shapes, dtypes), max_size=4)
)
def test_random_arrays_are_a_result_or_bad_results(tmp_path_factory, replaced):
    from nsmc.results.result import Result

    folder = saved_run(tmp_path_factory.mktemp("arrays"))
    members = {}
    for name, (shape, dtype) in replaced.items():
        if dtype == "|O":
            members[name] = npz_member(name, shape, dtype)
        else:
            buffer = io.BytesIO()
            np.save(buffer, np.zeros(shape, dtype=dtype), allow_pickle=False)
            members[name] = buffer.getvalue()
    replace_arrays(folder, members)
    try:
        result = Result.load(folder)
    except BadResults:
        return
    assert result.q.shape[0] == result.t.shape[0] and result.t.ndim == 1


def test_experiment_loader_errors_are_bad_experiment_files(tmp_path):
    """The classes above reach the loader as BadExperimentFile (the CLI's exit 2), not bare errors."""
    path = write(tmp_path, "deep.toml", b"a = " + b"[" * 5000 + b"]" * 5000)
    from nsmc.experiment.experiment import load_experiment

    with pytest.raises(BadExperimentFile):
        load_experiment(path)
