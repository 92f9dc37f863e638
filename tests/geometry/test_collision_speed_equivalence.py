"""The optimised hot paths of CollisionWorld against straightforward references.

Coal warm-starts each pair's GJK/EPA from that pair's previous query, so two
computations agree bit for bit only if every pair has seen the same queries.
The tight comparisons therefore use fresh worlds and fresh reference data with
the same history: no culling (every pair at every sample, in order) or one
sample per fresh world (every pair queried at most once). A batch with culling
is compared at the solvers' tolerance.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import SPATIAL_TABLE, dh_robot, random_configurations, spatial_obstacles

from varplan_pin.bench import mbm
from varplan_pin.geometry.world import CollisionWorld

ACTIVATION = 0.1
TIGHT = 1e-9


@pytest.fixture(scope="module")
def setups():
    """Per robot: (robot, obstacles); worlds are built fresh by the tests."""
    scene = mbm.problem_scene(mbm.get_problem("bookshelf_small", 2), "pose")
    return {
        "spatial": (dh_robot(SPATIAL_TABLE), spatial_obstacles()),
        "panda": (scene.robot, scene.obstacles),
    }


def fresh_world(setups, which) -> CollisionWorld:
    robot, obstacles = setups[which]
    return CollisionWorld(robot, obstacles)


def fresh_opt_data(world: CollisionWorld) -> pin.GeometryData:
    """A new GeometryData of the optimiser geometry, with the world's request settings."""
    data = pin.GeometryData(world.opt_model)
    for mine, theirs in zip(data.distanceRequests, world.opt_data.distanceRequests, strict=True):
        mine.enable_signed_distance = theirs.enable_signed_distance
        mine.gjk_tolerance = theirs.gjk_tolerance
        mine.epa_tolerance = theirs.epa_tolerance
    return data


def reference_distances(world: CollisionWorld, qs: np.ndarray, activation: float):
    """Every pair at every sample, one computeDistance each, clipped at ``activation``.

    Gradient ``n^T (J_p2 - J_p1)`` with ``J_p = J_lin - [p]x J_ang`` from the
    world-frame joint Jacobian of each witness point's body.
    """
    model, data, gm = world.model, world.model.createData(), world.opt_model
    gd = fresh_opt_data(world)
    num_samples, nv = qs.shape
    values = np.full((num_samples, world.num_pairs), activation)
    grads = np.zeros((num_samples, world.num_pairs, nv))

    def point_jacobian(point, geometry):
        joint = int(gm.geometryObjects[int(geometry)].parentJoint)
        if joint == 0:
            return np.zeros((3, nv))
        jac = pin.getJointJacobian(model, data, joint, pin.ReferenceFrame.WORLD)
        return jac[:3] - pin.skew(point) @ jac[3:]

    for s, q in enumerate(qs):
        pin.computeJointJacobians(model, data, q)
        pin.updateGeometryPlacements(model, data, gm, gd)
        for k, (a, b) in enumerate(world.pairs):
            res = pin.computeDistance(gm, gd, k)
            if res.min_distance >= activation:
                continue
            values[s, k] = res.min_distance
            normal = np.array(res.normal)
            p1, p2 = np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
            grads[s, k] = normal @ (point_jacobian(p2, b) - point_jacobian(p1, a))
    return values, grads


def sample_configurations(setups, which, seed, count):
    return random_configurations(setups[which][0], seed, count)


# ------------------------------------------------------------ distances
@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_batch_without_culling_equals_reference(setups, which):
    qs = sample_configurations(setups, which, 21, 12)
    world = fresh_world(setups, which)
    values, grads = world.distances(qs, np.inf, gradient=True)
    ref_values, ref_grads = reference_distances(world, qs, np.inf)
    np.testing.assert_allclose(values, ref_values, rtol=0, atol=TIGHT)
    np.testing.assert_allclose(grads, ref_grads, rtol=0, atol=TIGHT)
    assert np.abs(grads).max() > 0.1  # not vacuous
    only, none = fresh_world(setups, which).distances(qs, np.inf, gradient=False)
    assert none is None
    np.testing.assert_allclose(only, ref_values, rtol=0, atol=TIGHT)


