"""How short can a pose-mode MotionBenchMaker path be? An obstacle-free reference.

Usage::

    python benchmarks/l2_bound.py [--candidates 16] [--families F,G] [--start K --count N]
        [--workers 2]

For every problem (default: all 699 valid ones) it draws up to
``--candidates`` collision-free IK solutions of the goal pose, as the planner
does (``initial_guess.end_candidates``, IK seeded from the start, each
solution slid toward the start along its self-motion manifold, seed 0), and
reports two medians over the problems:

* the L2 length of the straight joint-space line from the start to the
  nearest of these goal configurations;
* the L2 length of the optimum *without obstacles* (the planner's own
  transcription and solver, free goal end), started from each of these lines,
  the shortest over the candidates.

The second is what the planner's objective reaches when no obstacle is in
the way, from the goal configurations its IK finds: a reference for the pose
mode's median L2 target (paths that avoid obstacles are longer, never
shorter, than the obstacle-free optimum of their own basin).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import time

import numpy as np


def bound(spec: str, candidates: int) -> tuple[str, float, float]:
    from varplan_pin.bspline import BSplinePath
    from varplan_pin.collision import CollisionWorld
    from varplan_pin.initial_guess import end_candidates, interpolate
    from varplan_pin.mbm import AL_OPTIONS, parse_spec, problem_scene
    from varplan_pin.metrics import l2_length
    from varplan_pin.planner import make_problem
    from varplan_pin.problem import Problem
    from varplan_pin.solvers import get_solver

    scene = problem_scene(parse_spec(spec), goal="pose")
    options = scene.options
    world = CollisionWorld(scene.robot, scene.obstacles)
    problem = make_problem(scene, options, world)
    free = Problem(scene.robot, world, problem.start, problem.goal, options, with_obstacles=False)
    q0 = problem.start.q
    goals = end_candidates(
        scene.robot,
        world,
        problem.goal,
        np.random.default_rng(0),
        near=[q0],
        wanted_free=candidates,
        count=candidates,
    )
    solve = get_solver("al")
    lines, optima = [], []
    s = np.linspace(0.0, 1.0, 400)
    for q, ok in zip(goals.configurations, goals.collision_free, strict=True):
        if not ok:
            continue
        line = interpolate(q0, q, options.num_control_points)
        out = solve(free, line.ravel(), time.perf_counter() + 10.0, **AL_OPTIONS)
        lines.append(float(np.linalg.norm(q - q0)))
        optima.append(l2_length(BSplinePath(free.control_points(out.x), options.order)(s)))
    return spec, min(lines, default=np.nan), min(optima, default=np.nan)


def main() -> None:
    from varplan_pin.mbm import load_problems

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=int, default=16)
    parser.add_argument("--families", help="comma-separated families (default: all)")
    parser.add_argument("--start", type=int, help="first index per family (default: all)")
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    problems = load_problems()
    chosen = args.families.split(",") if args.families else list(problems)
    specs = []
    for family in chosen:
        indices = [p.index for p in problems[family] if p.valid]
        if args.start is not None:
            indices = [i for i in indices if args.start <= i < args.start + args.count]
        specs += [f"{family}:{i}" for i in indices]
    with cf.ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(bound, specs, [args.candidates] * len(specs)))
    lines = np.array([r[1] for r in rows])
    optima = np.array([r[2] for r in rows])
    print(
        f"{len(rows)} problems, up to {args.candidates} collision-free goal IK solutions each\n"
        f"straight line to the nearest: median {np.nanmedian(lines):.3f} rad\n"
        f"obstacle-free optimum (shortest over the candidates): median "
        f"{np.nanmedian(optima):.3f} rad"
    )


if __name__ == "__main__":
    main()
