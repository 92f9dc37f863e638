"""Task-space regions: residuals, Jacobians, the optimum inside, data form and bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import PLANAR_SCENE, random_configurations

import varplan_pin as vp
from varplan_pin.core.errors import InputError
from varplan_pin.ends import Configuration, Region, end_from_data
from varplan_pin.scene import load_scene


def _regions(robot, q):
    """One region of every kind around the tool placement at ``q``, offset so
    that ``q`` is outside each (the hinge is active)."""
    tool = robot.tool_placement(q)
    moved = pin.SE3(pin.rpy.rpyToMatrix(0.4, -0.3, 0.5) @ tool.rotation, tool.translation + 0.2)
    return {
        "exact": Region(moved),
        "ball": Region(moved, position="ball", radius=0.05, orientation="free"),
        "box": Region(moved, position="box", half_extents=(0.02, 0.05, 0.01), orientation="free"),
        "free_axis": Region(moved, orientation="free_axis", axis=(0.0, 0.0, 1.0)),
        "cone": Region(moved, orientation="cone", axis=(0.0, 0.6, 0.8), half_angle=0.1),
    }


@pytest.mark.parametrize("kind", ["exact", "ball", "box", "free_axis", "cone"])
def test_jacobian_matches_finite_differences(panda, kind):
    for q in random_configurations(panda, 3, 4):
        region = _regions(panda, q)[kind]
        h, jac = region.residual_and_jacobian(panda, q)
        assert h.shape == (region.size,) and jac.shape == (region.size, panda.num_joints)
        assert np.linalg.norm(h) > 1e-3  # outside: the derivative is not the zero of the inside
        step = 1e-6
        fd = np.column_stack(
            [
                (region.residual(panda, q + step * e) - region.residual(panda, q - step * e))
                / (2 * step)
                for e in np.eye(panda.num_joints)
            ]
        )
        np.testing.assert_allclose(jac, fd, atol=1e-6)


def test_residual_is_zero_inside_and_the_distance_outside(panda):
    q = random_configurations(panda, 5, 1)[0]
    tool = panda.tool_placement(q)
    inside = Region(tool, position="ball", radius=0.1, orientation="free")
    assert np.all(inside.residual(panda, q) == 0.0) and inside.error(panda, q) == 0.0
    # 0.3 m from the centre of a 0.1 m ball: 0.2 m from the region.
    far = pin.SE3(tool.rotation, tool.translation + np.array([0.3, 0.0, 0.0]))
    ball = Region(far, position="ball", radius=0.1, orientation="free")
    assert ball.position_error(panda, q) == pytest.approx(0.2)
    # A cone of 0.2 rad around an axis 0.5 rad from the tool's: 0.3 rad away.
    tilted = pin.SE3(tool.rotation @ pin.rpy.rpyToMatrix(0.5, 0.0, 0.0), tool.translation)
    cone = Region(tilted, orientation="cone", axis=(0.0, 0.0, 1.0), half_angle=0.2)
    assert cone.residual(panda, q)[-1] == pytest.approx(0.3)
    # Rotation about the free axis changes nothing.
    spun = pin.SE3(tool.rotation @ pin.rpy.rpyToMatrix(0.0, 0.0, 1.3), tool.translation)
    free = Region(spun, orientation="free_axis", axis=(0.0, 0.0, 1.0))
    assert free.error(panda, q) < 1e-12


def test_a_region_containing_the_unconstrained_optimum_gives_it(planar3):
    """From a fixed start, a goal region holding the start's tool point: no motion."""
    q0 = np.array([0.3, -0.5, 0.8])
    tool = planar3.tool_placement(q0)
    centre = pin.SE3(np.eye(3), tool.translation + np.array([0.1, 0.05, 0.0]))
    goal = Region(centre, position="ball", radius=0.3, orientation="free")
    result = vp.Planner(planar3, []).plan(Configuration(q0), goal, seed=0)
    assert result.found, result.reason
    assert result.metrics["path_length"] < 1e-3
    np.testing.assert_allclose(result.control_points[-1], q0, atol=1e-3)


@pytest.mark.parametrize("solver", ["al", "ipopt"])
def test_both_backends_plan_to_a_region_among_obstacles(solver):
    scene = load_scene(PLANAR_SCENE)
    centre = pin.SE3(np.eye(3), scene.goal.target)
    goal = Region(centre, position="ball", radius=1.5, orientation="free")
    result = vp.Planner(scene.robot, scene.obstacles, scene.options).plan(
        scene.start, goal, seed=0, solver=solver
    )
    assert result.found, result.reason
    assert result.metrics["goal_error"] < 1e-3  # the distance to the region
    tip = scene.robot.tool_position(result.control_points[-1])
    assert np.linalg.norm(tip - scene.goal.target) <= 1.5 + 1e-3


def test_data_form_round_trips(panda):
    q = random_configurations(panda, 9, 1)[0]
    for region in _regions(panda, q).values():
        again = end_from_data(region.to_dict(), panda)
        assert isinstance(again, Region)
        np.testing.assert_allclose(again.residual(panda, q), region.residual(panda, q), atol=1e-12)


REGION = {"xyz": [0.4, 0.0, 0.5]}


@pytest.mark.parametrize(
    ("value", "field"),
    [
        ({**REGION, "position": {"ball": -0.1}}, "goal.region.position.ball"),
        ({**REGION, "position": {"ball": 0}}, "goal.region.position.ball"),
        ({**REGION, "position": {"box": [0.1, -0.1, 0.0]}}, "goal.region.position.box"),
        ({**REGION, "position": {"sphere": 1}}, "goal.region.position"),
        ({**REGION, "orientation": {"free_axis": [0, 0, 0]}}, "goal.region.orientation.free_axis"),
        (
            {**REGION, "orientation": {"free_axis": [float("nan"), 0, 1]}},
            "goal.region.orientation.free_axis[0]",
        ),
        (
            {**REGION, "orientation": {"cone": {"axis": "z", "half_angle": 0.0}}},
            "goal.region.orientation.cone.half_angle",
        ),
        (
            {**REGION, "orientation": {"cone": {"axis": "z", "half_angle": 3.2}}},
            "goal.region.orientation.cone.half_angle",
        ),
        ({**REGION, "orientation": {"cone": {"axis": "w", "half_angle": 0.1}}}, None),
        ({**REGION, "orientation": "sideways"}, "goal.region.orientation"),
    ],
)
def test_bad_regions_name_the_field(panda, value, field):
    with pytest.raises(InputError) as info:
        end_from_data({"region": value}, panda, where="goal")
    if field is not None:
        assert info.value.field == field
    assert "\n" not in str(info.value)
