"""Whole plans on every shipped scene, checked independently of the planner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from varplan_pin.ends import Position
from varplan_pin.geometry.verification import monotonic_optimum
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning import attempt as attempt_module
from varplan_pin.planning import planner, policy, seeding
from varplan_pin.planning.initial_guess import end_candidates, interpolate, ranked_pairs
from varplan_pin.planning.result import Result
from varplan_pin.scene import load_scene, plan

SCENES = sorted((Path(__file__).resolve().parents[2] / "scenes").glob("*.yaml"))
PAPER_SCENES = ["planar_three_obstacles", "staggered_cubes", "shelves", "bars"]


def best_pair_line(scene, count: int):
    """The joint-space line between the best IK pair of ``scene``, ``count`` points."""
    world = CollisionWorld(scene.robot, scene.obstacles)
    rng = np.random.default_rng(0)
    starts = end_candidates(scene.robot, world, scene.start, rng)
    goals = end_candidates(scene.robot, world, scene.goal, rng)
    i, j = ranked_pairs(starts, goals)[0]
    return world, interpolate(starts.configurations[i], goals.configurations[j], count)


def spy_on_solves(monkeypatch, hook):
    """Route every solve of ``plan`` through ``hook(solve, problem, x0, *args, **kwargs)``.

    The hook sees the solved problem and the solve's options (its count
    budget as ``budget``), and calls ``solve(problem, x0, *args, **kwargs)``.
    """
    from varplan_pin.planning import query

    real = query.get_backend

    class SpiedBackend:
        def __init__(self, backend):
            self.backend = backend

        def __getattr__(self, name):
            return getattr(self.backend, name)

        def solve(self, evaluator, x0, deadline=None, budget=None, **kwargs):
            def solve(problem, x0, *args, **options):
                return self.backend.solve(problem.evaluator(), x0, *args, **options)

            return hook(solve, evaluator.problem, x0, deadline, budget=budget, **kwargs)

    monkeypatch.setattr(query, "get_backend", lambda name: SpiedBackend(real(name)))


def test_the_four_paper_scenes_are_shipped():
    assert {p.stem for p in SCENES} >= set(PAPER_SCENES)


@pytest.fixture(scope="module", params=PAPER_SCENES)
def planned(request):
    scene = load_scene(Path(__file__).resolve().parents[2] / "scenes" / f"{request.param}.yaml")
    return scene, plan(scene, seed=0)


def test_plan_is_found_and_verified_independently(planned):
    scene, result = planned
    assert result.found, result.reason
    world = CollisionWorld(scene.robot, scene.obstacles)
    path = result.path
    # Re-check on our own dense grid, finer than the planner's 0.01 rad.
    s = np.linspace(0.0, 1.0, 3001)
    qs = path(s)
    assert np.max(np.abs(np.diff(qs, axis=0))) < 0.01
    assert not any(world.in_collision(q) for q in qs)
    assert np.all(qs >= scene.robot.lower - 1e-9) and np.all(qs <= scene.robot.upper + 1e-9)
    assert scene.start.position_error(scene.robot, qs[0]) < 1e-3
    assert scene.goal.position_error(scene.robot, qs[-1]) < 1e-3
    assert result.metrics["min_distance"] > 0


def test_reported_metrics_match_the_path(planned):
    scene, result = planned
    p = result.control_points
    assert result.metrics["optimal_length"] == pytest.approx(monotonic_optimum(p[0], p[-1]))
    # Total joint movement is at least its monotonic optimum.
    assert result.metrics["path_length"] >= result.metrics["optimal_length"] - 1e-9
    assert result.metrics["start_error"] < 1e-3 and result.metrics["goal_error"] < 1e-3
    # The samples are the checked configurations, consecutive ones within check_step.
    steps = np.abs(np.diff(result.samples, axis=0))
    assert steps.max() <= result.options["check_step"] + 1e-12


def test_result_json_round_trip(planned, tmp_path):
    _, result = planned
    path = tmp_path / "r.json"
    result.to_json(path)
    again = Result.from_json(path)
    assert again.found == result.found
    np.testing.assert_allclose(again.control_points, result.control_points)
    np.testing.assert_allclose(again.path(0.37), result.path(0.37))


@pytest.mark.parametrize("name", PAPER_SCENES)
def test_scene_is_non_trivial(name):
    """The straight joint-space line between the best IK pair collides."""
    scene = load_scene(Path(__file__).resolve().parents[2] / "scenes" / f"{name}.yaml")
    world, line = best_pair_line(scene, 101)
    assert any(world.in_collision(q) for q in line)


def test_plan_is_deterministic_under_a_seed():
    scene = load_scene(SCENES[0].parent / "planar_three_obstacles.yaml")
    a, b = plan(scene, seed=3), plan(scene, seed=3)
    np.testing.assert_array_equal(a.control_points, b.control_points)


def test_blas_runs_single_threaded_while_planning_and_is_restored(monkeypatch):
    """Small dense solves under a process pool: one BLAS thread inside plan(), the
    caller's setting outside it."""
    threadpoolctl = pytest.importorskip("threadpoolctl")

    def blas_threads() -> set[int]:
        return {
            pool["num_threads"]
            for pool in threadpoolctl.threadpool_info()
            if pool["user_api"] == "blas"
        }

    seen: list[set[int]] = []

    def spy(solve, *args, **kwargs):
        seen.append(blas_threads())
        return solve(*args, **kwargs)

    spy_on_solves(monkeypatch, spy)
    scene = load_scene(SCENES[0].parent / "planar_three_obstacles.yaml")
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        assert plan(scene, seed=0).found
        assert blas_threads() == before
    assert seen and all(threads == {1} for threads in seen)


