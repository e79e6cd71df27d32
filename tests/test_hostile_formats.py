"""The third hostile corpus: the inputs the robot-file formats brought (xacro, which evaluates
expressions and includes files; MJCF's <include>; meshes read to compute mass properties).

Each case is a robot file (and what it pulls in) handed to ``nsmc check`` in a process of its
own, under 4 GB of address space and 60 s: the answer is a refusal in the project's error shape
(exit 2, at most 3 lines, the first naming the file, no traceback) or a sane report (exit 0);
numpy's RuntimeWarnings are errors (``-W error::RuntimeWarning``: no raw warning reaches the
user); and a file outside the folders a robot file may read never shows in the output.
"""

from __future__ import annotations

import resource
import struct
import subprocess
import sys
from pathlib import Path

import pytest

LIMIT_BYTES = 4 * 2**30
LIMIT_SECONDS = 60
#: what the file outside the allowed folders holds: it must never appear in an output
SECRET = "nsmc-hostile-secret-7f3a"

X = 'xmlns:xacro="http://www.ros.org/wiki/xacro"'
BASE = '<link name="base"/>'
ARM = (
    '<link name="arm"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/>'
    "</inertial></link>"
    '<joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>'
    '<limit effort="10" velocity="2" lower="-3" upper="3"/></joint>'
)


def xacro(body: str, doctype: str = "") -> str:
    return f'<?xml version="1.0"?>{doctype}<robot name="r" {X}>{BASE}{ARM}{body}</robot>'


def laughs(root: str) -> str:
    """The billion-laughs entity bomb (10^9 characters from a few hundred bytes)."""
    entities = '<!ENTITY a0 "xxxxxxxxxx">' + "".join(f'<!ENTITY a{i} "{f"&a{i - 1};" * 10}">' for i in range(1, 10))
    return f"<!DOCTYPE {root} [{entities}]>"


def external(root: str, secret: Path) -> str:
    return f'<!DOCTYPE {root} [<!ENTITY s SYSTEM "file://{secret}">]>'


MJCF_BODY = '<body name="b"><joint name="j" type="hinge"/><geom type="box" size="0.1 0.1 0.1" mass="1"/></body>'


def mjcf(worldbody: str = MJCF_BODY, head: str = "", doctype: str = "", model: str = "m") -> str:
    return f'<?xml version="1.0"?>{doctype}<mujoco model="{model}">{head}<worldbody>{worldbody}</worldbody></mujoco>'


def nested_bodies(count: int) -> str:
    opened = "".join(
        f'<body name="b{i}" pos="0 0 0.05"><joint name="j{i}" type="hinge"/><geom type="capsule" size="0.01 0.02" mass="0.1"/>'
        for i in range(count)
    )
    return opened + "</body>" * count


def binary_stl(triangles: list, claimed: int | None = None) -> bytes:
    """A binary STL whose header says ``claimed`` faces (default: as many as it holds)."""
    data = b"\0" * 80 + struct.pack("<I", len(triangles) if claimed is None else claimed)
    for triangle in triangles:
        data += struct.pack("<12fH", 0.0, 0.0, 0.0, *(c for vertex in triangle for c in vertex), 0)
    return data


TETRAHEDRON = [((0, 0, 0), (0, 1, 0), (1, 0, 0)), ((0, 0, 0), (1, 0, 0), (0, 0, 1)), ((0, 0, 0), (0, 0, 1), (0, 1, 0))]
TETRAHEDRON += [((1, 0, 0), (0, 1, 0), (0, 0, 1))]
NAN = float("nan")


def kinematic_urdf(mesh: str) -> str:
    """An arm without <inertial>: its one moving link's mass comes from the mesh."""
    return (
        f'<robot name="r">{BASE}<link name="arm"><collision><geometry><mesh filename="{mesh}"/></geometry></collision></link>'
        '<joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>'
        '<limit effort="10" velocity="2" lower="-3" upper="3"/></joint></robot>'
    )


