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
   (``slope_weight = 0``), restarted between the same ends from the
   planner's own guesses when it fails.
4. If no path is found between these ends, a user picks other ones: the
   next collision-free IK solutions from the same seeded random starts (the
   start's, then the goal's from the new start), and steps 2-3 again.

Its budget is declared in counts (:class:`MethodIIBudget`,
:data:`DEFAULT_BUDGET`): pairs of end configurations tried, random IK starts
per end and pair, samples of each seeding RRT-Connect, and optimiser
restarts per pair. A run that fails does so within these counts, not at the
scene's time limit (the clock, shared by the whole run, stays the safety
net).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Configuration, EndCondition
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.planner import Planner, merged_options
from varplan_pin.planning.result import Result
from varplan_pin.planning.sampling import ConnectSearch, fit_control_points, shortcut
from varplan_pin.robots.robot import Robot


@dataclass(frozen=True)
class MethodIIBudget:
    """What one Method II run may use, in counts (the same on any machine).

    Attributes:
        end_pairs: Pairs of fixed end configurations tried, one after the
            other, until one gives a verified path.
        ik_starts: Random IK starts per end and pair (after the neutral
            configuration, or the start, tried first).
        rrt_samples: Random samples of the seeding RRT-Connect of each pair;
            a pair it joins no path between is given up without optimising.
        restarts: Optimiser restarts between one pair of ends
            (``max_restarts`` of the planner, from its own guesses: RRT-Connect
            seeds and perturbed straight lines between the fixed ends).
    """

    end_pairs: int = 5
    ik_starts: int = 200
    rrt_samples: int = 20000
    restarts: int = 0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            least = 1 if name == "end_pairs" else 0
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise InputError(
                    f"expected a whole number >= {least}, got {value!r}", field=f"budget.{name}"
                )

    def describe(self) -> str:
        """One sentence naming every count, for reports."""
        restarts = (
            f"{self.restarts} optimiser restart(s) within a pair"
            if self.restarts
            else "no optimiser restart within a pair"
        )
        return (
            f"up to {self.end_pairs} pairs of fixed end configurations, "
            f"{self.ik_starts} random IK starts per end and pair, "
            f"{self.rrt_samples} RRT-Connect samples per pair, {restarts}"
        )


#: The budget of ``varplan compare``. On the paper's four scenes, seeds 0-4,
#: with 20000 samples a pair: 5 pairs find 5, 5, 5 and 4 of 5 (planar,
#: staggered, shelves, bars), 4 pairs 5, 5, 5 and 3. With 10000 samples bars
#: stays at 3 of 5 up to 6 pairs; 2 or 4 optimiser restarts a pair cost up to
#: three times the evaluations and find no seed more (docs/benchmarks.md).
DEFAULT_BUDGET = MethodIIBudget()
#: Planner options every Method II run overrides (besides ``max_restarts``).
METHOD_II_OPTIONS = {"slope_weight": 0.0}


def fixed_end_configuration(
    robot: Robot,
    world: CollisionWorld,
    end: EndCondition,
    q_from: np.ndarray | None,
    rng: np.random.Generator,
    ik_starts: int = DEFAULT_BUDGET.ik_starts,
) -> np.ndarray | None:
    """IK from ``q_from`` (if given), else from seeded random starts; collision-free or None.

    Args:
        ik_starts: Random starts tried at most after ``q_from``.
    """
    if q_from is not None:
        q, ok = end.solve_ik(robot, q_from)
        if ok and not world.in_collision(q):
            return q
    for _ in range(ik_starts):
        q, ok = end.solve_ik(robot, robot.random_configuration(rng))
        if ok and not world.in_collision(q):
            return q
    return None


def seed_between(
    world: CollisionWorld,
    robot: Robot,
    ends: tuple[np.ndarray, np.ndarray],
    rng: np.random.Generator,
    options: PlannerOptions,
    max_samples: int,
    time_limit: float,
) -> tuple[np.ndarray | None, int]:
    """Control points of a shortcut RRT-Connect path between two configurations
    (or None), and the random samples the search drew.

    Args:
        ends: The start and goal configurations.
        options: Their ``num_control_points`` and ``order`` shape the fit.
        max_samples: Samples of the search at most.
        time_limit: Safety net of the search [s].
    """
    search = ConnectSearch(world, ends[0], ends[1], robot.lower, robot.upper)
    path = search.grow(rng, max_samples, time_limit)
    if path is None:
        return None, search.samples_used
    path = shortcut(world, path, rng)
    fitted = fit_control_points(path, options.num_control_points, options.order)
    return np.clip(fitted, robot.lower, robot.upper), search.samples_used


