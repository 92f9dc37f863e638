"""The augmented Lagrangian backend on small problems whose optimum is known."""

from __future__ import annotations

import inspect
import time

import numpy as np
import pytest
from conftest import dh_robot, planar_chain_dict, sphere

from varplan_pin.core.bspline import BSplinePath, open_uniform_knots
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Configuration, Position
from varplan_pin.geometry.verification import monotonic_optimum, path_length
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.solvers import get_backend
from varplan_pin.solvers.augmented_lagrangian import solve as _al_solve
from varplan_pin.solvers.solution import SolverOutput
from varplan_pin.transcription.problem import Problem


def solve(problem, x0, *args, **kwargs):
    """The backend on ``problem``'s evaluator."""
    return _al_solve(problem.evaluator(), x0, *args, **kwargs)


# Defaults of the backend, and its alternative inner methods when it has them.
INNER = [{}]
if "inner" in inspect.signature(solve).parameters:
    INNER.append({"inner": "lbfgsb"})

EQ_TOL, INEQ_TOL, DUAL_TOL = 1e-7, 1e-6, 1e-3


@pytest.fixture(params=INNER, ids=lambda o: o.get("inner", "default"))
def solver_options(request):
    return request.param


def greville(m: int, k: int) -> np.ndarray:
    knots = open_uniform_knots(m, k)
    return np.array([knots[i + 1 : i + k].mean() for i in range(m)])


def dense(path: BSplinePath, count: int = 4001) -> np.ndarray:
    return path(np.linspace(0.0, 1.0, count))


def assert_converged(out: SolverOutput, problem: Problem):
    assert isinstance(out, SolverOutput)
    assert out.converged and out.status == "converged", out.message
    assert out.primal_residual <= max(EQ_TOL, INEQ_TOL)
    assert out.dual_residual <= DUAL_TOL
    assert out.iterations >= 1 and out.function_evaluations >= 1 and out.wall_time > 0
    h, _ = problem.equalities(out.x)
    assert np.max(np.abs(h), initial=0.0) <= EQ_TOL
    g, _ = problem.inequalities(out.x, gradient=False)
    assert np.max(g, initial=0.0) <= INEQ_TOL
    assert np.all(out.x >= problem.lower) and np.all(out.x <= problem.upper)


# ------------------------------------------------ fixed ends, no obstacles
Q_START = np.array([-0.5, 0.3, 1.0])
Q_GOAL = np.array([1.0, -0.7, 0.2])


def fixed_end_problem(robot, obstacles=(), with_obstacles=False, **options):
    world = CollisionWorld(robot, list(obstacles))
    opts = PlannerOptions(num_control_points=6, **options)
    return Problem(
        robot, world, Configuration(Q_START), Configuration(Q_GOAL), opts, with_obstacles
    )


def test_fixed_ends_without_obstacles_give_the_straight_joint_line(planar3, solver_options):
    problem = fixed_end_problem(planar3)
    rng = np.random.default_rng(0)
    x0 = np.linspace(Q_START, Q_GOAL, 6) + rng.normal(0.0, 0.3, (6, 3))
    out = solve(problem, x0.ravel(), **solver_options)
    assert_converged(out, problem)
    p = problem.control_points(out.x)
    # The unique minimiser of the action: q(s) = q0 + s (q1 - q0), travelled at constant
    # speed. Its control points lie on the segment at the Greville abscissae of the knots
    # (evenly spaced inside, closer together next to the ends).
    t = greville(6, 4)[:, None]
    np.testing.assert_allclose(p, (1 - t) * Q_START + t * Q_GOAL, atol=1e-5)
    path = BSplinePath(p, 4)
    s = np.linspace(0.0, 1.0, 51)
    np.testing.assert_allclose(path(s), Q_START + s[:, None] * (Q_GOAL - Q_START), atol=1e-5)
    # Monotone in every joint: the path length is the monotonic optimum.
    assert path_length(dense(path)) == pytest.approx(monotonic_optimum(Q_START, Q_GOAL), rel=1e-5)
    assert problem.action(out.x) == pytest.approx(0.5 * np.sum((Q_GOAL - Q_START) ** 2), rel=1e-6)


def test_solution_does_not_depend_on_the_initial_guess(planar3):
    problem = fixed_end_problem(planar3)
    answers = []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        x0 = rng.uniform(problem.lower, problem.upper)  # even the ends are wrong
        out = solve(problem, x0)
        assert_converged(out, problem)
        answers.append(out.x)
    for x in answers[1:]:
        np.testing.assert_allclose(x, answers[0], atol=1e-5)


