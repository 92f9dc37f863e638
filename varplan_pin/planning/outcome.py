"""What a plan ends with: the reason an end cannot be reached, the failed or found result.

:func:`unreachable` names why no IK candidate of an end is admissible (out
of reach, a contact, a path constraint, the safety margin), and
:func:`final_result` makes the :class:`~varplan_pin.planning.result.Result`
of the best attempt, with its measures (lengths, curvature, the certified
clearance) and statistics.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from varplan_pin.constraints import PathConstraint
from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import EndCondition
from varplan_pin.geometry.verification import (
    FINE_SAMPLES,
    certify_clearance,
    curvature_of,
    l2_length,
    monotonic_optimum,
    path_length,
)
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.attempt import Attempt
from varplan_pin.planning.initial_guess import EndCandidates
from varplan_pin.planning.query import Ends, Query
from varplan_pin.planning.result import Result


def admissible_ends(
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


def unreachable(query: Query, ends: Ends) -> str:
    """Why the plan cannot start (the start's reason first); "" if it can."""
    args = (query.options, query.path_constraints)
    return _unreachable(query.planner, query.start, ends.starts, "start", *args) or _unreachable(
        query.planner, query.goal, ends.goals, "goal", *args
    )


def _unreachable(
    planner,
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


def failed_result(query: Query, reason: str) -> Result:
    """The result of a plan that found no path to certify."""
    name, source = query.label
    query.timing["total_s"] = time.perf_counter() - query.t0
    robot, options = query.robot, query.options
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
        timing=query.timing,
        seed=options.seed,
        options=options.to_dict(),
        scene_file=str(Path(source).resolve()) if source else "",
    )


def final_result(query: Query, attempts: list[Attempt]) -> Result:
    """The result of the best attempt (the first certified one, else the last)."""
    if not attempts:
        return failed_result(query, "time limit reached before any attempt")
    options = query.options
    best = next((a for a in attempts if a.ok), attempts[-1])
    # Budgets are counts; the clock only stops a plan that overran them all.
    # Say so when it did: such an answer depends on the machine's speed.
    clock_stopped = query.out_of_time or any(o.status == "time_limit" for o in query.outputs)
    if clock_stopped and not best.ok:
        best.reason = (
            f"time limit of {options.time_limit:g} s reached after {len(attempts)} "
            f"attempt(s); last: {best.reason}"
        )
    path = BSplinePath(best.control_points, options.order)
    stats = _stats(query, best, attempts, path, clock_stopped)
    name, source = query.label
    metrics = _metrics(best, path, query.world)
    query.timing["total_s"] = time.perf_counter() - query.t0
    ver = best.verification
    return Result(
        found=best.ok,
        reason=best.reason,
        scene=name,
        solver=options.solver,
        joint_names=query.robot.joint_names,
        order=options.order,
        control_points=best.control_points,
        s=ver.s,
        samples=ver.configurations,
        metrics=metrics,
        solver_stats=stats,
        timing=query.timing,
        seed=options.seed,
        options=options.to_dict(),
        scene_file=str(Path(source).resolve()) if source else "",
    )


def _metrics(best: Attempt, path: BSplinePath, world: CollisionWorld) -> dict:
    """The measures of the best attempt's path (the clearance certified if it was found)."""
    problem, p, ver = best.problem, best.control_points, best.verification
    robot = problem.robot
    clearance = certify_clearance(world, path) if best.ok else None
    fine = path.uniform(FINE_SAMPLES)
    kappa_s = np.linspace(0.0, 1.0, 201)
    # The derivatives on the uniform grid from the cached bases (the same values).
    kappa = curvature_of(path.uniform(len(kappa_s), 1), path.uniform(len(kappa_s), 2))
    return {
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


def _stats(
    query: Query, best: Attempt, attempts: list[Attempt], path: BSplinePath, clock_stopped: bool
) -> dict:
    """The solver statistics of a plan, and the goal-set members its path reaches."""
    out, ver, solves, world = best.output, best.verification, query.outputs, query.world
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
    problem, robot = best.problem, query.robot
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
    for key, end in (("start_member", query.start), ("goal_member", query.goal)):
        if len(end.end_members) > 1:  # which member of a goal set the path reaches
            q = best.control_points[0 if key == "start_member" else -1]
            member = end.member_of(robot, q)
            stats[key] = next(i for i, m in enumerate(end.end_members) if m is member)
    return stats
