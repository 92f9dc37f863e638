"""The batched Coal queries (C++ extension) against Pinocchio's, and the fallback."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import (
    SPATIAL_TABLE,
    box,
    cylinder,
    dh_robot,
    random_configurations,
    spatial_obstacles,
    sphere,
)

from varplan_pin.bench.mbm import parse_spec, problem_scene
from varplan_pin.geometry import batch_distance
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.geometry.world import EPA_TOLERANCE, GJK_TOLERANCE, CollisionWorld

needs_extension = pytest.mark.skipif(
    not batch_distance.available(),
    reason="varplan_pin.geometry._coal_batch is not built (.ci/run requires it)",
)


def panda_obstacles():
    return [
        sphere("ball", 0.15, [0.45, 0.1, 0.45]),
        box("crate", [0.3, 0.3, 0.3], [0.3, -0.3, 0.3], rpy=(0.3, 0.1, 0.7)),
        cylinder("pole", 0.05, 1.0, [-0.4, 0.3, 0.5], rpy=(0.5, 0.0, 0.2)),
        Obstacle(
            "pill",
            "capsule",
            {"radius": 0.06, "length": 0.3},
            pin.SE3(np.eye(3), np.array([0.0, 0.5, 0.4])),
        ),
    ]


def both_worlds(robot, obstacles):
    """The same world with the extension and with Pinocchio's loop."""
    batched, looped = CollisionWorld(robot, obstacles), CollisionWorld(robot, obstacles)
    looped._batch = None
    return batched, looped


def near_path(robot, seed: int, count: int) -> np.ndarray:
    """Configurations along a random segment: many pairs near contact, some inside."""
    q0, q1 = random_configurations(robot, seed, 2)
    t = np.linspace(0.0, 1.0, count)[:, None]
    return (1.0 - t) * q0 + t * q1


@needs_extension
@pytest.mark.parametrize("activation", [0.1, np.inf])
def test_panda_distances_and_gradients_equal_pinocchio(panda, activation):
    batched, looped = both_worlds(panda, panda_obstacles())
    assert batched._batch is not None
    for seed in range(3):
        qs = np.vstack([near_path(panda, seed, 24), random_configurations(panda, 10 + seed, 8)])
        bounds_b, bounds_l = (np.empty((len(qs), batched.num_pairs)) for _ in range(2))
        d_b, g_b = batched.distances(qs, activation, True, bounds_out=bounds_b)
        d_l, g_l = looped.distances(qs, activation, True, bounds_out=bounds_l)
        assert np.any(d_l < 0.0) and np.any((d_l > 0.0) & (d_l < 0.1))
        # To EPA's tolerance in penetration: the extension's box gaps skip
        # pairs the loop queries, so the queries' warm starts differ, and
        # EPA's normals of penetrating pairs differ by up to a few 1e-5.
        np.testing.assert_allclose(d_b, d_l, atol=EPA_TOLERANCE)
        np.testing.assert_allclose(g_b, g_l, atol=1e-4)
        assert_bounds_certified(batched, qs, bounds_b, bounds_l)
        values_only, none = batched.distances(qs, activation, False)
        assert none is None
        np.testing.assert_allclose(values_only, d_l, atol=EPA_TOLERANCE)


def assert_bounds_certified(world, qs, bounds_c, bounds_python, activation=0.1):
    """The extension's bounds are lower bounds, at least the loop's cheap ones,
    and the distance itself below ``activation``."""
    exact, _ = world.distances(qs, np.inf, False)
    assert np.all(bounds_c <= exact + EPA_TOLERANCE)
    cheap = np.abs(bounds_python - exact) > EPA_TOLERANCE  # the loop did not query these
    assert np.all(bounds_c[cheap] >= bounds_python[cheap] - EPA_TOLERANCE)
    below = bounds_c < activation
    np.testing.assert_allclose(bounds_c[below], exact[below], atol=EPA_TOLERANCE)


@needs_extension
def test_benchmark_scene_distances_equal_pinocchio():
    scene = problem_scene(parse_spec("bookshelf_small:5"), goal="pose")
    batched, looped = both_worlds(scene.robot, scene.obstacles)
    qs = np.vstack([near_path(scene.robot, s, 16) for s in range(4)])
    bounds_b, bounds_l = (np.empty((len(qs), batched.num_pairs)) for _ in range(2))
    d_b, g_b = batched.distances(qs, 0.1, True, bounds_out=bounds_b)
    d_l, g_l = looped.distances(qs, 0.1, True, bounds_out=bounds_l)
    np.testing.assert_allclose(d_b, d_l, atol=EPA_TOLERANCE)
    np.testing.assert_allclose(g_b, g_l, atol=1e-4)  # EPA normals, see above
    assert_bounds_certified(batched, qs, bounds_b, bounds_l)
    # The box gaps clear pairs that the bounding spheres do not: fewer pairs
    # beyond the activation distance are queried (their bound is their distance).
    exact, _ = batched.distances(qs, np.inf, False)
    wasted_b = (np.abs(bounds_b - exact) <= EPA_TOLERANCE) & (exact >= 0.1)
    wasted_l = (np.abs(bounds_l - exact) <= EPA_TOLERANCE) & (exact >= 0.1)
    assert np.count_nonzero(wasted_b) < 0.8 * np.count_nonzero(wasted_l)