def test_unreachable_goal_is_a_result_not_a_crash():
    scene = load_scene(SCENES[0].parent / "planar_three_obstacles.yaml")
    result = plan(scene, goal=Position(np.array([100.0, 0.0, 0.0])))
    assert not result.found
    assert "out of reach" in result.reason


def test_goal_inside_an_obstacle_is_reported_as_such():
    import pinocchio as pin

    from varplan_pin.geometry.obstacles import Obstacle

    scene = load_scene(SCENES[0].parent / "planar_three_obstacles.yaml")
    goal = np.array([30.0, 10.0, 0.0])
    scene.obstacles.append(Obstacle("cage", "sphere", {"radius": 2.0}, pin.SE3(np.eye(3), goal)))
    result = plan(scene)
    assert not result.found
    assert "goal point [30.0, 10.0, 0.0] is inside obstacle 'cage'" in result.reason


@pytest.mark.parametrize("solver", ["al", "ipopt"])
def test_time_limit_holds_for_both_backends(solver):
    scene = load_scene(SCENES[0].parent / "shelves.yaml")
    result = plan(scene, solver=solver, time_limit=2.0)
    # Solver time is capped; IK and the final verification come on top.
    assert result.timing.get("solver_s", 0.0) < 2.0 + 1.0
    assert result.timing["total_s"] < 2.0 + 15.0


def _planar_line():
    scene = load_scene(SCENES[0].parent / "planar_three_obstacles.yaml")
    return scene, best_pair_line(scene, 12)[1]


def test_a_free_end_in_collision_is_detected_and_fixed_ends_replace_free_ones():
    import pinocchio as pin

    from varplan_pin.ends import Configuration
    from varplan_pin.geometry.obstacles import Obstacle
    from varplan_pin.planning.attempt import _free_end_blocked, _with_fixed_ends
    from varplan_pin.solvers.solution import SolverOutput

    scene, line = _planar_line()

    def output(problem):
        return SolverOutput(line.ravel(), False, "max_iterations", "", 1, 1, 0.0, 0.0, 0.0)

    problem = scene.planner().problem(scene.start, scene.goal)
    assert not _free_end_blocked(problem, output(problem))  # collision-free IK ends
    # A ball on the last link at the goal configuration: the free goal end collides.
    robot = scene.robot
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, line[-1])
    elbow = data.oMi[robot.model.njoints - 1].translation
    ball = Obstacle("ball", "sphere", {"radius": 1.0}, pin.SE3(np.eye(3), elbow))
    blocked_scene = load_scene(SCENES[0].parent / "planar_three_obstacles.yaml")
    blocked_scene.obstacles.append(ball)
    blocked = blocked_scene.planner().problem(blocked_scene.start, blocked_scene.goal)
    assert _free_end_blocked(blocked, output(blocked))
    fixed = _with_fixed_ends(blocked, line)
    assert isinstance(fixed.start, Configuration) and isinstance(fixed.goal, Configuration)
    np.testing.assert_array_equal(fixed.start.q, line[0])
    np.testing.assert_array_equal(fixed.goal.q, line[-1])
    np.testing.assert_array_equal(fixed.sample_params, blocked.sample_params)
    # Fixed ends are never "blocked": their constant constraints are dropped.
    assert not _free_end_blocked(fixed, output(fixed))