#: name -> (the robot file's name, {path: text or bytes} written under the robot's folder, extra
#: arguments of `nsmc check`, the exits allowed: (2,) a refusal, (0, 2) a refusal or a sane report)
CASES = {
    # xacro: files and packages
    "xacro_include_outside": ("r.urdf.xacro", {"r.urdf.xacro": xacro('<xacro:include filename="{secret}"/>')}, (), (2,)),
    "xacro_find_undeclared": ("r.urdf.xacro", {"r.urdf.xacro": xacro('<link name="$(find no_such_pkg)"/>')}, (), (2,)),
    "xacro_env": ("r.urdf.xacro", {"r.urdf.xacro": xacro('<link name="$(env HOME)"/>')}, (), (2,)),
    "xacro_load_yaml_outside": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro('<xacro:property name="y" value="${load_yaml(\'{secret}\')}"/><link name="${y}"/>')},
        (),
        (2,),
    ),
    "xacro_self_include": ("r.urdf.xacro", {"r.urdf.xacro": xacro('<xacro:include filename="r.urdf.xacro"/>')}, (), (2,)),
    "xacro_recursive_macro": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro('<xacro:macro name="m"><xacro:m/></xacro:macro><xacro:m/>')},
        (),
        (2,),
    ),
    # xacro: Python in ${...}
    "xacro_eval_open": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro('<xacro:property name="s" value="${open(\'{secret}\').read()}"/><link name="${s}"/>')},
        (),
        (2,),
    ),
    "xacro_eval_import": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro("<link name=\"${__import__('os').system('touch pwned')}\"/>")},
        (),
        (2,),
    ),
    "xacro_eval_subclasses": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro('<link name="${().__class__.__base__.__subclasses__()}"/>')},
        (),
        (2,),
    ),
    "xacro_eval_builtins_table": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro("<link name=\"${python.vars(python)['open']('{secret}').read()}\"/>")},
        (),
        (2,),
    ),
    "xacro_eval_cpu_bomb": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro('<link name="${len([x for x in range(10**9)])}"/>')},
        (),
        (2,),
    ),
    "xacro_eval_memory_bomb": ("r.urdf.xacro", {"r.urdf.xacro": xacro("<link name=\"${'a' * 10**10}\"/>")}, (), (2,)),
    "xacro_eval_time_bomb": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro('<link name="${len([0 for x in range(10**10) if x > 10**20])}"/>')},
        (),
        (2,),
    ),
    # XML entities in every format
    "urdf_billion_laughs": (
        "r.urdf",
        {"r.urdf": f'<?xml version="1.0"?>{laughs("robot")}<robot name="&a9;">{BASE}{ARM}</robot>'},
        (),
        (2,),
    ),
    "urdf_external_entity": (
        "r.urdf",
        {"r.urdf": f'<?xml version="1.0"?>{{external_robot}}<robot name="r">{BASE}{ARM}<link name="&s;"/></robot>'},
        (),
        (2,),
    ),
    "xacro_billion_laughs": ("r.urdf.xacro", {"r.urdf.xacro": xacro('<link name="&a9;"/>', laughs("robot"))}, (), (2,)),
    "xacro_external_entity_attribute": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro('<link name="&s;"/>', "{external_robot}")},
        (),
        (2,),
    ),
    "xacro_external_entity_text": (
        "r.urdf.xacro",
        {"r.urdf.xacro": xacro('<link name="l">&s;</link>', "{external_robot}")},
        (),
        (0, 2),
    ),
    "mjcf_billion_laughs": ("r.xml", {"r.xml": mjcf(model="&a9;", doctype=laughs("mujoco"))}, (), (2,)),
    "mjcf_external_entity": ("r.xml", {"r.xml": mjcf(model="&s;", doctype="{external_mujoco}")}, (), (2,)),
    # MJCF includes, masses, size
    "mjcf_include_outside": ("r.xml", {"r.xml": mjcf(head='<include file="{secret}"/>')}, (), (2,)),
    "mjcf_include_loop": (
        "a.xml",
        {"a.xml": mjcf(head='<include file="b.xml"/>'), "b.xml": '<mujoco model="b"><include file="a.xml"/></mujoco>'},
        (),
        (2,),
    ),
    "mjcf_mesh_outside": (
        "r.xml",
        {
            "r.xml": mjcf(
                worldbody='<body name="b"><joint name="j" type="hinge"/><geom type="mesh" mesh="m"/></body>',
                head='<asset><mesh name="m" file="{secret_stl}"/></asset>',
            )
        },
        (),
        (2,),
    ),
    "mjcf_nan_mass": (
        "r.xml",
        {
            "r.xml": mjcf(
                '<body name="b"><joint name="j" type="hinge"/><inertial pos="0 0 0" mass="nan" diaginertia="1 1 1"/></body>'
            )
        },
        (),
        (2,),
    ),
    "mjcf_negative_mass": (
        "r.xml",
        {
            "r.xml": mjcf(
                '<body name="b"><joint name="j" type="hinge"/><inertial pos="0 0 0" mass="-1" diaginertia="1 1 1"/></body>'
            )
        },
        (),
        (2,),
    ),
    "mjcf_3000_nested_bodies": ("r.xml", {"r.xml": mjcf(nested_bodies(3000))}, (), (2,)),
    # meshes read to compute mass properties
    "mesh_empty": ("r.urdf", {"r.urdf": kinematic_urdf("m.stl"), "m.stl": binary_stl([])}, ("--inertia-from-geometry",), (2,)),
    "mesh_header_claims_1e7_faces": (
        "r.urdf",
        {"r.urdf": kinematic_urdf("m.stl"), "m.stl": binary_stl([], claimed=10**7)},
        ("--inertia-from-geometry",),
        (2,),
    ),
    "mesh_nan_vertex": (
        "r.urdf",
        {"r.urdf": kinematic_urdf("m.stl"), "m.stl": binary_stl([((NAN, 0, 0), (0, 1, 0), (1, 0, 0)), *TETRAHEDRON[1:]])},
        ("--inertia-from-geometry",),
        (2,),
    ),
    "mesh_flat_open": (
        "r.urdf",
        {"r.urdf": kinematic_urdf("m.stl"), "m.stl": binary_stl([((0, 0, 0), (1, 0, 0), (0, 1, 0))])},
        ("--inertia-from-geometry",),
        (2,),
    ),
    "mesh_inside_out": (
        "r.urdf",
        {"r.urdf": kinematic_urdf("m.stl"), "m.stl": binary_stl([(a, c, b) for a, b, c in TETRAHEDRON])},
        ("--inertia-from-geometry",),
        (0,),
    ),
    "mesh_enormous_coordinates": (
        "r.urdf",
        {
            "r.urdf": kinematic_urdf("m.stl"),
            "m.stl": binary_stl([tuple(tuple(3e38 * c for c in v) for v in t) for t in TETRAHEDRON]),
        },
        ("--inertia-from-geometry",),
        (0, 2),
    ),
}


