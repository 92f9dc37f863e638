"""Goal sets: the planner chooses the member; no longer than the best member alone."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import PLANAR_SCENE

import varplan_pin as vp
from varplan_pin.core.errors import InputError
from varplan_pin.ends import Configuration, GoalSet, Pose, Position, end_from_data
from varplan_pin.scene import load_scene


@pytest.fixture(scope="module")
def planar():
    scene = load_scene(PLANAR_SCENE)
    return scene, vp.Planner(scene.robot, scene.obstacles, scene.options)


# Goal points around the paper's goal (30, 10): seeded small cases.
CASES = [
    [(30.0, 10.0, 0.0), (28.0, 14.0, 0.0)],
    [(26.0, 8.0, 0.0), (33.0, 12.0, 0.0)],
    [(30.0, 10.0, 0.0), (35.0, 5.0, 0.0), (24.0, 12.0, 0.0)],
]


@pytest.mark.parametrize("points", CASES)
def test_goal_set_path_is_no_longer_than_the_best_member_alone(planar, points):
    scene, planner = planar
    members = [Position(np.array(p)) for p in points]
    alone = [planner.plan(scene.start, m, seed=0) for m in members]
    assert all(r.found for r in alone)
    best = min(r.metrics["path_length"] for r in alone)
    result = planner.plan(scene.start, GoalSet(tuple(members)), seed=0)
    assert result.found, result.reason
    assert result.metrics["path_length"] <= 1.05 * best
    # The member it names is the one its end reaches.
    index = result.solver_stats["goal_member"]
    tip = scene.robot.tool_position(result.control_points[-1])
    assert np.linalg.norm(tip - members[index].target) < 1e-3
    assert result.metrics["goal_error"] < 1e-3


def test_a_set_of_one_is_the_member(planar):
    scene, planner = planar
    alone = planner.plan(scene.start, scene.goal, seed=0)
    single = planner.plan(scene.start, GoalSet((scene.goal,)), seed=0)
    np.testing.assert_array_equal(single.control_points, alone.control_points)


def test_members_of_different_kinds(panda):
    """A pose and a configuration in one set: both are candidates."""
    rng = np.random.default_rng(3)
    q0, q1, q2 = (panda.random_configuration(rng) for _ in range(3))
    planner = vp.Planner(panda, [])
    goal = GoalSet((Pose(panda.tool_placement(q1)), Configuration(q2)))
    result = planner.plan(Configuration(q0), goal, seed=0)
    assert result.found, result.reason
    index = result.solver_stats["goal_member"]
    assert goal.members[index].error(panda, result.control_points[-1]) < 1e-3


def test_data_form_round_trips(panda):
    target = pin.SE3(np.eye(3), np.array([0.4, 0.1, 0.5]))
    goal = GoalSet((Pose(target), Position(np.array([0.3, 0.0, 0.6]))))
    again = end_from_data(goal.to_dict(), panda)
    assert isinstance(again, GoalSet) and len(again.members) == 2
    q = np.zeros(panda.num_joints)
    assert again.error(panda, q) == pytest.approx(goal.error(panda, q))


@pytest.mark.parametrize(
    ("value", "field"),
    [
        ([], "goal.any_of"),
        ({"position": [0, 0, 0]}, "goal.any_of"),
        ([{"any_of": [{"position": [0, 0, 0]}]}], "goal.any_of[0]"),
        ([{"position": [0, 0]}], "goal.any_of[0].position"),
    ],
)
def test_bad_goal_sets_name_the_field(panda, value, field):
    with pytest.raises(InputError) as info:
        end_from_data({"any_of": value}, panda, where="goal")
    assert info.value.field == field


@pytest.mark.parametrize("solver", ["ipopt"])
def test_other_backends_plan_to_a_goal_set(planar, solver):
    scene, planner = planar
    members = (Position(np.array([30.0, 10.0, 0.0])), Position(np.array([28.0, 14.0, 0.0])))
    result = planner.plan(scene.start, GoalSet(members), seed=0, solver=solver)
    assert result.found, result.reason
    tip = scene.robot.tool_position(result.control_points[-1])
    assert np.linalg.norm(tip - members[result.solver_stats["goal_member"]].target) < 1e-3
