"""Plan a path: a pipeline of IK, seed, solve, certify and refine.

:class:`Planner` builds the collision world of a robot among fixed obstacles
once; each :meth:`Planner.plan` runs :func:`_plan`: the end conditions' IK
candidates, then attempts until one is certified (each: an initial guess,
:mod:`~varplan_pin.planning.seeding`; a solve, its certification on the exact
geometry and refinements, :mod:`~varplan_pin.planning.attempt`), then the
result (:mod:`~varplan_pin.planning.outcome`). Every budget is a count
(:mod:`~varplan_pin.planning.policy`); the time limit is the safety net.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from threadpoolctl import ThreadpoolController

from varplan_pin.constraints import PathConstraint
from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import finite_array
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import EndCondition, check_end
from varplan_pin.geometry.infringement import PaperMeasure
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.attempt import Attempt, run_attempt
from varplan_pin.planning.initial_guess import ranked_pairs, spread_out
from varplan_pin.planning.outcome import admissible_ends, failed_result, final_result, unreachable
from varplan_pin.planning.query import Ends, Query
from varplan_pin.planning.result import Result
from varplan_pin.planning.seeding import Seeding
from varplan_pin.robots.robot import Robot
from varplan_pin.transcription.problem import Problem

SKIPPED_INDICES = 3  # attempt indices at most per allowed attempt (see _attempts)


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
    """One plan: set up, IK of both ends, attempts until one is certified, the result."""
    query = Query.begin(planner, start, goal, options, path_constraints, (name, source))
    admissible = admissible_ends(query.world, path_constraints, options.safety_margin)
    ends = query.end_candidates(admissible)
    failure = unreachable(query, ends)
    if failure:
        return failed_result(query, failure)
    return final_result(query, _attempts(query, ends, initial_control_points))


def _attempts(query: Query, ends: Ends, initial_control_points: np.ndarray | None) -> list[Attempt]:
    """Attempts from one initial guess after another, until one is certified.

    At most ``max_restarts + 1`` attempts. A line guess skipped as a repeat
    (:func:`~varplan_pin.planning.attempt.run_attempt`) is not an attempt:
    it costs nothing, and counting it would end a plan after a few real
    attempts, long before its time limit. The index still advances (the
    next guess differs); :data:`SKIPPED_INDICES` bounds the loop.
    """
    options = query.options
    pairs = spread_out(ranked_pairs(ends.starts, ends.goals), ends.starts, ends.goals)
    seeding, attempts = Seeding(), []
    tried_lines: list[tuple[np.ndarray, float]] = []  # failed line guesses, their budgets
    attempt_index = -1
    while len(attempts) <= options.max_restarts:
        attempt_index += 1
        if query.out_of_time or attempt_index > SKIPPED_INDICES * (options.max_restarts + 1):
            break
        t_guess = time.perf_counter()
        guess = seeding.guess(
            attempt_index,
            initial_control_points,
            ends.starts,
            ends.goals,
            pairs,
            query.world,
            options,
            query.rng,
            query.deadline,
        )
        query.timing["guess_s"] += time.perf_counter() - t_guess
        attempt = run_attempt(query, guess, attempt_index == 0, tried_lines)
        if attempt is None:
            continue
        attempts.append(attempt)
        if attempt.ok:
            break
    return attempts
