"""Which self pairs a robot checks: rules on the full model, welded links, SRDF, the
user's own pair list, payload touch links, and the reasons reported for each skip."""

from __future__ import annotations

import functools
import itertools

import coal
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from varplan_pin import Configuration, InputError, Planner, Robot
from varplan_pin.data import robot_file
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots import pairs as rules
from varplan_pin.robots.example_robots import EXAMPLE_ROBOTS, load_example_robot, robots_folder
from varplan_pin.robots.pairs import pair_key

WIDTH, STEP = 0.1, 0.3  # [m] box side and joint spacing of the test chain


def chain_urdf(links: list[str]) -> str:
    """A chain ``base - links[0] - links[1] ...``: revolute joints about y every STEP along z,
    each link a WIDTH x WIDTH box filling 90 % of the way to the next joint."""
    box = (
        f'<collision><origin xyz="0 0 {STEP / 2}"/><geometry>'
        f'<box size="{WIDTH} {WIDTH} {0.9 * STEP}"/></geometry></collision>'
    )
    parts = [
        '<robot name="chain"><link name="base"><collision><origin xyz="0 0 -0.05"/>'
        '<geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>'
    ]
    parent, offset = "base", 0.0
    for i, link in enumerate(links, start=1):
        parts.append(f'<link name="{link}">{box}</link>')
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="{link}"/>'
            f'<origin xyz="0 0 {offset}"/><axis xyz="0 1 0"/>'
            f'<limit lower="-3.2" upper="3.2" effort="1" velocity="1"/></joint>'
        )
        parent, offset = link, STEP
    parts.append(
        f'<link name="tip"/><joint name="tip_joint" type="fixed"><parent link="{parent}"/>'
        f'<child link="tip"/><origin xyz="0 0 {STEP}"/></joint></robot>'
    )
    return "".join(parts)


LINKS = [
    "arm_1",
    "arm_2",
    "arm_3",
    "arm_4",
]  # names ending in _<digits>, like Pinocchio's geometries


def folded_chain(**kwargs) -> Robot:
    """The chain with j2 and j3 locked at pi: arm_2 folds down onto arm_1, arm_3 back up
    along it (arm_1 and arm_3 overlap, welded); arm_4 is planned again on top."""
    return Robot.from_urdf_string(
        chain_urdf(LINKS),
        name="chain",
        tool_frame="tip",
        locked_joints={"j2": np.pi, "j3": np.pi},
        **kwargs,
    )


example = functools.cache(load_example_robot)


def old_rule(robot: Robot) -> set[tuple[str, str]]:
    """The former rule, same or parent/child joints of the *planned* model (to compare)."""
    geoms = list(robot.collision_model.geometryObjects)
    parents = robot.model.parents
    return {
        pair_key(a.name, b.name)
        for a, b in itertools.combinations(geoms, 2)
        if a.parentJoint == b.parentJoint
        or parents[a.parentJoint] == b.parentJoint
        or parents[b.parentJoint] == a.parentJoint
    }


# ------------------------------------------------------------ UR10, elbow locked
@pytest.fixture(scope="module")
def ur10_elbow_locked() -> Robot:
    folder = robots_folder()
    return Robot.from_urdf_file(
        folder / EXAMPLE_ROBOTS["ur10"].urdf,
        tool_frame="tool0",
        package_dirs=[str(folder.parent.parent)],
        locked_joints={"elbow_joint": 3.0},
    )


def test_ur10_shoulder_and_forearm_are_checked_when_the_elbow_is_locked(ur10_elbow_locked):
    robot = ur10_elbow_locked
    key = pair_key("shoulder_link_0", "forearm_link_0")
    # Two joints apart on the real robot; neighbours in the planned model (the old rule's mistake).
    assert key in old_rule(robot)
    assert key in robot.checked_pairs.checked
    assert key not in robot.disabled_pairs


