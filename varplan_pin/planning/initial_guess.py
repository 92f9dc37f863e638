"""Initial guesses: IK end configurations, interpolation, perturbation.

The paper's guess is "partly random, infeasible allowed", sweeping roughly the
Cartesian region between the start and goal points. Here: several IK
solutions per end are computed once; a guess picks a pair (the first guess
the pair with the shortest straight line among collision-free ones, as a
free-end planner should), interpolates it linearly in joint space and perturbs the
inner control points with a seeded random offset that grows with the attempt.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from varplan_pin.ends import EndCondition
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.kinematics.ik import STALL_ITERATIONS
from varplan_pin.robots.robot import Robot

# One quick IK round in this many draws its starts uniformly within the joint
# limits, the others around the other end of the path (when it is known).
# Starts around the other end find nearer collision-free goals; the uniform
# rounds keep the variety the restarts need (with fewer of them, some shelf
# problems find a single collision-free candidate and fail). Chosen on the
# MotionBenchMaker pose problems; see docs/benchmarks.md.
NEAR_ROUNDS_EVERY = 2
SAME_SOLUTION = 1e-2  # [rad] slid solutions closer than this are one candidate
# The search ends once this many collision-free solutions per wanted
# candidate were slid (duplicates included): the nearest branches are found by
# then, and stopping at the first ``wanted_free`` distinct ones gives longer
# paths. Chosen on the MotionBenchMaker pose problems; see docs/benchmarks.md.
SLIDES_PER_CANDIDATE = 4
DISTINCT_PAIR_GAP = 0.25  # [rad] see spread_out
# Patient IK starts that measure how far an end without any solution is out
# of reach (one per member of a goal set, at least this many in all).
CLOSEST_MISS_STARTS = 8
# A goal set's members share the rounds' IK starts: with more members than
# this, the rounds are cut so that all of them together make at most as many
# starts as this many members would (the search stays bounded by counts, and
# goal sets of a few members are searched as before).
FULL_BUDGET_MEMBERS = 16


@dataclass
class EndCandidates:
    """IK solutions of one end, collision-free first.

    Attributes:
        configurations: Solutions, collision-free ones first.
        collision_free: Whether each solution is collision-free.
        best_error: Smallest residual reached when no solution was found [m].
        best_member: The member of ``end.end_members`` that residual is of.
        closest: The configuration that reached it (None with solutions).
        members_tried: Members measured for ``best_error`` (all unless the
            deadline stopped the measuring).
        timed_out: Whether the deadline stopped the search.
    """

    configurations: list[np.ndarray]
    collision_free: list[bool]
    best_error: float = 0.0
    best_member: int = 0
    closest: np.ndarray | None = None
    members_tried: int = 0
    timed_out: bool = False


def _near_any(q: np.ndarray, found: list[np.ndarray], tolerance: float) -> bool:
    """Whether some configuration of ``found`` is within ``tolerance`` of ``q`` in every joint."""
    if not found:
        return False
    return bool(np.min(np.max(np.abs(np.asarray(found) - q), axis=1)) < tolerance)


def end_candidates(
    robot: Robot,
    world: CollisionWorld,
    end: EndCondition,
    rng: np.random.Generator,
    count: int = 12,
    attempts: int = 300,
    wanted_free: int = 4,
    near: list[np.ndarray] | None = None,
    admissible=None,
    deadline: float | None = None,
) -> EndCandidates:
    """IK solutions of ``end``, collision-free ones first.

    Starts IK from each configuration in ``near`` (e.g. the other end: the
    solution closest to it usually gives the shortest path), then from random
    starts, in rounds of four: with ``near``, every other round draws its
    starts around ``near[0]`` (:meth:`Robot.random_configuration_near`), the
    others uniformly. Each collision-free solution slides along its
    self-motion manifold toward ``near[0]`` while it stays collision-free
    (:func:`closest_solution`): the free end the least-action objective
    wants, and a shorter straight guess. Solutions that slide to the same
    place are kept once.

    The search ends when ``wanted_free`` collision-free solutions are found
    (without ``near``), or when ``SLIDES_PER_CANDIDATE * wanted_free``
    collision-free solutions were slid (with ``near``: so that the nearest
    branches are among them), or after ``attempts`` starts; then as many
    patient starts (see :func:`ik_solutions`) if none was collision-free: in
    cluttered scenes most IK solutions collide. At most ``count`` colliding
    solutions are kept.

    ``admissible`` (optional) is a further test of a configuration, such as
    the path constraints' (:meth:`PathConstraint.margins`): a solution that
    fails it counts as colliding, and slides stop before it.

    A goal set of more than :data:`FULL_BUDGET_MEMBERS` members gets fewer
    rounds (each round starts IK for every member), so that its search costs
    as many starts as one of that many members.

    ``deadline`` (a ``time.perf_counter()`` value) is the safety net: no
    round, start or slide begins after it (the first round always runs);
    the counts above shape the answer.
    """

    def late() -> bool:
        return deadline is not None and time.perf_counter() > deadline

    def free_at(q: np.ndarray) -> bool:
        return not world.in_collision(q) and (admissible is None or admissible(q))

    def first_blocked(qs: np.ndarray) -> int:
        first = world.first_in_collision(qs)
        if admissible is None:
            return first
        end = len(qs) if first < 0 else first
        for i in range(end):
            if not admissible(qs[i]):
                return i
        return first

    fixed = end.fixed_configuration
    if fixed is not None:
        return EndCandidates([fixed.copy()], [free_at(fixed)])
    found: list[np.ndarray] = []
    free: list[bool] = []
    seeds = [np.asarray(q, dtype=float) for q in (near or [])]

    rounds = max(1, attempts // 4)
    members = len(end.end_members)
    if members > FULL_BUDGET_MEMBERS:
        rounds = max(1, rounds * FULL_BUDGET_MEMBERS // members)
    slid = 0  # collision-free solutions slid, duplicates included
    timed_out = False
    for round_index in range(2 * rounds + len(seeds)):
        if round_index > 0 and late():
            timed_out = True
            break
        # Quick random starts first; patient ones (a second budget of
        # attempts) only if those found no collision-free solution: in a
        # cluttered scene every quick start may end in a colliding solution.
        patient = round_index >= rounds + len(seeds)
        if patient and any(free):
            break
        if round_index < len(seeds):
            q, ok = end.solve_ik(robot, seeds[round_index], stall_iterations=STALL_ITERATIONS)
            batch = [q] if ok else []
        else:
            # Most quick starts are drawn around the other end: they converge
            # more often and onto the branches of
            # the self-motion manifold nearest to it, which the least-action
            # path wants; the other rounds draw uniformly, for variety
            # (NEAR_ROUNDS_EVERY).
            near_round = seeds and not patient and round_index % NEAR_ROUNDS_EVERY != 0
            batch = end.ik_solutions(
                robot,
                rng,
                count=4,
                attempts=4,
                patient=patient,
                around=seeds[0] if near_round else None,
                **({"deadline": deadline} if deadline is not None else {}),
            )
        for q in batch:
            if late() and (found or round_index > 0):
                timed_out = True
                break
            if _near_any(q, found, 1e-3):
                continue
            is_free = free_at(q)
            if is_free and seeds:
                q = end.closest_solution(
                    robot, q, seeds[0], is_free=free_at, first_blocked=first_blocked
                )
                # Starts on one branch slide to the same nearest solution:
                # keep one of them, so that the candidates differ.
                slid += 1
                if _near_any(q, found, SAME_SOLUTION):
                    continue
            if is_free or len(found) - sum(free) < count:
                found.append(q)
                free.append(is_free)
        if seeds:
            done = any(free) and slid >= SLIDES_PER_CANDIDATE * wanted_free
        else:
            done = sum(free) >= wanted_free
        if done or timed_out:
            break
    if not found:
        return _closest_miss(robot, end, rng, late, timed_out)
    order = sorted(range(len(found)), key=lambda i: not free[i])
    return EndCandidates([found[i] for i in order], [free[i] for i in order], timed_out=timed_out)


def _closest_miss(robot: Robot, end: EndCondition, rng, late, timed_out: bool) -> EndCandidates:
    """No candidates: how close patient IK starts get, member by member.

    One start per member (in member order), then the rest of
    :data:`CLOSEST_MISS_STARTS` on the member that came closest, so that the
    reason names the member the tool came nearest and how near.
    """
    members = end.end_members
    best, best_member, closest, tried = np.inf, 0, None, 0
    for k in range(len(members) + CLOSEST_MISS_STARTS - 1):
        if k > 0 and late():
            timed_out = True
            break
        index = k if k < len(members) else best_member
        member = members[index]
        q, _ = member.solve_ik(
            robot, robot.random_configuration(rng), max_iterations=500, stall_iterations=None
        )
        tried = min(len(members), k + 1)
        error = float(np.linalg.norm(member.residual(robot, q)))
        if error < best:
            best, best_member, closest = error, index, q
    return EndCandidates([], [], best, best_member, closest, tried, timed_out)


def ranked_pairs(start: EndCandidates, goal: EndCandidates) -> list[tuple[int, int]]:
    """Index pairs ordered by (both collision-free first, shortest straight line).

    The line's length is the Euclidean joint-space distance: the action (the
    objective) of a straight path is half its square, so the pairs are ranked
    as the objective would rank their lines.
    """
    pairs = []
    for i, qs in enumerate(start.configurations):
        for j, qg in enumerate(goal.configurations):
            clash = (not start.collision_free[i]) + (not goal.collision_free[j])
            pairs.append((clash, float(np.linalg.norm(qg - qs)), i, j))
    pairs.sort()
    return [(i, j) for _, _, i, j in pairs]


def spread_out(
    pairs: list[tuple[int, int]],
    start: EndCandidates,
    goal: EndCandidates,
    count: int = 4,
    min_gap: float = DISTINCT_PAIR_GAP,
) -> list[tuple[int, int]]:
    """``pairs`` (ranked) with the first ``count`` ones mutually distinct.

    A pair is distinct from another when its start or its goal configuration
    differs from the other's by more than ``min_gap`` [rad] in some joint.
    The planner's restarts cycle through the first pairs: a slide that a
    collision stopped leaves several candidates a few hundredths of a radian
    apart, and restarting from those repeats the failure of the first.
    The order among the distinct pairs, and among the others after them, is
    kept.
    """
    chosen: list[tuple[int, int]] = []
    rest: list[tuple[int, int]] = []
    for i, j in pairs:
        qs, qg = start.configurations[i], goal.configurations[j]
        similar = any(
            np.max(np.abs(qs - start.configurations[a])) <= min_gap
            and np.max(np.abs(qg - goal.configurations[b])) <= min_gap
            for a, b in chosen
        )
        (rest if similar or len(chosen) >= count else chosen).append((i, j))
    return chosen + rest


def interpolate(q_start: np.ndarray, q_goal: np.ndarray, num_control_points: int) -> np.ndarray:
    """Control points evenly spaced on the joint-space segment (a straight path)."""
    t = np.linspace(0.0, 1.0, num_control_points)[:, None]
    return (1.0 - t) * q_start + t * q_goal


def perturbed(
    control_points: np.ndarray,
    rng: np.random.Generator,
    scale: float,
    lower: np.ndarray,
    upper: np.ndarray,
) -> np.ndarray:
    """Inner control points offset by seeded Gaussian noise of ``scale`` [rad]."""
    out = control_points.copy()
    if scale > 0 and len(out) > 2:
        # One smooth bump per joint, so the path stays a sweep, not a zigzag.
        t = np.linspace(0.0, 1.0, len(out))[1:-1, None]
        bump = np.sin(np.pi * t)
        out[1:-1] += bump * rng.normal(0.0, scale, size=(1, out.shape[1]))
        out[1:-1] += rng.normal(0.0, 0.25 * scale, size=out[1:-1].shape)
    return np.clip(out, lower, upper)