@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_single_samples_with_culling_equal_reference(setups, which):
    """One sample per fresh world: culled pairs report the activation distance exactly."""
    active = clipped = 0
    for q in sample_configurations(setups, which, 22, 15):
        world = fresh_world(setups, which)
        values, grads = world.distances(q[None], ACTIVATION, gradient=True)
        only, _ = fresh_world(setups, which).distances(q[None], ACTIVATION, gradient=False)
        ref_values, ref_grads = reference_distances(world, q[None], ACTIVATION)
        near = ref_values < ACTIVATION
        np.testing.assert_allclose(values[near], ref_values[near], rtol=0, atol=TIGHT)
        np.testing.assert_allclose(grads[near], ref_grads[near], rtol=0, atol=TIGHT)
        np.testing.assert_allclose(only[near], ref_values[near], rtol=0, atol=TIGHT)
        assert np.all(values[~near] == ACTIVATION) and np.all(only[~near] == ACTIVATION)
        assert np.all(grads[~near] == 0.0)
        active += int(near.sum())
        clipped += int((~near).sum())
    assert active > 20 and clipped > 100


@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_batch_with_culling_matches_reference(setups, which):
    """All samples in one call: same pairs below the activation distance, same values.

    Warm starts differ from the reference's (culled pairs are not queried), so
    values agree to the solvers' tolerance and gradients only loosely (witness
    points of touching faces are not unique).
    """
    qs = sample_configurations(setups, which, 23, 32)
    world = fresh_world(setups, which)
    values, grads = world.distances(qs, ACTIVATION, gradient=True)
    ref_values, ref_grads = reference_distances(world, qs, ACTIVATION)
    near = ref_values < ACTIVATION
    clear = np.abs(ref_values - ACTIVATION) > 1e-6
    assert np.array_equal((values < ACTIVATION)[clear], near[clear])
    np.testing.assert_allclose(values[near], ref_values[near], rtol=0, atol=1e-6)
    assert np.all(grads[~(values < ACTIVATION)] == 0.0)
    separated = near & (ref_values > 1e-3)
    np.testing.assert_allclose(grads[separated], ref_grads[separated], rtol=0, atol=1e-3)
    assert near.sum() > 30


def test_distances_leave_every_pair_active(setups):
    """Other users of opt_data (e.g. computeCollisions in the OMPL peer) check all pairs."""
    world = fresh_world(setups, "panda")
    world.distances(sample_configurations(setups, "panda", 27, 8), ACTIVATION)
    assert all(world.opt_data.activeCollisionPairs)


def test_replaced_pinocchio_data_is_used(setups):
    """The Python loop reads results through element views of opt_data (the
    batched queries do not use opt_data; they are compared in test_batch_distance)."""
    qs = sample_configurations(setups, "spatial", 28, 6)
    world = fresh_world(setups, "spatial")
    world._batch = None
    world.distances(qs, ACTIVATION)
    world.data = world.model.createData()
    world.opt_data = fresh_opt_data(world)
    values, grads = world.distances(qs, np.inf)
    ref_values, ref_grads = reference_distances(world, qs, np.inf)
    np.testing.assert_allclose(values, ref_values, rtol=0, atol=TIGHT)
    np.testing.assert_allclose(grads, ref_grads, rtol=0, atol=TIGHT)
    pin.forwardKinematics(world.model, world.data, qs[0])
    np.testing.assert_array_equal(world._sphere_bounds_current(), world._sphere_lower_bounds(qs)[0])


@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_sphere_bounds_are_lower_bounds_and_agree(setups, which):
    qs = sample_configurations(setups, which, 24, 20)
    world = fresh_world(setups, which)
    batch = world._sphere_lower_bounds(qs)
    ref_values, _ = reference_distances(world, qs, np.inf)
    assert np.all(batch <= ref_values + 1e-9)
    for s, q in enumerate(qs):
        pin.forwardKinematics(world.model, world.data, q)
        np.testing.assert_array_equal(world._sphere_bounds_current(), batch[s])
    # The straightforward formula: bounding spheres, obstacle AABBs for obstacle pairs.
    data = world.model.createData()
    a, b = world.pairs[:, 0], world.pairs[:, 1]
    for s, q in enumerate(qs):
        pin.forwardKinematics(world.model, data, q)
        placements = [data.oMi[int(j)] for j in world.parent_joint]
        centres = np.array(
            [m.act(c) for m, c in zip(placements, world.centres_in_joint, strict=True)]
        )
        expected = np.linalg.norm(centres[a] - centres[b], axis=1) - world.pair_radius
        obs = world.obstacle_pair
        c = centres[a[obs]]
        gap = np.maximum(world.world_aabb_lo[b[obs]] - c, 0.0) + np.maximum(
            c - world.world_aabb_hi[b[obs]], 0.0
        )
        expected[obs] = np.linalg.norm(gap, axis=1) - world.radii[a[obs]]
        np.testing.assert_allclose(batch[s], expected, rtol=0, atol=1e-12)


