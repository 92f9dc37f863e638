"""Whole plans with the compiled inner Newton loop against the Python one, interleaved.

Usage::

    python benchmarks/compiled_newton.py pose     # or config

plans the MotionBenchMaker problems ``k:7, k:17, ...`` of every family (70)
twice each way in one process, switching the augmented Lagrangian between
its compiled loop (``varplan_pin.solvers._newton``) and its Python loop from
plan to plan, in alternating order, so that the machine's drift hits both
alike. Prints the median over problems of the per-problem time ratios
compiled / Python, for the whole plan and for its solver part, and the
median plan times. Name the machine beside the figures.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from varplan_pin.bench.mbm import iter_problems, problem_scene
from varplan_pin.scene import plan
from varplan_pin.solvers import augmented_lagrangian


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("goal", choices=["pose", "config"])
    args = parser.parse_args()
    compiled = augmented_lagrangian._newton
    if compiled is None:
        raise SystemExit("varplan_pin.solvers._newton is not built")
    scenes = [problem_scene(p, args.goal) for p in iter_problems() if p.valid and p.index % 10 == 7]
    plan(scenes[0], seed=0)  # imports and caches
    plan_ratios, solver_ratios, medians = [], [], {True: [], False: []}
    try:
        for scene in scenes:
            wall = {True: [], False: []}
            solver = {True: [], False: []}
            for order in ((True, False), (False, True)):
                for use in order:
                    augmented_lagrangian._newton = compiled if use else None
                    t0 = time.perf_counter()
                    result = plan(scene, seed=0)
                    wall[use].append(time.perf_counter() - t0)
                    solver[use].append(result.timing["solver_s"])
            plan_ratios.append(np.median(wall[True]) / np.median(wall[False]))
            solver_ratios.append(np.median(solver[True]) / np.median(solver[False]))
            for use in (True, False):
                medians[use].append(np.median(wall[use]))
    finally:
        augmented_lagrangian._newton = compiled
    print(
        f"{args.goal}: {len(scenes)} problems; compiled / Python loop: plan time "
        f"{np.median(plan_ratios):.3f}, solver time {np.median(solver_ratios):.3f} "
        f"(medians over problems); median plan {np.median(medians[True]):.3f} s "
        f"against {np.median(medians[False]):.3f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
