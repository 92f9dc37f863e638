"""Plan a path: problem -> solver -> verification -> result.

:func:`plan` builds the transcription once, tries initial guesses (restarts
with other IK pairs and perturbations on failure, deterministic under the
seed), solves with the chosen backend, polishes the end configurations onto
the end conditions, and accepts a path only after the dense check on the exact
geometry.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import ThreadpoolController

from varplan_pin.constraints import PathConstraint
from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import finite_array
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Configuration, EndCondition, check_end
from varplan_pin.geometry.infringement import PaperMeasure
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.geometry.verification import (
    FINE_SAMPLES,
    Verification,
    certify_clearance,
    constraint_reasons,
    curvature_of,
    l2_length,
    monotonic_optimum,
    path_length,
    verify_path,
)
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.initial_guess import (
    EndCandidates,
    end_candidates,
    interpolate,
    perturbed,
    ranked_pairs,
    spread_out,
)
from varplan_pin.planning.result import Result
from varplan_pin.planning.sampling import ConnectSearch, edge_free, fit_control_points, shortcut
from varplan_pin.robots.robot import Robot
from varplan_pin.solvers import Backend, get_backend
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


def merged_options(
    base: PlannerOptions, options: PlannerOptions | None, overrides: dict
) -> PlannerOptions:
    """``options`` (or ``base``) with single ``overrides`` applied (None values skipped)."""
    base = options or base
    unknown = set(overrides) - set(base.to_dict())
    if unknown:
        raise InputError(f"unknown option(s) {sorted(unknown)}", field="options")
    values = {k: v for k, v in overrides.items() if v is not None}
    return base.replace(**values) if values else base


class Planner:
    """A robot among fixed obstacles: built once, planned in many times.

    The collision world (the robot's hulls and compiled kernels, the obstacle
    geometries, the culled pair list) is built here once; each :meth:`plan`
    builds its transcription and plans. Queries do not influence each other:
    a query planned alone and as the n-th of a sequence gives the same path.

    Args:
        robot: The robot.
        obstacles: Fixed obstacles (:class:`~varplan_pin.geometry.obstacles.Obstacle`).
        options: Default options of every query.

    Example::

        planner = Planner(robot, obstacles, PlannerOptions(time_limit=10))
        result = planner.plan(Configuration(q0), Pose(goal), seed=0)
    """

    def __init__(
        self,
        robot: Robot,
        obstacles: Sequence[Obstacle] = (),
        options: PlannerOptions | None = None,
    ):
        if not isinstance(robot, Robot):
            raise InputError(f"expected a Robot, got {type(robot).__name__}", field="robot")
        self.robot = robot
        self.obstacles = list(obstacles)
        for i, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, Obstacle):
                raise InputError(
                    f"expected an Obstacle, got {type(obstacle).__name__}",
                    field=f"obstacles[{i}]",
                )
        check_collision_size(robot, len(self.obstacles))
        if self.obstacles and robot.collision_model.ngeoms == 0:
            # Nothing of the robot could touch them: every path would pass.
            raise InputError(
                f"robot {robot.name!r} has no collision geometry, so no path can be checked "
                f"against the {len(self.obstacles)} obstacle(s); give its links <collision> "
                "elements (or plan without obstacles)",
                field="robot",
            )
        self.options = options or PlannerOptions()
        self._world = CollisionWorld(robot, self.obstacles)
        self._world_queried = False

    @property
    def world(self) -> CollisionWorld:
        """The collision world of the robot among the obstacles, built once."""
        self._world_queried = True  # a caller may query it: the next plan resets it
        return self._world

    def _world_as_new(self) -> CollisionWorld:
        """The world, answering the next queries as a newly built one would.

        Coal warm-starts each pair's query from its last one, so every plan
        starts from reset warm starts (answers independent of the queries
        before); a world nothing has queried since it was built is new.
        """
        if self._world_queried:
            self._world.reset_warm_starts()
        self._world_queried = True
        return self._world

    def problem(
        self,
        start: EndCondition,
        goal: EndCondition,
        options: PlannerOptions | None = None,
        with_obstacles: bool = True,
        path_constraints: Sequence[PathConstraint] = (),
    ) -> Problem:
        """The transcription of one query (build without solving)."""
        options = options or self.options
        measure = None
        if options.measure == "paper" and with_obstacles:
            measure = PaperMeasure(self.world)
        return Problem(
            self.robot,
            self.world,
            start,
            goal,
            options,
            with_obstacles=with_obstacles,
            measure=measure,
            path_constraints=tuple(path_constraints),
        )

    def plan(
        self,
        start: EndCondition,
        goal: EndCondition,
        *,
        options: PlannerOptions | None = None,
        initial_control_points: np.ndarray | None = None,
        name: str = "",
        source: str | None = None,
        path_constraints: Sequence[PathConstraint] = (),
        **overrides: Any,
    ) -> Result:
        """Plan a verified path from ``start`` to ``goal``.

        Args:
            start: Condition at ``s = 0`` (a goal set too: any of its members).
            goal: Condition at ``s = 1`` (likewise).
            path_constraints: Conditions along the whole path
                (:mod:`varplan_pin.constraints`), certified like collisions.
            options: Options replacing the planner's.
            initial_control_points: First initial guess (n+1, N), e.g. from a
                sampling-based planner; later restarts use the IK heuristic.
            name: Name recorded in the result (``Result.scene``).
            source: Scene file recorded in the result, if any.
            **overrides: Single options (``seed=1``, ``solver="ipopt"``, ...).

        Returns:
            A :class:`Result`; ``found`` is False (with the reason) when no
            verified path was found within ``time_limit`` and ``max_restarts``.

        Threads: plans for one robot run one at a time (they hold
        :attr:`Robot.planning_lock <varplan_pin.robots.Robot.planning_lock>`);
        a call made while another thread plans for the same robot waits for
        it, and both get the answers they would get one after the other.
        """
        start = check_end(start, self.robot, "start")
        goal = check_end(goal, self.robot, "goal")
        merged = merged_options(self.options, options, overrides)
        constraints = tuple(path_constraints)
        for i, constraint in enumerate(constraints):
            if not isinstance(constraint, PathConstraint):
                raise InputError(
                    f"expected a PathConstraint, got {type(constraint).__name__}",
                    field=f"path_constraints[{i}]",
                )
        if initial_control_points is not None:
            shape = (merged.num_control_points, self.robot.num_joints)
            initial_control_points = finite_array(
                initial_control_points, "plan", "initial_control_points", shape
            )
        with self.robot.planning_lock, _one_blas_thread():
            return _plan(
                self, start, goal, merged, initial_control_points, name, source, constraints
            )


#: Most candidate collision pairs (robot geometry pairs plus robot geometry x
#: obstacle) a planner is built for. The collision world's memory grows with
#: the pairs (and with joints x pairs): 20,000 pairs of a 200-link chain took
#: 1.4 GB to build and peaked at 1.9 GB in a plan; 80,000 took 9 GB to build
#: (docs/limits.md).
MAX_CANDIDATE_PAIRS = 25_000


def check_collision_size(robot: Robot, num_obstacles: int, source: str | None = None) -> None:
    """Refuse a robot and obstacles whose candidate pairs exceed :data:`MAX_CANDIDATE_PAIRS`.

    Checked before the collision world is built (its memory grows with them).

    Raises:
        InputError: Naming ``source`` and the field ``obstacles``.
    """
    g = robot.collision_model.ngeoms
    pairs = g * (g - 1) // 2 + g * num_obstacles
    if pairs > MAX_CANDIDATE_PAIRS:
        raise InputError(
            f"{g} robot collision geometries and {num_obstacles} obstacles make {pairs} "
            f"candidate collision pairs; at most {MAX_CANDIDATE_PAIRS} are accepted (merge "
            "obstacles, or leave out those the robot cannot reach)",
            source,
            "obstacles",
        )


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


class _OneBlasThread:
    """A context limiting BLAS to one thread while planning, shared by threads.

    The planner's matrices are small (up to a few hundred rows), where
    OpenBLAS's threads only add synchronisation, and several planners in a
    process pool oversubscribe the cores: a small dense solve with threads
    slows down badly while another process is busy. The limit is process
    wide, so plans in several threads share one: the first to enter sets it,
    the last to leave restores the previous setting.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._users = 0
        self._limit = None
        self._controller: ThreadpoolController | None = None  # built once: it scans the libraries

    def __enter__(self) -> None:
        with self._lock:
            if self._users == 0:
                if self._controller is None:
                    self._controller = ThreadpoolController()
                self._limit = self._controller.limit(limits=1, user_api="blas")
            self._users += 1

    def __exit__(self, *exc) -> None:
        with self._lock:
            self._users -= 1
            if self._users == 0:
                self._limit.restore_original_limits()
                self._limit = None