def test_ur10_shoulder_inside_forearm_is_reported_and_the_path_fails(ur10_elbow_locked):
    robot = ur10_elbow_locked
    q = np.zeros(robot.num_joints)
    # Independent check, without Coal: trimesh reads the two meshes, the full model
    # (elbow at 3.0 rad) places them, and forearm vertices lie inside the closed shoulder mesh.
    folder = robots_folder()
    full, geoms, _ = pin.buildModelsFromUrdf(
        str(folder / EXAMPLE_ROBOTS["ur10"].urdf), str(folder.parent.parent)
    )
    q_full = pin.neutral(full)
    q_full[full.joints[full.getJointId("elbow_joint")].idx_q] = 3.0
    data, gdata = full.createData(), geoms.createData()
    pin.updateGeometryPlacements(full, data, geoms, gdata, q_full)
    placed = {}
    for i, geom in enumerate(geoms.geometryObjects):
        if geom.name in ("shoulder_link_0", "forearm_link_0"):
            mesh = trimesh.load(geom.meshPath, force="mesh")
            mesh.apply_scale(geom.meshScale)
            mesh.apply_transform(gdata.oMg[i].homogeneous)
            placed[geom.name] = mesh
    assert placed["shoulder_link_0"].is_watertight
    assert placed["shoulder_link_0"].contains(placed["forearm_link_0"].vertices).sum() > 10

    # The planner's world reports the contact all along a straight path (the forearm,
    # folded back by 3 rad, stays inside the shoulder whatever the other joints do)...
    world = CollisionWorld(robot, [])
    goal = np.full(robot.num_joints, 0.5)
    for s in np.linspace(0.0, 1.0, 11):
        hits = {pair_key(p.name_a, p.name_b) for p in world.colliding_pairs((1 - s) * q + s * goal)}
        assert pair_key("shoulder_link_0", "forearm_link_0") in hits
    # ... so that path cannot be found.
    result = Planner(robot, []).plan(Configuration(q), Configuration(goal), seed=0)
    assert not result.found
    assert result.reason.startswith("start configuration is in collision")


# ------------------------------------------------------------------- the rules
def test_folded_chain_rules_on_the_full_model():
    robot = folded_chain()
    checked = set(robot.checked_pairs.checked)
    skipped = robot.checked_pairs.skipped
    g = {link: f"{link}_0" for link in ["base", *LINKS]}
    # Same or parent/child joints of the full model.
    for a, b in [("base", "arm_1"), ("arm_1", "arm_2"), ("arm_2", "arm_3"), ("arm_3", "arm_4")]:
        assert skipped[pair_key(g[a], g[b])] == rules.ADJACENT
    # arm_1 and arm_3: only locked joints between them.
    assert skipped[pair_key(g["arm_1"], g["arm_3"])] == "welded by locked joints j2, j3"
    # Two joints apart on the full model: checked, though neighbours in the planned one.
    for a, b in [("base", "arm_2"), ("base", "arm_3"), ("arm_1", "arm_4"), ("arm_2", "arm_4")]:
        assert pair_key(g[a], g[b]) in checked
        assert pair_key(g[a], g[b]) in old_rule(robot)
    assert checked == {pair_key(g[a], g[b]) for a, b in itertools.combinations(g, 2)} - set(skipped)


def test_welded_links_in_contact_do_not_block_every_configuration():
    robot = folded_chain()
    world = CollisionWorld(robot, [])
    q = np.zeros(robot.num_joints)  # j1 = j4 = 0: the folded stack, upright
    assert not world.in_collision(q)
    # arm_1 and arm_3 overlap there (known geometry: both boxes on the j1 axis), yet welded.
    data, gdata = robot.model.createData(), world.exact_model.createData()
    pin.updateGeometryPlacements(robot.model, data, world.exact_model, gdata, q)
    ids = [world.exact_model.getGeometryId(n) for n in ("arm_1_0", "arm_3_0")]
    result = coal.CollisionResult()
    coal.collide(
        world.exact_model.geometryObjects[ids[0]].geometry,
        gdata.oMg[ids[0]],
        world.exact_model.geometryObjects[ids[1]].geometry,
        gdata.oMg[ids[1]],
        coal.CollisionRequest(),
        result,
    )
    assert result.isCollision()
    # arm_4 turned flat (j4 = pi/2 about y, 0.3 m up) reaches over the stack and hits
    # arm_1 and arm_2, two and three joints away on the full model: both reported.
    q_flat = np.array([0.0, np.pi / 2])
    hits = {pair_key(p.name_a, p.name_b) for p in world.colliding_pairs(q_flat)}
    assert hits == {pair_key("arm_1_0", "arm_4_0"), pair_key("arm_2_0", "arm_4_0")}
    assert hits <= old_rule(robot)  # the old rule missed both


def test_the_tree_welds_as_pinocchio_reduces():
    """The rule's bodies are the planned model's: Pinocchio's reduction agrees."""
    robots = [folded_chain(), example("panda"), example("z1")]
    for robot in robots:
        tree = robot.link_tree
        for geom in robot.collision_model.geometryObjects:
            body = tree.body(tree.geometry_joint[geom.name])
            assert tree.joint_names[body] == robot.model.names[geom.parentJoint], geom.name


