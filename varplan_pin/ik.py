"""Inverse kinematics by damped least squares, for any :class:`EndCondition`."""

from __future__ import annotations

import numpy as np

from .ends import Configuration, EndCondition
from .robot import Robot

STALL_ITERATIONS = 20  # give up after this many steps without a 10 % gain


def solve_ik(
    robot: Robot,
    end: EndCondition,
    q0: np.ndarray,
    *,
    tolerance: float = 1e-9,
    max_iterations: int = 200,
    damping: float = 1e-6,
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
    if isinstance(end, Configuration):
        return end.q.copy(), True
    lo, hi = robot.lower, robot.upper
    q = np.clip(np.asarray(q0, dtype=float), lo, hi)
    best, best_at = np.inf, 0
    for iteration in range(max_iterations):
        r = end.residual(robot, q)
        err = float(np.linalg.norm(r))
        if err < tolerance:
            return q, True
        if err < 0.9 * best:
            best, best_at = err, iteration
        elif stall_iterations is not None and iteration - best_at >= stall_iterations:
            break  # stuck (a joint limit, a singularity): a new start is cheaper
        jac = end.jacobian(robot, q)
        lam = damping + 1e-3 * err**2
        step = jac.T @ np.linalg.solve(jac @ jac.T + lam * np.eye(jac.shape[0]), r)
        # Cap the step so Newton does not jump across the workspace.
        norm = np.linalg.norm(step)
        if norm > 0.5:
            step *= 0.5 / norm
        q = np.clip(q - step, lo, hi)
    return q, bool(np.linalg.norm(end.residual(robot, q)) < tolerance)


def ik_solutions(
    robot: Robot,
    end: EndCondition,
    rng: np.random.Generator,
    count: int,
    attempts: int | None = None,
    near: np.ndarray | None = None,
    tolerance: float = 1e-9,
) -> list[np.ndarray]:
    """Up to ``count`` distinct IK solutions from random starts.

    Args:
        near: If given, the first start is this configuration.
        attempts: Random starts at most (default ``4 * count``).
    """
    if isinstance(end, Configuration):
        return [end.q.copy()]
    attempts = attempts or 4 * count
    found: list[np.ndarray] = []
    for i in range(attempts):
        q0 = near if (i == 0 and near is not None) else robot.random_configuration(rng)
        q, ok = solve_ik(robot, end, q0, tolerance=tolerance, stall_iterations=STALL_ITERATIONS)
        if ok and all(np.max(np.abs(q - f)) > 1e-3 for f in found):
            found.append(q)
            if len(found) >= count:
                break
    return found