def plan_method_ii(
    planner: Planner,
    start: EndCondition,
    goal: EndCondition,
    *,
    seed: int = 0,
    name: str = "",
    source: str | None = None,
    budget: MethodIIBudget = DEFAULT_BUDGET,
    **overrides: Any,
) -> Result:
    """Plan with fixed IK end configurations from RRT-Connect seeds (see module doc).

    Args:
        planner: The robot among its obstacles, with the default options.
        start: Condition at ``s = 0`` (its configuration is fixed by IK here).
        goal: Condition at ``s = 1`` (likewise).
        seed: Seed of the IK starts, the RRTs and the planner.
        name: Name recorded in the result.
        source: Scene file recorded in the result, if any.
        budget: The counts the run may use.
        **overrides: Single options, as for :meth:`Planner.plan`
            (``time_limit`` is the whole run's; restarts are the budget's).

    Returns:
        The result of the first pair of ends that gave a verified path, else
        of the last pair optimised (or a failure naming why no pair was).
        Its ``solver_stats`` count every pair's solves (``iterations``,
        ``function_evaluations``, ``attempts``) and hold ``method_ii``: the
        pairs tried, the RRT samples drawn, the seeds they found and the
        budget. ``timing["total_s"]`` is the whole run's.

    Raises:
        InputError: ``max_restarts`` among ``overrides`` (set
            :attr:`MethodIIBudget.restarts` instead), or an unknown option.
    """
    if "max_restarts" in overrides:
        raise InputError(
            "Method II's restarts are its budget's: set MethodIIBudget(restarts=...)",
            field="max_restarts",
        )
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    robot, world = planner.robot, planner.world
    options = merged_options(planner.options, None, overrides)  # its sizes and clock
    neutral = np.clip(pin.neutral(robot.model), robot.lower, robot.upper)
    label = {"name": name, "source": source}
    plan_options = {**METHOD_II_OPTIONS, **overrides, "max_restarts": budget.restarts}
    usage: dict[str, Any] = {"end_pairs": 0, "rrt_samples": 0, "rrt_seeds_found": 0}
    usage.update(budget=asdict(budget), time_limit_reached=False)
    results: list[Result] = []
    reasons: list[str] = []
    for pair in range(budget.end_pairs):
        remaining = options.time_limit - (time.perf_counter() - t0)
        if remaining <= 0:  # the safety net: the counts did not end the run in time
            usage["time_limit_reached"] = True
            reasons.append(f"time limit of {options.time_limit:g} s reached")
            break
        usage["end_pairs"] += 1
        # The neutral configuration first, once: it gives the same solution every time.
        q_start = fixed_end_configuration(
            robot, world, start, neutral if pair == 0 else None, rng, budget.ik_starts
        )
        q_goal = None
        if q_start is not None:
            q_goal = fixed_end_configuration(robot, world, goal, q_start, rng, budget.ik_starts)
        if q_start is None or q_goal is None:
            which = "start" if q_start is None else "goal"
            reasons.append(f"no collision-free IK solution of the {which} from the starts tried")
            continue
        guess, samples = seed_between(
            world, robot, (q_start, q_goal), rng, options, budget.rrt_samples, remaining
        )
        usage["rrt_samples"] += samples
        if guess is None:
            reasons.append(f"no RRT-Connect path in {budget.rrt_samples} samples")
            continue
        usage["rrt_seeds_found"] += 1
        result = planner.plan(
            Configuration(q_start),
            Configuration(q_goal),
            initial_control_points=guess,
            seed=seed,
            **label,
            **{**plan_options, "time_limit": remaining},
        )
        results.append(result)
        reasons.append(result.reason)
        if result.found:
            break
    return _summary(planner, results, reasons, usage, label, options, seed, t0)


def _summary(
    planner: Planner,
    results: list[Result],
    reasons: list[str],
    usage: dict,
    label: dict,
    options: PlannerOptions,
    seed: int,
    t0: float,
) -> Result:
    """The run's result: its last plan's, with totals over every pair tried."""
    if results:
        result = results[-1]
    else:
        robot = planner.robot
        result = Result(
            found=False,
            reason="",
            scene=label["name"],
            solver=options.solver,
            joint_names=robot.joint_names,
            order=options.order,
            control_points=np.zeros((0, robot.num_joints)),
            s=np.zeros(0),
            samples=np.zeros((0, robot.num_joints)),
            seed=seed,
            options=options.to_dict(),
            scene_file=str(Path(label["source"]).resolve()) if label["source"] else "",
        )
    if not result.found:
        tried = "; ".join(f"pair {i + 1}: {why}" for i, why in enumerate(reasons))
        result.reason = f"no pair of fixed ends of {usage['end_pairs']} gave a path ({tried})"
    stats = result.solver_stats
    for key in ("iterations", "function_evaluations", "attempts"):
        stats[key] = int(sum(r.solver_stats.get(key, 0) for r in results))
    stats["time_limit_reached"] = usage["time_limit_reached"] or any(
        r.solver_stats.get("time_limit_reached", False) for r in results
    )
    stats["method_ii"] = usage
    result.timing["total_s"] = time.perf_counter() - t0
    return result
