"""Random scenes and DH chains: a verified path or a clear failure, never an exception."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Position
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.geometry.verification import verify_path
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots.dh import chain_from_dict, chain_to_robot
from varplan_pin.scene import Scene, plan


@st.composite
def random_scenes(draw):
    num_links = draw(st.integers(2, 5))
    lengths = draw(st.lists(st.floats(0.3, 1.5), min_size=num_links, max_size=num_links))
    spatial = draw(st.booleans())
    joints = [
        {"a": a, "alpha": (np.pi / 2 if (spatial and i % 2 == 0) else 0.0)}
        for i, a in enumerate(lengths)
    ]
    robot = chain_to_robot(chain_from_dict({"width": draw(st.floats(0.02, 0.2)), "joints": joints}))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    obstacles = []
    reach = sum(lengths)
    for i in range(draw(st.integers(0, 4))):
        centre = rng.uniform(-reach, reach, 3) * [1, 1, 0.5 if spatial else 0.0]
        size = float(rng.uniform(0.05, 0.3 * reach))
        if rng.random() < 0.5:
            obstacles.append(
                Obstacle(f"s{i}", "sphere", {"radius": size}, pin.SE3(np.eye(3), centre))
            )
        else:
            obstacles.append(
                Obstacle(f"b{i}", "box", {"size": [size] * 3}, pin.SE3(np.eye(3), centre))
            )
    q0, q1 = robot.random_configuration(rng), robot.random_configuration(rng)
    return Scene(
        name="random",
        robot=robot,
        obstacles=obstacles,
        start=Position(robot.tool_position(q0)),
        goal=Position(robot.tool_position(q1)),
        options=PlannerOptions(
            clearance=0.01, activation_distance=0.2, time_limit=8.0, max_restarts=1
        ),
    )


@settings(
    max_examples=12,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(scene=random_scenes())
def test_random_scene_gives_a_verified_path_or_a_clear_failure(scene):
    result = plan(scene, seed=0)
    assert isinstance(result.reason, str)
    # The time limit holds, with a margin for the final verification.
    assert result.timing["total_s"] < scene.options.time_limit + 10.0
    if not result.found:
        assert result.reason
        return
    robot = scene.robot
    world = CollisionWorld(robot, scene.obstacles)
    check = verify_path(world, result.path, 0.01, robot.lower, robot.upper)
    assert check.collision_free and check.within_limits
    assert np.all(result.control_points >= robot.lower - 1e-9)
    assert np.all(result.control_points <= robot.upper + 1e-9)
    assert scene.start.position_error(robot, result.control_points[0]) < 1e-3
    assert scene.goal.position_error(robot, result.control_points[-1]) < 1e-3


def test_random_configuration_draws_what_generator_uniform_draws(panda):
    """The cheaper formula gives rng.uniform's samples, bit for bit, and the same stream."""
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    for _ in range(500):
        np.testing.assert_array_equal(
            panda.random_configuration(a), b.uniform(panda.lower, panda.upper)
        )
    assert a.random() == b.random()
