"""Many queries in one scene: one ``Planner`` against ``vp.plan(scene)`` each time.

The queries are the starts and goals of the family's other MotionBenchMaker
problems that are collision-free in the chosen problem's scene (goal as the
hand pose in pose mode), each start paired with its own problem's goal and
then with the next problems' goals until there are ``--queries`` of them.
Each query is planned both ways, alternately, with the same seed; the
answers must be identical (a planner's answers do not depend on the queries
before), and the script prints the median time per query of each way and
their ratio; with ``--page`` it also writes them, with the command, date,
versions and machine, as a markdown page.

    python benchmarks/repeated_queries.py --queries 100 --page docs/bench_repeated.md
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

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
    parser.add_argument("--page", type=Path, default=None, help="also write the figures here")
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
    lines = [
        f"found {found}/{len(pairs)}; answers that differ between the two ways: {different}",
        f"one Planner:        median {m_reused * 1e3:.1f} ms per query",
        f"vp.plan(scene):     median {m_fresh * 1e3:.1f} ms per query",
        f"ratio (Planner / plan): {m_reused / m_fresh:.3f}",
    ]
    print("\n".join(lines))
    if args.page:
        from varplan_pin.bench.provenance import header

        args.page.write_text(
            "# Repeated queries in one scene\n\n"
            + header(["python", "benchmarks/repeated_queries.py", *sys.argv[1:]])
            + f"\n{len(pairs)} start/goal queries in `{scene.name}`, each planned with one "
            "`Planner` built once and with `vp.plan(scene)`, alternately, seed 0.\n\n"
            "| way | median time per query |\n|---|---|\n"
            f"| one `Planner` | {m_reused * 1e3:.1f} ms |\n"
            f"| `vp.plan(scene)` | {m_fresh * 1e3:.1f} ms |\n"
            f"| ratio | {m_reused / m_fresh:.3f} |\n\n"
            f"Found {found} of {len(pairs)}; answers that differ between the two ways: "
            f"{different}.\n"
        )
    return 1 if different else 0


if __name__ == "__main__":
    sys.exit(main())
