"""Initial guesses of the planner's attempts: straight lines and seeds from RRT-Connect.

Attempt 0 is the given guess or the straight joint-space line between the
best IK pair; odd attempts seed from RRT-Connect between an IK pair (a
feasible guess for cluttered scenes), even ones perturb the straight line
of another pair (:func:`initial_guess`). :class:`Seeding` keeps what the
seeds of one query share: how many found nothing (each doubles the next
one's samples) and the searches that can go on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from varplan_pin.core.options import PlannerOptions
from varplan_pin.geometry.verification import l2_length
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.initial_guess import EndCandidates, interpolate, perturbed
from varplan_pin.planning.sampling import ConnectSearch, edge_free, fit_control_points, shortcut

# [rad] Edge resolution of the seeds' validity checks. Twice the sampling
# module's default: a seed only has to be on the right side of the obstacles
# (the optimiser removes shallow contacts and the certified check has the last
# word), and coarser checks make seeding faster in cages and shelves.
SEED_EDGE_STEP = 0.04
# The first attempt's seeding RRT gets fewer random samples than later ones,
# and the straight line that replaces it when it fails a smaller evaluation
# budget (varplan_pin.planning.policy); a line replacing a later seed gets
# twice that (some cage problems,
# config goals, need 250-320 evaluations on a line after every RRT failed).
# In cages the RRT often needs many samples or fails, while the line then
# solves in a few dozen evaluations with a shorter path; where the line does
# not, the next attempt seeds again with more samples. Smaller first budgets
# lose cage problems; on shelves, a line that needs more than 400 has not
# been seen to succeed (bookshelf_tall:31, pose: 751 evaluations, then a
# collision). Chosen on the MotionBenchMaker set; see docs/benchmarks.md.
FIRST_SEED_SAMPLES = 600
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


def initial_guess(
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


@dataclass
class Guess:
    """One attempt's initial guess.

    Attributes:
        control_points: The guess (M, N).
        seeded: Whether it is a feasible (seeded) one.
        replaces_seed: Whether it is the straight line standing in for a
            seed that RRT-Connect did not find.
    """

    control_points: np.ndarray
    seeded: bool
    replaces_seed: bool


@dataclass
class Seeding:
    """The seeds of one query: their count of failures and their searches.

    Attributes:
        failed: Seeding RRTs that found nothing (each doubles the next one's
            samples, up to :data:`MAX_SEED_DOUBLINGS`).
        searches: The RRTs that found nothing, by their root sets (a later
            seed between the same roots grows their trees further).
    """

    failed: int = 0
    searches: dict = field(default_factory=dict)

    def guess(
        self,
        attempt_index: int,
        initial_control_points: np.ndarray | None,
        starts: EndCandidates,
        goals: EndCandidates,
        pairs: list[tuple[int, int]],
        world: CollisionWorld,
        options: PlannerOptions,
        rng: np.random.Generator,
        deadline: float,
    ) -> Guess:
        """The guess of attempt ``attempt_index`` (see :func:`initial_guess`)."""
        control_points, seeded, replaces_seed = initial_guess(
            attempt_index,
            initial_control_points,
            starts,
            goals,
            pairs,
            world,
            options,
            rng,
            deadline,
            SEED_SAMPLES * 2 ** min(self.failed, MAX_SEED_DOUBLINGS),
            every_root=self.failed > 0,
            searches=self.searches,
        )
        self.failed += replaces_seed
        return Guess(control_points, seeded, replaces_seed)
