"""Loading imperfect robot files honestly: what loads with a warning, what is refused and names the
flag that repairs it, and that flag on every command that loads a robot (run as real processes)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
PLANAR2 = REPO / "urdf" / "planar2.urdf"
LINK1_INERTIA = '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>'


def nsmc(*args: str | Path, cwd: Path = REPO, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "nsmc.cli", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


def planar2_variant(tmp_path: Path, name: str, old: str, new: str) -> Path:
    """planar2.urdf with one piece of text replaced, written where the test can read it."""
    text = PLANAR2.read_text()
    assert old in text, old
    path = tmp_path / f"{name}.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


def test_negative_moment_is_refused_naming_the_flag_that_every_command_takes(tmp_path: Path) -> None:
    from nsmc.results.result import Result
    from nsmc.viewer.scene import robot_of

    # ixx = -2e-6 beside 0.02: -1e-4 of the largest moment, beyond the -1e-6 a file may round to
    path = planar2_variant(tmp_path, "negative", LINK1_INERTIA, LINK1_INERTIA.replace('ixx="0.02"', 'ixx="-2e-6"'))
    refused = nsmc("check", path)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    (line,) = refused.stderr.strip().splitlines()
    assert line.startswith(f"nsmc: error: {path}: link 'link1': inertia is not positive definite")
    assert line.endswith("--balance-inertia repairs it")

    checked = nsmc("check", path, "--balance-inertia")
    assert checked.returncode == 0, checked.stderr
    assert "principal moments -2e-06, 0.02, 0.02 -> 2e-08, 0.02, 0.02 (balance_inertia)" in checked.stdout

    written = tmp_path / "negative_default.toml"
    out = tmp_path / "run"
    ran = nsmc(
        "run", "--robot", path, "--balance-inertia", "--write-experiment", written, "--out", out, "--no-plots", "--no-html"
    )
    assert ran.returncode == 0, ran.stderr
    assert "balance_inertia = true" in written.read_text()  # the written file reruns the repaired robot
    meta = json.loads((out / "NSMC" / "meta.json").read_text())
    assert meta["robot"]["balance_inertia"] is True
    assert robot_of(Result.load(out / "NSMC")).balance_inertia  # the viewer reloads it the same way

    assert nsmc("gains", written).returncode == 0  # from the file's [robot] balance_inertia
    without = written.read_text().replace("balance_inertia = true\n", "")
    (tmp_path / "plain.toml").write_text(without)
    assert nsmc("gains", tmp_path / "plain.toml").returncode == 2
    assert nsmc("gains", tmp_path / "plain.toml", "--balance-inertia").returncode == 0


def test_joint_moving_only_massless_links_is_locked_and_the_rest_runs(tmp_path: Path) -> None:
    from nsmc.robots.robot import load_robot

    # a finger on planar2's tool: a revolute joint whose only link has no <inertial>
    finger = (
        '<joint name="finger_joint" type="revolute"><parent link="tool"/><child link="finger"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint><link name="finger"/></robot>'
    )
    path = planar2_variant(tmp_path, "finger", "</robot>", finger)
    robot = load_robot(path)
    assert robot.n == 2 and robot.locked == {"finger_joint": 0.0}
    (warning,) = robot.warnings
    assert warning == (
        f"{path}: joint 'finger_joint' moves only massless links: it is locked at neutral (its mass-matrix row would be"
        " zero; give a link below it an <inertial> to simulate it, or lock it at a value to choose)"
    )
    assert np.all(np.isfinite(robot.model.inertias[2].inertia))
    checked = nsmc("check", path)
    assert checked.returncode == 0 and "locked: finger_joint = 0" in checked.stdout


@pytest.mark.parametrize("excess", ["0.0112", "0.05"])
def test_triangle_excess_loads_with_one_warning_per_link(tmp_path: Path, excess: str) -> None:
    inertia = f'<inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="{excess}"/>'
    path = planar2_variant(tmp_path, "triangle", LINK1_INERTIA, inertia)
    checked = nsmc("check", path)
    assert checked.returncode == 0, checked.stderr
    warnings = [line for line in checked.stdout.splitlines() if "triangle inequality" in line]
    assert len(warnings) == 1 and warnings[0].endswith("loaded as it is, --balance-inertia repairs it")


# --- no tracebacks, no silent wrong choices -------------------------------------------------------
def _link(name: str, mass: float = 1.0, inertia: float = 0.01, com: str = "0.2 0 0") -> str:
    if mass == 0:
        return f'<link name="{name}"/>'
    i = f'ixx="{inertia}" ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"'
    return f'<link name="{name}"><inertial><origin xyz="{com}"/><mass value="{mass}"/><inertia {i}/></inertial></link>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", xyz: str = "0 0 0", axis: str = "0 0 1") -> str:
    limit = '<limit lower="-1" upper="1" effort="50" velocity="2"/>' if kind in ("revolute", "prismatic") else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>{limit}</joint>'
    )


def write_urdf(tmp_path: Path, name: str, *parts: str, tail: str = "") -> Path:
    path = tmp_path / f"{name}.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(parts) + "\n</robot>\n" + tail)
    return path


def test_a_posture_search_skips_singular_inertia(tmp_path: Path) -> None:
    import pinocchio as pin

    from nsmc.experiment.default_experiment import postures
    from nsmc.robots.robot import load_robot

    # a turntable carrying a point mass on a slider: H_11 = m x², singular at the middle of the
    # slider's range, the first posture the search tries (it raised LinAlgError)
    slider = write_urdf(
        tmp_path, "slider", '<link name="base"/>', _joint("turn", "base", "arm"), '<link name="arm"/>',
        _joint("slide", "arm", "slider", "prismatic", axis="1 0 0"), POINT_MASS,
    )  # fmt: skip
    robot = load_robot(slider)
    assert robot.n == 2 and not robot.locked
    best = postures(robot)[0]
    H = pin.crba(robot.model, robot.model.createData(), best)
    assert abs(best[1]) > 1e-3 and np.linalg.eigvalsh(H).min() > 0
    checked = nsmc("check", slider)
    assert checked.returncode == 0 and "Traceback" not in checked.stderr, checked.stderr


#: a link that is a point mass at its joint's origin: on the axis of a revolute joint into it
POINT_MASS = (
    '<link name="slider"><inertial><mass value="1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>'
)


def test_a_joint_that_moves_no_inertia_about_its_axis_is_locked_with_a_warning(tmp_path: Path) -> None:
    from nsmc.robots.robot import load_robot

    # rtb-data's lynxmotion AL5D: every link a point mass at its frame, the wrist's on the
    # wrist's own axis, so H's wrist row is zero at every posture (the run was refused)
    wrist = write_urdf(
        tmp_path, "wrist", '<link name="base"/>', _joint("shoulder", "base", "arm", axis="0 1 0"), _link("arm"),
        _joint("wrist", "arm", "slider", xyz="0.4 0 0", axis="1 0 0"), POINT_MASS,
    )  # fmt: skip
    robot = load_robot(wrist)
    assert robot.n == 1 and "wrist" in robot.locked
    assert any("joint 'wrist' moves no inertia about its axis" in w and "locked" in w for w in robot.warnings)
    ran = nsmc("run", "--robot", wrist, "--no-plots", "--no-html", "--quiet", "--out", tmp_path / "run")
    assert ran.returncode == 0, ran.stderr
    # the same with the wrist joint named as its link and a frame below it (two frames 'slider'):
    # pin.buildReducedModel alone refused the reduction ("Several frames match the filter")
    shared = write_urdf(
        tmp_path, "shared", '<link name="base"/>', _joint("shoulder", "base", "arm", axis="0 1 0"), _link("arm"),
        _joint("slider", "arm", "slider", xyz="0.4 0 0", axis="1 0 0"), POINT_MASS,
        '<joint name="tip_joint" type="fixed"><parent link="slider"/><child link="tip"/></joint>', '<link name="tip"/>',
    )  # fmt: skip
    assert load_robot(shared).locked == {"slider": 0.0}
    # the wrist turned about another axis (y: the point mass off it) moves inertia: kept
    kept = write_urdf(
        tmp_path, "kept", '<link name="base"/>', _joint("shoulder", "base", "arm", axis="0 1 0"), _link("arm"),
        _joint("wrist", "arm", "slider", xyz="0.4 0 0", axis="0 0 1"), POINT_MASS, '<joint name="tip" type="fixed"><parent'
        ' link="slider"/><child link="tip"/><origin xyz="0.1 0 0"/></joint><link name="tip"><inertial><mass value="0.5"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>',
    )  # fmt: skip
    assert load_robot(kept).n == 2
    # a point mass on the only joint's axis: nothing is left to simulate, a one-line refusal
    axis = write_urdf(tmp_path, "axis", '<link name="base"/>', _joint("turn", "base", "slider"), POINT_MASS)
    ran = nsmc("run", "--robot", axis, "--out", tmp_path / "never")
    assert ran.returncode == 2 and "Traceback" not in ran.stderr and len(ran.stderr.strip().splitlines()) == 1, ran.stderr
    assert "no joint moves any inertia about its axis" in ran.stderr and not (tmp_path / "never").exists()


def test_lock_and_chain_on_a_file_whose_link_and_joint_share_a_name(tmp_path: Path) -> None:
    import pinocchio as pin

    from nsmc.robots.robot import load_robot

    parts = [
        '<link name="base"/>', _joint("j1", "base", "l1"), _link("l1"),
        _joint("l2", "l1", "l2", xyz="0.4 0 0"), _link("l2"),  # joint 'l2' into link 'l2'
        _joint("j3", "l2", "l3", xyz="0.4 0 0"), _link("l3"), '<joint name="tip_joint" type="fixed"><parent link="l3"/>'
        '<child link="tip"/><origin xyz="0.4 0 0"/></joint>', '<link name="tip"/>',
    ]  # fmt: skip
    same = write_urdf(tmp_path, "same", *parts)
    apart = write_urdf(tmp_path, "apart", *(p.replace('"l2"', '"link_l2"', 1) if "<link" in p else p for p in parts))
    apart.write_text(
        apart.read_text().replace('child link="l2"', 'child link="link_l2"').replace('parent link="l2"', 'parent link="link_l2"')
    )
    q = np.array([0.3, -0.2])
    for options in ({"lock": ["j1"]}, {"lock": ["l2"]}, {"chain": "l1..tip"}):
        robot, reference = load_robot(same, **options), load_robot(apart, **options)
        assert robot.ee_frame == "tip" and robot.model.existFrame("l2")  # the link's name is back after the reduction
        H, H_ref = (pin.crba(r.model, r.model.createData(), q) for r in (robot, reference))
        assert np.allclose(H, H_ref, rtol=1e-14, atol=1e-15), options
        assert np.allclose(robot.ee_position(q), reference.ee_position(q), atol=1e-15)
    for flag in (["--lock", "l2"], ["--chain", "l1..tip"]):
        checked = nsmc("check", same, *flag)
        assert checked.returncode == 0 and "Traceback" not in checked.stderr, checked.stderr


def test_trailing_nul_and_whitespace_and_an_undeclared_world_parent_load(tmp_path: Path) -> None:
    from nsmc.robots.robot import load_robot

    text = PLANAR2.read_text()
    nul = tmp_path / "nul.urdf"
    nul.write_bytes(text.encode() + b"\n\x00\x00  \n")
    robot = load_robot(nul)
    assert robot.n == 2 and robot.warnings == []
    # Drake's convention: the first joint's parent is a `world` the file never declares
    world = write_urdf(
        tmp_path, "drake", _joint("j1", "world", "l1"), _link("l1"), _joint("j2", "l1", "l2", xyz="0.4 0 0"), _link("l2")
    )
    robot = load_robot(world)
    assert robot.n == 2 and robot.warnings == [
        f"{world}: joint 'j1' names parent link 'world', which the file does not declare: it is taken as the fixed world frame"
    ]
    assert robot.visual_model is not None  # the viewer's geometry reads the same text
    checked = nsmc("check", world)
    assert checked.returncode == 0, checked.stderr


def test_blank_lines_before_the_xml_declaration_load_and_errors_keep_the_files_line_numbers(tmp_path: Path) -> None:
    """pybullet's biped2d puts three blank lines before ``<?xml?>``, which XML allows only at the
    very start (expat: "XML or text declaration not at start of entity"); urdfdom reads it."""
    from nsmc.robots.robot import load_robot

    text = PLANAR2.read_text()
    assert text.startswith("<?xml")
    blank = tmp_path / "blank.urdf"
    blank.write_text("\n\n\n" + text)
    robot = load_robot(blank)
    assert robot.n == 2 and robot.warnings == []
    broken = tmp_path / "broken.urdf"
    broken.write_text("\n\n\n" + text.replace("</robot>", "<link></robot>"))
    line = text.count("\n", 0, text.index("</robot>")) + 1 + 3  # the closing tag's line in the file as written
    assert nsmc("check", broken).stderr.startswith(f"nsmc: error: {broken}: not valid XML: mismatched tag at line {line},")


def test_a_spherical_joint_of_pybullet_is_a_ball_joint_with_the_files_dynamics(tmp_path: Path) -> None:
    """pybullet reads ``type="spherical"`` in URDF; URDF and Pinocchio's parser have no such type.
    The joint is built as Pinocchio's spherical joint, named in a warning (pybullet's cone limit
    dropped). Its dynamics are the file's: turned about the axis the file writes, the ball's rows
    of H and of the bias along that axis are those of a continuous joint there."""
    import pinocchio as pin

    from nsmc.robots.robot import load_robot

    parts = [
        _link("base"),
        _joint("j1", "base", "l1"),
        _link("l1"),
        _joint("shoulder", "l1", "l2", kind="spherical", xyz="0.4 0 0", axis="0 1 0").replace(
            "</joint>", '<limit lower="0" upper="1"/></joint>'
        ),
        _link("l2"),
        _joint("j3", "l2", "l3", xyz="0.4 0 0"),
        _link("l3"),
    ]
    path = write_urdf(tmp_path, "ball", *parts)
    robot = load_robot(path)
    assert (robot.model.nq, robot.n) == (6, 5) and robot.model.joints[2].shortname() == "JointModelSpherical"
    assert robot.warnings == [
        f"{path}: joint(s) 'shoulder' of type 'spherical' (pybullet's extension; URDF and Pinocchio's URDF parser have"
        " no such type): built as Pinocchio's spherical joint, tracked in the tangent space; pybullet's cone limit is dropped"
    ]
    hinge = load_robot(write_urdf(tmp_path, "hinge", *[part.replace('type="spherical"', 'type="continuous"') for part in parts]))
    axis = np.array([0.0, 1.0, 0.0])
    P = np.zeros((5, 3))  # hinge velocities -> ball velocities
    P[0, 0], P[1:4, 1], P[4, 2] = 1.0, axis, 1.0
    rng = np.random.default_rng(3)
    ball_data, hinge_data = robot.model.createData(), hinge.model.createData()
    for _ in range(5):
        a, theta, c = rng.uniform(-1, 1, 3)
        q_ball = np.r_[a, np.sin(theta / 2) * axis, np.cos(theta / 2), c]
        q_hinge = np.r_[a, np.cos(theta), np.sin(theta), c]
        v = rng.normal(size=3)
        H_ball, H_hinge = pin.crba(robot.model, ball_data, q_ball), pin.crba(hinge.model, hinge_data, q_hinge)
        H_ball, H_hinge = (
            np.triu(H_ball) + np.triu(H_ball, 1).T,
            np.triu(H_hinge) + np.triu(H_hinge, 1).T,
        )  # crba fills the upper half
        np.testing.assert_allclose(P.T @ H_ball @ P, H_hinge, atol=1e-12)
        bias_ball = pin.rnea(robot.model, ball_data, q_ball, P @ v, np.zeros(5))
        np.testing.assert_allclose(P.T @ bias_ball, pin.rnea(hinge.model, hinge_data, q_hinge, v, np.zeros(3)), atol=1e-12)


def test_a_limit_without_effort_or_velocity_is_no_bound_with_a_warning(tmp_path: Path) -> None:
    """PartNet-Mobility's URDFs (genesis ships one) give ``<limit lower upper>`` alone; urdfdom refuses
    such a limit (nsmc named the missing attribute), pybullet reads it. Now: no bound, said."""
    from nsmc.robots.robot import load_robot

    joint = _joint("j1", "base", "l1").replace('effort="50" velocity="2"', 'velocity="2"')
    path = write_urdf(
        tmp_path, "partnet", _link("base"), joint, _link("l1"), _joint("j2", "l1", "l2", xyz="0.4 0 0"), _link("l2")
    )
    robot = load_robot(path)
    assert robot.effort_limit.tolist() == [np.inf, 50.0] and robot.velocity_limit.tolist() == [2.0, 2.0]
    assert robot.warnings == [
        f"{path}: joint 'j1' <limit> has no effort: taken as no bound (urdfdom refuses such a limit; pybullet reads it)"
    ]


def test_an_undeclared_namespace_prefix_of_drake_is_read(tmp_path: Path) -> None:
    from nsmc.robots.robot import load_robot

    # airo-models' UR files: <limit drake:acceleration="2.5" ...> without xmlns:drake ("unbound prefix" to expat)
    path = planar2_variant(tmp_path, "drake_attr", '<limit lower="-6.2832"', '<limit drake:acceleration="2.5" lower="-6.2832"')
    robot = load_robot(path)
    assert robot.n == 2 and robot.effort_limit[0] == 200
    broken = planar2_variant(tmp_path, "broken", "</robot>", "<link></robot>")
    assert nsmc("check", broken).stderr.startswith(f"nsmc: error: {broken}: not valid XML: mismatched tag")


def test_a_transmission_reduction_other_than_one_is_a_warning(tmp_path: Path) -> None:
    from nsmc.robots.robot import load_robot

    transmissions = (
        '<transmission name="t1"><type>transmission_interface/SimpleTransmission</type><joint name="joint1">'
        '<hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="m1">'
        "<mechanicalReduction>100</mechanicalReduction></actuator></transmission>"
        '<transmission name="t2" type="pr2_mechanism_model/SimpleTransmission"><joint name="joint2"/>'
        '<actuator name="m2"/><mechanicalReduction>1</mechanicalReduction></transmission></robot>'
    )
    path = planar2_variant(tmp_path, "geared", "</robot>", transmissions)
    (warning,) = load_robot(path).warnings
    assert warning.startswith(f"{path}: transmission 't1' (joint 'joint1') has mechanicalReduction 100: ignored;")


def test_the_default_end_effector_is_named_like_one_or_the_deepest_not_on_a_finger(tmp_path: Path) -> None:
    from nsmc.robots.robot import load_robot

    def fixed(name: str, parent: str, child: str, xyz: str = "0 0 0.1") -> str:
        return f'<joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/><origin xyz="{xyz}"/></joint>'

    arm = ['<link name="base"/>', _joint("j1", "base", "l1"), _link("l1"), _joint("j2", "l1", "l2", xyz="0.4 0 0"), _link("l2")]
    fingers = [
        fixed("hand_joint", "l2", "hand"), _link("hand", 0.5),
        _joint("finger_joint1", "hand", "left_finger", "prismatic", axis="0 1 0"), _link("left_finger", 0.05, 1e-5),
        _joint("finger_joint2", "hand", "right_finger", "prismatic", axis="0 -1 0"), _link("right_finger", 0.05, 1e-5),
    ]  # fmt: skip
    tcp = [fixed("hand_tcp_joint", "hand", "hand_tcp"), '<link name="hand_tcp"/>']
    named = load_robot(write_urdf(tmp_path, "with_tcp", *arm, *fingers, *tcp))
    assert named.ee_frame == "hand_tcp" and named.ee_reason == "its name says tcp"
    plain = load_robot(write_urdf(tmp_path, "plain", *arm, *fingers))
    assert plain.ee_frame == "hand" and "not on a finger" in plain.ee_reason  # the deepest frame was a finger's
    checked = nsmc("check", tmp_path / "with_tcp.urdf")
    assert "end-effector frame 'hand_tcp' (its name says tcp; --ee-frame chooses another)" in checked.stdout
    given = nsmc("check", tmp_path / "with_tcp.urdf", "--ee-frame", "left_finger")
    assert "end-effector frame 'left_finger' (given)" in given.stdout


# --- joint types Pinocchio models -------------------------------------------------------------------
PLANAR = """<robot name="puck_arm"><link name="base"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
  <limit lower="-1.5" upper="1.5" effort="50" velocity="2"/></joint>