def test_a_free_end_that_misses_its_target_is_detected():
    """A free end away from its end condition (e.g. held at a joint limit) calls for
    the fixed-end retry too; ends on their targets and fixed ends do not."""
    from varplan_pin.planning.attempt import (
        Attempt,
        _free_end_missed,
        _with_fixed_ends,
    )

    scene, line = _planar_line()
    problem = scene.planner().problem(scene.start, scene.goal)

    def attempt(points):
        return Attempt(None, points, "", False, None)

    assert not _free_end_missed(problem, attempt(line))  # IK solutions at both ends
    off = line.copy()
    off[-1, 0] += 0.05  # the goal end 0.05 rad off its IK solution: millimetres off target
    assert _free_end_missed(problem, attempt(off))
    assert not _free_end_missed(_with_fixed_ends(problem, off), attempt(off))


def test_an_unconverged_blocked_seeded_solve_is_retried_from_the_seed_with_fixed_ends(
    monkeypatch,
):
    import dataclasses

    from varplan_pin.ends import Configuration

    scene, line = _planar_line()
    problems = []

    def spy(solve, problem, x0, *args, **kwargs):
        problems.append((problem, np.array(x0)))
        out = solve(problem, x0, *args, **kwargs)
        # The first solve "fails" at a blocked free end (and its check, below).
        return dataclasses.replace(out, converged=False) if len(problems) == 1 else out

    real_verify = attempt_module.certify

    def failing_first_verify(*args, **kwargs):
        attempt = real_verify(*args, **kwargs)
        return dataclasses.replace(attempt, ok=False) if len(problems) == 1 else attempt

    spy_on_solves(monkeypatch, spy)
    monkeypatch.setattr(attempt_module, "certify", failing_first_verify)
    monkeypatch.setattr(attempt_module, "_free_end_blocked", lambda problem, output: True)
    result = plan(scene, initial_control_points=line, seed=0)
    assert result.found, result.reason
    assert len(problems) >= 2
    retry, x0 = problems[1]
    assert isinstance(retry.goal, Configuration) and isinstance(retry.start, Configuration)
    np.testing.assert_array_equal(retry.goal.q, line[-1])
    np.testing.assert_array_equal(x0, line.ravel())  # from the seed, not the failed answer


def test_a_failed_first_seed_falls_back_to_the_line_with_a_small_budget(monkeypatch):
    """The first seeding RRT gets FIRST_SEED_SAMPLES; when it finds nothing, the
    straight line stands in with FALLBACK_EVALUATIONS (LATER_FALLBACK_EVALUATIONS
    for later seeds), and later seeds get SEED_SAMPLES, doubled for every seed
    that found nothing before."""

    scene = load_scene(SCENES[0].parent / "shelves.yaml")
    samples, budgets = [], []
    monkeypatch.setattr(
        seeding.ConnectSearch, "grow", lambda self, rng, count, **k: samples.append(count) or None
    )
    monkeypatch.setattr(seeding, "edge_free", lambda *a, **k: False)  # the line collides

    def spy(solve, problem, x0, *args, **kwargs):
        if problem.with_obstacles:
            budgets.append(kwargs.get("budget"))
        return solve(problem, x0, *args, **kwargs)

    spy_on_solves(monkeypatch, spy)
    plan(scene, seed=0, initial_guess="auto", max_restarts=3, time_limit=30)
    assert samples[0] == seeding.FIRST_SEED_SAMPLES < seeding.SEED_SAMPLES
    assert budgets[0] == policy.FALLBACK_EVALUATIONS
    assert budgets[1] == policy.LATER_FALLBACK_EVALUATIONS
    assert len(samples) >= 3  # every attempt seeds first here, and every seed fails
    for failed_before, count in enumerate(samples[1:], start=1):
        doublings = min(failed_before, seeding.MAX_SEED_DOUBLINGS)
        assert count == seeding.SEED_SAMPLES * 2**doublings


