"""The OMPL peer planner (RRT-Connect + simplifier on the convex-hull geometry)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ompl")

from varplan_pin import SolverNotFound
from varplan_pin.bench import mbm  # noqa: E402
from varplan_pin.bench.peers import available_peers, get_peer, plan_ompl  # noqa: E402
from varplan_pin.bench.peers.ompl_ import HullChecker, PeerPath  # noqa: E402
from varplan_pin.core.bspline import BSplinePath
from varplan_pin.geometry.verification import verify_path  # noqa: E402
from varplan_pin.geometry.world import CollisionWorld

# box:1 with seed 0: RRT-Connect finds a path in well under a second and the
# simplified polyline passes the exact-geometry verification (not every
# problem and seed does: the discrete motion check at 0.01 rad can miss thin
# penetrations, see the module docstring of varplan_pin.bench.peers.ompl_).
PROBLEM = ("box", 1)
SEED = 0
# RRT-Connect and its simplifier run on the wall clock: a generous limit keeps
# a loaded machine (pytest -n 2) from cutting either short, so the same seed
# gives the same path.
TIME_LIMIT = 60.0


@pytest.fixture(scope="module")
def box_problem():
    scene = mbm.problem_scene(mbm.get_problem(*PROBLEM), "config")
    world = CollisionWorld(scene.robot, scene.obstacles)
    return world, scene.start.q, scene.goal.q


@pytest.fixture(scope="module")
def box_path(box_problem) -> PeerPath:
    world, q_start, q_goal = box_problem
    return plan_ompl(world, q_start, q_goal, seed=SEED, time_limit=TIME_LIMIT)


def colliding_configuration(world: CollisionWorld, seed: int = 0) -> np.ndarray:
    """A configuration within the joint limits that collides on the hull geometry."""
    checker = HullChecker(world)
    rng = np.random.default_rng(seed)
    for _ in range(10_000):
        q = world.robot.random_configuration(rng)
        if checker.within_limits(q) and checker.in_collision(q):
            return q
    raise AssertionError("no colliding configuration found")


def test_finds_a_verified_path(box_problem, box_path):
    world, q_start, q_goal = box_problem
    lower, upper = world.robot.lower, world.robot.upper
    result = box_path
    assert result.found, result.reason
    assert result.reason == ""
    assert result.planner == "ompl-rrtconnect"
    assert 0.0 < result.planning_time < 10.0
    waypoints = result.waypoints
    assert waypoints.ndim == 2 and waypoints.shape[1] == world.robot.num_joints
    assert len(waypoints) >= 2
    np.testing.assert_allclose(waypoints[0], q_start, atol=1e-12)
    np.testing.assert_allclose(waypoints[-1], q_goal, atol=1e-12)
    checker = HullChecker(world)
    assert all(checker(q) for q in waypoints)
    # The order-2 B-spline through the waypoints is the polyline itself.
    polyline = BSplinePath(waypoints, order=2)
    np.testing.assert_allclose(polyline(np.linspace(0, 1, len(waypoints))), waypoints, atol=1e-12)
    verification = verify_path(world, polyline, 0.05, lower, upper)
    assert verification.complete
    assert verification.within_limits
    assert verification.collision_free, verification.first_collision


def test_same_seed_same_path(box_problem, box_path):
    world, q_start, q_goal = box_problem
    again = plan_ompl(world, q_start, q_goal, seed=SEED, time_limit=TIME_LIMIT)
    assert again.found
    np.testing.assert_array_equal(again.waypoints, box_path.waypoints)


def test_unsimplified_path_is_longer(box_problem, box_path):
    world, q_start, q_goal = box_problem
    raw = plan_ompl(world, q_start, q_goal, seed=SEED, simplify=False, time_limit=TIME_LIMIT)
    assert raw.found
    length = np.linalg.norm(np.diff(raw.waypoints, axis=0), axis=1).sum()
    simplified = np.linalg.norm(np.diff(box_path.waypoints, axis=0), axis=1).sum()
    assert simplified <= length + 1e-9


@pytest.mark.parametrize("end", ["start", "goal"])
def test_end_in_collision_is_reported(box_problem, end):
    world, q_start, q_goal = box_problem
    bad = colliding_configuration(world)
    ends = (bad, q_goal) if end == "start" else (q_start, bad)
    result = plan_ompl(world, *ends, time_limit=1.0)
    assert not result.found
    assert result.reason == f"{end} configuration in collision (convex-hull geometry)"
    assert result.waypoints.shape == (0, world.robot.num_joints)


def test_end_outside_limits_is_reported(box_problem):
    world, q_start, q_goal = box_problem
    bad = q_goal.copy()
    bad[0] = world.robot.upper[0] + 0.1
    result = plan_ompl(world, q_start, bad, time_limit=1.0)
    assert not result.found
    assert "outside the joint limits" in result.reason


def test_timeout_is_reported(box_problem):
    world, q_start, q_goal = box_problem
    result = plan_ompl(world, q_start, q_goal, time_limit=1e-3)
    assert not result.found
    assert result.reason == "no solution within 0.001 s"
    assert result.planning_time < 1.0


def test_registry():
    assert {"ompl", "ompl_bp"} <= set(available_peers)
    assert get_peer("ompl") is plan_ompl
    assert get_peer("ompl_bp").keywords == {"broad_phase": True}
    with pytest.raises(SolverNotFound, match="available: \\['ompl', 'ompl_bp'\\]"):
        get_peer("nope")


def test_the_broad_phase_checker_gives_the_narrow_phase_answers(box_problem):
    """Same validity on the hull geometry, whichever way the pairs are found."""
    world = box_problem[0]
    plain, broad = HullChecker(world), HullChecker(world, broad_phase=True)
    rng = np.random.default_rng(7)
    qs = np.array([world.robot.random_configuration(rng) for _ in range(300)])
    expected = np.array([plain.in_collision(q) for q in qs])
    assert 20 < expected.sum() < 280
    np.testing.assert_array_equal([broad.in_collision(q) for q in qs], expected)
    np.testing.assert_array_equal(world.hull_collisions(qs), expected)


def test_the_broad_phase_peer_plans_the_same_path(box_problem, box_path):
    """Same validity answers, same seed: OMPL takes the same decisions."""
    world, q_start, q_goal = box_problem
    result = get_peer("ompl_bp")(world, q_start, q_goal, seed=SEED, time_limit=TIME_LIMIT)
    assert result.found, result.reason
    assert result.planner == "ompl-rrtconnect-bp"
    np.testing.assert_array_equal(result.waypoints, box_path.waypoints)