# ---------------------------------------------------------- verification
def exact_truth(world, q):
    """Per pair: exact-geometry distance (<= 0 if the pair collides) and collision flags."""
    data = world.model.createData()
    em, ed = world.exact_model, pin.GeometryData(world.exact_model)
    pin.forwardKinematics(world.model, data, q)
    pin.updateGeometryPlacements(world.model, data, em, ed)
    dists = np.array([pin.computeDistance(em, ed, k).min_distance for k in range(world.num_pairs)])
    hits = np.array([pin.computeCollision(em, ed, k) for k in range(world.num_pairs)], dtype=bool)
    return np.where(hits, np.minimum(dists, 0.0), dists), hits


@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_clearance_bounds_never_exceed_exact_distances(setups, which):
    world = fresh_world(setups, which)
    needed = np.full(world.num_pairs, 0.05)
    colliding_seen = 0
    for q in sample_configurations(setups, which, 25, 40):
        bounds, colliding = world.clearance_bounds(q, needed)
        truth, hits = exact_truth(world, q)
        assert np.all(bounds <= truth + 1e-6), f"q={q.tolist()}"
        assert colliding == bool(hits.any()), f"q={q.tolist()}"
        colliding_seen += colliding
    assert 0 < colliding_seen < 40


@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_in_collision_equals_full_exact_check(setups, which):
    world = fresh_world(setups, which)
    data = world.model.createData()
    exact_data = pin.GeometryData(world.exact_model)
    hits = 0
    for q in sample_configurations(setups, which, 26, 200):
        expected = pin.computeCollisions(world.model, data, world.exact_model, exact_data, q, True)
        assert world.in_collision(q) == bool(expected), f"q={q.tolist()}"
        hits += bool(expected)
    assert 10 < hits < 190


@pytest.mark.parametrize("which", ["spatial", "panda"])
@pytest.mark.parametrize("chunk", [1, 3])
def test_any_in_collision_equals_in_collision_on_every_prefix(setups, which, chunk):
    """The batched check answers ``any(in_collision)`` for batches of every length,
    and so does the bound check of the RRT's edges (``first_collision_function``)."""
    world = fresh_world(setups, which)
    first_in_collision = world.first_collision_function()
    qs = sample_configurations(setups, which, 27, 120)
    single = np.array([world.in_collision(q) for q in qs])
    assert 0 < single.sum() < len(qs)
    rng = np.random.default_rng(3)
    for _ in range(40):
        begin = int(rng.integers(0, len(qs)))
        length = int(rng.integers(1, 25))
        block = qs[begin : begin + length]
        expected = bool(single[begin : begin + length].any())
        assert world.any_in_collision(block, chunk=chunk) == expected
        hits = np.flatnonzero(single[begin : begin + length])
        first = int(hits[0]) if hits.size else -1
        assert world.first_in_collision(block, chunk=chunk) == first
        assert first_in_collision(block) == first
    free = qs[~single]
    assert not world.any_in_collision(free, chunk=chunk)


@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_witness_points_are_a_signed_distance_apart_along_the_normal(setups, which):
    """``p2 = p1 + d n`` for separated and penetrating pairs alike: the distance
    gradient uses one witness point for both bodies because of it."""
    world = fresh_world(setups, which)
    gm, gd = world.opt_model, world.opt_data
    data = world.model.createData()
    signs = set()
    for q in sample_configurations(setups, which, 28, 100):
        pin.computeDistances(world.model, data, gm, gd, q)
        for result in gd.distanceResults:
            d = result.min_distance
            if d > 0.2 or not d > -1.0:
                continue
            signs.add(d > 0)
            gap = result.getNearestPoint2() - result.getNearestPoint1() - d * result.normal
            assert np.linalg.norm(gap) <= 1e-9
    assert signs == {True, False}