@pytest.mark.parametrize("name", sorted(EXAMPLE_ROBOTS))
def test_example_robots_keep_their_pairs(name):
    """No example robot has a locked joint inside the chain: the new rule checks what the
    old one did (the Panda's and Z1's locked fingers are at the end of the chain)."""
    robot = example(name)
    assert robot.disabled_pairs == old_rule(robot) | {
        k for k, why in robot.skipped_pairs.items() if why == rules.SRDF
    }


def test_mbm_panda_pairs_and_reasons():
    robot = Robot.from_urdf_file(
        robot_file("mbm_panda", "panda.urdf"),
        tool_frame="panda_hand",
        srdf_path=robot_file("mbm_panda", "panda.srdf"),
    )
    pairs = robot.checked_pairs
    n = robot.collision_model.ngeoms
    assert len(pairs.checked) + len(pairs.skipped) == n * (n - 1) // 2
    assert len(pairs.checked) == 21
    assert set(pairs.reasons()) == {rules.ADJACENT, rules.SRDF}
    assert pairs.skipped[pair_key("panda_link0_0", "panda_link2_0")] == rules.SRDF
    assert pairs.skipped[pair_key("panda_link0_0", "panda_link1_0")] == rules.ADJACENT
    text = str(pairs)
    assert text.splitlines()[0] == f"21 checked, {len(pairs.skipped)} skipped"
    assert "panda_link0_0 / panda_link2_0: SRDF disable_collisions" in text


# ------------------------------------------------------------------------ SRDF
def test_srdf_pairs_are_found_by_link_not_by_geometry_name(tmp_path):
    """Geometries named freely (a user's model): the SRDF still reaches them by their link."""
    text = chain_urdf(LINKS)
    model = pin.buildModelFromXML(text)
    collision = pin.buildGeomFromUrdfString(model, text, pin.COLLISION)
    for geom in collision.geometryObjects:
        geom.name = f"shell of {geom.name[:-2]}"  # no "_<index>" to strip
    srdf = tmp_path / "chain.srdf"
    srdf.write_text(
        '<robot name="chain"><disable_collisions link1="arm_1" link2="arm_3" reason="Never"/>'
        '<disable_collisions link1="arm_2" link2="base" reason="Never"/></robot>'
    )
    robot = Robot.from_pinocchio(model, collision, tool_frame="tip", srdf=srdf)
    assert robot.geometry_link("shell of arm_3") == "arm_3"
    skipped = robot.checked_pairs.skipped
    assert skipped[pair_key("shell of arm_1", "shell of arm_3")] == rules.SRDF
    assert skipped[pair_key("shell of arm_2", "shell of base")] == rules.SRDF
    assert pair_key("shell of arm_1", "shell of arm_4") in robot.checked_pairs.checked


# ------------------------------------------------------ the user's own pairs
@pytest.fixture()
def chain_models():
    text = chain_urdf(LINKS)
    model = pin.buildModelFromXML(text)
    return model, pin.buildGeomFromUrdfString(model, text, pin.COLLISION)


def test_model_pairs_are_exactly_the_geometry_models(chain_models):
    model, collision = chain_models
    chosen = [("arm_1_0", "arm_3_0"), ("base_0", "arm_4_0")]
    for a, b in chosen:
        collision.addCollisionPair(
            pin.CollisionPair(collision.getGeometryId(a), collision.getGeometryId(b))
        )
    for rule in ("model", "auto"):
        robot = Robot.from_pinocchio(model, collision, tool_frame="tip", pairs=rule)
        assert robot.pair_rule == "model"
        assert robot.checked_pairs.checked == tuple(sorted(pair_key(a, b) for a, b in chosen))
        assert set(robot.checked_pairs.reasons()) == {rules.NOT_IN_MODEL}
    # Folded: arm_1 overlaps arm_3 (listed) and arm_2 (not listed): only the listed pair
    # is reported.
    q = np.array([0.0, np.pi, np.pi, 0.0])
    hits = {pair_key(p.name_a, p.name_b) for p in CollisionWorld(robot, []).colliding_pairs(q)}
    assert hits == {pair_key("arm_1_0", "arm_3_0")}
    ours = Robot.from_pinocchio(model, collision, tool_frame="tip", pairs="all")
    assert ours.pair_rule == "all"
    assert (
        ours.checked_pairs
        == Robot.from_urdf_string(chain_urdf(LINKS), name="chain", tool_frame="tip").checked_pairs
    )
    # Pinocchio's own check of the user's pairs agrees with the planner's, pair by pair.
    data, gdata = model.createData(), collision.createData()
    world = CollisionWorld(robot, [])
    for q in np.random.default_rng(0).uniform(-3.2, 3.2, (40, 4)):
        pin.computeCollisions(model, data, collision, gdata, q, False)
        theirs = {
            pair_key(
                collision.geometryObjects[p.first].name, collision.geometryObjects[p.second].name
            )
            for p, r in zip(collision.collisionPairs, gdata.collisionResults, strict=True)
            if r.isCollision()
        }
        assert {pair_key(p.name_a, p.name_b) for p in world.colliding_pairs(q)} == theirs


