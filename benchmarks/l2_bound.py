"""How short can a pose-mode MotionBenchMaker path be? An obstacle-free reference.

Usage::

    python benchmarks/l2_bound.py [--solutions 64] [--families F,G] [--start K --count N]
        [--no-plan] [--seeds 1] [--workers 2] [--out rows.jsonl]

For every problem (default: all 699 valid ones) it computes:

* **reference**: the L2 length of the straight joint-space line from the
  start to the nearest collision-free solution of the goal pose among
  ``3 * --solutions`` IK solutions, each slid toward the start along its
  self-motion manifold (``ik.closest_solution``). A third of the IK starts
  are uniform within the joint limits, a third Gaussian around the start
  with 0.5 rad, a third with 1 rad. With no obstacle in the way the
  planner's objective (the action) would take that line; the nearest of so
  many solutions stands in for the nearest point of the goal's manifold;
* **planned** (unless ``--no-plan``): the L2 length of the planner's path,
  and the straight line from the start to the goal configuration it chose,
  whether that line is collision-free, and the ratios planned / line
  (the detour) and line / reference (the goal choice). With ``--seeds N``
  it plans with seeds 0..N-1 and keeps the shortest verified path, which
  says how much a multi-start search could still gain.

It prints the medians and quartiles. A path that must go around an obstacle
is longer than the line between its ends, and the reference is (nearly) the
shortest such line, so the reference's median bounds what the pose mode's
median L2 length can reach, and the two ratios say where the rest goes.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
from pathlib import Path

import numpy as np

SPREADS = (None, 0.5, 1.0)  # [rad] uniform starts, then Gaussian ones around the start


def measure(spec: str, solutions: int, with_plan: bool, seeds: int = 1) -> dict:
    from varplan_pin.bench.mbm import parse_spec, problem_scene
    from varplan_pin.geometry.world import CollisionWorld
    from varplan_pin.kinematics.ik import (
        RANDOM_START_ITERATIONS,
        STALL_ITERATIONS,
        closest_solution,
        solve_ik,
    )
    from varplan_pin.planning.sampling import edge_free
    from varplan_pin.scene import plan

    scene = problem_scene(parse_spec(spec), goal="pose")
    robot, end, q0 = scene.robot, scene.goal, scene.start.q
    world = CollisionWorld(robot, scene.obstacles)
    rng = np.random.default_rng(1)
    nearest = np.inf
    for spread in SPREADS:
        found = tries = 0
        while found < solutions and tries < 10 * solutions:
            tries += 1
            if spread is None:
                start = robot.random_configuration(rng)
            else:
                offset = spread * rng.standard_normal(q0.size)
                start = np.clip(q0 + offset, robot.lower, robot.upper)
            q, ok = solve_ik(
                robot,
                end,
                start,
                max_iterations=RANDOM_START_ITERATIONS,
                stall_iterations=STALL_ITERATIONS,
            )
            if not ok:
                continue
            found += 1
            slid = closest_solution(robot, end, q, q0, max_iterations=100)
            if not world.in_collision(slid):
                nearest = min(nearest, float(np.linalg.norm(slid - q0)))
    row = {"spec": spec, "reference": nearest}
    if with_plan:
        results = [plan(scene, seed=seed) for seed in range(seeds)]
        first = results[0]
        verified = [r for r in results if r.found] or [first]
        shortest = min(verified, key=lambda r: r.metrics.get("l2_length", np.inf))
        goal = first.control_points[-1]
        row.update(
            found=first.found,
            planned=first.metrics.get("l2_length", np.nan),
            best_planned=shortest.metrics.get("l2_length", np.nan),
            line=float(np.linalg.norm(goal - q0)),
            line_free=bool(edge_free(world, q0, goal, 0.02)),
        )
    return row


def quartiles(values: np.ndarray) -> str:
    q1, q2, q3 = np.nanpercentile(values, [25, 50, 75])
    return f"median {q2:.4f} (quartiles {q1:.4f}, {q3:.4f})"


def main() -> None:
    from varplan_pin.bench.mbm import load_problems

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solutions", type=int, default=64, help="IK solutions per start kind")
    parser.add_argument("--families", help="comma-separated families (default: all)")
    parser.add_argument("--start", type=int, help="first index per family (default: all)")
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--no-plan", action="store_true", help="only the reference")
    parser.add_argument("--seeds", type=int, default=1, help="plans per problem, best kept")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, help="write one JSON line per problem")
    args = parser.parse_args()
    problems = load_problems()
    chosen = args.families.split(",") if args.families else list(problems)
    unknown = sorted(set(chosen) - set(problems))
    if unknown:
        parser.error(f"--families: unknown {unknown}; known: {sorted(problems)}")
    specs = []
    for family in chosen:
        indices = [p.index for p in problems[family] if p.valid]
        if args.start is not None:
            indices = [i for i in indices if args.start <= i < args.start + args.count]
        specs += [f"{family}:{i}" for i in indices]
    if not specs:
        parser.error(f"no valid problem in families {chosen} with that --start/--count")
    with cf.ProcessPoolExecutor(args.workers) as pool:
        count = len(specs)
        rows = list(
            pool.map(
                measure,
                specs,
                [args.solutions] * count,
                [not args.no_plan] * count,
                [args.seeds] * count,
            )
        )
    if args.out:
        args.out.write_text("".join(json.dumps(row) + "\n" for row in rows))
    reference = np.array([r["reference"] for r in rows])
    reference[~np.isfinite(reference)] = np.nan  # no collision-free solution found
    print(f"{len(rows)} problems, {len(SPREADS)} x {args.solutions} slid IK solutions each")
    print(f"reference (line to the nearest free one) [rad]: {quartiles(reference)}")
    if args.no_plan:
        return
    planned = np.array([r["planned"] for r in rows])
    line = np.array([r["line"] for r in rows])
    free = np.array([r["line_free"] for r in rows])
    found = sum(r["found"] for r in rows)
    print(f"planned, verified {found}/{len(rows)} [rad]: {quartiles(planned)}")
    print(f"line to the planned goal [rad]: {quartiles(line)}")
    print(f"collision-free line to the planned goal: {free.mean():.1%} of the problems")
    print(f"detour, planned / line: {quartiles(planned / line)}")
    print(f"goal choice, line / reference: {quartiles(line / reference)}")
    print(f"planned / reference: {quartiles(planned / reference)}")
    if args.seeds > 1:
        best = np.array([r["best_planned"] for r in rows])
        print(f"shortest verified of seeds 0-{args.seeds - 1} [rad]: {quartiles(best)}")
        print(f"shortest / reference: {quartiles(best / reference)}")


if __name__ == "__main__":
    main()