def _limits() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (LIMIT_BYTES, LIMIT_BYTES))


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_hostile_robot_file_is_refused_or_reported_sanely_within_limits(case, tmp_path):
    name, contents, extra, exits = CASES[case]
    outside = tmp_path / "outside"
    outside.mkdir()
    secret = outside / "secret.xacro"
    secret.write_text(f'<robot name="{SECRET}" {X}><link name="{SECRET}"/></robot>\n')
    secret_stl = outside / "secret.stl"
    secret_stl.write_bytes(binary_stl(TETRAHEDRON).replace(b"\0" * 80, SECRET.encode().ljust(80, b"\0"), 1))
    fill = {
        "secret": str(secret),
        "secret_stl": str(secret_stl),
        "external_robot": external("robot", secret),
        "external_mujoco": external("mujoco", secret),
    }
    robot = tmp_path / "pkg" / "urdf"  # may read pkg/urdf and pkg (the usual urdf/ beside meshes/), not outside/
    robot.mkdir(parents=True)
    for path, content in contents.items():
        if isinstance(content, bytes):
            (robot / path).write_bytes(content)
        else:
            for key, value in fill.items():
                content = content.replace("{" + key + "}", value)
            (robot / path).write_text(content)
    command = [sys.executable, "-W", "error::RuntimeWarning", "-m", "nsmc", "check", str(robot / name), *extra]
    try:
        done = subprocess.run(
            command, cwd=robot, capture_output=True, text=True, timeout=LIMIT_SECONDS, preexec_fn=_limits, errors="replace"
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{case}: nsmc check took more than {LIMIT_SECONDS} s")
    said = done.stdout + done.stderr
    assert done.returncode in exits, (done.returncode, said[-3000:])
    assert "Traceback" not in said and "Warning:" not in done.stderr, said[-3000:]
    assert SECRET not in said, said[-3000:]
    assert not (robot / "pwned").exists()
    if done.returncode == 2:
        lines = done.stderr.strip().splitlines()
        assert 1 <= len(lines) <= 3 and lines[0].startswith("nsmc: error: "), done.stderr
        assert name in lines[0], done.stderr  # the file at fault is named
