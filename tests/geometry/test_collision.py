"""Distances between links and obstacles: values by hand, gradients by finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import (
    SPATIAL_TABLE,
    box,
    cylinder,
    dh_robot,
    pair_index,
    planar_chain_dict,
    random_configurations,
    spatial_obstacles,
    sphere,
)

from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots.pairs import pair_key


# ------------------------------------------------------------------ fixtures
def panda_obstacles():
    return [
        sphere("ball", 0.15, [0.45, 0.1, 0.45]),
        box("crate", [0.3, 0.3, 0.3], [0.3, -0.3, 0.3]),
        cylinder("pole", 0.05, 1.0, [-0.4, 0.3, 0.5]),
    ]


@pytest.fixture(scope="module")
def spatial_world():
    robot = dh_robot(SPATIAL_TABLE)
    return CollisionWorld(robot, spatial_obstacles())


@pytest.fixture(scope="module")
def panda_world(panda):
    return CollisionWorld(panda, panda_obstacles())


@pytest.fixture(scope="module")
def two_link_world():
    """Two planar links of length 2 and width 0.5 (boxes 2 x 0.5 x 0.5)."""
    robot = dh_robot(planar_chain_dict([2.0, 2.0], width=0.5))
    obstacles = [
        sphere("above", 0.5, [1.0, 2.0, 0.0]),
        sphere("touching", 0.5, [1.0, 0.5, 0.0]),
        sphere("inside", 0.2, [1.0, 0.0, 0.0]),
        sphere("corner", 0.5, [3.0, 1.0, -5.0]),
        box("wall", [1.0, 10.0, 10.0], [8.0, 0.0, 0.0]),
    ]
    return CollisionWorld(robot, obstacles)


def distance(world, q, a, b):
    values, _ = world.distances(np.atleast_2d(q), gradient=False)
    return float(values[0, pair_index(world, a, b)])


# ------------------------------------------------------------- known values
def test_box_link_against_sphere_at_known_poses(two_link_world):
    w = two_link_world
    # q = 0: link1 spans x in [0, 2], y and z in [-0.25, 0.25].
    q = np.array([0.0, 0.0])
    assert distance(w, q, "link1_0", "above") == pytest.approx(2.0 - 0.25 - 0.5, abs=1e-8)
    corner = np.linalg.norm([3.0 - 2.0, 1.0 - 0.25, 5.0 - 0.25]) - 0.5
    assert distance(w, q, "link1_0", "corner") == pytest.approx(corner, abs=1e-8)
    # link2 continues to x = 4; the wall's face is at x = 7.5.
    assert distance(w, q, "link2_0", "wall") == pytest.approx(7.5 - 4.0, abs=1e-8)
    # q1 = pi/2: link1 spans y in [0, 2], x in [-0.25, 0.25].
    q = np.array([np.pi / 2, 0.0])
    assert distance(w, q, "link1_0", "above") == pytest.approx(1.0 - 0.25 - 0.5, abs=1e-8)
    # link2 bends back along -x from (0, 2): x in [-2, 0], y in [1.75, 2.25].
    q = np.array([np.pi / 2, np.pi / 2])
    assert distance(w, q, "link2_0", "above") == pytest.approx(1.0 - 0.5, abs=1e-8)


def test_penetrating_sphere_gives_negative_depth(two_link_world):
    w = two_link_world
    q = np.zeros(2)
    # Sphere centre 0.25 above the top face, radius 0.5: 0.25 deep.
    assert distance(w, q, "link1_0", "touching") == pytest.approx(-0.25, abs=1e-6)
    # Sphere of radius 0.2 at the box centre: it must move 0.25 + 0.2 to get out.
    assert distance(w, q, "link1_0", "inside") == pytest.approx(-0.45, abs=1e-6)


def test_self_distance_of_folded_dh_arm():
    """Three links folded into a U: link1 and link3 face each other across a gap."""
    robot = dh_robot(planar_chain_dict([2.0, 2.0, 2.0], width=0.5))
    world = CollisionWorld(robot, [])
    names = {(p.name_a, p.name_b) for p in world.pair_info}
    assert names == {("link1_0", "link3_0")}
    q = np.array([0.0, np.pi / 2, np.pi / 2])  # link3 runs from (2, 2) back to (0, 2)
    assert distance(world, q, "link1_0", "link3_0") == pytest.approx(2.0 - 0.5, abs=1e-8)
    q = np.array([0.0, np.pi / 2, 3 * np.pi / 4])
    # link3 leaves (2, 2) at 225 degrees; the lowest corner of its far end is at
    # y = 2 - 2 sin(45 deg) - 0.25 cos(45 deg), above link1's top face y = 0.25.
    lowest = 2.0 - 2.0 * np.sin(np.pi / 4) - 0.25 * np.cos(np.pi / 4)
    assert distance(world, q, "link1_0", "link3_0") == pytest.approx(lowest - 0.25, abs=1e-8)
    assert not world.in_collision(q)


def rectangle_circle_distance(centre_local, half_x, half_y, radius):
    """Signed distance of a circle from a rectangle (2-D), by hand."""
    dx, dy = abs(centre_local[0]) - half_x, abs(centre_local[1]) - half_y
    if dx > 0 or dy > 0:
        return np.hypot(max(dx, 0.0), max(dy, 0.0)) - radius
    return -(radius + min(-dx, -dy))


def hand_distances(world, q):
    """Planar scene (box links, tall cylinders along z): every link-obstacle distance."""
    pin.forwardKinematics(world.model, world.data, q)
    pin.updateGeometryPlacements(world.model, world.data, world.opt_model, world.opt_data)
    out = {}
    for k, ((a, b), info) in enumerate(zip(world.pairs, world.pair_info, strict=True)):
        if info.self_collision:
            continue
        link, obstacle = world.opt_data.oMg[int(a)], world.opt_data.oMg[int(b)]
        half = world.opt_model.geometryObjects[int(a)].geometry.halfSide
        radius = world.opt_model.geometryObjects[int(b)].geometry.radius
        local = link.rotation.T @ (obstacle.translation - link.translation)
        out[k] = rectangle_circle_distance(local, half[0], half[1], radius)
    return out


def test_planar_scene_clear_distances_match_hand_calculation(planar_scene):
    world = CollisionWorld(planar_scene.robot, planar_scene.obstacles)
    compared = 0
    for q in random_configurations(planar_scene.robot, 5, 40):
        values, _ = world.distances(q[None], gradient=False)
        for k, expected in hand_distances(world, q).items():
            if expected > 0:
                assert values[0, k] == pytest.approx(expected, abs=1e-6)
                compared += 1
    assert compared > 500


def test_planar_scene_penetration_depths_match_hand_calculation(planar_scene):
    """A straight joint line through the obstacles: each link's depth in each cylinder."""
    from varplan_pin.kinematics.ik import solve_ik

    robot = planar_scene.robot
    world = CollisionWorld(robot, planar_scene.obstacles)
    q_start, _ = solve_ik(robot, planar_scene.start, np.zeros(8))
    q_goal, _ = solve_ik(robot, planar_scene.goal, np.zeros(8))
    errors = []
    for q in np.linspace(q_start, q_goal, 100):
        # A fresh world each time: the depth must not depend on earlier queries.
        values, _ = CollisionWorld(robot, planar_scene.obstacles).distances(q[None], gradient=False)
        for k, expected in hand_distances(world, q).items():
            if expected < 0:
                errors.append(abs(values[0, k] - expected))
    assert len(errors) > 100
    assert max(errors) < 1e-4


