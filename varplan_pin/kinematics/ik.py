"""Inverse kinematics by damped least squares, for any end condition.

The functions take any object with the :class:`~varplan_pin.ends.EndCondition`
interface (residual, Jacobian, ``kernel_target``, ``fixed_configuration``);
they never ask which kind of condition it is.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Protocol

import numpy as np

from varplan_pin.kinematics.kernel import kernel_for

if TYPE_CHECKING:
    from varplan_pin.robots.robot import Robot


class IKTarget(Protocol):
    """What IK needs of a condition (an :class:`~varplan_pin.ends.EndCondition`).

    Spelled out here so that this layer, below the end conditions, does not
    import them.
    """

    @property
    def size(self) -> int: ...

    @property
    def fixed_configuration(self) -> np.ndarray | None: ...

    @property
    def kernel_target(self) -> tuple[int, np.ndarray] | None: ...

    def residual(self, robot: Robot, q: np.ndarray) -> np.ndarray: ...

    def residual_and_jacobian(
        self, robot: Robot, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]: ...


STALL_ITERATIONS = 10  # give up after this many steps without a 10 % gain
# Newton steps at most from a random start: a start that has not converged by
# then rarely does, and a fresh start is cheaper. Chosen, with
# STALL_ITERATIONS, on the MotionBenchMaker pose goals; see docs/benchmarks.md.
RANDOM_START_ITERATIONS = 50
IK_DAMPING = 1e-6  # Levenberg damping of the IK steps (scaled by the residual)


def _spd_solve(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``matrix^-1 rhs`` for a small symmetric positive definite ``matrix``.

    LAPACK's ``posv`` directly: for the 6 x 6 systems of IK the checks and
    dispatch of ``numpy.linalg.solve`` cost more than the solve, and IK runs
    very many of them.
    """
    from scipy.linalg import lapack  # slow to import: on first use

    _, solution, info = lapack.dposv(matrix, rhs)
    if info != 0:  # not positive definite (a degenerate Jacobian without damping)
        return np.linalg.solve(matrix, rhs)
    return solution


def solve_ik(
    robot: Robot,
    end: IKTarget,
    q0: np.ndarray,
    *,
    tolerance: float = 1e-9,
    max_iterations: int = 200,
    damping: float = IK_DAMPING,
    stall_iterations: int | None = None,
) -> tuple[np.ndarray, bool]:
    """Damped least-squares IK from ``q0``, clipped to the joint limits.

    Args:
        robot: The robot.
        end: The condition to satisfy (position, pose or configuration).
        q0: Initial configuration [rad or m].
        tolerance: Stop when ``|h(q)|`` is below this [m or rad].
        max_iterations: Newton steps at most.
        damping: Levenberg damping (scaled by the residual).
        stall_iterations: Give up after this many steps without a 10 % gain
            (None, the default: never, which also finds the closest point to
            an unreachable target); random restarts use :data:`STALL_ITERATIONS`.

    Returns:
        ``(q, converged)``.
    """
    if end.fixed_configuration is not None:
        return end.fixed_configuration.copy(), True
    lo, hi = robot.lower, robot.upper
    spec = end.kernel_target
    kernel = kernel_for(robot) if spec is not None else None
    if kernel is not None:
        # The loop below, compiled (the same iterates to rounding).
        kind, target = spec
        q, converged, _ = kernel.solve_ik(
            kind,
            robot.tool_frame_id,
            target,
            np.asarray(q0, dtype=float),
            lo,
            hi,
            tolerance,
            max_iterations,
            damping,
            -1 if stall_iterations is None else int(stall_iterations),
        )
        return q, bool(converged)
    q = np.clip(np.asarray(q0, dtype=float), lo, hi)
    best, best_at = np.inf, 0
    eye = np.eye(end.size)
    for iteration in range(max_iterations):
        r, jac = end.residual_and_jacobian(robot, q)
        err = math.sqrt(r @ r)
        if err < tolerance:
            return q, True
        if err < 0.9 * best:
            best, best_at = err, iteration
        elif stall_iterations is not None and iteration - best_at >= stall_iterations:
            break  # stuck (a joint limit, a singularity): a new start is cheaper
        lam = damping + 1e-3 * err**2
        step = jac.T @ _spd_solve(jac @ jac.T + lam * eye, r)
        # Cap the step so Newton does not jump across the workspace.
        norm = math.sqrt(step @ step)
        if norm > 0.5:
            step *= 0.5 / norm
        q = np.minimum(np.maximum(q - step, lo), hi)
    return q, bool(np.linalg.norm(end.residual(robot, q)) < tolerance)


