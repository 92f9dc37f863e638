"""Path constraints: the axis cone's gradient, its certification, and plans that keep it."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT, random_configurations

import varplan_pin as vp
from varplan_pin.constraints import AxisCone, path_constraints_from_data
from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.errors import InputError
from varplan_pin.geometry.verification import certify_path_constraint, verify_path
from varplan_pin.geometry.world import CollisionWorld

CARRY = ROOT / "scenes" / "carry_upright.yaml"


def test_gradient_matches_finite_differences(panda):
    cone = AxisCone(axis=(0.2, 0.0, 1.0), direction=(0.0, 0.3, -1.0), half_angle=0.3)
    qs = random_configurations(panda, 4, 5)
    g, grads = cone.values_and_gradients(panda, qs)
    step = 1e-6
    for q, row in zip(qs, grads, strict=True):
        fd = [
            (cone.values_and_gradients(panda, q + step * e)[0][0]
             - cone.values_and_gradients(panda, q - step * e)[0][0]) / (2 * step)
            for e in np.eye(panda.num_joints)
        ]  # fmt: skip
        np.testing.assert_allclose(row, fd, atol=1e-7)
    # g <= 0 exactly when the tilt is within the half-angle.
    tilt = cone.tilt(panda, qs)
    np.testing.assert_array_equal(g <= 0, tilt <= 0.3)


def test_a_violation_between_two_samples_is_caught(panda):
    """A path whose ends hold the cone and whose middle tilts past it."""
    rng = np.random.default_rng(0)
    q0 = random_configurations(panda, 11, 1)[0]
    cone_axis = panda.tool_placement(q0).rotation[:, 2]
    q_mid = q0.copy()
    q_mid[5] += 0.9  # the wrist tilts the hand
    tilt_mid = np.arccos(np.clip(panda.tool_placement(q_mid).rotation[:, 2] @ cone_axis, -1, 1))
    assert tilt_mid > 0.3
    cone = AxisCone(direction=tuple(cone_axis), half_angle=0.2, tolerance=0.01)
    points = np.array([q0, q0, q_mid, q0, q0]) + 1e-9 * rng.normal(size=(5, panda.num_joints))
    path = BSplinePath(points, 4)
    ends = np.array([0.0, 1.0])
    assert np.all(cone.margins(panda, path(ends)) >= 0)  # the two samples hold it
    s, margins, violated, complete = certify_path_constraint(panda, cone, path, ends)
    assert complete and violated.size
    assert np.all(np.abs(violated - 0.5) < 0.4)
    world = CollisionWorld(panda, [])
    ver = verify_path(world, path, 0.05, panda.lower, panda.upper, path_constraints=(cone,))
    assert not ver.constraints_hold and ver.violated_s.size


def test_certification_agrees_with_a_dense_check(panda):
    """Above the path's largest tilt the constraint is certified; below it, violated."""
    q0 = random_configurations(panda, 12, 1)[0]
    q1 = q0 + np.array([0.8, -0.3, 0.2, 0.3, -0.4, 0.5, 0.6])
    path = BSplinePath(np.linspace(q0, q1, 6), 4)
    direction = tuple(panda.tool_placement(q0).rotation[:, 2])
    probe = AxisCone(direction=direction, half_angle=np.pi)
    worst = float(np.max(probe.tilt(panda, path(np.linspace(0.0, 1.0, 4001)))))
    assert 0.1 < worst < 3.0
    ends = np.array([0.0, 1.0])
    holds = AxisCone(direction=direction, half_angle=worst + 0.05, tolerance=0.0)
    _, _, violated, complete = certify_path_constraint(panda, holds, path, ends)
    assert complete and violated.size == 0
    fails = AxisCone(direction=direction, half_angle=worst - 0.05, tolerance=0.01)
    _, _, violated, complete = certify_path_constraint(panda, fails, path, ends)
    assert complete and violated.size


def test_carry_upright_keeps_the_tray_level():
    scene = vp.load_scene(CARRY)
    assert any(g.name == "tray" for g in scene.robot.collision_model.geometryObjects)
    result = vp.plan(scene, seed=0)
    assert result.found, result.reason
    (stats,) = result.solver_stats["path_constraints"]
    cone = scene.path_constraints[0]
    assert stats["holds"] and stats["max"] <= cone.half_angle + cone.tolerance
    # An independent dense check of the tilt.
    tilt = cone.tilt(scene.robot, result.path(np.linspace(0.0, 1.0, 4001)))
    assert np.max(tilt) <= cone.half_angle + cone.tolerance + 1e-6


def test_scene_round_trips_with_its_constraint_and_payload(tmp_path):
    scene = vp.load_scene(CARRY)
    again_path = tmp_path / "again.yaml"
    again_path.write_text(scene.to_yaml())
    again = vp.load_scene(again_path)
    assert [c.to_dict() for c in again.path_constraints] == [
        c.to_dict() for c in scene.path_constraints
    ]
    assert [o.name for o in again.attached] == ["tray"]


@pytest.mark.parametrize(
    ("item", "field"),
    [
        ({"axis_cone": {"half_angle": 0.0}}, "path_constraints[0].axis_cone.half_angle"),
        ({"axis_cone": {"half_angle": 4.0}}, "path_constraints[0].axis_cone.half_angle"),
        (
            {"axis_cone": {"half_angle": 0.1, "axis": [0, 0, 0]}},
            "path_constraints[0].axis_cone.axis",
        ),
        (
            {"axis_cone": {"half_angle": 0.1, "direction": [float("nan"), 0, 1]}},
            "path_constraints[0].axis_cone.direction[0]",
        ),
        (
            {"axis_cone": {"half_angle": 0.1, "tolerance": -1}},
            "path_constraints[0].axis_cone.tolerance",
        ),
        ({"upright": {}}, "path_constraints[0]"),
    ],
)
def test_bad_path_constraints_name_the_field(item, field):
    with pytest.raises(InputError) as info:
        path_constraints_from_data([item])
    assert info.value.field == field