_BLAS_LIMIT = _OneBlasThread()


def _one_blas_thread() -> _OneBlasThread:
    """The process's :class:`_OneBlasThread` context."""
    return _BLAS_LIMIT


def _plan(
    planner: Planner,
    start: EndCondition,
    goal: EndCondition,
    options: PlannerOptions,
    initial_control_points: np.ndarray | None,
    name: str,
    source: str | None,
    path_constraints: tuple[PathConstraint, ...] = (),
) -> Result:
    t0 = time.perf_counter()
    backend = get_backend(options.solver)
    backend.check_options(options.solver_options)
    solve = backend.solve
    deadline = t0 + options.time_limit
    rng = np.random.default_rng(options.seed)
    robot = planner.robot
    world = planner._world_as_new()  # answers independent of the queries before
    # One transcription per pair of members reached (a goal set has several);
    # a single condition's is built here, with the setup.
    if path_constraints and options.measure == "paper":
        raise InputError(
            "path constraints need the signed-distance measure", field="planner.measure"
        )
    problems = _Transcriptions(planner, options, path_constraints)
    if len(start.end_members) == 1 and len(goal.end_members) == 1:
        problems.get(start, goal)
    label = (name, source)
    t_setup = time.perf_counter()

    # IK seeded from the other end first: the nearest solution on the end's
    # manifold usually gives the least joint movement.
    fixed = goal.fixed_configuration
    fixed_goal = None if fixed is None else [fixed]
    wanted = options.ik_candidates
    admissible = _admissible_ends(world, path_constraints, options.safety_margin)

    ik_start, ik_goal = start, goal
    for constraint in path_constraints:  # ends whose IK solutions satisfy the constraints
        ik_start = constraint.ik_end(robot, ik_start)
        ik_goal = constraint.ik_end(robot, ik_goal)
    starts = end_candidates(
        robot,
        world,
        ik_start,
        rng,
        near=fixed_goal,
        wanted_free=wanted,
        admissible=admissible,
        deadline=deadline,
    )
    pairs_free = zip(starts.configurations, starts.collision_free, strict=True)
    near_start = [q for q, ok in pairs_free if ok][:2]
    goals = end_candidates(
        robot,
        world,
        ik_goal,
        rng,
        near=near_start,
        wanted_free=wanted,
        admissible=admissible,
        deadline=deadline,
    )
    t_ik = time.perf_counter()
    timing = {"setup_s": t_setup - t0, "ik_s": t_ik - t_setup}
    failure = _unreachable(planner, start, starts, "start", options, path_constraints)
    failure = failure or _unreachable(planner, goal, goals, "goal", options, path_constraints)
    if failure:
        return _failed(label, options, robot, failure, timing, t0)

    pairs = spread_out(ranked_pairs(starts, goals), starts, goals)
    attempts: list[Attempt] = []
    solver_time = guess_time = verify_time = 0.0
    solves: list[SolverOutput] = []  # every solve: warm-up, refinements, restarts
    tried_lines: list[tuple[np.ndarray, float]] = []  # failed line guesses, their budgets
    # A line guess skipped as a repeat (below) is not an attempt: it costs
    # nothing, and counting it would end a plan after a few real attempts,
    # long before its time limit. The index still advances (the next guess
    # differs); SKIPPED_INDICES bounds the loop.
    attempt_index = -1
    failed_seeds = 0  # seeding RRTs that found nothing (each doubles the next one's samples)
    searches: dict = {}  # those RRTs by root sets (a later seed between them goes on)
    while len(attempts) <= options.max_restarts:
        attempt_index += 1
        if time.perf_counter() > deadline or attempt_index > SKIPPED_INDICES * (
            options.max_restarts + 1
        ):
            break
        # Attempts are bounded by iteration counts (deterministic); the time
        # limit is only the overall safety net.
        attempt_deadline = deadline
        t_guess = time.perf_counter()
        guess, seeded, after_failed_seed = _initial_guess(
            attempt_index,
            initial_control_points,
            starts,
            goals,
            pairs,
            world,
            options,
            rng,
            attempt_deadline,
            SEED_SAMPLES * 2 ** min(failed_seeds, MAX_SEED_DOUBLINGS),
            every_root=failed_seeds > 0,
            searches=searches,
        )
        failed_seeds += after_failed_seed
        guess_time += time.perf_counter() - t_guess
        # The members this attempt plans to: those its guess's ends reach.
        problem, free_problem = problems.get(
            start.member_of(robot, guess[0]), goal.member_of(robot, guess[-1])
        )
        line_budget = _line_budget(options, backend, after_failed_seed, attempt_index == 0)
        if not seeded:
            # Continuation: settle the free ends without obstacles first.
            # Only a warm start: a few outer iterations are enough.
            free_options = {**backend.warm_up_options, **options.solver_options}
            free = solve(free_problem, guess.ravel(), attempt_deadline, **free_options)
            solver_time += free.wall_time
            solves.append(free)
            guess = free_problem.control_points(free.x)
            if any(
                np.max(np.abs(guess - line)) < SAME_GUESS and line_budget <= tried
                for line, tried in tried_lines
            ):
                # The free solve settled a perturbed line where an earlier one
                # went: the same solve, with no larger budget, would fail the
                # same way.
                continue
            tried_lines.append((guess, line_budget))
        attempt_problem = problem
        seed_guess = guess
        warm: dict = {}
        for refinement in range(MAX_REFINEMENTS + 1):
            solver_options = dict(options.solver_options)
            if backend.evaluation_budget and (refinement or not seeded):
                # Warm-started re-solves polish locally, and a straight-line
                # guess that does not converge quickly is usually stuck on the
                # wrong side of an obstacle: smaller budgets, so that the
                # feasible (RRT-seeded) restarts come sooner; smallest for the
                # line standing in for the first seed, when it was not found.
                budget = options.refinement_evaluations if refinement else line_budget
                if backend.budget_cap is not None:
                    budget = min(budget, backend.budget_cap)
                solver_options.setdefault(backend.evaluation_budget, budget)
            for key, value in warm.items():
                solver_options.setdefault(key, value)
            output = solve(attempt_problem, guess.ravel(), attempt_deadline, **solver_options)
            solver_time += output.wall_time
            solves.append(output)
            if not seeded and not refinement and output.status in BUDGET_FREE_STOPS:
                # Converged or stuck before its budget: no larger one changes
                # this solve (the budget only stops its iterations).
                tried_lines[-1] = (tried_lines[-1][0], np.inf)
            t_verify = time.perf_counter()
            attempt = _verify(attempt_problem, world, output, options, deadline)
            attempt.problem = attempt_problem
            verify_time += time.perf_counter() - t_verify
            colliding = attempt.verification.violated_s
            if attempt.ok or time.perf_counter() > attempt_deadline:
                break
            blocked = _free_end_blocked(attempt_problem, output) or _free_end_missed(
                attempt_problem, attempt
            )
            if seeded and not output.converged and blocked:
                # A free end slid along its end manifold into an obstacle (and
                # the end condition holds it there) or into a joint limit (and
                # misses its target). The seed's ends are collision-free IK
                # solutions: solve again from the seed with the free ends
                # fixed there (feasible from a feasible seed).
                attempt_problem = _with_fixed_ends(attempt_problem, seed_guess)
                guess, warm = seed_guess, {}
                continue
            if not colliding.size:
                break
            if not seeded and not output.converged:
                # A straight-line guess that did not converge is stuck on the
                # wrong side of an obstacle, not clipping one between samples:
                # the next (RRT-seeded) attempt does better than refining it.
                break
            if refinement and not output.converged:
                # A refined re-solve that did not converge has left the answer
                # it refined (with Ipopt on the paper's bars scene the
                # objective grew tenfold a refinement): refining it again
                # rarely helps, and the next attempt, from a new seed, does.
                break
            # Collisions between collision samples: add samples there, warm start.
            refined = _refined(attempt_problem, colliding)
            warm = backend.warm_start(attempt_problem, refined, output)
            attempt_problem = refined
            guess = attempt.control_points
        attempts.append(attempt)
        if attempt.ok:
            break
    timing.update(solver_s=solver_time, guess_s=guess_time, verify_s=verify_time)
    if not attempts:
        return _failed(label, options, robot, "time limit reached before any attempt", timing, t0)
    best = next((a for a in attempts if a.ok), attempts[-1])
    # Budgets are counts; the clock only stops a plan that overran them all.
    # Say so when it did: such an answer depends on the machine's speed.
    clock_stopped = time.perf_counter() > deadline or any(o.status == "time_limit" for o in solves)
    if clock_stopped and not best.ok:
        best.reason = (
            f"time limit of {options.time_limit:g} s reached after {len(attempts)} "
            f"attempt(s); last: {best.reason}"
        )
    result = _result(
        label, options, best.problem, world, best, attempts, solves, timing, t0, clock_stopped
    )
    for key, end in (("start_member", start), ("goal_member", goal)):
        if len(end.end_members) > 1:  # which member of a goal set the path reaches
            q = best.control_points[0 if key == "start_member" else -1]
            member = end.member_of(robot, q)
            result.solver_stats[key] = next(i for i, m in enumerate(end.end_members) if m is member)
    return result


