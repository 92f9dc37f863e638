"""Robot.from_pinocchio: the way in from a user's own Pinocchio objects."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from varplan_pin import Configuration, InputError, Obstacle, Planner, Pose, Robot, Scene
from varplan_pin.data import robot_file
from varplan_pin.scene import load_scene

PANDA = robot_file("mbm_panda", "panda.urdf")
PANDA_SRDF = robot_file("mbm_panda", "panda.srdf")
FINGERS: dict[str, float] = {}  # the benchmark Panda's fingers are fixed joints already


@pytest.fixture(scope="module")
def models():
    return pin.buildModelsFromUrdf(str(PANDA), str(PANDA.parent))


def test_the_users_models_are_copied_not_changed(models):
    model, collision, visual = models
    frames, geometries = model.nframes, collision.ngeoms
    robot = Robot.from_pinocchio(
        model, collision, visual, tool_frame="panda_hand", srdf=PANDA_SRDF, locked_joints=FINGERS
    )
    assert robot.num_joints == 7
    assert model.nframes == frames and collision.ngeoms == geometries
    assert robot.model is not model and robot.collision_model is not collision


def test_same_robot_as_the_urdf_path(models):
    model, collision, visual = models
    ours = Robot.from_pinocchio(
        model, collision, visual, tool_frame="panda_hand", srdf=PANDA_SRDF, locked_joints=FINGERS
    )
    theirs = Robot.from_urdf_file(
        PANDA, tool_frame="panda_hand", srdf_path=PANDA_SRDF, locked_joints=FINGERS
    )
    assert ours.joint_names == theirs.joint_names
    assert ours.disabled_pairs == theirs.disabled_pairs
    q = np.linspace(-0.5, 0.5, 7)
    np.testing.assert_allclose(ours.tool_position(q), theirs.tool_position(q), atol=1e-12)


def test_continuous_joints_are_refused_with_the_way_out():
    model = pin.Model()
    model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    model.addFrame(pin.Frame("tool", 1, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(InputError, match=r"'wheel' has nq=2 != nv=1 .*from_urdf_file"):
        Robot.from_pinocchio(model, pin.GeometryModel(), tool_frame="tool")


def test_a_python_scene_plans_and_writes_out(models, tmp_path):
    model, collision, visual = models
    robot = Robot.from_pinocchio(
        model,
        collision,
        visual,
        tool_frame="panda_hand",
        srdf=PANDA_SRDF,
        locked_joints=FINGERS,
        urdf=PANDA,
    )
    table = Obstacle.box("table", [0.6, 1.2, 0.05], pin.SE3(np.eye(3), np.array([0.6, 0, 0.2])))
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    q1 = np.array([1.0, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8])
    goal = Pose(robot.tool_placement(q1))
    result = Planner(robot, [table]).plan(Configuration(q0), goal, seed=0, time_limit=60)
    assert result.found, result.reason
    scene = Scene("python_scene", robot, [table], Configuration(q0), goal)
    path = tmp_path / "scene.yaml"
    scene.to_yaml(path)
    again = load_scene(path)
    assert again.robot.joint_names == robot.joint_names
    assert again.obstacles[0].name == "table"
    np.testing.assert_allclose(again.goal.target.homogeneous, goal.target.homogeneous, atol=1e-12)
    np.testing.assert_array_equal(again.start.q, q0)


def test_a_robot_with_no_file_form_cannot_be_written(models):
    model, collision, visual = models
    robot = Robot.from_pinocchio(model, collision, tool_frame="panda_hand", locked_joints=FINGERS)
    scene = Scene("x", robot, [], Configuration(np.zeros(7)), Configuration(np.zeros(7)))
    with pytest.raises(InputError, match="no file form"):
        scene.to_yaml()