@needs_extension
def test_dh_chain_self_pairs_equal_pinocchio():
    robot = dh_robot(SPATIAL_TABLE)
    batched, looped = both_worlds(robot, spatial_obstacles())
    assert np.any(batched.pairs[:, 1] < batched.num_robot_geometries)  # self pairs too
    qs = random_configurations(robot, 3, 40)
    d_b, g_b = batched.distances(qs)
    d_l, g_l = looped.distances(qs)
    np.testing.assert_allclose(d_b, d_l, atol=1e-9)
    np.testing.assert_allclose(g_b, g_l, atol=1e-7)


@needs_extension
def test_rebuilt_hull_has_the_same_distances_as_coal():
    """A hull rebuilt from its vertices (how the extension takes it) is the same hull."""
    rng = np.random.default_rng(0)
    points = rng.normal(size=(60, 3)) * [0.1, 0.05, 0.2]
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(0, len(points))
    mesh.addVertices(points)
    mesh.endModel()
    mesh.buildConvexHull(True, "Qt")
    hull, cube = mesh.convex, coal.Box(0.2, 0.3, 0.1)
    batch = batch_distance._coal_batch.BatchDistance(GJK_TOLERANCE, EPA_TOLERANCE)
    batch.add_convex_hull(np.asarray(hull.points()))
    batch.add_box(0.1, 0.15, 0.05)
    batch.add_pair(0, 1)
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.gjk_tolerance, request.epa_tolerance = GJK_TOLERANCE, EPA_TOLERANCE
    placements, expected = [], []
    for _ in range(30):
        pose = pin.SE3.Random()
        pose.translation = rng.uniform(-0.4, 0.4, 3)
        result = coal.DistanceResult()
        expected.append(coal.distance(hull, coal.Transform3s(), cube, pose, request, result))
        placements.append([np.eye(4), pose.homogeneous])
    placements = np.array(placements)
    index = np.arange(30)
    got, normals, witness = batch.distances(placements, index, np.zeros(30, dtype=int))
    np.testing.assert_allclose(got, expected, atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    assert witness.shape == (30, 3)


@needs_extension
def test_bad_batch_input_raises_clear_errors():
    batch = batch_distance._coal_batch.BatchDistance(GJK_TOLERANCE, EPA_TOLERANCE)
    batch.add_sphere(0.1)
    batch.add_box(0.1, 0.1, 0.1)
    with pytest.raises(IndexError, match="shape index"):
        batch.add_pair(0, 5)
    batch.add_pair(0, 1)
    placements = np.tile(np.eye(4), (2, 2, 1, 1))
    with pytest.raises(IndexError, match="out of range"):
        batch.distances(placements, np.array([2]), np.array([0]))
    with pytest.raises(IndexError, match="out of range"):
        batch.distances(placements, np.array([0]), np.array([1]))
    with pytest.raises(ValueError, match="lengths differ"):
        batch.distances(placements, np.array([0, 1]), np.array([0]))
    with pytest.raises(ValueError, match=r"\(S, G, 4, 4\)"):
        batch.distances(np.zeros((2, 2, 3, 4)), np.array([0]), np.array([0]))
    with pytest.raises(ValueError, match=r"\(V, 3\)"):
        batch.add_convex_hull(np.zeros((10, 2)))


def test_environment_variable_selects_the_python_loop(panda, monkeypatch):
    monkeypatch.setenv(batch_distance.DISABLE_VARIABLE, "1")
    assert not batch_distance.available()
    world = CollisionWorld(panda, panda_obstacles())
    assert world._batch is None
    qs = random_configurations(panda, 5, 6)
    values, grads = world.distances(qs, 0.1, True)
    assert values.shape == (6, world.num_pairs) and grads.shape == (6, world.num_pairs, 7)


@needs_extension
def test_version_mismatch_falls_back_with_a_warning(monkeypatch):
    monkeypatch.setattr(batch_distance._coal_batch, "COAL_VERSION", "0.0.0")
    with pytest.warns(RuntimeWarning, match="built against Coal 0.0.0"):
        assert not batch_distance.available()


def test_unsupported_shape_falls_back(panda):
    """A mesh obstacle has no equivalent in the extension: the loop answers."""
    mesh = coal.BVHModelOBBRSS()
    vertices = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2]], dtype=float)
    mesh.beginModel(4, 4)
    mesh.addVertices(vertices)
    mesh.addTriangles(np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))
    mesh.endModel()
    geometry_model = pin.GeometryModel()
    geometry_model.addGeometryObject(pin.GeometryObject("tet", 0, 0, pin.SE3.Identity(), mesh))
    geometry_model.addGeometryObject(
        pin.GeometryObject("ball", 0, 0, pin.SE3.Identity(), coal.Sphere(0.1))
    )
    assert batch_distance.batch_for(geometry_model, np.array([[0, 1]]), 1e-9, 1e-7) is None