MAX_REFINEMENTS = 3
# Solver stops that an evaluation budget does not move: the same solve with
# a larger budget ends at the same point.
BUDGET_FREE_STOPS = ("converged", "infeasible")
# Largest obstacle-constraint value (penalty units) at a free end that counts
# as clear: the augmented Lagrangian's default ``ineq_tol`` (its option
# overrides it).
FREE_END_TOLERANCE = 1e-4
SKIPPED_INDICES = 3  # attempt indices at most per allowed attempt (see _plan)
# [rad] A line guess (after its obstacle-free warm-up) this close to an
# earlier one in every control point is not solved again: perturbed lines
# often settle on the same guess and would fail identically. A larger budget
# than the earlier solve's makes it another solve, if that one stopped on its
# budget: in config mode every line settles on the same straight line, and
# some cage problems need the full line budget after the fallback's smaller
# one failed.
SAME_GUESS = 1e-3
# [rad] Edge resolution of the seeds' validity checks. Twice the sampling
# module's default: a seed only has to be on the right side of the obstacles
# (the optimiser removes shallow contacts and the certified check has the last
# word), and coarser checks make seeding faster in cages and shelves.
SEED_EDGE_STEP = 0.04
# The first attempt's seeding RRT gets fewer random samples than later ones,
# and the straight line that replaces it when it fails a smaller evaluation
# budget; a line replacing a later seed gets twice that (some cage problems,
# config goals, need 250-320 evaluations on a line after every RRT failed).
# In cages the RRT often needs many samples or fails, while the line then
# solves in a few dozen evaluations with a shorter path; where the line does
# not, the next attempt seeds again with more samples. Smaller first budgets
# lose cage problems; on shelves, a line that needs more than 400 has not
# been seen to succeed (bookshelf_tall:31, pose: 751 evaluations, then a
# collision). Chosen on the MotionBenchMaker set; see docs/benchmarks.md.
FIRST_SEED_SAMPLES = 600
FALLBACK_EVALUATIONS = 200
LATER_FALLBACK_EVALUATIONS = 400
LINE_EVALUATIONS = 800  # a line tried for its own sake (e.g. a collision-free one)
SEED_SAMPLES = 2000  # later attempts
# Each seeding RRT-Connect that found no path doubles the samples of the next
# (up to 2000 * 2^5): narrow passages need more, and the time limit is the
# budget: with fixed samples a plan in a narrow passage gives up early, every
# RRT having failed and every line guess settling on a tried one.
MAX_SEED_DOUBLINGS = 5
# A shortcut seed longer than this many times the straight line between its
# ends is compared with a second search's between the same roots, and the
# shorter one is kept. RRT-Connect's first path decides the optimum the solver
# reaches: in cages, the two ways around an obstacle often differ by a third
# in length, and the optimiser does not move a path from one to the other. A
# seed closer to the straight line leaves too little to gain for the second
# search's cost. Chosen on the MotionBenchMaker set; see docs/benchmarks.md.
SEED_DETOUR = 1.5
VERIFICATION_MARGIN = 5.0  # [s] the final check may run this long past the time limit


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