def test_far_obstacle_changes_nothing(planar3):
    """An obstacle that the straight line never comes near leaves the optimum unchanged."""
    far = [sphere("far", 0.2, [0.0, -2.5, 0.0])]
    problem = fixed_end_problem(
        planar3, far, with_obstacles=True, clearance=0.05, activation_distance=0.5
    )
    assert problem.num_inequalities > 0
    out = solve(problem, np.linspace(Q_START, Q_GOAL, 6).ravel())
    assert_converged(out, problem)
    t = greville(6, 4)[:, None]
    np.testing.assert_allclose(
        problem.control_points(out.x), (1 - t) * Q_START + t * Q_GOAL, atol=1e-5
    )


BALL_Q0, BALL_Q1 = np.array([-0.6, 0.0]), np.array([0.6, 0.0])


def ball_on_the_sweep():
    """A 2-link arm between fixed ends whose straight sweep crosses a ball."""
    robot = dh_robot(planar_chain_dict([1.0, 1.0], width=0.1))
    world = CollisionWorld(robot, [sphere("ball", 0.1, [1.6, 0.0, 0.0])])
    opts = PlannerOptions(
        num_control_points=8, collision_samples=32, clearance=0.02, activation_distance=0.3
    )
    problem = Problem(robot, world, Configuration(BALL_Q0), Configuration(BALL_Q1), opts)
    return world, opts, problem


def test_obstacle_constraints_hold_at_the_samples():
    """A ball on the straight sweep of a 2-link arm: the solution clears it at every sample."""
    world, opts, problem = ball_on_the_sweep()
    q0, q1 = BALL_Q0, BALL_Q1
    x0 = np.linspace(q0, q1, 8).ravel()  # straight through the ball
    assert problem.inequalities(x0, gradient=False)[0].max() > 0
    out = solve(problem, x0)
    assert_converged(out, problem)
    # The transcription imposes clearance at the collision samples (the planner's dense
    # check and sample refinement deal with what lies between them).
    values, _ = world.distances(problem.samples(out.x), gradient=False)
    # ineq_tol applies to the scaled constraint, about (clearance - d) / reach.
    assert values.min() >= opts.clearance - 1.01 * INEQ_TOL * problem.length_scale
    p = problem.control_points(out.x)
    np.testing.assert_allclose(p[0], q0, atol=1e-6)
    np.testing.assert_allclose(p[-1], q1, atol=1e-6)


def test_warm_started_multipliers_resume_a_converged_solve():
    """Restarting from a solution with its multipliers and penalty converges at once,
    to the same point; wrong multiplier shapes are refused."""
    _, _, problem = ball_on_the_sweep()
    cold = solve(problem, np.linspace(BALL_Q0, BALL_Q1, 8).ravel())
    assert_converged(cold, problem)
    assert np.max(cold.extra["inequality_multipliers"]) > 0  # the ball is active
    warm = solve(
        problem,
        cold.x,
        equality_multipliers=cold.extra["equality_multipliers"],
        inequality_multipliers=cold.extra["inequality_multipliers"],
        penalty_init=cold.extra["final_penalty"],
    )
    assert_converged(warm, problem)
    assert warm.function_evaluations < cold.function_evaluations / 2
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-4)
    with pytest.raises(ValueError, match="inequality_multipliers"):
        solve(problem, cold.x, inequality_multipliers=np.zeros(3))


# ------------------------------------------------ free ends (the paper's Method I)
LINKS = [1.0, 0.7]
Q_REF = np.array([-0.4, 1.1])


@pytest.fixture(scope="module")
def two_link():
    return dh_robot(planar_chain_dict(LINKS, width=0.1))


@pytest.mark.parametrize("rotation", [0.9, -0.6])
def test_free_ends_related_by_a_base_rotation(two_link, rotation, solver_options):
    """Start and goal on a circle about the base: the optimum turns joint 1 only.

    For a 2-link arm a position fixes the joint angles up to the elbow branch, so on
    the same branch the least-action path keeps the elbow still and turns the base
    joint by the rotation angle: path length = |rotation|.
    """
    robot = two_link
    q_goal = Q_REF + [rotation, 0.0]
    start, goal = Position(robot.tool_position(Q_REF)), Position(robot.tool_position(q_goal))
    world = CollisionWorld(robot, [])
    problem = Problem(
        robot, world, start, goal, PlannerOptions(num_control_points=6), with_obstacles=False
    )
    rng = np.random.default_rng(1)
    ends = [Q_REF + rng.normal(0, 0.2, 2), q_goal + rng.normal(0, 0.2, 2)]
    x0 = np.linspace(*ends, 6)
    out = solve(problem, x0.ravel(), **solver_options)
    assert_converged(out, problem)
    p = problem.control_points(out.x)
    path = BSplinePath(p, 4)
    assert np.linalg.norm(robot.tool_position(p[0]) - start.target) < 1e-6
    assert np.linalg.norm(robot.tool_position(p[-1]) - goal.target) < 1e-6
    np.testing.assert_allclose(p[0], Q_REF, atol=1e-5)
    np.testing.assert_allclose(p[-1], q_goal, atol=1e-5)
    qs = dense(path)
    np.testing.assert_allclose(qs[:, 1], Q_REF[1], atol=1e-5)  # the elbow does not move
    assert path_length(qs) == pytest.approx(abs(rotation), abs=1e-4)
    assert path_length(qs) == pytest.approx(monotonic_optimum(p[0], p[-1]), abs=1e-6)
    assert problem.action(out.x) == pytest.approx(0.5 * rotation**2, rel=1e-4)


