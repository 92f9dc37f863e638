"""The seeding RRT-Connect: valid paths, and the extension equal to its Python fallback."""

from __future__ import annotations

import numpy as np
import pytest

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


@pytest.mark.skipif(sampling._rrt is None, reason="extension _rrt not built")
@pytest.mark.parametrize("spec", ["bookshelf_small:32", "box:30"])
def test_extension_takes_the_python_steps(monkeypatch, spec):
    world, q_start, q_goal = _panda_world(spec)
    compiled, rng_compiled = _run(world, q_start, q_goal, seed=3, max_samples=8000)
    monkeypatch.setattr(sampling, "_rrt", None)
    python, rng_python = _run(world, q_start, q_goal, seed=3, max_samples=8000)
    assert compiled is not None and python is not None
    assert len(compiled) == len(python)
    for a, b in zip(compiled, python, strict=True):
        np.testing.assert_array_equal(a, b)
    # Both leave the generator at the same state: what follows does not change.
    assert rng_compiled.random() == rng_python.random()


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
