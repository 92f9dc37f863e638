"""Path measures (SPEC section 7) and the dense verification of a path."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import box, dh_robot, planar_chain_dict, sphere
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from varplan_pin.core.bspline import BSplinePath, basis_matrix, open_uniform_knots
from varplan_pin.geometry.verification import (
    check_parameters,
    curvature,
    l2_length,
    monotonic_optimum,
    path_length,
    verify_path,
)
from varplan_pin.geometry.world import CollisionWorld


def greville_line(q0, q1, m=8, k=4) -> BSplinePath:
    knots = open_uniform_knots(m, k)
    t = np.array([knots[i + 1 : i + k].mean() for i in range(m)])[:, None]
    return BSplinePath((1 - t) * np.asarray(q0, float) + t * np.asarray(q1, float), k)


# ---------------------------------------------------------------- lengths
@settings(max_examples=50, deadline=None)
@given(
    q0=arrays(np.float64, 4, elements=st.floats(-3, 3)),
    q1=arrays(np.float64, 4, elements=st.floats(-3, 3)),
)
def test_straight_path_length_equals_monotonic_optimum(q0, q1):
    path = greville_line(q0, q1)
    qs = path(np.linspace(0, 1, 501))
    assert path_length(qs) == pytest.approx(monotonic_optimum(q0, q1), rel=1e-9, abs=1e-12)
    assert l2_length(qs) == pytest.approx(np.linalg.norm(q1 - q0), rel=1e-9, abs=1e-12)


def test_monotone_but_curved_path_is_still_optimal():
    """Each joint monotone: total joint movement is the optimum whatever the shape."""
    s = np.linspace(0, 1, 1001)
    qs = np.column_stack([s**3, np.sin(0.5 * np.pi * s), -2 * s])
    assert path_length(qs) == pytest.approx(monotonic_optimum(qs[0], qs[-1]), rel=1e-12)
    assert monotonic_optimum(qs[0], qs[-1]) == pytest.approx(1 + 1 + 2)
    # ... though not the shortest in the Euclidean sense.
    assert l2_length(qs) > np.linalg.norm(qs[-1] - qs[0]) + 1e-3


def test_non_monotone_path_is_longer():
    s = np.linspace(0, 1, 2001)
    overshoot = np.column_stack([1.5 * np.sin(np.pi * s) + s, s])  # joint 0 goes up, then back
    optimum = monotonic_optimum(overshoot[0], overshoot[-1])
    assert optimum == pytest.approx(2.0)
    assert path_length(overshoot) > optimum + 1.0
    # There and back again: length 2, optimum 0.
    back = np.column_stack([np.sin(np.pi * s)])
    assert monotonic_optimum(back[0], back[-1]) == pytest.approx(0.0, abs=1e-12)
    assert path_length(back) == pytest.approx(2.0, rel=1e-6)


@settings(max_examples=50, deadline=None)
@given(points=arrays(np.float64, (7, 3), elements=st.floats(-3, 3)))
def test_path_length_is_at_least_the_optimum(points):
    path = BSplinePath(points, 4)
    qs = path(np.linspace(0, 1, 801))
    assert path_length(qs) >= monotonic_optimum(qs[0], qs[-1]) - 1e-9
    assert l2_length(qs) <= path_length(qs) + 1e-12


def test_length_of_a_sampled_polyline():
    qs = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [0.0, 2.0]])
    assert path_length(qs) == pytest.approx(4.0)
    assert l2_length(qs) == pytest.approx(4.0)
    assert monotonic_optimum(qs[0], qs[-1]) == pytest.approx(2.0)


# ------------------------------------------------------------- curvature
def test_curvature_of_a_straight_line_is_zero():
    path = greville_line([0.0, 1.0, -1.0], [2.0, -1.0, 0.5])
    s = np.linspace(0, 1, 101)
    np.testing.assert_allclose(curvature(path, s), 0.0, atol=1e-6)
    # Also for a straight segment travelled at a varying speed.
    even = BSplinePath(np.linspace([0.0, 1.0], [2.0, -1.0], 9), 4)
    np.testing.assert_allclose(curvature(even, s), 0.0, atol=1e-6)


@pytest.mark.parametrize("radius", [0.5, 2.0])
def test_curvature_of_a_circular_arc_is_one_over_radius(radius):
    # Least-squares fit of a B-spline to half a circle, in two joints.
    m, k = 24, 4
    s = np.linspace(0, 1, 2000)
    targets = radius * np.column_stack([np.cos(np.pi * s), np.sin(np.pi * s)])
    basis = basis_matrix(s, m, k)
    points, *_ = np.linalg.lstsq(basis, targets, rcond=None)
    path = BSplinePath(points, k)
    inner = np.linspace(0.05, 0.95, 91)
    np.testing.assert_allclose(curvature(path, inner), 1.0 / radius, rtol=1e-2)


def test_curvature_does_not_depend_on_the_extra_joints_idling():
    """Adding a joint that does not move leaves the curvature unchanged."""
    rng = np.random.default_rng(0)
    points = rng.normal(size=(8, 2))
    s = np.linspace(0.01, 0.99, 50)
    flat = curvature(BSplinePath(points, 4), s)
    padded = curvature(BSplinePath(np.column_stack([points, np.full(8, 0.3)]), 4), s)
    np.testing.assert_allclose(padded, flat, rtol=1e-9, atol=1e-9)


def test_curvature_of_a_resting_path_is_zero():
    path = BSplinePath(np.ones((6, 3)), 4)
    np.testing.assert_array_equal(curvature(path, np.linspace(0, 1, 11)), 0.0)


# --------------------------------------------------------- check parameters
@settings(max_examples=60, deadline=None)
@given(
    points=arrays(
        np.float64,
        st.tuples(st.integers(4, 10), st.integers(1, 4)),
        elements=st.floats(-3.0, 3.0),
    ),
    max_step=st.floats(0.005, 0.5),
)
def test_check_parameters_bound_every_joint_step(points, max_step):
    path = BSplinePath(points, 4)
    s = check_parameters(path, max_step)
    assert s[0] == 0.0 and s[-1] == 1.0
    assert np.all(np.diff(s) > 0)
    steps = np.abs(np.diff(path(s), axis=0))
    assert np.all(steps <= max_step + 1e-12)


def test_check_parameters_of_a_fast_path_are_refined():
    """A path that moves 40 rad in one joint, checked at 0.001 rad: > 40000 parameters."""
    path = greville_line([0.0, 0.0], [40.0, 0.1])
    s = check_parameters(path, 1e-3)
    assert s[0] == 0.0 and s[-1] == 1.0
    assert np.max(np.abs(np.diff(path(s), axis=0))) <= 1e-3 + 1e-12
    assert len(s) >= 40000


def test_check_parameters_of_a_resting_path():
    s = check_parameters(BSplinePath(np.zeros((5, 2)), 4), 0.01)
    assert s[0] == 0.0 and s[-1] == 1.0


def test_check_parameters_are_not_wasteful():
    """A straight path of 1 rad checked at 0.01 rad needs about 100 parameters, not 4001."""
    s = check_parameters(greville_line([0.0], [1.0]), 0.01)
    assert 100 <= len(s) <= 110


# ------------------------------------------------------------ verification
@pytest.fixture(scope="module")
def arm_world():
    robot = dh_robot(planar_chain_dict([1.0, 1.0], width=0.1))
    return CollisionWorld(robot, [sphere("ball", 0.2, [1.2, 1.2, 0.0])])


def test_verify_path_finds_the_collision(arm_world):
    robot = arm_world.robot
    # Sweep joint 1 from -0.5 to 2.0 rad: the stretched arm passes through the ball at 45 deg.
    path = greville_line([-0.5, 0.0], [2.0, 0.0])
    result = verify_path(arm_world, path, 0.01, robot.lower, robot.upper)
    assert not result.collision_free
    assert result.within_limits
    s_hit, name_a, name_b = result.first_collision
    assert "ball" in (name_a, name_b)
    angle = path(s_hit)[0]
    assert 0.5 < angle < np.pi / 4 + 1e-9  # first contact before the centre line
    # Touching (clearance below 1e-5 m) counts as a collision too.
    assert np.all(result.min_distance[np.isin(result.s, result.colliding_s)] <= 1e-5)
    assert len(result.s) == len(result.configurations) == len(result.min_distance)


def test_verify_path_accepts_a_free_path(arm_world):
    robot = arm_world.robot
    path = greville_line([-0.5, 0.0], [0.3, 0.2])
    result = verify_path(arm_world, path, 0.01, robot.lower, robot.upper)
    assert result.collision_free and result.within_limits
    assert result.first_collision is None and result.colliding_s.size == 0
    assert np.all(result.min_distance > 0)
    # Every checked configuration is a point of the path, no joint step above the bound.
    np.testing.assert_allclose(result.configurations, path(result.s), atol=1e-12)
    assert np.max(np.abs(np.diff(result.configurations, axis=0))) <= 0.01 + 1e-12


def test_verify_path_reports_joint_limit_violation(arm_world):
    robot = arm_world.robot
    path = greville_line([-0.5, 0.0], [-0.5, 3.5])  # past +pi on joint 2
    result = verify_path(arm_world, path, 0.05, robot.lower, robot.upper)
    assert not result.within_limits


def test_thin_wall_between_joint_steps_is_caught():
    """A 1 mm wall that 0.01 rad joint steps jump over is still found.

    The 1 mm wide arm sweeps 2.5 rad; its tip moves 2 cm per 0.01 rad, so
    checking every 0.01 rad misses the wall, but conservative advancement
    (steps bounded by the clearance) cannot.
    """
    robot = dh_robot(planar_chain_dict([1.0, 1.0], width=0.001))
    # Thin wall across the tip's circle at radius ~2, between two uniform checks.
    path = greville_line([-0.5, 0.0], [2.0, 0.0])
    uniform = check_parameters(path, 0.01)
    angles = path(uniform)[:, 0]
    gap = int(np.argmin(np.abs(angles - 0.8)))
    between = 0.5 * (angles[gap] + angles[gap + 1])
    tip_zone = np.array([np.cos(between), np.sin(between), 0.0]) * 1.95
    wall = box("wall", [0.1, 0.001, 0.05], tip_zone, rpy=(0.0, 0.0, between))
    world = CollisionWorld(robot, [wall])
    assert not any(world.in_collision(q) for q in path(uniform)), "uniform checks must miss it"
    result = verify_path(world, path, 0.01, robot.lower, robot.upper)
    assert not result.collision_free
    assert result.first_collision[1:] in (("link2_0", "wall"), ("wall", "link2_0"))


def _dense_exact_minimum(world, path, count: int) -> float:
    """The smallest exact distance over every pair at ``count`` uniform parameters."""
    qs = path(np.linspace(0.0, 1.0, count))
    everything = np.ones((len(qs), world.num_pairs), dtype=bool)
    return float(np.min(world.exact_distances_many(qs, everything)))


def test_clearance_is_certified_below_the_continuous_minimum_and_near_it():
    """Known geometry: the certified figure is below the path's true minimum, and near it."""
    from varplan_pin.geometry.verification import CLEARANCE_FRACTION, certify_clearance

    robot = dh_robot(planar_chain_dict([1.0, 1.0], width=0.1))
    world = CollisionWorld(robot, [sphere("ball", 0.2, [1.2, 1.2, 0.0])])
    path = greville_line([-0.5, 0.0], [0.3, 0.2])
    clearance = certify_clearance(world, path)
    truth = _dense_exact_minimum(world, path, 20001)
    assert clearance.certified <= truth + 1e-9
    assert clearance.certified >= CLEARANCE_FRACTION * clearance.sampled - 1e-12
    assert clearance.sampled - truth < 0.02 * truth  # the samples found the minimum's basin
    # The cheap bounds of the plain verification are far looser.
    result = verify_path(world, path, 0.01, robot.lower, robot.upper)
    assert np.min(result.min_distance) < clearance.certified - 0.05


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_certified_clearance_is_a_lower_bound_of_every_pair_on_random_paths(seed):
    """Random collision-free paths of a 3-link arm among spheres: the law holds for every pair."""
    from varplan_pin.geometry.verification import certify_clearance

    robot = dh_robot(planar_chain_dict([1.0, 0.8, 0.6], width=0.1))
    world = CollisionWorld(
        robot, [sphere("a", 0.3, [1.5, 1.5, 0.0]), sphere("b", 0.25, [-1.2, 1.4, 0.0])]
    )
    rng = np.random.default_rng(seed)
    points = rng.uniform(-1.5, 1.5, size=(6, 3))
    path = BSplinePath(points, 4)
    if not verify_path(world, path, 0.05, robot.lower, robot.upper).collision_free:
        return
    clearance = certify_clearance(world, path)
    truth = _dense_exact_minimum(world, path, 4001)
    assert clearance.certified <= min(truth, clearance.sampled) + 1e-9