def test_a_line_guess_that_settles_where_a_failed_one_did_is_not_solved_again(monkeypatch):
    """Perturbed lines that the obstacle-free warm-up brings back to an earlier
    failed guess are skipped: every line solved with obstacles differs from the
    others by at least SAME_GUESS, and the plan still reports its failure."""
    import dataclasses

    scene, _ = _planar_line()
    free_guesses, line_guesses = [], []

    def spy(solve, problem, x0, *args, **kwargs):
        out = solve(problem, x0, *args, **kwargs)
        (line_guesses if problem.with_obstacles else free_guesses).append(
            problem.control_points(x0 if problem.with_obstacles else out.x)
        )
        return out

    real_verify = attempt_module.certify
    spy_on_solves(monkeypatch, spy)
    monkeypatch.setattr(seeding.ConnectSearch, "grow", lambda *a, **k: None)  # lines only
    monkeypatch.setattr(
        attempt_module,
        "certify",
        lambda *a, **k: dataclasses.replace(real_verify(*a, **k), ok=False),
    )
    # Straight lines only, all with one budget ("auto" gives the line that
    # stands in for a failed first seed a smaller one, and a larger budget
    # makes a repeated guess another solve).
    result = plan(scene, seed=0, max_restarts=6, initial_guess="straight")
    assert not result.found
    # One warm-up per attempt index. A skipped line is not an attempt: the plan
    # goes on until 7 attempts were made, here until the bound on the indices.
    assert result.solver_stats["attempts"] < 7
    assert len(free_guesses) == planner.SKIPPED_INDICES * 7 + 1
    assert 1 <= len(line_guesses) < len(free_guesses)
    for i, a in enumerate(line_guesses):
        for b in line_guesses[i + 1 :]:
            assert np.max(np.abs(a - b)) >= attempt_module.SAME_GUESS


def test_pairs_rank_collision_free_ends_first_then_the_shortest_line():
    """The straight line's Euclidean length decides (the action of a line is half its
    square), not the total joint movement: here they disagree."""
    from varplan_pin.planning.initial_guess import EndCandidates

    start = EndCandidates([np.zeros(2)], [True])
    goals = EndCandidates(
        [np.array([1.8, 0.0]), np.array([1.0, 1.0]), np.array([0.1, 0.0])], [True, True, False]
    )
    # Lengths 1.8, 1.414 and 0.1 (colliding); total movements 1.8, 2.0 and 0.1.
    assert ranked_pairs(start, goals) == [(0, 1), (0, 0), (0, 2)]


def _line_solves(monkeypatch, fallback_evaluations: int) -> list[tuple]:
    """(guess, budget, status) of the line solves with obstacles of a planar plan
    whose every seed fails and whose every answer is rejected."""
    import dataclasses

    scene, _ = _planar_line()
    solved = []

    def spy(solve, problem, x0, *args, **kwargs):
        out = solve(problem, x0, *args, **kwargs)
        if problem.with_obstacles:
            guess = problem.control_points(x0)
            budget = kwargs.get("budget")
            solved.append((guess, budget, out.status, len(problem.sample_params)))
        return out

    real_verify = attempt_module.certify
    spy_on_solves(monkeypatch, spy)
    monkeypatch.setattr(policy, "FALLBACK_EVALUATIONS", fallback_evaluations)
    monkeypatch.setattr(seeding.ConnectSearch, "grow", lambda *a, **k: None)
    monkeypatch.setattr(seeding, "edge_free", lambda *a, **k: False)  # seeds are wanted
    monkeypatch.setattr(
        attempt_module,
        "certify",
        lambda *a, **k: dataclasses.replace(real_verify(*a, **k), ok=False),
    )
    result = plan(scene, seed=0, max_restarts=6, initial_guess="auto")
    assert not result.found
    first = min(samples for *_, samples in solved)  # refinements have more samples
    return [entry[:3] for entry in solved if entry[3] == first]


