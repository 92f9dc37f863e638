"""Development A/B benchmark: two option sets on the same problems, interleaved.

Usage::

    python benchmarks/ab_bench.py MODE A_JSON B_JSON [--start K] [--count N]
        [--families F,G] [--workers N]

plans problems ``K .. K+N-1`` of every family (``MODE`` is ``pose`` or
``config``) once with the planner option overrides ``A_JSON`` and once with
``B_JSON``, in the same worker process, alternating which goes first from
one problem to the next. This machine's speed drifts by tens of percent
within minutes; interleaving puts the drift on both sides, so the per-problem
time ratio B/A means more than two separate runs of
``benchmarks/subset_bench.py``. An override ``"env"`` (a mapping) sets
environment variables for that variant only, e.g. ``'{"env":
{"VARPLAN_PURE_PYTHON": "1"}}'`` for the pure-Python distance path.

Prints, per variant, what ``subset_bench.py`` prints (success, times,
evaluations, median L2, median timing split), then the median of the
per-problem time ratios B/A and the problems whose evaluations changed most.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os

import numpy as np
from subset_bench import run  # this folder is on sys.path when run as a script


def run_pair(specs: list[str], mode: str, a: dict, b: dict) -> list[tuple[str, dict]]:
    rows = []
    for i, spec in enumerate(specs):
        row = {}
        order = (("A", a), ("B", b)) if i % 2 == 0 else (("B", b), ("A", a))
        for name, overrides in order:
            overrides = dict(overrides)
            env = overrides.pop("env", {})
            saved = {key: os.environ.get(key) for key in env}
            os.environ.update(env)
            try:
                row[name] = run(spec, mode, overrides)
            finally:
                for key, value in saved.items():
                    if value is None:
                        os.environ.pop(key, None)
                    else:
                        os.environ[key] = value
        rows.append((spec, row))
    return rows


def main() -> None:
    from varplan_pin.bench.mbm import families

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=["pose", "config"])
    parser.add_argument("a", help="option overrides of variant A (JSON)")
    parser.add_argument("b", help="option overrides of variant B (JSON)")
    parser.add_argument("--start", type=int, default=2)
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--families", help="comma-separated families (default: all)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    a, b = json.loads(args.a), json.loads(args.b)
    for overrides in (a, b):
        overrides.setdefault("time_limit", 60)
    chosen = args.families.split(",") if args.families else families()
    specs = [f"{f}:{i}" for f in chosen for i in range(args.start, args.start + args.count)]
    shares = [specs[w :: args.workers] for w in range(args.workers)]
    with cf.ProcessPoolExecutor(args.workers) as pool:
        parts = pool.map(run_pair, shares, *zip(*[(args.mode, a, b)] * len(shares), strict=True))
        rows = [row for part in parts for row in part]
    for name in "AB":
        got = [r[name] for _, r in rows]
        times = np.array([g["time"] for g in got])
        evals = np.array([g["evaluations"] for g in got])
        split = {
            k: round(float(np.median([g["timing"].get(k, 0.0) for g in got])), 4)
            for k in got[0]["timing"]
        }
        print(
            f"{name}: found {sum(g['found'] for g in got)}/{len(got)}  "
            f"time median {np.median(times):.3f} mean {times.mean():.3f} "
            f"p95 {np.percentile(times, 95):.3f} s  "
            f"evaluations median {np.median(evals):.1f} total {evals.sum()}  "
            f"L2 median {np.nanmedian([g['l2'] for g in got]):.3f} rad  {split}"
        )
    ratios = [r["B"]["time"] / r["A"]["time"] for _, r in rows]
    print(f"median of the per-problem time ratios B/A: {np.median(ratios):.3f}")
    change = sorted(rows, key=lambda sr: sr[1]["B"]["evaluations"] - sr[1]["A"]["evaluations"])
    moved = [(s, r["A"]["evaluations"], r["B"]["evaluations"]) for s, r in change]
    print("evaluations A -> B, most reduced:", moved[:3], " most increased:", moved[-3:])


if __name__ == "__main__":
    main()
