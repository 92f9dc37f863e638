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
   (:func:`varplan_pin.planner.plan`), with both ends fixed
   (:class:`~varplan_pin.ends.Configuration`) and no slope-deviation penalty
   (``slope_weight = 0``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from varplan_pin.ends import Configuration, EndCondition
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.planner import plan
from varplan_pin.planning.result import Result
from varplan_pin.planning.sampling import fit_control_points, rrt_connect, shortcut
from varplan_pin.scene.yaml_format import Scene


def fixed_end_configuration(
    scene: Scene,
    world: CollisionWorld,
    end: EndCondition,
    q_from: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray | None:
    """IK from ``q_from``, else from seeded random starts; collision-free or None."""
    robot = scene.robot
    q, ok = end.solve_ik(robot, q_from)
    if ok and not world.in_collision(q):
        return q
    for _ in range(200):
        q, ok = end.solve_ik(robot, robot.random_configuration(rng))
        if ok and not world.in_collision(q):
            return q
    return None


def plan_method_ii(scene: Scene, seed: int = 0, **overrides) -> Result:
    """Plan with fixed IK end configurations from an RRT-Connect seed (see module doc)."""
    rng = np.random.default_rng(seed)
    robot = scene.robot
    world = CollisionWorld(robot, scene.obstacles)
    neutral = np.clip(pin.neutral(robot.model), robot.lower, robot.upper)
    q_start = fixed_end_configuration(scene, world, scene.start, neutral, rng)
    q_goal = (
        fixed_end_configuration(scene, world, scene.goal, q_start, rng)
        if q_start is not None
        else None
    )
    guess = None
    if q_start is not None and q_goal is not None:
        path = rrt_connect(world, q_start, q_goal, robot.lower, robot.upper, rng, time_limit=30.0)
        if path is not None:
            path = shortcut(world, path, rng)
            guess = np.clip(
                fit_control_points(path, scene.options.num_control_points, scene.options.order),
                robot.lower,
                robot.upper,
            )
    if q_start is None or q_goal is None:
        # Let the planner report the failure in its usual form.
        return plan(scene, seed=seed, slope_weight=0.0, max_restarts=0, **overrides)
    return plan(
        scene,
        start=Configuration(q_start),
        goal=Configuration(q_goal),
        initial_control_points=guess,
        seed=seed,
        slope_weight=0.0,
        **overrides,
    )