def test_mesh_clearance_is_below_the_exact_mesh_minimum(panda):
    """Meshes: the certified figure bounds the mesh distances, not only their hulls."""
    from varplan_pin.geometry.verification import certify_clearance

    world = CollisionWorld(panda, [box("crate", [0.3, 0.3, 0.3], [0.45, 0.0, 0.2])])
    q0 = np.array([0.6, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    q1 = np.array([-0.6, -0.2, 0.1, -2.2, 0.2, 2.0, 0.6])
    path = greville_line(q0, q1)
    assert verify_path(world, path, 0.05, panda.lower, panda.upper).collision_free
    clearance = certify_clearance(world, path)
    truth = _dense_exact_minimum(world, path, 801)
    assert clearance.certified <= truth + 1e-9
    hulls = world.full_bounds_many(path(np.linspace(0.0, 1.0, 801)))
    assert clearance.sampled > float(np.min(hulls))  # exact meshes, not their hulls


@given(
    st.lists(
        st.tuples(st.floats(0.0, 1.0), st.floats(1e-9, 0.5), st.integers(2, 64)),
        min_size=1,
        max_size=20,
    )
)
def test_refinement_points_are_the_interior_of_equal_splits(intervals):
    """The verifier's refinement points: for every interval, the interior
    points of ``np.linspace`` over it, bit for bit and in order."""
    from varplan_pin.geometry.verification import _interior_points

    lo = np.array([a for a, _, _ in intervals])
    hi = lo + np.array([w for _, w, _ in intervals])
    pieces = np.array([k for _, _, k in intervals])
    expected = np.concatenate(
        [np.linspace(a, b, k + 1)[1:-1] for a, b, k in zip(lo, hi, pieces, strict=True)]
    )
    np.testing.assert_array_equal(_interior_points(lo, hi, pieces), expected)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    spans=st.integers(1, 12),
    columns=st.integers(1, 4),
)
def test_span_maximum_is_the_largest_row_over_the_spans_an_interval_meets(seed, spans, columns):
    """Brute force: every span whose closed extent meets [a, b] (by the
    right-continuous span lookup), its row's maximum, for every interval."""
    from varplan_pin.geometry.verification import _span_maximum

    rng = np.random.default_rng(seed)
    breaks = np.sort(np.concatenate([[0.0, 1.0], rng.random(spans - 1)]))
    per_span = rng.random((spans, columns))
    a = rng.random(40)
    b = np.minimum(a + rng.random(40) * rng.choice([0.05, 0.5, 1.0]), 1.0)
    got = _span_maximum(breaks, per_span)(a, b)
    last = spans - 1
    for k in range(len(a)):
        first = min(max(int(np.searchsorted(breaks, a[k], side="right")) - 1, 0), last)
        final = min(max(int(np.searchsorted(breaks, b[k], side="right")) - 1, 0), last)
        np.testing.assert_array_equal(got[k], per_span[first : final + 1].max(axis=0))