def test_a_line_stopped_by_its_budget_is_solved_again_with_a_larger_one(monkeypatch):
    """The line standing in for a failed first seed has a small budget: when
    that budget stopped it, the same guess later, with the larger budget, is a
    different solve and runs."""

    solved = _line_solves(monkeypatch, fallback_evaluations=3)
    assert [b for _, b, _ in solved[:2]] == [3, policy.LATER_FALLBACK_EVALUATIONS]
    assert solved[0][2] == "max_evaluations"
    for i, (a, budget_a, status_a) in enumerate(solved):
        for b, budget_b, _ in solved[i + 1 :]:
            same = np.max(np.abs(a - b)) < attempt_module.SAME_GUESS
            assert not same or (budget_b > budget_a and status_a == "max_evaluations")


def test_a_line_that_stopped_before_its_budget_is_not_solved_again(monkeypatch):
    """A line solve that converged (or got stuck) before its budget would retrace
    the same iterations with a larger one: no line guess is solved twice."""

    solved = _line_solves(monkeypatch, fallback_evaluations=policy.FALLBACK_EVALUATIONS)
    assert solved and all(status in attempt_module.BUDGET_FREE_STOPS for _, _, status in solved)
    for i, (a, _, _) in enumerate(solved):
        for b, _, _ in solved[i + 1 :]:
            assert np.max(np.abs(a - b)) >= attempt_module.SAME_GUESS


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_start=st.integers(1, 3),
    n_goal=st.integers(1, 8),
    count=st.integers(1, 5),
)
def test_spread_out_puts_distinct_pairs_first_and_keeps_every_pair(seed, n_start, n_goal, count):
    """spread_out is a permutation of the ranked pairs whose first pairs (up to
    ``count``) are mutually distinct, in their ranked order, and the first
    pair stays first."""
    from varplan_pin.planning.initial_guess import EndCandidates, ranked_pairs, spread_out

    rng = np.random.default_rng(seed)

    def candidates(n):  # clustered: several within the gap of each other
        centres = rng.normal(size=(2, 3))
        qs = [centres[rng.integers(2)] + 0.3 * rng.random(3) for _ in range(n)]
        return EndCandidates(qs, [bool(b) for b in rng.random(n) < 0.8])

    starts, goals = candidates(n_start), candidates(n_goal)
    pairs = ranked_pairs(starts, goals)
    spread = spread_out(pairs, starts, goals, count=count, min_gap=0.25)
    assert sorted(spread) == sorted(pairs)
    assert spread[0] == pairs[0]

    def distinct(p, r):
        ds = np.max(np.abs(starts.configurations[p[0]] - starts.configurations[r[0]]))
        dg = np.max(np.abs(goals.configurations[p[1]] - goals.configurations[r[1]]))
        return ds > 0.25 or dg > 0.25

    # The head is the greedy choice: distinct pairs in ranked order.
    greedy = []
    for p in pairs:
        if len(greedy) < count and all(distinct(p, r) for r in greedy):
            greedy.append(p)
    assert spread[: len(greedy)] == greedy
    rest = spread[len(greedy) :]
    assert rest == [p for p in pairs if p not in greedy]


@pytest.mark.parametrize("name", ["al", "ipopt"])
def test_line_budgets_keep_their_shares_under_a_backend_cap(name):
    """A backend whose budget is capped below LINE_EVALUATIONS gets the three line
    budgets scaled together (the cap is the line's); the options' value is final."""
    from varplan_pin.core.options import PlannerOptions
    from varplan_pin.solvers import get_backend

    backend = get_backend(name)
    solves = policy.Solves(backend, PlannerOptions())
    cap = solves.policy.budget_cap
    budgets = [
        solves.line_budget(replaces_seed, first)
        for replaces_seed, first in ((True, True), (True, False), (False, True))
    ]
    if cap is None:
        assert budgets == [
            policy.FALLBACK_EVALUATIONS,
            policy.LATER_FALLBACK_EVALUATIONS,
            policy.LINE_EVALUATIONS,
        ]
    else:
        assert budgets[-1] == cap
        shares = np.array(budgets) / cap
        expected = (
            np.array([policy.FALLBACK_EVALUATIONS, policy.LATER_FALLBACK_EVALUATIONS])
            / policy.LINE_EVALUATIONS
        )
        np.testing.assert_allclose(shares[:2], expected, atol=1.0 / cap)
    given = policy.Solves(backend, PlannerOptions(solver_options={backend.budget_option: 7}))
    assert given.line_budget(True, True) == 7
    assert given.budget(given.line_budget(True, True)) is None  # the option itself sets it


