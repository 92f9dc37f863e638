"""Planner: built once, planned in many times, with answers independent of query order."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from conftest import PLANAR_SCENE

from varplan_pin import Configuration, Planner, Position, load_scene
from varplan_pin.bench.mbm import get_problem, problem_scene
from varplan_pin.scene import plan


def _same(a, b):
    assert a.found == b.found
    assert a.control_points.tobytes() == b.control_points.tobytes()


def test_one_call_plan_is_the_planner():
    scene = load_scene(PLANAR_SCENE)
    alone = plan(scene, seed=0)
    planned = scene.planner().plan(scene.start, scene.goal, seed=0, name=scene.name)
    _same(alone, planned)
    assert alone.scene == planned.scene == scene.name


def test_queries_do_not_depend_on_their_order_planar():
    scene = load_scene(PLANAR_SCENE)
    other_goal = Position(np.array([35.0, -10.0, 0.0]))
    first = Planner(scene.robot, scene.obstacles, scene.options).plan(
        scene.start, scene.goal, seed=3
    )
    planner = Planner(scene.robot, scene.obstacles, scene.options)
    planner.plan(scene.start, other_goal, seed=1)
    planner.plan(other_goal, scene.start, seed=2)
    second = planner.plan(scene.start, scene.goal, seed=3)
    _same(first, second)


@pytest.mark.parametrize("goal_mode", ["pose", "config"])
def test_queries_do_not_depend_on_their_order_mbm(goal_mode):
    scene = problem_scene(get_problem("box", 1), goal_mode)
    other = get_problem("box", 2)
    alone = scene.planner().plan(scene.start, scene.goal, seed=0)
    planner = scene.planner()
    # Another query in the same scene first: the other problem's start, reversed.
    planner.plan(scene.start, Configuration(np.array(other.start)), seed=0)
    again = planner.plan(scene.start, scene.goal, seed=0)
    _same(alone, again)


@pytest.mark.parametrize("goal_mode", ["pose", "config"])
def test_queries_on_the_world_before_the_first_plan_do_not_change_it(goal_mode):
    """A plan answers as a new world would even when the caller queried it first."""
    scene = problem_scene(get_problem("box", 1), goal_mode)
    alone = scene.planner().plan(scene.start, scene.goal, seed=0)
    planner = scene.planner()
    q = np.array(get_problem("box", 2).start)
    planner.world.distances(np.array([q, scene.start.fixed_configuration]))
    _same(alone, planner.plan(scene.start, scene.goal, seed=0))


def test_a_robot_builds_its_own_geometry_once_for_every_scene():
    """Two scenes of one robot share its self pairs and levers; the pairs are the same."""
    from varplan_pin.geometry.world import CollisionWorld

    a = problem_scene(get_problem("box", 1), "pose")
    b = problem_scene(get_problem("bookshelf_small", 1), "pose")
    assert a.robot is b.robot
    world_a = CollisionWorld(a.robot, a.obstacles)
    cached = dict(a.robot.geometry_cache)
    world_b = CollisionWorld(b.robot, b.obstacles)
    assert a.robot.geometry_cache == cached  # reused, not rebuilt
    nr = world_a.num_robot_geometries
    self_a = world_a.pairs[world_a.pairs[:, 1] < nr]
    self_b = world_b.pairs[world_b.pairs[:, 1] < nr]
    np.testing.assert_array_equal(self_a, self_b)
    assert world_b.num_pairs == len(self_b) + nr * (len(world_b.opt_model.geometryObjects) - nr)
    # Pair k is the same pair in both geometry models and in every (..., P) array.
    for model in (world_b.opt_model, world_b.exact_model):
        in_model = [[p.first, p.second] for p in model.collisionPairs]
        np.testing.assert_array_equal(in_model, world_b.pairs)


def test_a_scene_pickles_and_plans_the_same():
    scene = load_scene(PLANAR_SCENE)
    copy = pickle.loads(pickle.dumps(scene))
    _same(plan(scene, seed=0), plan(copy, seed=0))


def test_concurrent_plans_on_one_planner_answer_as_sequential_ones():
    """Four threads planning on one Planner get the sequential answers, bit for bit.

    Plans for one robot hold its lock (Coal and Pinocchio data are not
    shared between threads), so each answers as if planned alone.
    """
    import threading

    scene = problem_scene(get_problem("box", 1), "pose")
    other = problem_scene(get_problem("box", 2), "config")
    queries = [
        (scene.start, scene.goal, 0),
        (scene.start, other.goal, 1),
        (other.start, scene.goal, 2),
        (scene.start, scene.goal, 3),
    ] * 2
    sequential = [scene.planner().plan(s, g, seed=k) for s, g, k in queries]
    planner = scene.planner()
    answers: list = [None] * len(queries)
    errors: list = []
    start = threading.Barrier(4)

    def worker(indices: list[int]) -> None:
        try:
            start.wait()
            for i in indices:
                s, g, k = queries[i]
                answers[i] = planner.plan(s, g, seed=k)
        except Exception as exc:  # noqa: BLE001  reported below, with its thread
            errors.append(exc)

    threads = [
        threading.Thread(target=worker, args=(list(range(t, len(queries), 4)),)) for t in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for alone, threaded in zip(sequential, answers, strict=True):
        _same(alone, threaded)
        assert alone.metrics == threaded.metrics