<link name="l1"><inertial><origin xyz="0.2 0 0"/><mass value="2"/>
  <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
<joint name="puck" type="planar"><parent link="l1"/><child link="l2"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/></joint>
<link name="l2"><inertial><origin xyz="0.15 0 0"/><mass value="1"/>
  <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
<joint name="tip_joint" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.3 0 0"/></joint><link name="tip"/>
</robot>
"""


def test_a_planar_joint_is_tracked_in_the_tangent_space_with_auto_gains(tmp_path: Path) -> None:
    path = tmp_path / "puck_arm.urdf"
    path.write_text(PLANAR)
    out = tmp_path / "run"
    ran = nsmc("run", "--robot", path, "--out", out, "--no-plots", "--no-html", "--quiet")
    assert ran.returncode == 0, ran.stderr
    meta = json.loads((out / "NSMC" / "meta.json").read_text())
    assert (meta["robot"]["n"], meta["robot"]["nq"]) == (4, 5)  # 1 + 3 velocities, 1 + 4 coordinates (x, y, cos, sin)
    for law in ("NSMC", "CT"):
        metrics = json.loads((out / law / "metrics.json").read_text())
        # the floors (before q̇_d of a planar joint was J(u) u̇, CT with the exact model kept 9.6e-3 rad)
        assert max(metrics["rms_joint_error"]) < 1.5e-3 and metrics["max_cartesian_error"] < 2e-3, (law, metrics)
    tilted = tmp_path / "tilted.urdf"
    tilted.write_text(PLANAR.replace('<origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>', '<origin xyz="0.4 0 0"/><axis xyz="1 0 0"/>'))
    refused = nsmc("check", tilted)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1
    assert 'is planar with <axis xyz="1 0 0">, but Pinocchio\'s planar joint always moves in the x-y plane' in refused.stderr


def test_a_spherical_joint_is_tracked_in_the_tangent_space_with_auto_gains() -> None:
    import pinocchio as pin

    from nsmc.control.auto_gains import resolve
    from nsmc.control.registry import make_controller
    from nsmc.experiment.default_experiment import posture
    from nsmc.results.metrics import MetricOptions, compute_metrics
    from nsmc.robots.robot import Robot
    from nsmc.sim.reference import multisine
    from nsmc.sim.simulator import simulate

    model = pin.Model()  # a turntable with a ball joint at its rim (URDF has no spherical joint; MJCF's ball is one)
    turn = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "turn")
    model.appendBodyToJoint(turn, pin.Inertia(2.0, np.array([0.2, 0, 0]), np.diag([0.01, 0.03, 0.03])), pin.SE3.Identity())
    ball = model.addJoint(turn, pin.JointModelSpherical(), pin.SE3(np.eye(3), np.array([0.4, 0, 0])), "ball")
    model.appendBodyToJoint(ball, pin.Inertia(1.0, np.array([0.15, 0, 0.05]), np.diag([0.004, 0.01, 0.012])), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", ball, 0, pin.SE3(np.eye(3), np.array([0.3, 0, 0])), pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion.Zero()
    robot = Robot.from_model(model, name="ball")
    assert (robot.n, robot.nq, robot.ee_frame) == (4, 5, "tip")
    reference = multisine(robot, posture(robot), 0.2, [0.4], 12.0, 1e-3)
    q0, v0 = pin.integrate(model, reference.q[0], np.full(4, 0.1)), np.zeros(4)
    for law in ("neuro_sliding_mode", "computed_torque"):
        gains = resolve(law, robot, reference.q, reference.v, reference.a, q0, v0, 1e-3)
        result = simulate(robot, make_controller(law, **gains), reference, q0, v0=v0)
        metrics = compute_metrics(result, MetricOptions(t_start=3.6))
        assert max(metrics["rms_joint_error"]) < 1.5e-3 and metrics["max_cartesian_error"] < 2e-3, (law, metrics)


# --- auto gains on arms nobody tuned for ---------------------------------------------------------------
def test_a_small_arm_gets_a_circle_of_a_tenth_of_its_reach_when_the_5_cm_one_does_not_fit(tmp_path: Path) -> None:
    from nsmc.experiment.default_experiment import RADIUS_MIN, reach, reference_spec
    from nsmc.robots.robot import load_robot

    # 4 cm of reach: no posture fits a 10 cm wide circle (iCub's arm fell back to a single-frequency
    # multisine, on which the Adaline's weights drifted until the run saturated, 0.68 rad)
    small = write_urdf(
        tmp_path, "small", '<link name="base"/>', _joint("j1", "base", "l1"), _link("l1", 0.3, 1e-4, "0.01 0 0"),
        _joint("j2", "l1", "l2", xyz="0.02 0 0"), _link("l2", 0.2, 5e-5, "0.01 0 0"),
        '<joint name="tip_joint" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.02 0 0"/></joint><link name="tip"/>',
    )  # fmt: skip
    robot = load_robot(small)
    spec = reference_spec(robot, 2.0)
    assert spec["kind"] == "circle" and spec["radius"] < RADIUS_MIN
    assert spec["radius"] == pytest.approx(0.1 * reach(robot, np.array(spec["posture"])), rel=1e-5)


def test_an_mjcf_joint_moving_only_massless_bodies_is_locked(tmp_path: Path) -> None:
    from nsmc.robots.robot import load_robot

    # gymnasium's reacher: a target marker on two slide joints, its geom of zero mass (contype 0, density 0)
    path = tmp_path / "reacher_like.xml"
    path.write_text(
        """<mujoco model="reacher_like"><compiler angle="radian"/><worldbody>
  <body name="arm" pos="0 0 0"><joint name="j0" type="hinge" axis="0 0 1"/>
    <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" mass="0.04"/>
    <body name="fore" pos="0.1 0 0"><joint name="j1" type="hinge" axis="0 0 1" range="-3 3" limited="true"/>
      <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" mass="0.03"/>
      <body name="fingertip" pos="0.11 0 0"><geom type="sphere" size="0.01" mass="0.004"/></body></body></body>
  <body name="target" pos="0.1 -0.1 0"><joint name="target_x" type="slide" axis="1 0 0"/>
    <geom type="sphere" size="0.01" mass="0"/></body>
</worldbody></mujoco>
"""
    )
    robot = load_robot(path)
    assert robot.n == 2 and "target_x" in robot.locked
    assert any("joint 'target_x' moves only massless bodies: it is locked at neutral" in w for w in robot.warnings)
