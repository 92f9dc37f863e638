"""One attempt of a plan: solve from a guess, certify, refine where it collides.

From its initial guess (:mod:`varplan_pin.planning.seeding`) an attempt
settles a straight-line guess's free ends without obstacles first, then
solves with obstacles, certifies the answer on the exact geometry
(:func:`certify`) and, where the path collides between the collision
samples, adds samples there and solves again from the answer, warm-started
(:func:`run_attempt`). A free end the solver pushed into an obstacle or a
joint limit is fixed at the seed's end and solved again from the seed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from varplan_pin.core.bspline import BSplinePath
from varplan_pin.ends import Configuration
from varplan_pin.geometry.verification import Verification, constraint_reasons, verify_path
from varplan_pin.planning.query import Query
from varplan_pin.planning.seeding import Guess
from varplan_pin.solvers.solution import SolverOutput
from varplan_pin.transcription.problem import Problem


@dataclass
class Attempt:
    """One solve from one initial guess, verified."""

    output: SolverOutput
    control_points: np.ndarray
    reason: str
    ok: bool
    verification: Verification
    problem: Problem | None = None  # the transcription it solved (its ends: the members reached)


MAX_REFINEMENTS = 3
# Solver stops that an evaluation budget does not move: the same solve with
# a larger budget ends at the same point.
BUDGET_FREE_STOPS = ("converged", "infeasible")
# Largest obstacle-constraint value (penalty units) at a free end that counts
# as clear: the augmented Lagrangian's default ``ineq_tol`` (its option
# overrides it).
FREE_END_TOLERANCE = 1e-4
# [rad] A line guess (after its obstacle-free warm-up) this close to an
# earlier one in every control point is not solved again: perturbed lines
# often settle on the same guess and would fail identically. A larger budget
# than the earlier solve's makes it another solve, if that one stopped on its
# budget: in config mode every line settles on the same straight line, and
# some cage problems need the full line budget after the fallback's smaller
# one failed.
SAME_GUESS = 1e-3
VERIFICATION_MARGIN = 5.0  # [s] the final check may run this long past the time limit


def polish_ends(problem: Problem, control_points: np.ndarray) -> np.ndarray:
    """Project the end control points onto their end conditions by Newton steps.

    The optimiser stops at a small constraint violation; a few IK iterations
    from its answer move the ends by far less than the check step.
    """
    p = control_points.copy()
    for index, end in ((0, problem.start), (-1, problem.goal)):
        q, ok = end.solve_ik(problem.robot, p[index], tolerance=1e-10, max_iterations=50)
        if ok and np.max(np.abs(q - p[index])) < 0.05:
            p[index] = q
    return p


def _refined(problem: Problem, violated_s: np.ndarray) -> Problem:
    """``problem`` with extra samples over each stretch of ``s`` where a path condition failed.

    The ends and middle of each stretch become samples (configurations
    found in violation get a constraint), and each stretch between the
    existing samples around it gets samples four times denser than there.
    Local spacings, so that a second refinement of the same stretch adds new
    samples instead of repeating the first one's.
    """
    params = problem.sample_params
    extra = []
    s_sorted = np.sort(violated_s)
    spacing = float(np.max(np.diff(params)))
    breaks = np.flatnonzero(np.diff(s_sorted) > spacing) + 1
    for stretch in np.split(s_sorted, breaks):
        extra.append(stretch[[0, len(stretch) // 2, -1]])
        left = params[max(int(np.searchsorted(params, stretch[0], side="right")) - 1, 0)]
        right = params[min(int(np.searchsorted(params, stretch[-1], side="left")), len(params) - 1)]
        local = float(np.max(np.diff(params[(params >= left) & (params <= right)]), initial=0.0))
        local = local if local > 0 else spacing
        lo, hi = max(0.0, left - local), min(1.0, right + local)
        extra.append(np.linspace(lo, hi, int(np.ceil(4 * (hi - lo) / local)) + 1))
    return problem.replaced(sample_params=np.concatenate([params, *extra]))


def _free_end_blocked(problem: Problem, output: SolverOutput) -> bool:
    """Whether ``output`` violates an obstacle constraint at a free end (s = 0 or 1)."""
    if not problem.with_obstacles or problem.options.measure != "signed_distance":
        return False
    g, _ = problem.evaluator().inequalities(output.x, gradient=False)
    g = g.reshape(len(problem.sample_params), -1)
    tolerance = problem.options.solver_options.get("ineq_tol", FREE_END_TOLERANCE)
    return any(
        end.fixed_configuration is None and float(np.max(g[row])) > tolerance
        for end, row in ((problem.start, 0), (problem.goal, -1))
    )


def _free_end_missed(problem: Problem, attempt: Attempt) -> bool:
    """Whether a free end of ``attempt``'s (polished) path misses its end condition.

    A free end can slide along its self-motion manifold until a joint reaches
    its limit, short of its target, and attempt after attempt then ends there.
    """
    p = attempt.control_points
    tolerance = problem.options.end_tolerance
    return any(
        end.fixed_configuration is None
        and float(np.linalg.norm(end.residual(problem.robot, q))) > tolerance
        for end, q in ((problem.start, p[0]), (problem.goal, p[-1]))
    )


def _with_fixed_ends(problem: Problem, control_points: np.ndarray) -> Problem:
    """``problem`` with its free end conditions replaced by ``control_points``' ends."""
    p = np.asarray(control_points, dtype=float)
    start = problem.start if problem.start.fixed_configuration is not None else Configuration(p[0])
    goal = problem.goal if problem.goal.fixed_configuration is not None else Configuration(p[-1])
    return problem.replaced(start=start, goal=goal)


