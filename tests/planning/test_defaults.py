"""One set of defaults: every shipped robot and scene plans with the library's options alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import ROBOTS

import varplan_pin as vp
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots.dh import chain_to_robot, load_dh_file
from varplan_pin.robots.example_robots import EXAMPLE_ROBOTS, load_example_robot
from varplan_pin.scene import packaged_scenes


def _free_configurations(robot, world, rng, count):
    found = []
    while len(found) < count:
        q = robot.random_configuration(rng)
        if not world.in_collision(q):
            found.append(q)
    return found


def _plans_with_defaults(robot):
    """A start configuration and a goal tool position, both collision-free, planned."""
    world = CollisionWorld(robot, [])
    rng = np.random.default_rng(7)
    q_start, q_goal = _free_configurations(robot, world, rng, 2)
    planner = vp.Planner(robot, [])
    assert planner.options == vp.PlannerOptions()
    goal = vp.Position(robot.tool_position(q_goal))
    return planner.plan(vp.Configuration(q_start), goal, seed=0)


@pytest.mark.parametrize("name", sorted(p.name for p in ROBOTS.glob("*.yaml")))
def test_dh_robots_plan_with_the_defaults(name):
    result = _plans_with_defaults(chain_to_robot(load_dh_file(ROBOTS / name)))
    assert result.found, result.reason
    assert result.metrics["min_distance"] > 0  # self-collision pairs, certified


@pytest.mark.parametrize("name", sorted(EXAMPLE_ROBOTS))
def test_example_robots_plan_with_the_defaults(name):
    result = _plans_with_defaults(load_example_robot(name))
    assert result.found, result.reason
    assert result.metrics["min_distance"] > 0  # self-collision pairs, certified


@pytest.mark.parametrize("name", list(packaged_scenes()))
def test_packaged_scenes_plan_with_the_defaults(name):
    """The packaged scenes (the paper's and the others) with their planner
    options dropped (time limit kept)."""
    scene = vp.load_scene(name)
    defaults = vp.PlannerOptions(time_limit=scene.options.time_limit)
    result = vp.plan(dataclasses.replace(scene, options=defaults))
    assert result.found, result.reason