def test_free_ends_keep_the_elbow_branch_of_the_guess(two_link):
    """Started on the other elbow branch, it finds that branch's optimum (mirror image)."""
    robot = two_link
    rotation = 0.7
    start = Position(robot.tool_position(Q_REF))
    goal = Position(robot.tool_position(Q_REF + [rotation, 0.0]))
    # Same tool point, elbow the other way: q2 -> -q2 and q1 -> q1 + 2 atan2(l2 s2, l1 + l2 c2).
    mirror = np.array(
        [
            Q_REF[0]
            + 2 * np.arctan2(LINKS[1] * np.sin(Q_REF[1]), LINKS[0] + LINKS[1] * np.cos(Q_REF[1])),
            -Q_REF[1],
        ]
    )
    np.testing.assert_allclose(robot.tool_position(mirror), start.target, atol=1e-12)
    problem = Problem(
        robot, CollisionWorld(robot, []), start, goal, PlannerOptions(num_control_points=6), False
    )
    x0 = np.linspace(mirror, mirror + [rotation, 0.0], 6)
    out = solve(problem, x0.ravel())
    assert_converged(out, problem)
    p = problem.control_points(out.x)
    np.testing.assert_allclose(p[0], mirror, atol=1e-5)
    np.testing.assert_allclose(p[-1], mirror + [rotation, 0.0], atol=1e-5)
    assert path_length(dense(BSplinePath(p, 4))) == pytest.approx(rotation, abs=1e-4)


# ------------------------------------------------------------- robustness
def test_initial_guess_outside_the_bounds_is_clipped(planar3):
    problem = fixed_end_problem(planar3)
    x0 = np.full(problem.num_variables, 10.0)
    out = solve(problem, x0)
    assert np.all(out.x >= problem.lower) and np.all(out.x <= problem.upper)
    assert_converged(out, problem)


def test_deadline_in_the_past_stops_at_once(planar3):
    problem = fixed_end_problem(planar3)
    x0 = np.linspace(Q_START, Q_GOAL, 6).ravel() + 0.1
    t0 = time.perf_counter()
    out = solve(problem, x0, deadline=time.perf_counter() - 1.0)
    assert time.perf_counter() - t0 < 1.0
    assert not out.converged and out.status == "time_limit"
    assert out.x.shape == x0.shape


def test_iteration_limit_is_reported(planar8):
    """One outer iteration on a hard start is not enough: the status says so."""
    start = Position([40.0, 30.0, 0.0])
    goal = Position([30.0, 10.0, 0.0])
    problem = Problem(
        planar8,
        CollisionWorld(planar8, []),
        start,
        goal,
        PlannerOptions(num_control_points=6),
        with_obstacles=False,
    )
    out = solve(problem, np.zeros(problem.num_variables), max_outer=1)
    assert not out.converged
    assert out.status != "converged" and out.message
    assert out.iterations == 1


def test_registered_as_al():
    backend = get_backend("al")
    assert backend.load().solve is _al_solve
    assert backend.budget_unit == "evaluations" and backend.budget_option == "max_evaluations"


def test_a_fixed_end_closer_than_the_clearance_does_not_block_the_solve():
    """A given start configuration 5 mm from a ball, with a 2 cm clearance: the
    constraints at s = 0 are constants the solver cannot change, so they are
    dropped, and the path still moves away from the ball."""
    robot = dh_robot(planar_chain_dict([1.0, 1.0], width=0.1))
    q0, q1 = np.array([0.0, 0.0]), np.array([1.2, -0.4])
    tip = robot.tool_position(q0)
    # The ball beyond the stretched arm's tip, 5 mm from its geometry.
    probe = CollisionWorld(robot, [sphere("ball", 0.1, tip + [1.0, 0.0, 0.0])])
    d_far, _ = probe.distances(q0[None], gradient=False)
    centre = tip + np.array([1.0 - (float(d_far.min()) - 0.005), 0.0, 0.0])
    world = CollisionWorld(robot, [sphere("ball", 0.1, centre)])
    d0, _ = world.distances(q0[None], gradient=False)
    assert d0.min() == pytest.approx(0.005, abs=1e-4)
    opts = PlannerOptions(num_control_points=8, clearance=0.02, activation_distance=0.3)
    problem = Problem(robot, world, Configuration(q0), Configuration(q1), opts)
    g, _ = problem.inequalities(np.linspace(q0, q1, 8).ravel(), gradient=False)
    assert np.all(g.reshape(len(problem.sample_params), -1)[0] < 0)
    out = solve(problem, np.linspace(q0, q1, 8).ravel())
    assert_converged(out, problem)


