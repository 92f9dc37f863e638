"""Initial guesses (Sec. 1): IK end configurations, interpolation, perturbation.

The paper's guess is "partly random, infeasible allowed", sweeping roughly the
Cartesian region between the start and goal points. Here: several IK
solutions per end are computed once; a guess picks a pair (the first guess
the pair with the shortest straight line among collision-free ones, as a
free-end planner should), interpolates it linearly in joint space and perturbs the
inner control points with a seeded random offset that grows with the attempt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .collision import CollisionWorld
from .ends import Configuration, EndCondition
from .ik import STALL_ITERATIONS, closest_solution, ik_solutions, solve_ik
from .robot import Robot


@dataclass
class EndCandidates:
    """IK solutions of one end, collision-free first.

    Attributes:
        configurations: Solutions, collision-free ones first.
        collision_free: Whether each solution is collision-free.
        best_error: Smallest residual reached when no solution was found [m].
    """

    configurations: list[np.ndarray]
    collision_free: list[bool]
    best_error: float = 0.0


def end_candidates(
    robot: Robot,
    world: CollisionWorld,
    end: EndCondition,
    rng: np.random.Generator,
    count: int = 12,
    attempts: int = 300,
    wanted_free: int = 4,
    near: list[np.ndarray] | None = None,
) -> EndCandidates:
    """IK solutions of ``end``, collision-free ones first.

    Starts IK from each configuration in ``near`` (e.g. the other end: the
    solution closest to it usually gives the shortest path), then draws random
    IK starts until ``wanted_free`` collision-free solutions are found
    (keeping at most ``count`` solutions in all) or ``attempts`` starts were
    tried (then as many patient starts, see :func:`ik_solutions`, if none was
    collision-free): in cluttered scenes most IK solutions collide. Each collision-free
    solution then slides along its self-motion manifold toward ``near[0]``
    while it stays collision-free (:func:`closest_solution`): the free end
    the least-movement objective wants, and a shorter straight guess.
    """
    if isinstance(end, Configuration):
        return EndCandidates([end.q.copy()], [not world.in_collision(end.q)])
    found: list[np.ndarray] = []
    free: list[bool] = []
    seeds = [np.asarray(q, dtype=float) for q in (near or [])]

    def free_at(q: np.ndarray) -> bool:
        return not world.in_collision(q)

    rounds = max(1, attempts // 4)
    for round_index in range(2 * rounds + len(seeds)):
        # Quick random starts first; patient ones (a second budget of
        # attempts) only if those found no collision-free solution: measured
        # on bookshelf_small:89 (pose), where 300 quick starts found 12
        # colliding solutions and no free one.
        patient = round_index >= rounds + len(seeds)
        if patient and any(free):
            break
        if round_index < len(seeds):
            q, ok = solve_ik(robot, end, seeds[round_index], stall_iterations=STALL_ITERATIONS)
            batch = [q] if ok else []
        else:
            batch = ik_solutions(robot, end, rng, count=4, attempts=4, patient=patient)
        for q in batch:
            if any(np.max(np.abs(q - f)) < 1e-3 for f in found):
                continue
            is_free = not world.in_collision(q)
            if is_free and seeds:
                q = closest_solution(
                    robot, end, q, seeds[0], is_free=free_at, first_blocked=world.first_in_collision
                )
            if is_free or len(found) - sum(free) < count:
                found.append(q)
                free.append(is_free)
        if sum(free) >= wanted_free:
            break
    if not found:
        best = np.inf
        for _ in range(8):
            q, _ = solve_ik(
                robot,
                end,
                robot.random_configuration(rng),
                max_iterations=500,
                stall_iterations=None,
            )
            best = min(best, float(np.linalg.norm(end.residual(robot, q))))
        return EndCandidates([], [], best)
    order = sorted(range(len(found)), key=lambda i: not free[i])
    return EndCandidates([found[i] for i in order], [free[i] for i in order])


def ranked_pairs(start: EndCandidates, goal: EndCandidates) -> list[tuple[int, int]]:
    """Index pairs ordered by (both collision-free first, shortest straight line).

    The line's length is the Euclidean joint-space distance: the action (the
    objective) of a straight path is half its square. Against the total joint
    movement (the L1 distance) used before: on MotionBenchMaker problems 2-11
    (pose) 3 of 70 plans chose another pair, all three shorter, and the
    evaluations went 6313 -> 6117.
    """
    pairs = []
    for i, qs in enumerate(start.configurations):
        for j, qg in enumerate(goal.configurations):
            clash = (not start.collision_free[i]) + (not goal.collision_free[j])
            pairs.append((clash, float(np.linalg.norm(qg - qs)), i, j))
    pairs.sort()
    return [(i, j) for _, _, i, j in pairs]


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