@pytest.mark.parametrize("which", ["spatial", "panda"])
def test_carried_bounds_skip_pairs_without_changing_distances(setups, which):
    """Bounds returned by one call, propagated to nearby configurations, are certified
    lower bounds there, and skipping the pairs they clear leaves every distance as it
    is (the same pairs below the activation distance, the same values)."""
    rng = np.random.default_rng(31)
    qs_then = sample_configurations(setups, which, 29, 24)
    world = fresh_world(setups, which)
    bounds = np.empty((len(qs_then), world.num_pairs))
    world.distances(qs_then, ACTIVATION, gradient=False, bounds_out=bounds)
    all_then, _ = reference_distances(world, qs_then, np.inf)
    # Certified where culled, the distance where computed (EPA depths of
    # penetrating pairs agree to its 1e-7 tolerance only).
    assert np.all(bounds <= all_then + 1e-6)
    assert np.sum(np.isclose(bounds, all_then, atol=1e-6, rtol=0)) > 20
    for step in (1e-3, 1e-2, 0.1):
        qs_now = qs_then + rng.uniform(-step, step, qs_then.shape)
        carried = world.propagated_bounds(bounds, qs_then, qs_now)
        truth, _ = reference_distances(world, qs_now, np.inf)
        assert np.all(carried <= truth + 1e-6)
        with_bounds, grads = world.distances(qs_now, ACTIVATION, lower_bounds=carried)
        without, grads_ref = fresh_world(setups, which).distances(qs_now, ACTIVATION)
        near = truth < ACTIVATION
        clear = np.abs(truth - ACTIVATION) > 1e-6
        assert np.array_equal((with_bounds < ACTIVATION)[clear], near[clear])
        np.testing.assert_allclose(with_bounds[near], truth[near], rtol=0, atol=1e-6)
        np.testing.assert_allclose(with_bounds, without, rtol=0, atol=1e-6)
        # Small steps skip pairs (the point of the bounds); they never skip a near one.
        if step == 1e-3:
            assert np.sum(carried >= ACTIVATION) > np.sum(bounds >= ACTIVATION) / 2


def _hull_collides(world: CollisionWorld, q: np.ndarray) -> bool:
    data, hull_data = world.model.createData(), pin.GeometryData(world.opt_model)
    return bool(pin.computeCollisions(world.model, data, world.opt_model, hull_data, q, True))


def _first_true(predicate, a: np.ndarray, b: np.ndarray, iterations: int = 40) -> float:
    """Smallest t in [0, 1] (to bisection precision) with predicate(a + t (b - a)), given
    predicate(a) false and predicate(b) true."""
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if predicate(a + mid * (b - a)) else (mid, hi)
    return hi


def test_broad_phase_false_alarm_is_resolved_on_the_meshes(setups):
    """A configuration whose hulls touch while its meshes do not is collision-free,
    alone and inside a batch (the batched check resumes after it)."""
    world = fresh_world(setups, "panda")
    qs = sample_configurations(setups, "panda", 29, 200)
    exact = np.array([world.in_collision(q) for q in qs])
    free, hit = qs[~exact], qs[exact]
    false_alarm = None
    for a, b in zip(free, hit, strict=False):
        # Along a -> b the hulls touch first (they contain the meshes).
        t_hull = _first_true(lambda q: _hull_collides(world, q), a, b)
        t_mesh = _first_true(world.in_collision, a, b)
        if t_mesh - t_hull > 1e-6:
            false_alarm = a + 0.5 * (t_hull + t_mesh) * (b - a)
            break
    assert false_alarm is not None, "no hull/mesh gap found on 200 samples"
    assert _hull_collides(world, false_alarm)
    assert not world.in_collision(false_alarm)
    assert not world.any_in_collision(np.array([false_alarm, free[0], false_alarm, free[1]]))
    assert world.any_in_collision(np.array([false_alarm, free[0], hit[0]]))