def test_a_refinement_that_did_not_converge_is_not_refined_again(monkeypatch):
    """An unconverged refined re-solve ends its attempt: the next solve starts a
    new attempt (as many samples as the first), it does not refine further."""
    scene = load_scene(SCENES[0].parent / "shelves.yaml")
    solves = []  # (samples, converged) of the solves with obstacles

    def spy(solve, problem, x0, *args, **kwargs):
        out = solve(problem, x0, *args, **kwargs)
        if problem.with_obstacles:
            solves.append((len(problem.sample_params), out.converged))
        return out

    spy_on_solves(monkeypatch, spy)
    result = plan(scene, seed=10)
    assert result.found
    first = solves[0][0]
    unconverged_refinements = [
        i for i, (samples, converged) in enumerate(solves) if samples > first and not converged
    ]
    assert unconverged_refinements  # the case under test happens on this scene and seed
    for i in unconverged_refinements:
        if i + 1 < len(solves):
            assert solves[i + 1][0] == first


def test_a_seed_with_a_detour_is_compared_with_a_second_one(monkeypatch):
    """A shortcut seed longer than SEED_DETOUR times its ends' straight line
    meets a second search's between the same roots; the guess is fitted to
    the shorter of the two. Seeds closer to the line are used as found."""
    from varplan_pin.bench import mbm

    rounds = []  # per fitted guess: the shortcut paths made for it, the path fitted

    def length(path):
        return float(np.sum(np.linalg.norm(np.diff(np.asarray(path), axis=0), axis=1)))

    real_shortcut, real_fit = seeding.shortcut, seeding.fit_control_points
    made = []

    def spied_shortcut(*args, **kwargs):
        made.append(real_shortcut(*args, **kwargs))
        return made[-1]

    def spied_fit(path, *args, **kwargs):
        rounds.append((list(made), path))
        made.clear()
        return real_fit(path, *args, **kwargs)

    monkeypatch.setattr(seeding, "shortcut", spied_shortcut)
    monkeypatch.setattr(seeding, "fit_control_points", spied_fit)
    compared = 0
    for index in (5, 28):  # cage problems with two ways around the bars
        scene = mbm.problem_scene(mbm.get_problem("cage", index), "config")
        assert plan(scene, seed=0).found
    for candidates, fitted in rounds:
        first = candidates[0]
        detour = length(first) / float(np.linalg.norm(first[-1] - first[0]))
        if detour <= seeding.SEED_DETOUR:
            assert len(candidates) == 1 and fitted is first
        else:
            assert len(candidates) <= 2
            assert length(fitted) == min(length(c) for c in candidates)
            compared += len(candidates) == 2
    assert compared  # the case under test happens on these problems


def test_a_safety_margin_is_certified_over_the_whole_path():
    """With safety_margin, found means every pair keeps it (certified), meshes as meshes."""
    from varplan_pin.bench.mbm import get_problem, problem_scene
    from varplan_pin.scene import plan

    scene = problem_scene(get_problem("box", 1), "pose")
    result = plan(scene, seed=0, safety_margin=0.002)
    assert result.found, result.reason
    assert result.metrics["min_distance"] > 0.002
    assert result.metrics["min_distance_sampled"] >= result.metrics["min_distance"]


def test_a_safety_margin_that_an_end_cannot_keep_is_a_named_failure():
    """Ends closer than the margin: found is False, and the reason names the margin."""
    import pinocchio as pin

    from varplan_pin import Configuration, Obstacle, Planner, PlannerOptions
    from varplan_pin.bench.mbm import mbm_robot

    robot = mbm_robot()
    q_goal = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    hand = robot.tool_placement(q_goal).translation
    # A thin plate 3 mm below the lowest point of the hand's collision mesh, roughly.
    plate = Obstacle.box(
        "plate", [0.4, 0.4, 0.01], pin.SE3(np.eye(3), hand + np.array([0.0, 0.0, -0.2]))
    )
    planner = Planner(robot, [plate], PlannerOptions())
    world = planner.world
    gap = float(world.exact_min_distance(q_goal)[0])
    assert gap > 0
    q_start = q_goal + np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    options = PlannerOptions(safety_margin=gap + 0.001, max_restarts=1)
    result = planner.plan(Configuration(q_start), Configuration(q_goal), options=options)
    assert not result.found
    assert "closer than the safety margin" in result.reason, result.reason
