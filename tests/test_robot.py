"""Robots from a Pinocchio model in memory (``Robot.from_model``, a RobotWrapper) and the
simulator, meta.json and viewer geometry on them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import nsmc
from nsmc.errors import BadRobotFile, FloatingBase
from nsmc.robots.robot import URDF_DIR, Robot

REPO_DATA = Path(__file__).resolve().parent / "data"


def _quintic(robot: Robot, duration: float = 0.5):
    q0 = robot.neutral() + 0.1
    return nsmc.quintic(robot, q0, q0 + 0.2, duration / 2, duration, 1e-3)


def test_simulate_runs_on_a_pin_model_built_in_the_test():
    model = pin.buildSampleModelManipulator()
    robot = Robot.from_model(model, "effector_body")
    assert robot.n == model.nv == 6 and robot.urdf_path is None
    ref = _quintic(robot)
    law = lambda: nsmc.make_controller("computed_torque", kp=400.0, kv=40.0)  # noqa: E731
    unsaturated = nsmc.SimOptions(saturate=False)  # the sample model's effort limits are 10 N m
    result = nsmc.simulate(robot, law(), ref, ref.q[0], options=unsaturated)
    assert result.meta["robot"]["urdf"] == "in-memory model"
    assert result.meta["robot"]["ee_frame"] == "effector_body"
    # exact model, started on the reference: only the zero-order hold's error, on a 0.2 rad move
    assert np.abs(result.e_q).max() < 1e-3
    # a bare pin.Model goes to simulate as it is (wrapped by from_model)
    again = nsmc.simulate(model, law(), ref, ref.q[0], options=unsaturated)
    np.testing.assert_array_equal(again.q, result.q)
    # with the model's own limits the torque saturates and the error shows it
    saturated = nsmc.simulate(robot, law(), ref, ref.q[0])
    assert np.abs(saturated.tau).max() == 10.0 and np.abs(saturated.e_q).max() > 0.1


def test_simulate_runs_on_a_robot_wrapper_and_keeps_its_visual_model():
    wrapper = pin.RobotWrapper.BuildFromURDF(str(URDF_DIR / "planar2.urdf"), str(URDF_DIR))
    robot = Robot.from_model(wrapper, "tool", name="planar2_in_memory")
    assert robot.visual_model is wrapper.visual_model
    loaded = nsmc.load_robot("planar2")
    ref = nsmc.circle(loaded, duration=0.3, dt=1e-3, posture=[-0.5, 1.5], **nsmc.sim.reference.PAPER_CIRCLE)
    law = lambda: nsmc.make_controller("neuro_sliding_mode", kd=[30, 1.8], alpha=5, ki=0.01, gamma=10)  # noqa: E731
    from_wrapper = nsmc.simulate(robot, law(), ref, ref.q[0] + 0.3)
    from_file = nsmc.simulate(loaded, law(), ref, ref.q[0] + 0.3)
    # the same model, however it came: the same numbers
    np.testing.assert_array_equal(from_wrapper.q, from_file.q)
    np.testing.assert_array_equal(from_wrapper.tau, from_file.tau)
    assert from_wrapper.meta["robot"]["name"] == "planar2_in_memory"
    assert from_wrapper.meta["robot"]["urdf"] == "in-memory model"


def test_a_model_without_geometry_gets_simple_geometry():
    model = pin.buildSampleModelManipulator()
    geom = Robot.from_model(model).visual_model
    kinds = {type(o.geometry).__name__ for o in geom.geometryObjects}
    assert kinds == {"Sphere", "Capsule"}
    assert sum(type(o.geometry).__name__ == "Sphere" for o in geom.geometryObjects) == model.njoints - 1
    # each capsule spans its joint's offset to the child joint
    data, gdata = model.createData(), pin.GeometryData(geom)
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    for obj, placement in zip(geom.geometryObjects, gdata.oMg):
        if type(obj.geometry).__name__ == "Capsule":
            child = next(c for c in range(1, model.njoints) if obj.name.endswith(model.names[c]))
            mid = 0.5 * (data.oMi[obj.parentJoint].translation + data.oMi[child].translation)
            np.testing.assert_allclose(placement.translation, mid, atol=1e-12)


def test_the_caller_s_model_is_copied_not_changed():
    model = pin.buildSampleModelManipulator()
    robot = Robot.from_model(model)
    robot.model.inertias[1].mass = 99.0
    assert model.inertias[1].mass != 99.0


def test_bad_models_are_refused_with_a_clear_message():
    with pytest.raises(BadRobotFile, match=r"in-memory model 'model': no frame 'wrist2_bdy' \(did you mean wrist2_body"):
        Robot.from_model(pin.buildSampleModelManipulator(), "wrist2_bdy")
    free = pin.Model()
    free.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    with pytest.raises(FloatingBase, match="in-memory model .* floating base"):
        Robot.from_model(free)
    with pytest.raises(BadRobotFile, match="no movable joint"):
        Robot.from_model(pin.Model())
    with pytest.raises(BadRobotFile, match="needs a pin.Model or a pin.RobotWrapper"):
        Robot.from_model("planar2")  # type: ignore[arg-type]


def test_the_peer_plants_say_that_they_need_a_file():
    from nsmc.errors import BadParameter
    from nsmc.sim.peers.mujoco_plant import mujoco_model

    with pytest.raises(BadParameter, match="MuJoCo plant: model is a model in memory"):
        mujoco_model(Robot.from_model(pin.buildSampleModelManipulator()))


# --- sub-chains: chain = "from_link..to_link" ------------------------------------------------

ARMS = [
    ("talos", "torso_2_link..arm_left_7_link", "arm_left_1_joint", "arm_left_7_joint"),
    ("tiago", "torso_lift_link..arm_7_link", "arm_1_joint", "arm_7_joint"),
    ("baxter", "torso..left_wrist", "left_s0", "left_w2"),
]


@pytest.mark.parametrize(("name", "chain", "first", "last"), ARMS, ids=[a[0] for a in ARMS])
def test_an_arm_of_a_bigger_robot_loads_with_one_chain(name, chain, first, last):
    whole = nsmc.load_robot(name)
    robot = nsmc.load_robot(name, chain=chain)
    assert robot.n == 7 and robot.joint_names[0] == first and robot.joint_names[-1] == last
    assert robot.ee_frame == chain.split("..")[1] and robot.chain == chain
    assert len(robot.locked) == whole.n + len(whole.locked) - 7  # every other movable joint is locked
    # the arm moves as the same joints of the whole robot (the rest at neutral)
    q = whole.neutral()
    x = 0.1 * np.arange(1, 8)
    for k, joint in enumerate(robot.joint_names):
        q[whole.model.joints[whole.model.getJointId(joint)].idx_q] = x[k]
    tip = whole.model.getFrameId(robot.ee_frame)
    pin.framesForwardKinematics(whole.model, whole.data, q)
    np.testing.assert_allclose(robot.ee_position(x), whole.data.oMf[tip].translation, atol=1e-12)
    assert "sub-chain " + chain in robot.summary()


def test_chain_takes_lock_values_by_name():
    robot = nsmc.load_robot("baxter", lock={"right_s0": 0.5}, chain="torso..left_wrist")
    assert robot.locked["right_s0"] == 0.5 and robot.locked["right_s1"] == 0.0


def test_chain_fixes_a_floating_base_in_place():
    path = REPO_DATA / "floating_base.urdf"
    with pytest.raises(FloatingBase):
        nsmc.load_robot(path)
    robot = nsmc.load_robot(path, chain="base..tool")
    assert robot.joint_names == ["joint1", "joint2"] and robot.locked == {"base_mount": 0.0} and robot.ee_frame == "tool"


@pytest.mark.parametrize(
    ("chain", "fragment"),
    [
        ("base-tool", "chain 'base-tool' is not 'from_link..to_link'"),
        ("base..tol", "chain 'base..tol': no link 'tol' (did you mean tool"),
        ("link2..link1", "link 'link1' is not below link 'link2'"),
        ("link2..tool", "no movable joint between 'link2' and 'tool'"),
    ],
)
def test_bad_chains_are_refused_naming_the_link(chain, fragment):
    path = REPO_DATA / "floating_base.urdf"
    with pytest.raises(BadRobotFile) as caught:
        nsmc.load_robot(path, chain=chain)
    assert str(caught.value).startswith(f"{path.resolve()}: ") and fragment in str(caught.value)
