"""One query of a planner: what it plans, with what, and its running totals.

:class:`Query` holds what every stage of a plan reads (the robot's world, the
end conditions, the options, the solver and its policy, the random stream,
the deadline) and what they add up (every solve, the time of each stage); the
stages are in :mod:`varplan_pin.planning.planner` (the pipeline),
:mod:`~varplan_pin.planning.seeding`, :mod:`~varplan_pin.planning.attempt`
and :mod:`~varplan_pin.planning.outcome`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from varplan_pin.constraints import PathConstraint
from varplan_pin.core.errors import InputError
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import EndCondition
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.initial_guess import EndCandidates, end_candidates
from varplan_pin.planning.policy import Solves
from varplan_pin.robots.robot import Robot
from varplan_pin.solvers import Backend, get_backend
from varplan_pin.solvers.solution import SolverOutput
from varplan_pin.transcription.problem import Problem

if TYPE_CHECKING:
    from varplan_pin.planning.planner import Planner


class Transcriptions:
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


@dataclass
class Ends:
    """The IK candidates of both ends."""

    starts: EndCandidates
    goals: EndCandidates


@dataclass
class Query:
    """The fixed inputs of one plan and its running totals.

    Attributes:
        planner: The planner (robot, obstacles, world).
        start: Condition at ``s = 0``.
        goal: Condition at ``s = 1``.
        options: The plan's options.
        path_constraints: Conditions along the whole path.
        label: ``(name, source)`` recorded in the result.
        backend: The solver backend.
        solves: Its options and budgets (the planner's policy).
        world: The world, answering as a newly built one would.
        problems: The transcriptions, by the end members they plan to.
        rng: The plan's random stream (seeded by ``options.seed``).
        t0: ``time.perf_counter()`` at the start.
        deadline: The safety-net clock's end.
        outputs: Every solve's output (warm-ups and refinements too).
        timing: Seconds spent, by stage.
    """

    planner: Planner
    start: EndCondition
    goal: EndCondition
    options: PlannerOptions
    path_constraints: tuple[PathConstraint, ...]
    label: tuple[str, str | None]
    backend: Backend
    solves: Solves
    world: CollisionWorld
    problems: Transcriptions
    rng: np.random.Generator
    t0: float
    deadline: float
    outputs: list[SolverOutput] = field(default_factory=list)
    timing: dict[str, float] = field(default_factory=dict)

    @classmethod
    def begin(
        cls,
        planner: Planner,
        start: EndCondition,
        goal: EndCondition,
        options: PlannerOptions,
        path_constraints: tuple[PathConstraint, ...],
        label: tuple[str, str | None],
    ) -> Query:
        """Set up a plan: the backend, the world as new, the transcription of single ends."""
        t0 = time.perf_counter()
        backend = get_backend(options.solver)
        backend.check_options(options.solver_options)
        if path_constraints and options.measure == "paper":
            raise InputError(
                "path constraints need the signed-distance measure", field="planner.measure"
            )
        query = cls(
            planner=planner,
            start=start,
            goal=goal,
            options=options,
            path_constraints=path_constraints,
            label=label,
            backend=backend,
            solves=Solves(backend, options),
            world=planner._world_as_new(),  # answers independent of the queries before
            problems=Transcriptions(planner, options, path_constraints),
            rng=np.random.default_rng(options.seed),
            t0=t0,
            deadline=t0 + options.time_limit,
        )
        # One transcription per pair of members reached (a goal set has
        # several); a single condition's is built here, with the setup.
        if len(start.end_members) == 1 and len(goal.end_members) == 1:
            query.problems.get(start, goal)
        query.timing = {"setup_s": time.perf_counter() - t0, "ik_s": 0.0}
        query.timing.update(solver_s=0.0, guess_s=0.0, verify_s=0.0)
        return query

    @property
    def robot(self) -> Robot:
        return self.planner.robot

    @property
    def out_of_time(self) -> bool:
        """Whether the safety-net clock has run out."""
        return time.perf_counter() > self.deadline

    def end_candidates(self, admissible) -> Ends:
        """IK candidates of both ends, the start's first.

        Seeded from the other end: the nearest solution on the end's manifold
        usually gives the least joint movement. The ends' IK ask for
        solutions that satisfy the path constraints where they can
        (:meth:`PathConstraint.ik_end`); ``admissible`` is the further test
        a candidate must pass (path constraints, safety margin), or None.
        """
        t = time.perf_counter()
        robot, world, options = self.robot, self.world, self.options
        ik_start, ik_goal = self.start, self.goal
        for constraint in self.path_constraints:
            ik_start = constraint.ik_end(robot, ik_start)
            ik_goal = constraint.ik_end(robot, ik_goal)
        fixed = self.goal.fixed_configuration
        kwargs = {
            "wanted_free": options.ik_candidates,
            "admissible": admissible,
            "deadline": self.deadline,
        }
        near = None if fixed is None else [fixed]
        starts = end_candidates(robot, world, ik_start, self.rng, near=near, **kwargs)
        free = zip(starts.configurations, starts.collision_free, strict=True)
        near_start = [q for q, ok in free if ok][:2]
        goals = end_candidates(robot, world, ik_goal, self.rng, near=near_start, **kwargs)
        self.timing["ik_s"] = time.perf_counter() - t
        return Ends(starts, goals)

    def solve(
        self, problem: Problem, guess: np.ndarray, budget: int | None, warm: dict | None = None
    ) -> SolverOutput:
        """One solve of ``problem`` from ``guess``: the plan's options over the
        policy's defaults, a warm start's under them, ``budget`` (a count)."""
        options = {**self.solves.policy.defaults, **(warm or {}), **self.options.solver_options}
        return self._run(problem, guess, budget, options)

    def warm_up(self, problem: Problem, guess: np.ndarray) -> SolverOutput:
        """The obstacle-free warm-up solve of ``problem`` (the policy's warm-up options)."""
        options = {**self.solves.policy.defaults, **self.solves.warm_up_options()}
        return self._run(problem, guess, self.solves.budget(), options)

    def _run(self, problem: Problem, guess, budget, options: dict) -> SolverOutput:
        output = self.backend.solve(
            problem.evaluator(), np.asarray(guess).ravel(), self.deadline, budget, **options
        )
        self.timing["solver_s"] += output.wall_time
        self.outputs.append(output)
        return output