def certify(query: Query, problem: Problem, output: SolverOutput) -> Attempt:
    """The attempt of ``output``: its ends polished, then certified on the exact geometry.

    ``ok`` when the whole path is collision-free (with the safety margin),
    within the joint limits and the path constraints, and both end errors
    are below ``end_tolerance``.
    """
    t = time.perf_counter()
    options, world, deadline = query.options, query.world, query.deadline
    p = polish_ends(problem, problem.control_points(output.x))
    path = BSplinePath(p, options.order)
    start_err = problem.start.position_error(problem.robot, p[0])
    goal_err = problem.goal.position_error(problem.robot, p[-1])
    h0 = np.linalg.norm(problem.start.residual(problem.robot, p[0]))
    h1 = np.linalg.norm(problem.goal.residual(problem.robot, p[-1]))
    ver = verify_path(
        world,
        path,
        options.check_step,
        problem.robot.lower,
        problem.robot.upper,
        min_clearance=options.certified_gap,
        deadline=deadline + VERIFICATION_MARGIN,
        path_constraints=problem.path_constraints,
    )
    reasons = []
    if max(start_err, goal_err, h0, h1) > options.end_tolerance:
        reasons.append(
            f"end error {max(start_err, goal_err, h0, h1):.3g} above {options.end_tolerance}"
        )
    if not ver.complete:
        reasons.append("verification stopped at the time limit")
    elif not ver.collision_free:
        reasons.append(ver.collision_reason())
    if not ver.within_limits:
        reasons.append("joint limits violated")
    reasons += constraint_reasons(ver, problem.path_constraints, problem.robot, path)
    if not reasons and not output.converged:
        note = f"verified although the solver stopped with: {output.message}"
    else:
        note = "; ".join(reasons) + (f" (solver: {output.message})" if reasons else "")
    query.timing["verify_s"] += time.perf_counter() - t
    return Attempt(output, p, note, not reasons, ver, problem)