def test_an_infeasible_end_stops_early_as_infeasible():
    """A free goal whose only tool position is inside a ball: no penalty makes it
    feasible, and the solver says so instead of idling to max_outer."""
    robot = dh_robot(planar_chain_dict([1.0, 1.0], width=0.1))
    q0, q_goal = np.array([0.0, 0.0]), np.array([1.0, -0.5])
    target = robot.tool_position(q_goal)
    world = CollisionWorld(robot, [sphere("ball", 0.3, target)])
    opts = PlannerOptions(num_control_points=6, clearance=0.01, activation_distance=0.5)
    problem = Problem(robot, world, Configuration(q0), Position(target), opts)
    out = solve(problem, np.linspace(q0, q_goal, 6).ravel(), max_outer=25)
    assert not out.converged
    # "infeasible" (the largest penalty makes no progress) or "stalled" (no
    # inner step at all), whichever comes first: either way well before max_outer.
    assert out.status in ("infeasible", "stalled"), out.message
    assert out.iterations < 25


def test_cycling_feasible_iterates_end_at_the_best_one(planar3, monkeypatch):
    """When feasible outer iterates stop improving (the cycling seen near contacts,
    where witness features switch), the solver returns the best feasible one.

    The inner minimiser is scripted: it returns three feasible but not stationary
    paths whose actions are low, high, middle."""
    from varplan_pin.solvers import augmented_lagrangian

    problem = fixed_end_problem(planar3)
    line = np.linspace(Q_START, Q_GOAL, 6)
    bump = np.zeros_like(line)
    bump[1:-1, 1] = np.sin(np.linspace(0.0, np.pi, 6)[1:-1])
    iterates = [(line + a * bump).ravel() for a in (0.05, 0.2, 0.1, 0.0)]
    actions = [problem.action(x) for x in iterates]
    assert actions[0] < actions[2] < actions[1]
    calls = []

    def scripted(augmented, merit, x, *args):
        calls.append(x)
        return iterates[min(len(calls) - 1, 3)], 5, True, "scripted"

    monkeypatch.setattr(augmented_lagrangian, "_projected_newton", scripted)
    monkeypatch.setattr(augmented_lagrangian, "_newton", None)  # the Python loop is scripted
    out = solve(problem, line.ravel(), max_outer=10)
    assert out.converged and "best feasible" in out.message, out.message
    np.testing.assert_array_equal(out.x, iterates[0])
    assert len(calls) == 3


def test_inner_rtol_ends_an_inner_solve_whose_window_gains_too_little():
    """With ``inner_rtol`` the projected Newton method stops at the first
    iteration whose last INNER_WINDOW iterations gained at most that fraction
    of the value; without it the same trust-radius-limited descent runs on."""
    from varplan_pin.solvers import augmented_lagrangian as al

    values = []

    def augmented(x, want_hessian=False, counted=True):
        # A large constant keeps the relative decreases small.
        value = 10.0 + 0.5 * x @ x
        if counted:  # uncounted: the derivatives at the point merit just valued
            values.append(value)
        return (value, x.copy(), np.eye(x.size)) if want_hessian else (value, x.copy())

    def merit(x):
        return augmented(x)[0]

    x0, lo, hi = np.ones(3), np.full(3, -5.0), np.full(3, 5.0)
    args = (augmented, merit, x0, lo, hi, 500, 1e-9, 0.01)
    _, plain_iterations, _, plain_message = al._projected_newton(*args)
    values.clear()
    rtol = 1e-3
    _, iterations, ok, message = al._projected_newton(*args, rtol)
    assert "inner_rtol" not in plain_message
    assert ok and message == "relative decrease below inner_rtol"
    assert iterations < plain_iterations
    # Every trial step is a full one here, accepted: one value per iterate.
    assert len(values) == iterations + 1
    w = al.INNER_WINDOW
    assert values[-1 - w] - values[-1] <= rtol * values[-1]
    assert values[-2 - w] - values[-2] > rtol * values[-2]
