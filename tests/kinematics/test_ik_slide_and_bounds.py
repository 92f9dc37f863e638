"""Sliding IK solutions along the self-motion manifold, batched clearance bounds, certified checks.

* :func:`varplan_pin.kinematics.ik.closest_solution` on the benchmark's 7-DoF Panda: the
  result still satisfies the end condition, is never farther from the
  reference, usually nearer, and keeps a given predicate (a joint bound, no
  collision in a benchmark scene).
* :meth:`CollisionWorld.clearance_bounds_many` equals
  :meth:`CollisionWorld.clearance_bounds` configuration by configuration, and
  its bounds are lower bounds of the exact distances.
* :func:`varplan_pin.geometry.verification.verify_path` (certified intervals): a verified
  path is free at dense samples, a reported collision is consistent, and the
  checked grid is sorted, spans [0, 1] and has joint steps of at most
  ``max_step``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from varplan_pin.bench import mbm
from varplan_pin.core.bspline import BSplinePath
from varplan_pin.ends import Configuration, EndCondition, Pose, Position
from varplan_pin.geometry.verification import Verification, verify_path
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.kinematics.ik import STALL_ITERATIONS, closest_solution, solve_ik
from varplan_pin.robots.robot import Robot

END_TOL = 1e-8  # [m and rad] residual of a returned solution
BOUND_TOL = 1e-9  # [m] agreement of bounds, and slack of a lower bound over the exact distance
MIN_CLEARANCE = 1e-5  # [m] verify_path's default: at or below it counts as a collision
PROBLEM = ("bookshelf_small", 2)  # shelves close around the goal: slides and paths do collide


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def robot() -> Robot:
    """The benchmark's Panda (7 joints, tool frame ``panda_hand``)."""
    return mbm.mbm_robot()


@pytest.fixture(scope="module")
def scene():
    """A benchmark scene with a pose goal inside a bookshelf."""
    return mbm.problem_scene(mbm.get_problem(*PROBLEM), "pose")


@pytest.fixture(scope="module")
def world(scene) -> CollisionWorld:
    """The scene's collision world (shared: only read-only queries are compared on it)."""
    return CollisionWorld(scene.robot, scene.obstacles)


# ------------------------------------------------------------------- helpers
def ik_solution(
    robot: Robot, end: EndCondition, rng: np.random.Generator, attempts: int = 40
) -> np.ndarray | None:
    """A converged IK solution of ``end`` from random starts, or None."""
    for _ in range(attempts):
        q0 = robot.random_configuration(rng)
        q, ok = solve_ik(robot, end, q0, stall_iterations=STALL_ITERATIONS)
        if ok:
            return q
    return None


def random_end(robot: Robot, kind: str, rng: np.random.Generator) -> EndCondition:
    """A reachable end condition: the tool pose or position at a random configuration."""
    q_true = robot.random_configuration(rng)
    if kind == "pose":
        return Pose(robot.tool_placement(q_true))
    return Position(robot.tool_position(q_true))


def slide_cases(
    robot: Robot, kind: str, seed: int, count: int
) -> list[tuple[EndCondition, np.ndarray, np.ndarray]]:
    """``count`` triples ``(end, q, reference)``: ``q`` solves ``end``, ``reference`` is random."""
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < count:
        end = random_end(robot, kind, rng)
        q = ik_solution(robot, end, rng)
        if q is not None:
            cases.append((end, q, robot.random_configuration(rng)))
    return cases


def residual_norm(robot: Robot, end: EndCondition, q: np.ndarray) -> float:
    return float(np.linalg.norm(end.residual(robot, q)))


def distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))


def exact_pair_distances(world: CollisionWorld, q: np.ndarray) -> np.ndarray:
    """Every pair's distance on the exact geometry at ``q``, at most 0 where the pair collides.

    Uses its own Pinocchio and geometry data, so the world's caches are untouched.
    """
    data = world.model.createData()
    em, ed = world.exact_model, pin.GeometryData(world.exact_model)
    pin.forwardKinematics(world.model, data, q)
    pin.updateGeometryPlacements(world.model, data, em, ed)
    dists = np.array([pin.computeDistance(em, ed, k).min_distance for k in range(world.num_pairs)])
    hits = np.array([pin.computeCollision(em, ed, k) for k in range(world.num_pairs)], dtype=bool)
    return np.where(hits, np.minimum(dists, 0.0), dists)