@needs_extension
def test_lower_bounds_skip_the_same_pairs_in_both_paths(panda):
    """Given bounds (NaN meaning none) cull the same pairs in C++ as in Python."""
    batched, looped = both_worlds(panda, panda_obstacles())
    qs = near_path(panda, 4, 20)
    rng = np.random.default_rng(5)
    lower = rng.uniform(-0.05, 0.3, (len(qs), batched.num_pairs))
    lower[rng.random(lower.shape) < 0.2] = np.nan
    out_b, out_l = (np.empty_like(lower) for _ in range(2))
    d_b, g_b = batched.distances(qs, 0.1, True, lower_bounds=lower, bounds_out=out_b)
    d_l, g_l = looped.distances(qs, 0.1, True, lower_bounds=lower, bounds_out=out_l)
    np.testing.assert_allclose(d_b, d_l, atol=EPA_TOLERANCE)
    np.testing.assert_allclose(g_b, g_l, atol=1e-4)  # EPA normals, see above
    # (The given bounds are made up, not certified.) Pairs the extension did
    # not clear are queried by both paths, to the same distance.
    below = out_b < 0.1
    np.testing.assert_allclose(out_b[below], out_l[below], atol=EPA_TOLERANCE)
    skipped = lower >= 0.1
    assert skipped.any() and np.all(d_b[skipped] == 0.1) and np.all(g_b[skipped] == 0.0)


@needs_extension
def test_evaluate_rejects_mismatched_arrays(panda):
    world = CollisionWorld(panda, panda_obstacles())
    joints = np.tile(np.eye(4), (3, len(world.moving_joints), 1, 1))
    with pytest.raises(ValueError, match=r"lower bounds must have shape \(S, P\)"):
        world._batch.evaluate(joints, np.zeros((2, world.num_pairs)), 0.1)
    with pytest.raises(ValueError, match=r"joint placements must have shape"):
        world._batch.evaluate(joints[:, :2], np.empty((0, 0)), 0.1)
    fresh = batch_distance._coal_batch.BatchDistance(GJK_TOLERANCE, EPA_TOLERANCE)
    fresh.add_sphere(0.1)
    with pytest.raises(ValueError, match="culling arrays do not match"):
        fresh.set_culling(
            np.zeros(2, dtype=int),
            np.zeros((1, 4, 4)),
            np.zeros((1, 3)),
            np.zeros(0, dtype=int),
            np.zeros(0),
            np.zeros((0, 3)),
            np.zeros((0, 3)),
        )


def test_results_say_which_distance_path_served(monkeypatch):
    """A plan's solver_stats (and the benchmark's records) name the distance path."""
    from varplan_pin.scene import plan

    scene = problem_scene(parse_spec("table_pick:10"), goal="config")
    expected = "c++ batch" if batch_distance.available() else "python loop"
    assert plan(scene).solver_stats["distance_queries"] == expected
    monkeypatch.setenv(batch_distance.DISABLE_VARIABLE, "1")
    result = plan(scene)
    assert result.found and result.solver_stats["distance_queries"] == "python loop"


@needs_extension
def test_sphere_culling_alone_queries_what_the_loop_queries(panda):
    """With the box gaps off, the extension queries exactly the loop's pairs."""
    batched, looped = both_worlds(panda, panda_obstacles())
    assert batched._batch.box_culling
    batched._batch.box_culling = False
    qs = np.vstack([near_path(panda, 6, 24), random_configurations(panda, 16, 8)])
    bounds_b, bounds_l = (np.empty((len(qs), batched.num_pairs)) for _ in range(2))
    d_b, g_b = batched.distances(qs, 0.1, True, bounds_out=bounds_b)
    d_l, g_l = looped.distances(qs, 0.1, True, bounds_out=bounds_l)
    np.testing.assert_allclose(d_b, d_l, atol=1e-9)
    np.testing.assert_allclose(g_b, g_l, atol=1e-7)
    np.testing.assert_allclose(bounds_b, bounds_l, atol=1e-9)


