"""CollisionWorld composes its parts: they share one model and one workspace."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pinocchio as pin
from conftest import SPATIAL_TABLE, dh_robot, random_configurations, spatial_obstacles

from varplan_pin.geometry.world import CollisionWorld

GEOMETRY = Path(__file__).resolve().parents[2] / "varplan_pin" / "geometry"
PARTS = ("collision_model", "workspace", "broad_phase", "distances", "certification", "world")


def _world():
    return CollisionWorld(dh_robot(SPATIAL_TABLE), spatial_obstacles())


def test_parts_share_the_model_and_the_workspace():
    world = _world()
    for part in (world.broad_phase, world.signed_distances, world.certifier):
        assert part.geometry is world.geometry
        assert part.workspace is world.workspace
    assert world.model is world.geometry.model is world.robot.model
    assert world.pairs is world.geometry.pairs


def test_replaced_data_and_batch_reach_every_part():
    world = _world()
    data, opt_data = world.model.createData(), world.opt_data
    world.data = data
    assert world.workspace.data is data and world.opt_data is opt_data
    world._batch = None
    assert world.geometry.batch is None and world.distance_queries == "python loop"
    q = random_configurations(world.robot, 3, 1)[0]
    world.certifier.clearance_bounds(q, np.full(world.num_pairs, np.inf))
    np.testing.assert_array_equal(np.asarray(data.oMi[1].homogeneous), _fk(world, q))


def _fk(world, q):
    fresh = world.model.createData()
    pin.forwardKinematics(world.model, fresh, q)
    return np.asarray(fresh.oMi[1].homogeneous)


def test_world_and_parts_answer_the_same():
    world = _world()
    qs = random_configurations(world.robot, 4, 12)
    twin = _world()
    values, grads = world.distances(qs, 0.5)
    part_values, part_grads = twin.signed_distances.distances(qs, 0.5)
    assert values.tobytes() == part_values.tobytes() and grads.tobytes() == part_grads.tobytes()
    assert [world.in_collision(q) for q in qs] == [twin.broad_phase.in_collision(q) for q in qs]


def test_no_class_is_over_300_lines():
    for name in PARTS:
        tree = ast.parse((GEOMETRY / f"{name}.py").read_text())
        for node in tree.body:
            if isinstance(node, ast.ClassDef):
                assert node.end_lineno - node.lineno < 300, (name, node.name)