def test_panda_penetration_depths_are_bounded(panda):
    world = CollisionWorld(panda, panda_obstacles())
    lowest = np.inf
    for q in random_configurations(panda, 1, 25):
        for j in range(7):
            for sign in (1.0, -1.0):
                e = np.zeros(7)
                e[j] = sign * 1e-4
                values, _ = world.distances((q + e)[None], gradient=False)
                lowest = min(lowest, float(values.min()))
    # Nothing on a Panda penetrates anything by more than a metre.
    assert -1.0 < lowest < 0.0


def test_activation_distance_caps_far_pairs(two_link_world):
    w = two_link_world
    q = np.zeros((1, 2))
    exact, _ = w.distances(q, gradient=False)
    capped, grads = w.distances(q, activation_distance=1.0)
    near = exact[0] < 1.0
    assert near.any() and (~near).any()
    np.testing.assert_allclose(capped[0, near], exact[0, near], atol=1e-12)
    np.testing.assert_allclose(capped[0, ~near], 1.0)
    assert np.all(grads[0, ~near] == 0.0)


def test_distances_shapes(spatial_world):
    qs = random_configurations(spatial_world.robot, 0, 4)
    values, grads = spatial_world.distances(qs)
    assert values.shape == (4, spatial_world.num_pairs)
    assert grads.shape == (4, spatial_world.num_pairs, 5)
    values_only, none = spatial_world.distances(qs, gradient=False)
    assert none is None
    np.testing.assert_allclose(values_only, values, atol=1e-9)


