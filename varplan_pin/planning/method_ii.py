"""The paper's "Method II" baseline: fixed end configurations.

What it is, exactly (the paper compares against Dasgupta et al.'s earlier
variational planner, whose ends are fixed by a separate IK routine):

1. End configurations are fixed by inverse kinematics the way a user of a
   fixed-end planner picks them: damped least squares started from the
   robot's neutral configuration (all joints at zero, clipped to the limits);
   if that solution collides, the first collision-free solution from seeded
   random starts. The goal is solved from the start configuration, as a user
   moving "from where the arm is" would.
2. A feasible initial path from RRT-Connect between them (joint space, exact
   geometry, edges checked every 0.02 rad), shortcut and fitted by the
   B-spline (``sampling.py``).
3. The same variational optimisation and verification as Method I
   (:meth:`varplan_pin.planning.Planner.plan`), with both ends fixed
   (:class:`~varplan_pin.ends.Configuration`) and no slope-deviation penalty
   (``slope_weight = 0``).

Its budget is declared in counts (:data:`METHOD_II_BUDGET`): 200 random IK
starts per end, one RRT-Connect of :data:`RRT_SAMPLES` samples, and one
attempt from that seed (``max_restarts = 0``) with the planner's refinements
and evaluation budgets. A run that fails does so within these counts, not
at the scene's time limit (the clock stays the safety net).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from varplan_pin.ends import Configuration, EndCondition
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.planner import Planner
from varplan_pin.planning.result import Result
from varplan_pin.planning.sampling import fit_control_points, rrt_connect, shortcut
from varplan_pin.robots.robot import Robot

IK_STARTS = 200  # random IK starts per end after the neutral one
RRT_SAMPLES = 2000  # random samples of the one seeding RRT-Connect
#: Planner options every Method II run overrides (its declared budget).
METHOD_II_BUDGET = {"slope_weight": 0.0, "max_restarts": 0}


def fixed_end_configuration(
    robot: Robot,
    world: CollisionWorld,
    end: EndCondition,
    q_from: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray | None:
    """IK from ``q_from``, else from seeded random starts; collision-free or None."""
    q, ok = end.solve_ik(robot, q_from)
    if ok and not world.in_collision(q):
        return q
    for _ in range(IK_STARTS):
        q, ok = end.solve_ik(robot, robot.random_configuration(rng))
        if ok and not world.in_collision(q):
            return q
    return None


def plan_method_ii(
    planner: Planner,
    start: EndCondition,
    goal: EndCondition,
    *,
    seed: int = 0,
    name: str = "",
    source: str | None = None,
    **overrides: Any,
) -> Result:
    """Plan with fixed IK end configurations from an RRT-Connect seed (see module doc).

    Args:
        planner: The robot among its obstacles, with the default options.
        start: Condition at ``s = 0`` (its configuration is fixed by IK here).
        goal: Condition at ``s = 1`` (likewise).
        seed: Seed of the IK starts and of the RRT.
        name: Name recorded in the result.
        source: Scene file recorded in the result, if any.
        **overrides: Single options, as for :meth:`Planner.plan`.
    """
    rng = np.random.default_rng(seed)
    robot, world, options = planner.robot, planner.world, planner.options
    neutral = np.clip(pin.neutral(robot.model), robot.lower, robot.upper)
    q_start = fixed_end_configuration(robot, world, start, neutral, rng)
    q_goal = (
        fixed_end_configuration(robot, world, goal, q_start, rng) if q_start is not None else None
    )
    guess = None
    if q_start is not None and q_goal is not None:
        path = rrt_connect(
            world,
            q_start,
            q_goal,
            robot.lower,
            robot.upper,
            rng,
            max_samples=RRT_SAMPLES,
            time_limit=options.time_limit,
        )
        if path is not None:
            path = shortcut(world, path, rng)
            guess = np.clip(
                fit_control_points(path, options.num_control_points, options.order),
                robot.lower,
                robot.upper,
            )
    label = {"name": name, "source": source}
    budget = {**METHOD_II_BUDGET, **overrides}
    if q_start is None or q_goal is None:
        # Let the planner report the failure in its usual form.
        return planner.plan(start, goal, seed=seed, **label, **budget)
    return planner.plan(
        Configuration(q_start),
        Configuration(q_goal),
        initial_control_points=guess,
        seed=seed,
        **label,
        **budget,
    )