def _line_budget(
    options: PlannerOptions, backend: Backend, replaces_seed: bool, first: bool
) -> float | int:
    """Evaluation budget of a first solve from a straight-line guess.

    For a line standing in for a seed that RRT-Connect did not find,
    :data:`FALLBACK_EVALUATIONS` in the first attempt and
    :data:`LATER_FALLBACK_EVALUATIONS` in later ones; :data:`LINE_EVALUATIONS`
    for a line tried for its own sake (e.g. a collision-free one). The
    backend's evaluation-budget option in the solver options overrides all
    three (infinite for backends that declare no such budget). A backend
    with a ``budget_cap`` below :data:`LINE_EVALUATIONS` gets the three
    scaled down together, so that the cap is the line's and the stand-ins
    keep their shares of it (Ipopt, capped at 120 iterations: 30, 60 and
    120): a stand-in line that does not converge soon is on the wrong side
    of an obstacle whatever the solver, and the seeded attempt after it is
    the one that succeeds. The options' value is not scaled.
    """
    if backend.evaluation_budget is None:
        return np.inf
    if replaces_seed:
        default = FALLBACK_EVALUATIONS if first else LATER_FALLBACK_EVALUATIONS
    else:
        default = LINE_EVALUATIONS
    if backend.budget_cap is not None and backend.budget_cap < LINE_EVALUATIONS:
        default = max(1, round(default * backend.budget_cap / LINE_EVALUATIONS))
    return options.solver_options.get(backend.evaluation_budget, default)