def test_all_samples_in_one_call_equal_one_call_each(spatial_world):
    qs = random_configurations(spatial_world.robot, 11, 6)
    together, grads = spatial_world.distances(qs)
    for s, q in enumerate(qs):
        alone, grad = spatial_world.distances(q[None])
        clear = together[s] > 0
        np.testing.assert_allclose(alone[0, clear], together[s, clear], atol=1e-8)
        np.testing.assert_allclose(grad[0, clear], grads[s, clear], rtol=1e-3, atol=1e-4)


# --------------------------------------------------------------- gradients
def check_gradients(world, configurations, step=1e-4, deep=-0.02):
    """Compare dd/dq with central differences; return how many entries were compared.

    Clear pairs must match tightly. In shallow penetration the depth comes from EPA,
    whose tolerance makes the differences noisy, so those match loosely; deeper
    penetration (EPA not smooth) is skipped.
    """
    robot = world.robot
    compared = 0
    for q in configurations:
        values, grads = world.distances(q[None])
        for j in range(robot.num_joints):
            e = np.zeros(robot.num_joints)
            e[j] = step
            plus, _ = world.distances((q + e)[None], gradient=False)
            minus, _ = world.distances((q - e)[None], gradient=False)
            with np.errstate(over="ignore", invalid="ignore"):  # deep EPA queries may overflow
                fd = (plus[0] - minus[0]) / (2 * step)
            lowest = np.minimum.reduce([values[0], plus[0], minus[0]])
            for mask, atol in ((lowest > 0, 1e-4), ((lowest > deep) & (lowest <= 0), 1e-2)):
                np.testing.assert_allclose(
                    grads[0, mask, j],
                    fd[mask],
                    rtol=1e-3,
                    atol=atol,
                    err_msg=f"q={q.tolist()} joint {j}",
                )
                compared += int(mask.sum())
    return compared


def test_gradients_match_finite_differences_dh_chain(spatial_world):
    qs = random_configurations(spatial_world.robot, 0, 60)
    compared = check_gradients(spatial_world, qs)
    assert compared > 5000
    # Not a vacuous comparison: gradients are non-zero.
    _, grads = spatial_world.distances(qs[:5])
    assert np.abs(grads).max() > 0.1


def test_gradients_match_finite_differences_near_contact(spatial_world):
    """Configurations where the pole is close to or slightly into a link."""
    robot = spatial_world.robot
    rng = np.random.default_rng(7)
    near = []
    k = pair_index(spatial_world, "link3_0", "pole")
    while len(near) < 15:
        q = robot.random_configuration(rng)
        values, _ = spatial_world.distances(q[None], gradient=False)
        if -0.01 < values[0, k] < 0.05:
            near.append(q)
    compared = check_gradients(spatial_world, np.array(near))
    assert compared > 1000


def test_gradients_match_finite_differences_panda(panda_world):
    qs = random_configurations(panda_world.robot, 1, 25)
    compared = check_gradients(panda_world, qs)
    assert compared > 5000


def test_gradient_is_along_the_normal_for_a_single_link(two_link_world):
    """Turning link1 towards the 'above' sphere closes the gap at rate = lever arm."""
    w = two_link_world
    k = pair_index(w, "link1_0", "above")
    q = np.array([0.3, 0.0])
    _, grads = w.distances(q[None])
    assert grads[0, k, 0] < 0  # rotating anticlockwise approaches the sphere
    assert grads[0, k, 1] == 0.0  # link2 does not move link1


# --------------------------------------------------- exact-geometry checks
@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_in_collision_agrees_with_sign_of_exact_distance(which, spatial_world, panda_world):
    world = spatial_world if which == "spatial" else panda_world
    colliding = free = 0
    for q in random_configurations(world.robot, 3, 80):
        d, k = world.exact_min_distance(q)
        assert 0 <= k < world.num_pairs
        hit = world.in_collision(q)
        if abs(d) < 1e-6:
            continue
        assert hit == (d < 0), f"q={q.tolist()} d={d}"
        if hit:
            colliding += 1
            assert world.colliding_pairs(q)
        else:
            free += 1
            assert world.colliding_pairs(q) == []
    assert colliding > 3 and free > 3


def test_colliding_pairs_names_the_pair(two_link_world):
    w = two_link_world
    names = {(p.name_a, p.name_b) for p in w.colliding_pairs(np.zeros(2))}
    assert ("link1_0", "touching") in names and ("link1_0", "inside") in names
    assert ("link1_0", "above") not in names


def test_exact_distance_agrees_with_optimiser_distance_on_primitives(spatial_world):
    """DH links are boxes, so exact and optimiser geometry coincide."""
    for q in random_configurations(spatial_world.robot, 9, 20):
        values, _ = spatial_world.distances(q[None], gradient=False)
        d, k = spatial_world.exact_min_distance(q)
        if d > 0:
            assert d == pytest.approx(values[0].min(), abs=1e-6)
            assert values[0, k] == pytest.approx(d, abs=1e-6)