def closest_solution(
    robot: Robot,
    end: IKTarget,
    q: np.ndarray,
    reference: np.ndarray,
    *,
    is_free=None,
    first_blocked=None,
    max_step: float = 0.1,
    max_iterations: int = 60,
    tolerance: float = 1e-9,
) -> np.ndarray:
    """Slide an IK solution ``q`` along its self-motion manifold toward ``reference``.

    Sequential quadratic programming on ``min |q - reference|^2 s.t. h(q) = 0``
    from ``q`` (a solution of ``end``), with steps capped at ``max_step``
    [rad] per joint so that it follows the nearby manifold instead of jumping
    to another branch. A redundant arm reaches the same pose with many
    configurations; the one nearest to the other end of the path is the
    shortest straight path, and it is the free end the planner's objective
    (least joint movement) asks for.

    Args:
        is_free: Optional predicate on configurations (e.g. not
            ``CollisionWorld.in_collision``): the slide stops at the last
            iterate for which it holds.
        first_blocked: Optional batched form of the same test (e.g.
            ``CollisionWorld.first_in_collision``): the index of the first
            configuration of an (K, N) array for which ``is_free`` would be
            False, or -1. Used instead of ``is_free`` on the iterates, which
            do not depend on it: the whole slide is computed, then checked in
            one call.

    Returns:
        A solution at least as close to ``reference`` as ``q`` is, or ``q``
        itself when the slide does not end on a solution.
    """
    if end.fixed_configuration is not None:
        return np.asarray(q, dtype=float).copy()
    lo, hi = robot.lower, robot.upper
    reference = np.asarray(reference, dtype=float)
    current = np.asarray(q, dtype=float).copy()
    last_good = current
    per_iterate = is_free if first_blocked is None else None
    spec = end.kernel_target
    kernel = kernel_for(robot) if per_iterate is None and spec is not None else None
    if kernel is not None:
        # The loop below, compiled (the same iterates to rounding).
        kind, target = spec
        iterates = kernel.slide(
            kind,
            robot.tool_frame_id,
            target,
            current,
            reference,
            lo,
            hi,
            max_step,
            max_iterations,
        )
        if len(iterates):
            last_good = iterates[-1]
    else:
        iterates = []
        for _ in range(max_iterations):
            r, jac = end.residual_and_jacobian(robot, current)
            e = current - reference
            gram = jac @ jac.T + 1e-9 * np.eye(jac.shape[0])
            step = -e + jac.T @ _spd_solve(gram, jac @ e - r)
            biggest = float(np.max(np.abs(step)))
            if biggest > max_step:
                step *= max_step / biggest
            current = np.clip(current + step, lo, hi)
            if per_iterate is not None and not per_iterate(current):
                break
            last_good = current
            iterates.append(current)
            if biggest < 1e-6:
                break
    if first_blocked is not None and len(iterates):
        blocked = first_blocked(np.array(iterates))
        if blocked >= 0:
            last_good = iterates[blocked - 1] if blocked > 0 else np.asarray(q, dtype=float).copy()
    solution, ok = solve_ik(robot, end, last_good, tolerance=tolerance, max_iterations=50)
    closer = np.linalg.norm(solution - reference) <= np.linalg.norm(q - reference)
    if ok and closer and (is_free is None or is_free(solution)):
        return solution
    return np.asarray(q, dtype=float).copy()


def _distinct(q: np.ndarray, found: list[np.ndarray]) -> bool:
    """Whether ``q`` differs from every solution in ``found`` by more than 1e-3 in some joint."""
    return all(np.max(np.abs(q - f)) > 1e-3 for f in found)


def ik_solutions(
    robot: Robot,
    end: IKTarget,
    rng: np.random.Generator,
    count: int,
    attempts: int | None = None,
    near: np.ndarray | None = None,
    tolerance: float = 1e-9,
    patient: bool = False,
    around: np.ndarray | None = None,
    deadline: float | None = None,
) -> list[np.ndarray]:
    """Up to ``count`` distinct IK solutions from random starts.

    Args:
        near: If given, the first start is this configuration.
        around: If given, the random starts are drawn around this
            configuration (:meth:`Robot.random_configuration_near`) instead
            of uniformly within the joint limits.
        patient: Give each start up to 200 steps and 20 stalled ones instead
            of :data:`RANDOM_START_ITERATIONS` and :data:`STALL_ITERATIONS`
            (for targets that the quick starts rarely reach).
        attempts: Random starts at most (default ``4 * count``).
        deadline: A ``time.perf_counter()`` value: no start begins after it
            (a safety net; the counts above shape the answer).
    """
    if end.fixed_configuration is not None:
        return [end.fixed_configuration.copy()]
    attempts = attempts or 4 * count
    found: list[np.ndarray] = []
    spec = end.kernel_target
    kernel = kernel_for(robot) if spec is not None else None
    many = getattr(kernel, "solve_ik_many", None)  # None with an extension built before it
    if many is not None and attempts <= count:
        # Every start is used (the search cannot have its count before the
        # last): the same starts, drawn at once, solved in one compiled call.
        draws = attempts - (near is not None)
        if around is not None:
            drawn = robot.random_configurations_near(around, rng, draws)
        else:
            drawn = robot.random_configurations(rng, draws)
        starts = drawn if near is None else np.vstack([np.asarray(near, dtype=float), drawn])
        kind, target = spec
        solutions, converged = many(
            kind,
            robot.tool_frame_id,
            target,
            starts,
            robot.lower,
            robot.upper,
            tolerance,
            200 if patient else RANDOM_START_ITERATIONS,
            IK_DAMPING,
            20 if patient else STALL_ITERATIONS,
        )
        for q, ok in zip(solutions, converged, strict=True):
            if ok and _distinct(q, found):
                found.append(q.copy())
        return found
    for i in range(attempts):
        if deadline is not None and i > 0 and time.perf_counter() > deadline:
            break
        if i == 0 and near is not None:
            q0 = near
        elif around is not None:
            q0 = robot.random_configuration_near(around, rng)
        else:
            q0 = robot.random_configuration(rng)
        q, ok = solve_ik(
            robot,
            end,
            q0,
            tolerance=tolerance,
            max_iterations=200 if patient else RANDOM_START_ITERATIONS,
            stall_iterations=20 if patient else STALL_ITERATIONS,
        )
        if ok and _distinct(q, found):
            found.append(q)
            if len(found) >= count:
                break
    return found