def mixed_configurations(scene, seed: int, count: int) -> np.ndarray:
    """Half near the start (among the shelves, some colliding), half uniformly random."""
    robot = scene.robot
    rng = np.random.default_rng(seed)
    near = scene.start.q + rng.normal(0.0, 0.4, (count // 2, robot.num_joints))
    far = np.array([robot.random_configuration(rng) for _ in range(count - count // 2)])
    return np.clip(np.vstack([near, far]), robot.lower, robot.upper)


# ------------------------------------------------------- closest_solution
@pytest.mark.parametrize("kind", ["pose", "position"])
def test_slide_keeps_the_end_condition_and_never_moves_away(robot, kind):
    """On the end condition, within the limits, never farther and usually nearer."""
    cases = slide_cases(robot, kind, seed=11, count=12)
    reductions = []
    for end, q, reference in cases:
        out = closest_solution(robot, end, q, reference)
        assert residual_norm(robot, end, out) < END_TOL
        assert robot.within_limits(out, tol=0.0)
        before, after = distance(q, reference), distance(out, reference)
        assert after <= before + 1e-12
        reductions.append(before - after)
    reductions = np.array(reductions)
    # A 1-D (pose) or 4-D (position) self-motion lets most solutions move toward the reference.
    assert np.mean(reductions) > 0.05
    assert np.count_nonzero(reductions > 1e-6) >= len(cases) // 2


def test_slide_moves_a_pose_solution_substantially_along_its_self_motion(robot):
    """Not only tiny corrections: some solutions travel far and still reach the same pose."""
    moved = []
    for end, q, reference in slide_cases(robot, "pose", seed=12, count=10):
        out = closest_solution(robot, end, q, reference)
        np.testing.assert_allclose(
            robot.tool_placement(out).homogeneous, end.target.homogeneous, atol=1e-8
        )
        moved.append(float(np.max(np.abs(out - q))))
    assert max(moved) > 0.2  # [rad] in some joint


def test_slide_of_a_configuration_end_returns_q_unchanged(robot):
    rng = np.random.default_rng(13)
    for _ in range(5):
        q = robot.random_configuration(rng)
        reference = robot.random_configuration(rng)
        end = Configuration(q)
        out = closest_solution(robot, end, q, reference)
        np.testing.assert_array_equal(out, q)
        # The predicate does not matter either: there is nothing to slide along.
        out = closest_solution(robot, end, q, reference, is_free=lambda x: False)
        np.testing.assert_array_equal(out, q)


def test_slide_respects_a_joint_bound_predicate(robot):
    """A predicate that the unconstrained slide would break holds at the constrained result.

    The bound on ``panda_joint1`` (index 0) is put halfway between where the
    solution starts and where the free slide ends, so the free slide crosses it.
    """
    biting = 0
    for end, q, reference in slide_cases(robot, "pose", seed=14, count=16):
        free_out = closest_solution(robot, end, q, reference)
        shift = free_out[0] - q[0]
        if abs(shift) < 1e-2:
            continue
        middle = q[0] + 0.5 * shift
        sign = np.sign(shift)

        def is_free(x: np.ndarray, middle=middle, sign=sign) -> bool:
            return bool(sign * (x[0] - middle) < 0.0)

        assert not is_free(free_out) and is_free(q)
        out = closest_solution(robot, end, q, reference, is_free=is_free)
        assert is_free(out)
        assert residual_norm(robot, end, out) < END_TOL
        assert distance(out, reference) <= distance(q, reference) + 1e-12

        def first_blocked(xs: np.ndarray, is_free=is_free) -> int:
            blocked = [i for i, x in enumerate(xs) if not is_free(x)]
            return blocked[0] if blocked else -1

        # The batched test of the whole slide ends at the same iterate (to
        # rounding: the batched slide runs compiled when the extension is built).
        batched = closest_solution(
            robot, end, q, reference, is_free=is_free, first_blocked=first_blocked
        )
        np.testing.assert_allclose(batched, out, rtol=0, atol=1e-9)
        biting += 1
    assert biting >= 3


def test_slide_stays_collision_free_in_a_benchmark_scene(robot, scene, world):
    """With ``is_free`` = not in collision, the slide never ends in the shelves."""
    rng = np.random.default_rng(15)
    end = scene.goal  # the hand pose inside the bookshelf

    def is_free(x: np.ndarray) -> bool:
        return not world.in_collision(x)

    checked = unconstrained_collisions = 0
    for _ in range(60):
        q = ik_solution(robot, end, rng, attempts=1)
        if q is None or not is_free(q):
            continue
        reference = robot.random_configuration(rng)
        out = closest_solution(robot, end, q, reference, is_free=is_free)
        assert is_free(out)
        assert residual_norm(robot, end, out) < END_TOL
        assert distance(out, reference) <= distance(q, reference) + 1e-12
        unconstrained_collisions += not is_free(closest_solution(robot, end, q, reference))
        checked += 1
    assert checked >= 5
    assert unconstrained_collisions >= 1  # the predicate did change some answers


# -------------------------------------------------- clearance_bounds_many
def needed_arrays(num_configs: int, num_pairs: int) -> dict[str, np.ndarray | float]:
    """Kinds of ``needed``: scalar infinity (all pairs), scalar zero, and a mix per row."""
    rng = np.random.default_rng(21)
    mixed = rng.uniform(0.0, 0.2, (num_configs, num_pairs))
    mixed[0::3] = np.inf
    mixed[1::3] = 0.0
    return {"inf": np.inf, "zero": 0.0, "mixed": mixed}


@pytest.mark.parametrize("batched", [True, False], ids=["extension", "python-loop"])
@pytest.mark.parametrize("kind", ["inf", "zero", "mixed"])
def test_clearance_bounds_many_equals_clearance_bounds_row_by_row(scene, kind, batched):
    """Same bounds and collision flags as one :meth:`clearance_bounds` call per configuration.

    Coal warm-starts each pair from its last query, so each side has a fresh
    world and both see the same queries in the same order. The extension's
    oriented-box gaps clear some pairs before their hull query: there its
    bound is the gap, at least what the pair needs and at most the hull bound.
    """
    qs = mixed_configurations(scene, seed=22, count=40)
    batch_world = CollisionWorld(scene.robot, scene.obstacles)
    if not batched:
        batch_world._batch = None
    single_world = CollisionWorld(scene.robot, scene.obstacles)
    needed = needed_arrays(len(qs), batch_world.num_pairs)[kind]
    bounds, colliding = batch_world.clearance_bounds_many(qs, needed)
    assert bounds.shape == (len(qs), batch_world.num_pairs)
    assert colliding.shape == (len(qs),) and colliding.dtype == bool
    rows = np.broadcast_to(needed, bounds.shape)
    boxed = 0
    for i, q in enumerate(qs):
        expected, hit = single_world.clearance_bounds(q, np.array(rows[i]))
        if batched:
            gap = np.abs(bounds[i] - expected) > BOUND_TOL
            assert np.all(bounds[i][gap] >= rows[i][gap]), f"configuration {i}"
            assert np.all(bounds[i][gap] <= expected[gap]), f"configuration {i}"
            boxed += np.count_nonzero(gap)
        else:
            np.testing.assert_allclose(
                bounds[i], expected, rtol=0.0, atol=BOUND_TOL, err_msg=f"{i}"
            )
        assert bool(colliding[i]) == hit, f"configuration {i}"
    assert 0 < np.count_nonzero(colliding) < len(qs)
    if batched and kind != "inf":
        assert boxed > 0  # the box gaps did clear pairs


def test_clearance_bounds_many_are_lower_bounds_of_the_exact_distances(scene, world):
    qs = mixed_configurations(scene, seed=23, count=24)
    needed = needed_arrays(len(qs), world.num_pairs)
    full, full_hits = world.clearance_bounds_many(qs, needed["inf"])
    mixed, _ = world.clearance_bounds_many(qs, needed["mixed"])
    collisions = 0
    for i, q in enumerate(qs):
        exact = exact_pair_distances(world, q)
        for bounds in (full[i], mixed[i]):
            # GJK stops within a relative 1e-9 or so: hull vs cylinder at 1 m can read 1.5 nm long.
            assert np.all(bounds <= exact + BOUND_TOL + 1e-8 * np.abs(exact)), f"configuration {i}"
            assert np.min(bounds) <= world.exact_min_distance(q)[0] + BOUND_TOL
        # Every pair queried: the flag is the exact collision check.
        in_collision = world.in_collision(q)
        assert bool(full_hits[i]) == in_collision, f"configuration {i}"
        collisions += in_collision
    assert 0 < collisions < len(qs)


def test_clearance_bounds_many_queries_only_where_needed(scene, world):
    """Sphere bounds alone where they reach ``needed``; more queries only tighten bounds."""
    qs = mixed_configurations(scene, seed=24, count=30)
    spheres, no_hits = world.clearance_bounds_many(qs, -np.inf)  # nothing is needed
    assert not no_hits.any()
    zero, _ = world.clearance_bounds_many(qs, 0.0)
    full, _ = world.clearance_bounds_many(qs, np.inf)
    far = spheres >= 0.0
    assert far.any() and (~far).any()
    np.testing.assert_array_equal(zero[far], spheres[far])
    assert np.all(zero >= spheres - BOUND_TOL)
    assert np.all(full >= zero - BOUND_TOL)
    # Exact queries do tighten: the hulls are much closer bounds than the spheres.
    assert np.mean(full - spheres) > 0.01


# --------------------------------------------------------------- verify_path
def check_verification(world: CollisionWorld, path: BSplinePath, max_step: float) -> Verification:
    """Run :func:`verify_path` and assert the properties every outcome must have."""
    robot = world.robot
    result = verify_path(world, path, max_step, robot.lower, robot.upper)
    assert result.complete
    s = result.s
    assert s[0] == 0.0 and s[-1] == 1.0
    assert np.all(np.diff(s) > 0.0)
    np.testing.assert_allclose(result.configurations, path(s), atol=1e-12)
    steps = np.abs(np.diff(result.configurations, axis=0))
    assert np.all(steps <= max_step + 1e-9)
    assert len(result.min_distance) == len(s)
    if result.collision_free:
        assert result.first_collision is None and result.colliding_s.size == 0
        assert np.all(result.min_distance > MIN_CLEARANCE)
        dense = path(np.linspace(0.0, 1.0, 400))
        hits = [i for i, q in enumerate(dense) if world.in_collision(q)]
        assert not hits, f"certified free, but collides at dense samples {hits[:5]}"
    else:
        assert result.first_collision is not None
        assert result.colliding_s.size > 0
        s_hit = result.first_collision[0]
        assert s_hit in result.colliding_s
        assert s_hit == result.colliding_s[0]
        assert set(result.colliding_s) <= set(s)
        # A reported collision is a real contact (within the clearance) on the exact geometry.
        assert world.exact_min_distance(path(s_hit))[0] <= MIN_CLEARANCE + BOUND_TOL
    return result


def make_path(anchor: np.ndarray, offset: np.ndarray, bumps: np.ndarray, order: int, lower, upper):
    """A straight line ``anchor -> anchor + offset`` with ``bumps`` added to its inner points."""
    count = len(bumps)
    w = np.linspace(0.0, 1.0, count)[:, None]
    points = anchor + w * offset
    points[1:-1] += bumps[1:-1]
    return BSplinePath(np.clip(points, lower, upper), order)


@st.composite
def benchmark_paths(draw, anchors: tuple[np.ndarray, ...], lower, upper):
    """Straight or curved B-spline paths from a collision-free benchmark configuration."""
    order = draw(st.integers(2, 5))
    count = draw(st.integers(max(order, 2), 7))
    anchor = anchors[draw(st.integers(0, len(anchors) - 1))]
    offset = draw(arrays(float, 7, elements=st.floats(-1.2, 1.2)))
    bend = draw(st.sampled_from([0.0, 0.2, 0.5]))  # 0: a straight line
    bumps = bend * draw(arrays(float, (count, 7), elements=st.floats(-1.0, 1.0)))
    return make_path(anchor, offset, bumps, order, lower, upper)


_ROBOT = mbm.mbm_robot()
_PROBLEM = mbm.get_problem(*PROBLEM)
_ANCHORS = (np.array(_PROBLEM.start), np.array(_PROBLEM.goal))


@settings(max_examples=15, deadline=None, derandomize=True)
@given(
    path=benchmark_paths(_ANCHORS, _ROBOT.lower, _ROBOT.upper),
    max_step=st.sampled_from([0.02, 0.05, 0.1]),
)
def test_verify_path_certificates_hold_on_dense_samples(world, path, max_step):
    check_verification(world, path, max_step)


def test_verify_path_reports_both_outcomes_consistently(world):
    """Seeded paths of both kinds, so neither branch of the checks is left untested."""
    rng = np.random.default_rng(31)
    lower, upper = _ROBOT.lower, _ROBOT.upper
    outcomes = []
    for i in range(12):
        order = int(rng.integers(2, 6))
        count = int(rng.integers(order, 8))
        offset = rng.uniform(-1.0, 1.0, 7)
        bumps = (0.0 if i % 3 == 0 else 0.3) * rng.normal(size=(count, 7))
        path = make_path(_ANCHORS[i % 2], offset, bumps, order, lower, upper)
        outcomes.append(check_verification(world, path, 0.05).collision_free)
    assert any(outcomes) and not all(outcomes)


def test_verify_path_finds_a_collision_the_dense_samples_show(world):
    """A path through the shelves (seen at dense samples) is never certified free."""
    rng = np.random.default_rng(32)
    found = 0
    for _ in range(20):
        path = make_path(
            _ANCHORS[1], rng.uniform(-1.0, 1.0, 7), np.zeros((4, 7)), 4, _ROBOT.lower, _ROBOT.upper
        )
        dense = path(np.linspace(0.0, 1.0, 400))
        if not any(world.in_collision(q) for q in dense):
            continue
        found += 1
        result = check_verification(world, path, 0.05)
        assert not result.collision_free
    assert found >= 3
