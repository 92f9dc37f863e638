"""The seeding RRT-Connect: valid paths, and the extension equal to its Python fallback."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from varplan_pin.bench import mbm
from varplan_pin.planning import sampling


def _panda_world(spec: str = "bookshelf_small:32"):
    problem = mbm.parse_spec(spec)
    planner = mbm.problem_scene(problem, "config").planner()
    return planner.world, np.array(problem.start), np.array(problem.goal)


def _run(world, q_start, q_goal, seed: int, max_samples: int):
    rng = np.random.default_rng(seed)
    robot = world.robot
    path = sampling.rrt_connect(
        world, q_start, q_goal, robot.lower, robot.upper, rng,
        edge_step=0.04, max_samples=max_samples, time_limit=600.0,
    )  # fmt: skip
    return path, rng


def _same_steps(monkeypatch, world, q_start, q_goal, seed: int) -> list[np.ndarray]:
    """The extension's path, checked equal to the Python fallback's, bit for bit."""
    compiled, rng_compiled = _run(world, q_start, q_goal, seed=seed, max_samples=8000)
    with monkeypatch.context() as patch:
        patch.setattr(sampling, "_rrt", None)
        python, rng_python = _run(world, q_start, q_goal, seed=seed, max_samples=8000)
    assert compiled is not None and python is not None
    assert len(compiled) == len(python)
    for a, b in zip(compiled, python, strict=True):
        np.testing.assert_array_equal(a, b)
    # Both leave the generator at the same state: what follows does not change.
    assert rng_compiled.random() == rng_python.random()
    return compiled


@pytest.mark.skipif(sampling._rrt is None, reason="extension _rrt not built")
@pytest.mark.parametrize("spec", ["bookshelf_small:32", "box:30"])
def test_extension_takes_the_python_steps(monkeypatch, spec):
    world, q_start, q_goal = _panda_world(spec)
    _same_steps(monkeypatch, world, q_start, q_goal, seed=3)


def test_path_joins_the_ends_with_free_edges():
    world, q_start, q_goal = _panda_world()
    path, _ = _run(world, q_start, q_goal, seed=1, max_samples=8000)
    assert path is not None
    np.testing.assert_array_equal(path[0], q_start)
    np.testing.assert_array_equal(path[-1], q_goal)
    for a, b in zip(path, path[1:], strict=False):
        assert np.max(np.abs(b - a)) <= 0.3 + 1e-12  # max_extension
        assert sampling.edge_free(world, a, b, 0.04)


def test_generator_advances_by_the_samples_used(monkeypatch):
    # The samples are drawn ahead; the generator must end where drawing them
    # one at a time (0.1.0's way) would have left it.
    world, q_start, q_goal = _panda_world()
    n = len(q_start)
    seen: list[int] = []
    original = sampling._advance

    def spy(rng, samples, used):
        seen.append(used)
        original(rng, samples, used)

    monkeypatch.setattr(sampling, "_advance", spy)
    _, rng = _run(world, q_start, q_goal, seed=5, max_samples=8000)
    reference = np.random.default_rng(5)
    reference.random((seen[0], n))
    assert rng.random() == reference.random()


def test_gives_up_after_its_samples():
    world, q_start, q_goal = _panda_world()
    path, rng = _run(world, q_start, q_goal, seed=1, max_samples=3)
    assert path is None
    reference = np.random.default_rng(1)
    reference.random((3, len(q_start)))
    assert rng.random() == reference.random()


def _free_configurations(world, near: np.ndarray, count: int, seed: int) -> np.ndarray:
    """``count`` collision-free configurations within 0.5 rad of ``near``."""
    rng = np.random.default_rng(seed)
    robot = world.robot
    found = []
    while len(found) < count:
        q = np.clip(near + rng.uniform(-0.5, 0.5, near.size), robot.lower, robot.upper)
        if not world.in_collision(q):
            found.append(q)
    return np.array(found)


@pytest.mark.skipif(sampling._rrt is None, reason="extension _rrt not built")
def test_several_roots_join_one_start_and_one_goal_root(monkeypatch):
    """With several roots a tree, the path runs from one start root to one goal
    root over free edges; the extension and the fallback take the same steps."""
    world, q_start, q_goal = _panda_world()
    goals = np.vstack([q_goal, _free_configurations(world, q_goal, 3, seed=7)])
    starts = np.vstack([q_start, _free_configurations(world, q_start, 2, seed=8)])
    path = _same_steps(monkeypatch, world, starts, goals, seed=2)
    assert any(np.array_equal(path[0], q) for q in starts)
    assert any(np.array_equal(path[-1], q) for q in goals)
    for a, b in zip(path, path[1:], strict=False):
        assert sampling.edge_free(world, a, b, 0.04)


def test_colliding_roots_are_dropped():
    world, q_start, q_goal = _panda_world()
    robot = world.robot
    rng = np.random.default_rng(0)
    colliding = next(
        q for q in (robot.random_configuration(rng) for _ in range(500)) if world.in_collision(q)
    )
    with_colliding, _ = _run(
        world, q_start, np.vstack([colliding, q_goal]), seed=1, max_samples=8000
    )
    alone, _ = _run(world, q_start, q_goal, seed=1, max_samples=8000)
    assert with_colliding is not None and len(with_colliding) == len(alone)
    np.testing.assert_array_equal(with_colliding[-1], q_goal)
    path, _ = _run(world, q_start, colliding[None], seed=1, max_samples=8000)
    assert path is None


def _grown_in_steps(world, q_start, q_goal, seed: int, counts: list[int]):
    """The path of one search grown by ``counts`` samples in turn (None after all
    but the last), its samples used, and the generator after."""
    rng = np.random.default_rng(seed)
    robot = world.robot
    search = sampling.ConnectSearch(
        world, q_start, q_goal, robot.lower, robot.upper, edge_step=0.04
    )
    for count in counts[:-1]:
        assert search.grow(rng, count, time_limit=600.0) is None
    return search.grow(rng, counts[-1], time_limit=600.0), search.samples_used, rng


@pytest.mark.parametrize("pure_python", [False, True])
def test_a_search_grown_in_steps_takes_the_steps_of_one_search(monkeypatch, pure_python):
    """A failed search grown further (what later seeding attempts do) finds the
    path one search with all those samples finds, and leaves the generator at
    the same state; in the extension and in the fallback."""
    if pure_python:
        monkeypatch.setattr(sampling, "_rrt", None)
    elif sampling._rrt is None:
        pytest.skip("extension _rrt not built")
    world, q_start, q_goal = _panda_world("box:30")
    at_once, used, rng_once = _grown_in_steps(world, q_start, q_goal, seed=3, counts=[8000])
    stepped, used_stepped, rng_stepped = _grown_in_steps(
        world, q_start, q_goal, seed=3, counts=[5, 20, 8000]
    )
    assert at_once is not None and stepped is not None
    assert used == used_stepped > 25
    assert len(at_once) == len(stepped)
    for a, b in zip(at_once, stepped, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rng_once.random() == rng_stepped.random()


def test_a_found_path_is_kept():
    """Growing a search that found its path returns that path and draws nothing."""
    world, q_start, q_goal = _panda_world()
    robot = world.robot
    rng = np.random.default_rng(1)
    search = sampling.ConnectSearch(
        world, q_start, q_goal, robot.lower, robot.upper, edge_step=0.04
    )
    path = search.grow(rng, 8000, time_limit=600.0)
    assert path is not None
    after = rng.bit_generator.state
    assert search.grow(rng, 8000, time_limit=600.0) is path
    assert rng.bit_generator.state == after


@given(
    seed=st.integers(0, 2**32 - 1), sizes=st.lists(st.integers(2, 12000), min_size=1, max_size=20)
)
@settings(max_examples=60, deadline=None)
def test_two_distinct_draws_what_choice_draws(seed, sizes):
    """The shortcut's pair draw equals numpy's ``choice`` without replacement,
    and leaves the generator where ``choice`` leaves it."""
    ours, numpys = np.random.default_rng(seed), np.random.default_rng(seed)
    for n in sizes:
        expected = tuple(int(k) for k in sorted(numpys.choice(n, size=2, replace=False)))
        assert sampling._two_distinct(ours, n) == expected
    assert ours.random() == numpys.random()
