"""Robots from a Pinocchio model in memory (``Robot.from_model``, a RobotWrapper) and the
simulator, meta.json and viewer geometry on them."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import nsmc
from nsmc.errors import BadRobotFile, FloatingBase
from nsmc.robots.robot import URDF_DIR, Robot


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
