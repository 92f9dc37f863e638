"""OMPL's RRT-Connect with OMPL's path simplifier, as a peer planner for benchmarks.

Plans in joint space between two configurations of a
:class:`~varplan_pin.geometry.world.CollisionWorld`:

* state space: ``RealVectorStateSpace(N)`` bounded by the robot's joint limits;
* state validity: within the joint limits and no colliding pair on the
  *optimiser* geometry (robot meshes as convex hulls, obstacles exact), a
  boolean Coal check through Pinocchio called back from OMPL in Python;
* motions: OMPL's default ``DiscreteMotionValidator``, with the checking
  resolution set so that consecutive checked states are at most
  ``resolution`` [rad] apart in the Euclidean joint-space norm, hence no joint
  moves more than ``resolution`` between checks;
* planner: ``RRTConnect`` with its default range, then, when a path is found,
  ``PathSimplifier.simplify`` (shortcutting, B-spline smoothing, vertex
  reduction) within what is left of ``time_limit``, at least one pass (as
  MoveIt does). The simplified path's states are returned, not interpolated.

Written against the nanobind bindings of the ``ompl`` 2.0 wheel. Quirks:

* ``ompl.util.RNG.setSeed`` reseeds the generator of per-instance seeds every
  time it is called, but logs an error ("Random number generation already
  started") after the first instance was made, and ignores a seed of 0. Seeds
  are therefore passed as ``seed + 1`` with the log silenced; the sampler,
  nearest-neighbour structure and simplifier are created afterwards, so a
  given seed gives the same path run after run (unless the simplifier is cut
  short by the time limit).
* The binding has no ``DiscreteMotionValidator`` class; it is the default
  motion validator of ``SpaceInformation``.
* ``SimpleSetup.getSolutionPath()`` returns a reference: the simplifier
  changes it in place.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from varplan_pin.geometry.world import CollisionWorld

PLANNER_NAME = "ompl-rrtconnect"


@dataclass
class PeerPath:
    """A peer planner's path.

    Attributes:
        found: OMPL reported an exact solution.
        waypoints: (K, N) joint configurations [rad], start first, goal last;
            (0, N) if not found.
        planning_time: Wall time of setup, solve and simplification [s] (not
            the caller's verification).
        reason: ``""`` or why no path was found.
        planner: Name of the planner, ``"ompl-rrtconnect"``.
    """

    found: bool
    waypoints: np.ndarray
    planning_time: float
    reason: str
    planner: str = PLANNER_NAME


class HullChecker:
    """Boolean validity of configurations on a world's convex-hull geometry.

    Args:
        world: The collision world; its ``data`` and ``opt_data`` are used as
            scratch space (not thread-safe).
        broad_phase: Check through Pinocchio's broad phase (an AABB tree, one
            C++ call; :meth:`CollisionWorld.hull_collisions`) instead of every
            pair's narrow phase in turn. The same answers, faster: the
            checker our own seeds use.
    """

    def __init__(self, world: CollisionWorld, broad_phase: bool = False):
        self.world = world
        self.broad_phase = broad_phase
        self.lower = world.robot.lower
        self.upper = world.robot.upper
        self.calls = 0

    def within_limits(self, q: np.ndarray) -> bool:
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def in_collision(self, q: np.ndarray) -> bool:
        """True if any checked pair collides on the optimiser (convex-hull) geometry."""
        w = self.world
        if self.broad_phase:
            return bool(w.hull_collisions(q[None])[0])
        return bool(pin.computeCollisions(w.model, w.data, w.opt_model, w.opt_data, q, True))

    def __call__(self, q: np.ndarray) -> bool:
        """Valid: within the joint limits and collision-free on the hull geometry."""
        self.calls += 1
        q = np.asarray(q, dtype=float)
        return self.within_limits(q) and not self.in_collision(q)

    def why_invalid(self, q: np.ndarray, what: str) -> str:
        """``""`` if ``q`` is valid, else a reason naming ``what`` (e.g. ``"start"``)."""
        q = np.asarray(q, dtype=float)
        if q.shape != self.lower.shape:
            return f"{what} configuration has shape {q.shape}, expected {self.lower.shape}"
        if not np.all(np.isfinite(q)):
            return f"{what} configuration is not finite"
        if not self.within_limits(q):
            return f"{what} configuration outside the joint limits"
        if self.in_collision(q):
            return f"{what} configuration in collision (convex-hull geometry)"
        return ""


def _ompl_seed(seed: int) -> int:
    """A seed OMPL accepts (1 .. 2^32 - 1; 0 is ignored by OMPL)."""
    return int(seed) % (2**32 - 1) + 1


def plan_ompl(
    world: CollisionWorld,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    *,
    time_limit: float = 5.0,
    seed: int = 0,
    simplify: bool = True,
    resolution: float = 0.01,
    broad_phase: bool = False,
) -> PeerPath:
    """Plan from ``q_start`` to ``q_goal`` with OMPL's RRT-Connect and path simplifier.

    Args:
        world: Robot and obstacles; validity is checked on its convex-hull
            (optimiser) geometry.
        q_start: Start configuration (N,) [rad].
        q_goal: Goal configuration (N,) [rad].
        time_limit: Time given to RRT-Connect [s]; the simplifier gets what is
            left of it (at least one pass).
        seed: Seed of OMPL's random number generators.
        simplify: Simplify the path found.
        resolution: Largest joint-space step between checked states along a
            motion [rad] (Euclidean norm, so also the largest joint step).
        broad_phase: Validity through the broad phase (see
            :class:`HullChecker`); the peer ``"ompl_bp"`` sets it.

    Returns:
        The path; on failure ``found`` is False and ``reason`` says why
        (invalid start or goal, or no solution within the time limit).
    """
    t0 = time.perf_counter()
    q_start = np.asarray(q_start, dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    n = world.robot.num_joints
    checker = HullChecker(world, broad_phase)
    name = PLANNER_NAME + ("-bp" if broad_phase else "")

    def failure(reason: str) -> PeerPath:
        return PeerPath(False, np.zeros((0, n)), time.perf_counter() - t0, reason, name)

    for q, what in ((q_start, "start"), (q_goal, "goal")):
        reason = checker.why_invalid(q, what)
        if reason:
            return failure(reason)

    previous_level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        # Before any OMPL object that owns a random number generator.
        ou.RNG.setSeed(_ompl_seed(seed))
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for j in range(n):
            bounds.setLow(j, float(checker.lower[j]))
            bounds.setHigh(j, float(checker.upper[j]))
        space.setBounds(bounds)
        setup = og.SimpleSetup(space)

        def is_valid(state) -> bool:
            return checker(state[0:n])

        setup.setStateValidityChecker(is_valid)
        info = setup.getSpaceInformation()
        extent = space.getMaximumExtent()
        info.setStateValidityCheckingResolution(min(1.0, resolution / extent))
        setup.setPlanner(og.RRTConnect(info))
        start, goal = info.allocState(), info.allocState()
        for j in range(n):
            start[j] = float(q_start[j])
            goal[j] = float(q_goal[j])
        setup.setStartAndGoalStates(start, goal)
        status = setup.solve(float(time_limit))
        if not setup.haveExactSolutionPath():
            kind = status.getStatus()
            timeout = (
                ob.PlannerStatus.PlannerStatusType.TIMEOUT,
                ob.PlannerStatus.PlannerStatusType.APPROXIMATE_SOLUTION,
            )
            if kind in timeout:
                return failure(f"no solution within {time_limit:g} s")
            return failure(f"OMPL: {status.asString()}")
        path = setup.getSolutionPath()
        if simplify:
            raw = og.PathGeometric(path)
            remaining = max(0.0, time_limit - (time.perf_counter() - t0))
            valid = setup.getPathSimplifier().simplify(path, remaining, True)
            if not valid:  # the simplifier could not repair its own output
                path = raw
        waypoints = np.array([state[0:n] for state in path.getStates()], dtype=float)
    finally:
        ou.setLogLevel(previous_level)
    if len(waypoints) == 1:  # start == goal
        waypoints = np.vstack([waypoints, q_goal])
    return PeerPath(True, waypoints, time.perf_counter() - t0, "", name)
