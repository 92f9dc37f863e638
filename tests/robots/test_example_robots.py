"""Every robot of example-robot-data that varplan_pin offers loads and is plannable."""

from __future__ import annotations

import numpy as np
import pytest

from varplan_pin.core.errors import InputError
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots.example_robots import EXAMPLE_ROBOTS, load_example_robot, robots_folder
from varplan_pin.robots.robot import TOOL_FRAME_NAME

# Planned degrees of freedom: the arm joints only (grippers are locked).
EXPECTED_DOF = {
    "panda": 7,
    "ur3": 6,
    "ur5": 6,
    "ur10": 6,
    "kinova": 6,
    "xarm7": 7,
    "z1": 6,
}

_cache: dict = {}


def robot_named(name: str):
    if name not in _cache:
        _cache[name] = load_example_robot(name)
    return _cache[name]


@pytest.fixture(params=sorted(EXAMPLE_ROBOTS), scope="module")
def name(request):
    return request.param


def test_every_entry_has_an_expected_dof():
    """A new entry must be added to EXPECTED_DOF above (so that it is checked)."""
    assert set(EXPECTED_DOF) == set(EXAMPLE_ROBOTS)


def test_files_of_every_entry_exist(name):
    entry = EXAMPLE_ROBOTS[name]
    assert (robots_folder() / entry.urdf).is_file()
    if entry.srdf is not None:
        assert (robots_folder() / entry.srdf).is_file()


def test_loads_with_expected_dof(name):
    robot = robot_named(name)
    assert robot.name == name
    assert robot.model.nq == robot.model.nv == EXPECTED_DOF[name]
    assert robot.num_joints == EXPECTED_DOF[name]
    assert len(robot.joint_names) == EXPECTED_DOF[name]
    assert np.all(np.isfinite(robot.lower)) and np.all(np.isfinite(robot.upper))
    assert np.all(robot.lower < robot.upper)


def test_tool_frame_exists(name):
    robot = robot_named(name)
    entry = EXAMPLE_ROBOTS[name]
    assert robot.tool_frame == entry.tool_frame
    assert robot.model.existFrame(entry.tool_frame)
    assert robot.model.existFrame(TOOL_FRAME_NAME)


def test_tool_position_and_jacobian_are_finite(name):
    robot = robot_named(name)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = robot.random_configuration(rng)
        assert robot.within_limits(q)
        x = robot.tool_position(q)
        assert x.shape == (3,) and np.all(np.isfinite(x))
        jac = robot.tool_jacobian(q)
        assert jac.shape == (6, robot.num_joints) and np.all(np.isfinite(jac))
        # The tool is within the chain's reach of the first joint.
        first_joint = robot.data.oMi[1].translation
        assert np.linalg.norm(x - first_joint) <= robot.reach + 1e-9


def test_tool_moves_with_the_joints(name):
    """Not every joint is idle: the tool Jacobian has full positional rank somewhere."""
    robot = robot_named(name)
    q = robot.random_configuration(np.random.default_rng(1))
    assert np.linalg.matrix_rank(robot.tool_jacobian(q)[:3], tol=1e-6) == 3


def test_collision_pairs_exist_and_some_configuration_is_free(name):
    robot = robot_named(name)
    world = CollisionWorld(robot, [])
    assert world.num_pairs > 0
    assert all(info.self_collision for info in world.pair_info)
    # No pair is in permanent contact: a few random configurations suffice to find a free one.
    rng = np.random.default_rng(2)
    free = [not world.in_collision(robot.random_configuration(rng)) for _ in range(30)]
    assert any(free)


def test_panda_fingers_are_locked():
    robot = robot_named("panda")
    assert robot.num_joints == 7
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert not any("finger" in joint for joint in robot.joint_names)
    # Their geometry is still there, carried by the last arm joint.
    names = [g.name for g in robot.collision_model.geometryObjects]
    assert any("finger" in n for n in names)


def test_panda_srdf_pairs_are_disabled():
    robot = robot_named("panda")
    # Declared "Never" in the SRDF, and not adjacent.
    assert ("panda_link0_0", "panda_link2_0") in robot.disabled_pairs
    world = CollisionWorld(robot, [])
    checked = {(p.name_a, p.name_b) for p in world.pair_info}
    assert ("panda_link0_0", "panda_link2_0") not in checked


def test_tool_frame_and_offset_can_be_overridden():
    robot = load_example_robot("ur5", tool_offset=(0.0, 0.0, 0.1))
    default = robot_named("ur5")
    q = default.random_configuration(np.random.default_rng(4))
    placement = default.tool_placement(q)
    np.testing.assert_allclose(
        robot.tool_position(q), placement.act(np.array([0.0, 0.0, 0.1])), atol=1e-12
    )


def test_unknown_tool_frame_is_an_input_error():
    with pytest.raises(InputError, match="no_such_frame"):
        load_example_robot("ur5", tool_frame="no_such_frame")


def test_unknown_name_lists_the_available_robots():
    with pytest.raises(InputError) as info:
        load_example_robot("pandas")
    message = str(info.value)
    assert "pandas" in message
    for name in EXAMPLE_ROBOTS:
        assert name in message
