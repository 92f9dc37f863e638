"""Many queries in one scene: one ``Planner`` against ``vp.plan(scene)`` each time.

The queries are the starts and goals of the family's other MotionBenchMaker
problems that are collision-free in the chosen problem's scene (goal as the
hand pose in pose mode), each start paired with its own problem's goal and
then with the next problems' goals until there are ``--queries`` of them.
Each query is planned both ways, alternately, with the same seed; the
answers must be identical (a planner's answers do not depend on the queries
before), and the script prints the median time per query of each way and
their ratio. Name the machine beside the figures.

    python benchmarks/repeated_queries.py --problem box:1 --queries 100
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from varplan_pin import Configuration, Pose, plan
from varplan_pin.bench.mbm import iter_problems, parse_spec, problem_scene


def queries(spec: str, goal_mode: str, count: int):
    """``(scene, [(start, goal), ...])`` for the problem named ``spec``."""
    problem = parse_spec(spec)
    scene = problem_scene(problem, goal_mode)
    planner = scene.planner()
    robot, world = scene.robot, planner.world
    starts, goals = [], []
    for other in iter_problems([problem.family]):
        if other.index == problem.index:
            continue
        q0, q1 = np.array(other.start), np.array(other.goal)
        if not world.in_collision(q0):
            starts.append(Configuration(q0))
        if not world.in_collision(q1):
            goals.append(
                Pose(robot.tool_placement(q1)) if goal_mode == "pose" else Configuration(q1)
            )
    # Each start with its own problem's goal first, then with the next ones'.
    out = []
    for offset in range(len(goals)):
        for k, start in enumerate(starts):
            if len(out) < count:
                out.append((start, goals[(k + offset) % len(goals)]))
    return scene, out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default="box:1", help="FAMILY:INDEX of the scene")
    parser.add_argument("--goal", choices=["pose", "config"], default="pose")
    parser.add_argument("--queries", type=int, default=100)
    args = parser.parse_args()
    scene, pairs = queries(args.problem, args.goal, args.queries)
    print(f"{len(pairs)} queries in {scene.name}")
    planner = scene.planner()
    reused, fresh, found, different = [], [], 0, 0
    for start, goal in pairs:
        t0 = time.perf_counter()
        a = planner.plan(start, goal, seed=0)
        t1 = time.perf_counter()
        b = plan(scene, start=start, goal=goal, seed=0)
        t2 = time.perf_counter()
        reused.append(t1 - t0)
        fresh.append(t2 - t1)
        found += a.found
        different += a.control_points.tobytes() != b.control_points.tobytes()
    m_reused, m_fresh = statistics.median(reused), statistics.median(fresh)
    print(f"found {found}/{len(pairs)}; answers that differ between the two ways: {different}")
    print(f"one Planner:        median {m_reused * 1e3:.1f} ms per query")
    print(f"vp.plan(scene):     median {m_fresh * 1e3:.1f} ms per query")
    print(f"ratio (Planner / plan): {m_reused / m_fresh:.3f}")
    return 1 if different else 0


if __name__ == "__main__":
    sys.exit(main())