class _Transcriptions:
    """The transcriptions of one query, with and without obstacles, by the
    pair of end members they plan to (built on first use)."""

    def __init__(self, planner: Planner, options: PlannerOptions, path_constraints: tuple = ()):
        self._planner, self._options = planner, options
        self._constraints = path_constraints
        self._built: dict[tuple[int, int], tuple[Problem, Problem]] = {}

    def get(self, start: EndCondition, goal: EndCondition) -> tuple[Problem, Problem]:
        key = (id(start), id(goal))
        if key not in self._built:
            planner, options = self._planner, self._options
            self._built[key] = (
                planner.problem(start, goal, options, path_constraints=self._constraints),
                planner.problem(start, goal, options, with_obstacles=False),
            )
        return self._built[key]


def _free_end_blocked(problem: Problem, output: SolverOutput) -> bool:
    """Whether ``output`` violates an obstacle constraint at a free end (s = 0 or 1)."""
    if not problem.with_obstacles or problem.options.measure != "signed_distance":
        return False
    g, _ = problem.inequalities(output.x, gradient=False)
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


def _initial_guess(
    attempt_index: int,
    initial_control_points: np.ndarray | None,
    starts: EndCandidates,
    goals: EndCandidates,
    pairs: list[tuple[int, int]],
    world: CollisionWorld,
    options: PlannerOptions,
    rng: np.random.Generator,
    deadline: float,
    seed_samples: int = SEED_SAMPLES,
    every_root: bool = False,
    searches: dict | None = None,
) -> tuple[np.ndarray, bool, bool]:
    """The guess of one attempt, whether it is a feasible (seeded) one, and
    whether it is the straight line standing in for a seed RRT-Connect did
    not find.

    Attempt 0 is the given guess or the straight joint-space line between the
    best IK pair (least joint movement, collision-free ends). Odd attempts
    seed from RRT-Connect between an IK pair (a feasible guess for cluttered
    scenes); even ones perturb the straight line of another pair. With
    ``every_root`` (after a seed was not found) the RRT's trees grow from
    the ends of every pair the attempts cycle through (the four best, mutually
    distinct), the attempt's pair first: the pair's configuration may sit in
    a pocket that another IK solution of the same end avoids. Only those:
    the other candidates' paths are longer. ``searches`` holds the searches
    that found nothing, by their root sets: a seed between the same roots
    grows their trees further (found paths are not reused: a later attempt
    wants another seed). A shortcut seed that makes a detour of more than
    :data:`SEED_DETOUR` is compared with a second search's (between the same
    roots, with as many samples as the first one used, at most the
    attempt's), and the shorter is the guess.
    """
    robot = world.robot
    searches = {} if searches is None else searches
    m = options.num_control_points
    if attempt_index == 0 and initial_control_points is not None:
        return np.asarray(initial_control_points, dtype=float), True, False
    tried = pairs[: min(len(pairs), 4)]  # the pairs the attempts cycle through
    i, j = tried[(attempt_index // 2) % len(tried)]
    q_start, q_goal = starts.configurations[i], goals.configurations[j]
    sample_first = attempt_index % 2 == 1
    if options.initial_guess == "auto" and attempt_index % 2 == 0:
        # Cluttered scenes: a line through obstacles is rarely pulled out by
        # the optimiser; start from a feasible path unless the line is free.
        sample_first = not edge_free(world, q_start, q_goal, SEED_EDGE_STEP)
    if sample_first:
        budget = max(0.0, deadline - time.perf_counter())
        start_roots = _roots(starts, [i, *(a for a, _ in tried)]) if every_root else q_start
        goal_roots = _roots(goals, [j, *(b for _, b in tried)]) if every_root else q_goal
        key = (_root_set(start_roots), _root_set(goal_roots))

        def new_search() -> ConnectSearch:
            return ConnectSearch(
                world, start_roots, goal_roots, robot.lower, robot.upper, edge_step=SEED_EDGE_STEP
            )

        search = searches.pop(key, None) or new_search()
        allotted = FIRST_SEED_SAMPLES if attempt_index == 0 else seed_samples
        path = search.grow(rng, allotted, time_limit=budget)
        if path is None:
            searches[key] = search  # the next seed between these roots goes on from its trees
        if path is not None:
            path = shortcut(world, path, rng, edge_step=SEED_EDGE_STEP)
            if _detour(path) > SEED_DETOUR:
                samples = min(search.samples_used, allotted)
                second = new_search().grow(rng, samples, max(0.0, deadline - time.perf_counter()))
                if second is not None:
                    second = shortcut(world, second, rng, edge_step=SEED_EDGE_STEP)
                    if l2_length(np.asarray(second)) < l2_length(np.asarray(path)):
                        path = second
            fitted = fit_control_points(path, m, options.order)
            return np.clip(fitted, robot.lower, robot.upper), True, False
    scale = 0.0 if attempt_index == 0 else 0.1 * attempt_index
    line = interpolate(q_start, q_goal, m)
    return perturbed(line, rng, scale, robot.lower, robot.upper), False, sample_first


def _detour(path: list[np.ndarray]) -> float:
    """``path``'s length over the straight line between its ends (1 for a line)."""
    line = float(np.linalg.norm(path[-1] - path[0]))
    return l2_length(np.asarray(path)) / line if line > 0 else 1.0


def _root_set(roots: np.ndarray) -> frozenset[bytes]:
    """The rows of ``roots`` (N,) or (K, N) as a set (a search's key: its roots in any order)."""
    return frozenset(row.tobytes() for row in np.atleast_2d(np.asarray(roots, dtype=float)))


def _roots(candidates: EndCandidates, indices: list[int]) -> np.ndarray:
    """The collision-free candidates ``indices`` (first occurrences, in order), (K, N).

    The first index alone if none is collision-free (the search then finds
    nothing, as it would from that pair).
    """
    chosen = [k for k in dict.fromkeys(indices) if candidates.collision_free[k]] or indices[:1]
    return np.array([candidates.configurations[k] for k in chosen])


def _admissible_ends(
    world: CollisionWorld, path_constraints: tuple[PathConstraint, ...], margin: float
):
    """The test end configurations must pass besides being collision-free, or None.

    The path constraints hold there, and every pair keeps the safety margin
    (the certificate asks it of the ends too).
    """
    if not path_constraints and margin <= 0.0:
        return None
    robot = world.robot

    def admissible(q: np.ndarray) -> bool:
        if not all(c.values_and_gradients(robot, q)[0][0] <= 0.0 for c in path_constraints):
            return False
        return margin <= 0.0 or world.clear_by(q, margin)

    return admissible


def _unreachable(
    planner: Planner,
    end: EndCondition,
    candidates: EndCandidates,
    label: str,
    options: PlannerOptions,
    path_constraints: tuple[PathConstraint, ...] = (),
) -> str:
    """Why ``end`` cannot be planned to, naming the obstacle, pair, path
    constraint or closest goal-set member; "" if it can."""
    robot = planner.robot
    clock = (
        f"time limit of {options.time_limit:g} s reached during the {label}'s IK; "
        if candidates.timed_out
        else ""
    )
    if candidates.configurations:
        if any(candidates.collision_free):
            return ""
        if end.fixed_configuration is None and end.fixes_tool_point:
            point = end.target_position(robot)
            inside = [o.name for o in planner.obstacles if o.contains(point)]
            if inside:
                return (
                    f"{label} point {np.round(point, 6).tolist()} is inside obstacle {inside[0]!r}"
                )
        kind, cause = _blocking_cause(
            planner.world, candidates.configurations, options, path_constraints
        )
        if end.fixed_configuration is not None:
            return f"{clock}{label} configuration {_FIXED_END_FAILS[kind]}{cause}"
        count = len(candidates.configurations)
        return f"{clock}{label} is reached only by {_FREE_END_FAILS[kind].format(count)} ({cause})"
    members = end.end_members
    member = members[candidates.best_member]
    q = candidates.closest
    distance = candidates.best_error if q is None else member.position_error(robot, q)
    target = np.round(np.asarray(member.target_position(robot), dtype=float), 6).tolist()
    closest = f"the closest tool position found is {distance:.4g} m from the target {target}"
    if len(members) > 1:
        closest += (
            f" of member {candidates.best_member}, the closest of "
            f"{candidates.members_tried} of the {len(members)} members"
        )
    if abs(candidates.best_error - distance) > 1e-9 + 1e-6 * distance:
        closest += f" (end-condition residual {candidates.best_error:.4g})"
    if candidates.timed_out:  # not a verdict on reachability: the search was cut short
        return f"{clock}no IK solution of the {label} was found in time ({closest})"
    return f"{label} is out of reach: {closest}"


def _blocking_cause(
    world: CollisionWorld,
    configurations: list[np.ndarray],
    options: PlannerOptions,
    path_constraints: tuple[PathConstraint, ...],
) -> tuple[str, str]:
    """What keeps most of ``configurations`` out, as ``(kind, cause)``.

    The kind is ``"collision"`` (a contact on the exact geometry),
    ``"constraint"`` (a violated path constraint) or ``"margin"`` (a pair
    closer than the safety margin), checked in that order.
    """
    counts: dict[tuple[str, str], int] = {}
    robot = world.robot
    for q in configurations:
        pairs = world.colliding_pairs(q)
        broken = [c for c in path_constraints if c.values_and_gradients(robot, q)[0][0] > 0.0]
        if pairs:
            key = ("collision", f"{pairs[0].name_a!r} collides with {pairs[0].name_b!r}")
        elif broken:
            k = path_constraints.index(broken[0])
            text = f"outside path constraint {k} ({broken[0].key}): {broken[0].describe(robot, q)}"
            key = ("constraint", text)
        else:
            d, k = world.exact_min_distance(q)
            info = world.pair_info[k] if k >= 0 else None
            names = f"{info.name_a!r} and {info.name_b!r}" if info else "no pair"
            key = ("margin", f"{names} {d:.4g} m apart, margin {options.safety_margin:g} m")
        counts[key] = counts.get(key, 0) + 1
    (kind, cause), n = max(counts.items(), key=lambda item: item[1])
    where = f" in {n} of {len(configurations)}" if len(configurations) > 1 else ""
    return kind, cause + where


# How an end that no admissible configuration reaches is described, by kind.
_FIXED_END_FAILS = {
    "collision": "is in collision: ",
    "constraint": "is ",
    "margin": "is closer than the safety margin: ",
}
_FREE_END_FAILS = {
    "collision": "colliding configurations: none of {} IK solutions is collision-free",
    "constraint": "configurations outside the path constraints: none of {} IK solutions "
    "is within them",
    "margin": "configurations closer than the safety margin: none of {} IK solutions keeps it",
}


def _verify(
    problem: Problem,
    world: CollisionWorld,
    output: SolverOutput,
    options: PlannerOptions,
    deadline: float,
) -> Attempt:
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
    return Attempt(output, p, note, not reasons, ver)


def _failed(label, options, robot, reason, timing, t0) -> Result:
    name, source = label
    timing["total_s"] = time.perf_counter() - t0
    n = robot.num_joints
    return Result(
        found=False,
        reason=reason,
        scene=name,
        solver=options.solver,
        joint_names=robot.joint_names,
        order=options.order,
        control_points=np.zeros((0, n)),
        s=np.zeros(0),
        samples=np.zeros((0, n)),
        timing=timing,
        seed=options.seed,
        options=options.to_dict(),
        scene_file=str(Path(source).resolve()) if source else "",
    )


def _result(
    label, options, problem, world, best: Attempt, attempts, solves, timing, t0, clock_stopped
) -> Result:
    name, source = label
    robot = problem.robot
    p = best.control_points
    path = BSplinePath(p, options.order)
    ver = best.verification
    clearance = certify_clearance(world, path) if best.ok else None
    fine = path.uniform(FINE_SAMPLES)
    kappa_s = np.linspace(0.0, 1.0, 201)
    # The derivatives on the uniform grid from the cached bases (the same values).
    kappa = curvature_of(path.uniform(len(kappa_s), 1), path.uniform(len(kappa_s), 2))
    metrics = {
        "path_length": path_length(fine),
        "optimal_length": monotonic_optimum(p[0], p[-1]),
        "l2_length": l2_length(fine),
        "curvature_max": float(np.max(kappa)),
        "curvature_mean": float(np.mean(kappa)),
        "min_distance": clearance.certified if clearance else float(np.min(ver.min_distance)),
        "min_distance_sampled": clearance.sampled if clearance else None,
        "start_error": problem.start.position_error(robot, p[0]),
        "goal_error": problem.goal.position_error(robot, p[-1]),
        "action": problem.action(p.ravel()),
        "min_distance_profile": (
            {"s": clearance.profile_s.tolist(), "d": clearance.profile_d.tolist()}
            if clearance
            else {"s": ver.s.tolist(), "d": ver.min_distance.tolist()}
        ),
        "curvature_profile": {"s": kappa_s.tolist(), "kappa": kappa.tolist()},
    }
    out = best.output
    stats = {
        "attempts": len(attempts),
        "status": out.status,
        "message": out.message,
        # Totals over every solve (obstacle-free warm-ups and refinements too).
        "solves": len(solves),
        "iterations": int(sum(o.iterations for o in solves)),
        "function_evaluations": int(sum(o.function_evaluations for o in solves)),
        "primal_residual": out.primal_residual,
        "dual_residual": out.dual_residual,
        "checked_configurations": len(ver.s),
        "collision_pairs": world.num_pairs,
        # Which distance path served the optimiser (varplan_pin.geometry.batch_distance).
        "distance_queries": world.distance_queries,
        "attempt_reasons": [a.reason for a in attempts],
        # Whether the wall clock ended any part of the plan (then the answer
        # may differ on a faster or slower machine).
        "time_limit_reached": bool(clock_stopped),
    }
    if problem.path_constraints:
        # The constrained quantity's worst value over the certification's
        # checked configurations (e.g. the largest tilt [rad]).
        stats["path_constraints"] = [
            {
                "key": c.key,
                "checked": len(s_c),
                "max": float(np.max(c.measure(robot, path(s_c)))),
                "holds": not ver.constraint_violations[i][1].size,
            }
            for i, (c, (s_c, _)) in enumerate(
                zip(problem.path_constraints, ver.constraint_checks, strict=True)
            )
        ]
    timing["total_s"] = time.perf_counter() - t0
    return Result(
        found=best.ok,
        reason=best.reason,
        scene=name,
        solver=options.solver,
        joint_names=robot.joint_names,
        order=options.order,
        control_points=p,
        s=ver.s,
        samples=ver.configurations,
        metrics=metrics,
        solver_stats=stats,
        timing=timing,
        seed=options.seed,
        options=options.to_dict(),
        scene_file=str(Path(source).resolve()) if source else "",
    )