def run_attempt(
    query: Query, guess: Guess, first: bool, tried_lines: list[tuple[np.ndarray, float]]
) -> Attempt | None:
    """The attempt from ``guess``: solved, certified and refined; None when skipped.

    A straight-line guess is settled without obstacles first; if that puts
    it where an earlier failed line went (within :data:`SAME_GUESS`), with
    no larger budget, the same solve would fail the same way and the
    attempt is skipped. ``tried_lines`` holds those lines and their budgets
    (infinite once a solve of one stopped before its budget).

    Args:
        query: The plan.
        guess: The initial guess.
        first: Whether this is the plan's first attempt (a line standing in
            for its seed gets the smallest budget).
        tried_lines: The plan's failed line guesses, updated.
    """
    robot = query.robot
    points = guess.control_points
    # The members this attempt plans to: those its guess's ends reach.
    problem, free_problem = query.problems.get(
        query.start.member_of(robot, points[0]), query.goal.member_of(robot, points[-1])
    )
    line_budget = query.solves.line_budget(guess.replaces_seed, first)
    if not guess.seeded:
        # Continuation: settle the free ends without obstacles first.
        free = query.warm_up(free_problem, points)
        points = free_problem.control_points(free.x)
        if any(
            np.max(np.abs(points - line)) < SAME_GUESS and line_budget <= tried
            for line, tried in tried_lines
        ):
            return None
        tried_lines.append((points, line_budget))
    return _solve_and_refine(query, problem, points, guess.seeded, line_budget, tried_lines)


def _solve_and_refine(
    query: Query,
    problem: Problem,
    guess: np.ndarray,
    seeded: bool,
    line_budget: float,
    tried_lines: list[tuple[np.ndarray, float]],
) -> Attempt:
    """Solve, certify, then refine or retry with fixed ends (at most :data:`MAX_REFINEMENTS`)."""
    attempt_problem, seed_guess, warm = problem, guess, {}
    for refinement in range(MAX_REFINEMENTS + 1):
        # Warm-started re-solves polish locally, and a straight-line guess
        # that does not converge quickly is usually stuck on the wrong side
        # of an obstacle: smaller budgets, so that the feasible (RRT-seeded)
        # restarts come sooner.
        wanted = query.options.refinement_evaluations if refinement else None
        if not seeded and not refinement:
            wanted = line_budget
        output = query.solve(attempt_problem, guess, query.solves.budget(wanted), warm)
        if not seeded and not refinement and output.status in BUDGET_FREE_STOPS:
            # Converged or stuck before its budget: no larger one changes
            # this solve (the budget only stops its iterations).
            tried_lines[-1] = (tried_lines[-1][0], np.inf)
        attempt = certify(query, attempt_problem, output)
        step = _next_step(query, attempt, seeded, refinement)
        if step == "done":
            break
        if step == "fix_ends":
            attempt_problem = _with_fixed_ends(attempt_problem, seed_guess)
            guess, warm = seed_guess, {}
            continue
        # Collisions between collision samples: add samples there, warm start.
        refined = _refined(attempt_problem, attempt.verification.violated_s)
        warm = query.backend.warm_start(attempt_problem.evaluator(), refined.evaluator(), output)
        attempt_problem, guess = refined, attempt.control_points
    return attempt


def _next_step(query: Query, attempt: Attempt, seeded: bool, refinement: int) -> str:
    """After a certified solve: ``"done"``, ``"fix_ends"`` or ``"refine"``."""
    output, problem = attempt.output, attempt.problem
    if attempt.ok or query.out_of_time:
        return "done"
    blocked = _free_end_blocked(problem, output) or _free_end_missed(problem, attempt)
    if seeded and not output.converged and blocked:
        # A free end slid along its end manifold into an obstacle (and the
        # end condition holds it there) or into a joint limit (and misses
        # its target). The seed's ends are collision-free IK solutions:
        # solve again from the seed with the free ends fixed there
        # (feasible from a feasible seed).
        return "fix_ends"
    if not attempt.verification.violated_s.size:
        return "done"
    if not seeded and not output.converged:
        # A straight-line guess that did not converge is stuck on the wrong
        # side of an obstacle, not clipping one between samples: the next
        # (RRT-seeded) attempt does better than refining it.
        return "done"
    if refinement and not output.converged:
        # A refined re-solve that did not converge has left the answer it
        # refined (with Ipopt on the paper's bars scene the objective grew
        # tenfold a refinement): refining it again rarely helps, and the
        # next attempt, from a new seed, does.
        return "done"
    return "refine"
