"""Allowed contacts with obstacles (``touch_links``): a robot base standing on a table,
in Python and in scene files, and the world's report of what it does not check."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml

from varplan_pin import Configuration, InputError, Obstacle, Planner, Robot, Scene
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots import pairs as rules
from varplan_pin.robots.example_robots import EXAMPLE_ROBOTS, load_example_robot, robots_folder
from varplan_pin.scene import load_scene

# A UR5 standing on a table: the table's top (z = 5 mm) is 8 mm into the base mesh
# (which starts at z = -3 mm), and clear of every other link with the arm up.
TABLE_AT = pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.045]))
TABLE_SIZE = [0.6, 0.6, 0.1]
START = [0.0, -1.57, 0.0, -1.57, 0.0, 0.0]
GOAL = [1.5, -1.2, 0.8, -1.57, 0.5, 0.0]


@pytest.fixture(scope="module")
def ur5():
    return load_example_robot("ur5")


def test_base_on_table_plans_only_when_the_contact_is_allowed(ur5):
    table = Obstacle.box("table", TABLE_SIZE, TABLE_AT)
    refused = Planner(ur5, [table]).plan(Configuration(START), Configuration(GOAL), seed=0)
    assert not refused.found
    assert refused.reason == (
        "start configuration is in collision: 'base_link_0' collides with 'table'"
    )
    allowed_table = Obstacle.box("table", TABLE_SIZE, TABLE_AT, touch_links=["base_link"])
    planner = Planner(ur5, [allowed_table])
    result = planner.plan(Configuration(START), Configuration(GOAL), seed=0)
    assert result.found, result.reason
    # Only the base's pair with the table is dropped; every other link is still checked
    # against it, along the whole verified path.
    world = planner.world
    assert world.skipped_pairs[("base_link_0", "table")] == rules.OBSTACLE_TOUCH_LINK
    obstacle_pairs = [(p.name_a, p.name_b) for p in world.pair_info if not p.self_collision]
    assert len(obstacle_pairs) == world.num_robot_geometries - 1
    assert ("base_link_0", "table") not in obstacle_pairs
    strict = CollisionWorld(ur5, [table])
    assert strict.num_pairs == world.num_pairs + 1
    for q in result.samples:
        hits = strict.colliding_pairs(q)
        assert [(p.name_a, p.name_b) for p in hits] == [("base_link_0", "table")]


def test_the_worlds_skipped_pairs_hold_the_robots_too(ur5):
    table = Obstacle.box("table", TABLE_SIZE, TABLE_AT, touch_links=["base_link"])
    world = CollisionWorld(ur5, [table])
    skipped = world.skipped_pairs
    assert {k: v for k, v in skipped.items() if k[1] != "table"} == ur5.skipped_pairs
    self_checked = [p for p in world.pair_info if p.self_collision]
    assert len(self_checked) == len(ur5.checked_pairs.checked)


def test_unknown_touch_link_in_python_is_an_input_error(ur5):
    table = Obstacle.box("table", TABLE_SIZE, TABLE_AT, touch_links=["base"])
    with pytest.raises(InputError, match=r"obstacle 'table': touch_links \['base'\] are not"):
        Planner(ur5, [table])
    with pytest.raises(ValueError, match="expected link names"):
        Obstacle.box("table", TABLE_SIZE, TABLE_AT, touch_links=[3])


def scene_data(touch_links=None) -> dict:
    table = {"name": "table", "type": "box", "size": TABLE_SIZE, "xyz": [0, 0, -0.045]}
    if touch_links is not None:
        table["touch_links"] = touch_links
    return {
        "name": "ur5_on_table",
        "robot": {"example": "ur5"},
        "attached": [
            {"name": "tray", "type": "box", "size": [0.1, 0.1, 0.01], "xyz": [0, 0, 0.05]},
            {
                "name": "cup",
                "type": "cylinder",
                "radius": 0.03,
                "length": 0.08,
                "xyz": [0, 0, 0.1],
                "touch_links": ["tray", "wrist_3_link"],
            },
        ],
        "obstacles": [table],
        "task": {"start": {"configuration": START}, "goal": {"configuration": GOAL}},
    }


def test_scene_file_touch_links_plan_and_round_trip(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(scene_data(["base_link"])))
    scene = load_scene(path)
    assert scene.obstacles[0].touch_links == ("base_link",)
    assert scene.attached[0].touch_links is None and scene.attached[1].touch_links is not None
    skipped = scene.robot.skipped_pairs
    assert skipped[("cup", "tray")] == rules.PAYLOAD_TOUCH_LINK
    assert skipped[("cup", "wrist_3_link_0")] == rules.PAYLOAD_TOUCH_LINK
    assert skipped[("cup", "ee_link_0")] == rules.RIGID_WITH_PAYLOAD
    assert ("cup", "wrist_2_link_0") in scene.robot.checked_pairs.checked
    assert skipped[("tray", "wrist_2_link_0")] == rules.PAYLOAD_TOUCH_LINK  # the default rule
    result = scene.planner().plan(scene.start, scene.goal, seed=0)
    assert result.found, result.reason
    again = load_scene(_written(scene, tmp_path / "again.yaml"))
    assert again.obstacles[0].touch_links == ("base_link",)
    assert [a.touch_links for a in again.attached] == [a.touch_links for a in scene.attached]
    assert again.robot.skipped_pairs == scene.robot.skipped_pairs
    path.write_text(yaml.safe_dump(scene_data()))
    refused = load_scene(path)
    assert not refused.planner().plan(refused.start, refused.goal, seed=0).found


def _written(scene: Scene, path):
    scene.to_yaml(path)
    return path


def test_a_robot_checking_its_models_own_pairs_has_no_file_form():
    folder = robots_folder()
    urdf = folder / EXAMPLE_ROBOTS["ur5"].urdf
    model, collision, _ = pin.buildModelsFromUrdf(str(urdf), str(folder.parent.parent))
    collision.addCollisionPair(pin.CollisionPair(0, 3))
    robot = Robot.from_pinocchio(model, collision, tool_frame="tool0", urdf=urdf)
    assert robot.pair_rule == "model"
    assert robot.checked_pairs.checked == (("base_link_0", "forearm_link_0"),)
    scene = Scene("s", robot, [], Configuration(START), Configuration(GOAL))
    with pytest.raises(InputError, match="GeometryModel's own collision pairs"):
        scene.to_yaml()