def test_model_pairs_with_locked_joints_skip_the_welded_ones(chain_models):
    model, collision = chain_models
    collision.addAllCollisionPairs()
    robot = Robot.from_pinocchio(
        model, collision, tool_frame="tip", locked_joints={"j2": np.pi, "j3": np.pi}
    )
    skipped = robot.checked_pairs.skipped
    assert skipped[pair_key("arm_1_0", "arm_3_0")] == "welded by locked joints j2, j3"
    assert skipped[pair_key("arm_1_0", "arm_2_0")] == "welded by locked joint j2"
    # Adjacent pairs are the user's to decide: addAllCollisionPairs keeps them.
    assert pair_key("base_0", "arm_1_0") in robot.checked_pairs.checked


def test_pairs_argument_is_checked(chain_models):
    model, collision = chain_models
    with pytest.raises(InputError, match="pairs='model' but the GeometryModel activates no"):
        Robot.from_pinocchio(model, collision, tool_frame="tip", pairs="model")
    with pytest.raises(InputError, match=r"pairs must be one of \['auto', 'model', 'all'\]"):
        Robot.from_pinocchio(model, collision, tool_frame="tip", pairs="some")
    # Default without any pair in the model: the planner's rule.
    assert Robot.from_pinocchio(model, collision, tool_frame="tip").pair_rule == "all"


def test_duplicate_geometry_names_are_refused(chain_models):
    model, collision = chain_models
    collision.geometryObjects[1].name = collision.geometryObjects[0].name
    with pytest.raises(InputError, match="must be unique"):
        Robot.from_pinocchio(model, collision, tool_frame="tip")


# ------------------------------------------------------------ payload touch links
@pytest.fixture(scope="module")
def mbm_panda() -> Robot:
    return Robot.from_urdf_file(
        robot_file("mbm_panda", "panda.urdf"),
        tool_frame="panda_hand",
        srdf_path=robot_file("mbm_panda", "panda.srdf"),
    )


def test_payload_default_touch_links_are_the_tool_joint_and_its_neighbours(mbm_panda):
    tray = mbm_panda.with_attached("tray", coal.Box(0.2, 0.2, 0.01), pin.SE3.Identity())
    skipped = {k: v for k, v in tray.skipped_pairs.items() if "tray" in k}
    links = {tray.geometry_link(b if a == "tray" else a) for a, b in skipped}
    # Joint 7 carries link7, the hand and the fixed fingers; joint 6 carries link6.
    assert links == {"panda_link6", "panda_link7", "panda_hand", "panda_leftfinger",
                     "panda_rightfinger"}  # fmt: skip
    assert set(skipped.values()) == {rules.PAYLOAD_TOUCH_LINK}
    assert pair_key("tray", "panda_link5_0") in tray.checked_pairs.checked
    assert "tray" in tray.collision_links


def test_payload_explicit_touch_links(mbm_panda):
    # A rod along the hand's z axis reaching back past the wrist: it overlaps link6 at q.
    rod = coal.Box(0.03, 0.03, 0.5)
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    default = mbm_panda.with_attached("rod", rod, pin.SE3(np.eye(3), np.array([0, 0, -0.1])))
    explicit = mbm_panda.with_attached(
        "rod", rod, pin.SE3(np.eye(3), np.array([0, 0, -0.1])), touch_links=["panda_hand"]
    )
    reasons = {k: v for k, v in explicit.skipped_pairs.items() if "rod" in k}
    assert reasons[pair_key("rod", "panda_hand_0")] == rules.PAYLOAD_TOUCH_LINK
    # On the hand's body but not named: rigid with the rod, so never checked either.
    assert reasons[pair_key("rod", "panda_link7_0")] == rules.RIGID_WITH_PAYLOAD
    assert pair_key("rod", "panda_link6_0") in explicit.checked_pairs.checked
    hits = {pair_key(p.name_a, p.name_b) for p in CollisionWorld(explicit, []).colliding_pairs(q)}
    assert pair_key("rod", "panda_link6_0") in hits
    assert not CollisionWorld(default, []).in_collision(q)
    with pytest.raises(InputError, match=r"touch_links \['panda_palm'\] are not links"):
        mbm_panda.with_attached("rod", rod, pin.SE3.Identity(), touch_links=["panda_palm"])
