"""Development benchmark: a few MotionBenchMaker problems per family, with evaluation counts.

Usage::

    python benchmarks/subset_bench.py MODE COUNT [OPTIONS_JSON] [--start K] [--families F,G]
        [--workers N] [--out FILE]

plans problems ``K .. K+COUNT-1`` of every family (or of ``--families``;
``MODE`` is ``pose`` or ``config``) with the benchmark's options plus
``OPTIONS_JSON`` (planner option overrides, e.g. ``'{"time_limit": 60}'``;
a ``solver_options`` mapping is merged into the benchmark's augmented
Lagrangian options, e.g. ``'{"solver_options": {"penalty_max": 1e5}}'``), and prints success, time
median / mean / p95, the median and total of the solver evaluations over
every solve, the median L2 length and the median timing split. Evaluation
counts are deterministic (with a time limit that is not reached), so they
compare two versions of the code better than the wall-clock times of this
noisy machine. The README's speed notes quote it for problems 2-11
(``--start 2``, COUNT 10) and 40-47.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import time

import numpy as np


def run(spec: str, mode: str, overrides: dict) -> dict:
    from varplan_pin.bench.mbm import parse_spec, problem_scene
    from varplan_pin.scene import plan

    scene = problem_scene(parse_spec(spec), goal=mode)
    overrides = dict(overrides)
    if "solver_options" in overrides:
        overrides["solver_options"] = {
            **scene.options.solver_options,
            **overrides["solver_options"],
        }
    t0 = time.perf_counter()
    result = plan(scene, **overrides)
    return {
        "spec": spec,
        "found": bool(result.found),
        "time": time.perf_counter() - t0,
        "evaluations": int(result.solver_stats.get("function_evaluations", 0)),
        "l2": float(result.metrics.get("l2_length", np.nan)),
        "timing": result.timing,
    }


def main() -> None:
    from varplan_pin.bench.mbm import load_problems

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=["pose", "config"])
    parser.add_argument("count", type=int)
    parser.add_argument("options", nargs="?", default="{}")
    parser.add_argument("--start", type=int, default=2)
    parser.add_argument("--families", help="comma-separated families (default: all)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", help="also write one JSON line per problem here")
    args = parser.parse_args()
    overrides = json.loads(args.options)
    problems = load_problems()
    chosen = args.families.split(",") if args.families else list(problems)
    unknown = sorted(set(chosen) - set(problems))
    if unknown:
        parser.error(f"--families: unknown {unknown}; known: {sorted(problems)}")
    wanted = range(args.start, args.start + args.count)
    # Only the valid problems, as in `varplan bench mbm` (table_pick:41 is not).
    specs = [f"{f}:{p.index}" for f in chosen for p in problems[f] if p.valid and p.index in wanted]
    with cf.ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, specs, [args.mode] * len(specs), [overrides] * len(specs)))
    if args.out:
        with open(args.out, "w") as stream:
            stream.writelines(json.dumps(r) + "\n" for r in rows)
    times = np.array([r["time"] for r in rows])
    evals = np.array([r["evaluations"] for r in rows])
    print(
        f"found {sum(r['found'] for r in rows)}/{len(rows)}  "
        f"time median {np.median(times):.3f} mean {times.mean():.3f} "
        f"p95 {np.percentile(times, 95):.3f} s  "
        f"evaluations median {np.median(evals):.1f} total {evals.sum()}  "
        f"L2 median {np.nanmedian([r['l2'] for r in rows]):.3f} rad"
    )
    keys = rows[0]["timing"].keys()
    split = {k: round(float(np.median([r["timing"].get(k, 0.0) for r in rows])), 4) for k in keys}
    print("timing medians [s]:", split)


if __name__ == "__main__":
    main()