def test_panda_optimiser_hulls_never_report_more_clearance_than_meshes(panda_world):
    """Convex hulls contain the meshes: their distances are not larger."""
    for q in random_configurations(panda_world.robot, 4, 15):
        values, _ = panda_world.distances(q[None], gradient=False)
        d, _ = panda_world.exact_min_distance(q)
        assert values[0].min() <= d + 1e-6


# ------------------------------------------------------------------- pairs
def test_self_collision_pairs_exclude_adjacent_links():
    robot = dh_robot(planar_chain_dict([1.0] * 5, width=0.1))
    world = CollisionWorld(robot, [sphere("ball", 0.1, [9.0, 0.0, 0.0])])
    selfs = {(p.name_a, p.name_b) for p in world.pair_info if p.self_collision}
    expected = {(f"link{i}_0", f"link{j}_0") for i in range(1, 6) for j in range(i + 2, 6)}
    assert selfs == expected
    obstacle_pairs = {(p.name_a, p.name_b) for p in world.pair_info if not p.self_collision}
    assert obstacle_pairs == {(f"link{i}_0", "ball") for i in range(1, 6)}


def test_panda_self_collision_pairs_skip_adjacent_and_srdf_pairs(panda_world, panda):
    import xml.etree.ElementTree as ET

    from varplan_pin.robots.example_robots import EXAMPLE_ROBOTS, robots_folder

    srdf = ET.parse(robots_folder() / EXAMPLE_ROBOTS["panda"].srdf).getroot()
    never = {
        tuple(sorted((e.get("link1"), e.get("link2")))) for e in srdf.iter("disable_collisions")
    }
    geoms = {g.name: g for g in panda.collision_model.geometryObjects}
    parents = panda.model.parents
    selfs = [p for p in panda_world.pair_info if p.self_collision]
    assert selfs
    for info in selfs:
        ja, jb = geoms[info.name_a].parentJoint, geoms[info.name_b].parentJoint
        assert ja != jb and parents[ja] != jb and parents[jb] != ja
        links = tuple(sorted(n.rsplit("_", 1)[0] for n in (info.name_a, info.name_b)))
        assert links not in never
        assert pair_key(info.name_a, info.name_b) not in panda.disabled_pairs
    # Every obstacle is checked against every robot geometry.
    for obstacle in ("ball", "crate", "pole"):
        count = sum(1 for p in panda_world.pair_info if p.name_b == obstacle)
        assert count == len(geoms)


def test_worlds_of_one_robot_share_its_hulls_and_pickles_drop_them(panda):
    import pickle

    first = CollisionWorld(panda, panda_obstacles())
    assert panda.hull_cache  # built by the first world
    cached = dict(panda.hull_cache)
    second = CollisionWorld(panda, panda_obstacles())
    assert all(panda.hull_cache[name] is hull for name, hull in cached.items())
    copy = pickle.loads(pickle.dumps(panda))
    assert copy.hull_cache == {}
    third = CollisionWorld(copy, panda_obstacles())
    qs = np.random.default_rng(5).uniform(panda.lower, panda.upper, (12, panda.num_joints))
    d1, _ = first.distances(qs, gradient=False)
    d2, _ = second.distances(qs, gradient=False)
    d3, _ = third.distances(qs, gradient=False)
    np.testing.assert_allclose(d2, d1, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d3, d1, rtol=0, atol=1e-9)


@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_pair_levers_bound_how_fast_every_pair_closes(which, spatial_world, panda_world):
    """``|d(q + dq) - d(q)| <= |dq| @ pair_lever`` for the exact distance of every pair.

    The verification's certificate rests on this law; self pairs count only
    the joints that move one body and not the other.
    """
    world = spatial_world if which == "spatial" else panda_world
    rng = np.random.default_rng(7)
    everything = np.ones((1, world.num_pairs), dtype=bool)
    checked = 0
    for q in random_configurations(world.robot, 11, 12):
        d0 = world.exact_distances_many(q[None], everything)[0]
        for _ in range(3):
            dq = rng.normal(size=q.size) * 0.05
            q1 = np.clip(q + dq, world.robot.lower, world.robot.upper)
            d1 = world.exact_distances_many(q1[None], everything)[0]
            apart = (d0 > 1e-4) & (d1 > 1e-4)  # penetration depths are not distances
            rate = np.abs(q1 - q) @ world.pair_lever
            assert np.all(np.abs(d1 - d0)[apart] <= rate[apart] + 1e-9)
            checked += int(apart.sum())
    assert checked > 100