@needs_extension
@pytest.mark.parametrize("spec", ["cage:4", "bookshelf_small:5"])
def test_first_hull_collision_equals_the_broad_phase(spec):
    """The compiled first-hit test agrees with Pinocchio's broad phase on the hulls."""
    from varplan_pin.kinematics import kernel as kinematics_kernel

    if not kinematics_kernel.available():
        pytest.skip("varplan_pin.kinematics._pin_kernels is not built")
    scene = problem_scene(parse_spec(spec), goal="pose")
    world = CollisionWorld(scene.robot, scene.obstacles)
    qs = random_configurations(scene.robot, 12, 300)
    flags = world.hull_collisions(qs)  # the broad phase, every configuration
    assert 0.1 < flags.mean() < 0.9
    joints = world._kernel.joint_placements(qs, world._moving_list)
    single = np.array([world._batch.first_collision(joints[i : i + 1]) == 0 for i in range(300)])
    np.testing.assert_array_equal(single, flags)
    for begin in (0, 17, 150):
        expected = np.flatnonzero(flags[begin:])
        assert world._first_hull_hit(qs, begin) == begin + int(expected[0])
    assert world._batch.first_collision(joints[~flags]) == -1


@needs_extension
@pytest.mark.parametrize("spec", ["cage:4", "bookshelf_small:5"])
def test_exact_first_collision_equals_the_mesh_broad_phase(spec):
    """Hulls confirmed on their meshes in C++ agree with Pinocchio's broad phase on the meshes."""
    from varplan_pin.kinematics import kernel as kinematics_kernel

    if not kinematics_kernel.available():
        pytest.skip("varplan_pin.kinematics._pin_kernels is not built")
    scene = problem_scene(parse_spec(spec), goal="pose")
    world = CollisionWorld(scene.robot, scene.obstacles)
    qs = random_configurations(scene.robot, 13, 2000)
    broad = world.broad_phase
    exact = np.array([broad._exact_flag(q) for q in qs])  # Pinocchio, meshes as meshes
    hulls = world.hull_collisions(qs)
    # Hull false alarms, for the exact check to matter (cage:4 has one in these 2000).
    assert np.sum(hulls & ~exact) >= 1 and 0.1 < exact.mean() < 0.9
    joints = world._kernel.joint_placements(qs, world._moving_list)
    single = np.array(
        [world._batch.first_collision(joints[i : i + 1], True) == 0 for i in range(2000)]
    )
    np.testing.assert_array_equal(single, exact)
    for begin in (0, 17, 150):
        expected = np.flatnonzero(exact[begin:])
        assert world.first_in_collision(qs[begin:]) == int(expected[0])


@needs_extension
def test_compiled_barrier_equals_the_barrier_of_the_distances():
    """``barrier_hits`` (one C++ call) gives what the transcription's numpy
    barrier gives on ``distance_hits``: values, the queried pairs, gradients;
    penetrations, unreachable clearances (-inf) and pairs beyond the
    activation distance included."""
    from varplan_pin.transcription.problem import penalty

    scene = problem_scene(parse_spec("bookshelf_small:5"), goal="pose")
    world = CollisionWorld(scene.robot, scene.obstacles)
    qs = np.vstack([near_path(scene.robot, s, 16) for s in range(4)])
    shape = (len(qs), world.num_pairs)
    rng = np.random.default_rng(0)
    clearance = rng.uniform(0.0, 0.02, shape)
    clearance[rng.random(shape) < 0.05] = -np.inf
    c1, c2, scale, activation = 1.0, 0.01, 0.37, 0.05
    at_activation = penalty(activation - clearance, c1, c2)[0]
    compiled = world.barrier_hits(qs, activation, clearance, at_activation, c1, c2, scale)
    assert compiled is not None
    values, (hit_s, hit_k, grads) = compiled
    dist, (d_s, d_k, rows) = world.distance_hits(qs, activation, True)
    expected = at_activation.copy()
    active = dist < activation
    expected[active], slope = penalty(dist[active] - clearance[active], c1, c2)
    np.testing.assert_allclose(values, scale * expected, rtol=1e-12, atol=scale * EPA_TOLERANCE)
    assert np.count_nonzero(active) > 20 and np.any(dist < 0)  # contacts and overlaps
    slopes = np.zeros(shape)
    slopes[active] = slope
    dense = np.zeros((*shape, qs.shape[1]))
    dense[d_s, d_k] = scale * slopes[d_s, d_k][:, None] * rows
    compiled_dense = np.zeros_like(dense)
    compiled_dense[hit_s, hit_k] = grads
    assert sorted(zip(hit_s, hit_k, strict=True)) == sorted(zip(d_s, d_k, strict=True))
    np.testing.assert_allclose(compiled_dense, dense, atol=1e-4 * scale * c1 / c2)
