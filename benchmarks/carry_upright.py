"""The shipped "carry upright" scene over several seeds, with each backend.

Usage::

    python benchmarks/carry_upright.py --seeds 10 --out docs/bench_carry_upright.md

Plans ``scenes/carry_upright.yaml`` (the Panda carries a tray between two
shelves, the hand's z axis within 10 degrees of straight down along the
whole path) for seeds 0..N-1 with every backend, one plan at a time. Per
run: found, the time, the L2 length and the largest tilt of the hand's z
axis on a dense check of 4001 configurations (independent of the
certification, which the planner ran). Writes a Markdown page with the
command, date, versions and machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    import varplan_pin as vp
    from varplan_pin.bench.provenance import header

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--solvers", default="al,ipopt")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    scene = vp.load_scene(ROOT / "scenes" / "carry_upright.yaml")
    (cone,) = scene.path_constraints
    planner = scene.planner()
    rows = []
    for solver in args.solvers.split(","):
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            result = planner.plan(
                scene.start,
                scene.goal,
                seed=seed,
                solver=solver,
                name=scene.name,
                path_constraints=scene.path_constraints,
            )
            elapsed = time.perf_counter() - t0
            tilt = np.nan
            if len(result.control_points):
                dense = result.path(np.linspace(0.0, 1.0, 4001))
                tilt = float(np.degrees(np.max(cone.tilt(scene.robot, dense))))
            rows.append(
                (solver, seed, result.found, elapsed, result.metrics.get("l2_length"), tilt)
            )
            print(
                f"{solver} seed {seed}: found {result.found}, {elapsed:.2f} s, tilt {tilt:.2f} deg"
            )
    lines = [
        "# Carry upright",
        "",
        header(["python", "benchmarks/carry_upright.py", *sys.argv[1:]]),
        f"The hand's z axis within {np.degrees(cone.half_angle):.1f} deg of straight down, "
        f"certified to {np.degrees(cone.half_angle + cone.tolerance):.1f} deg "
        "(the half-angle plus the constraint's tolerance); the tray collides like a link.",
        "",
        "| solver | found | time median [s] | time max [s] | L2 median [rad] "
        "| largest tilt, dense check [deg] |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for solver in args.solvers.split(","):
        mine = [r for r in rows if r[0] == solver]
        found = [r for r in mine if r[2]]
        times = [r[3] for r in mine]
        l2 = [r[4] for r in found]
        tilt = max((r[5] for r in found), default=float("nan"))
        lines.append(
            f"| {solver} | {len(found)}/{len(mine)} | {np.median(times):.2f} | {max(times):.2f} | "
            f"{np.median(l2) if l2 else float('nan'):.3f} | {tilt:.2f} |"
        )
    lines += [
        "",
        "OMPL's constrained planning is not beside it: the `ompl` wheel exposes "
        "`ProjectedStateSpace` and `Constraint`, but a constrained state cannot be set from "
        "Python (it has no item access, and `copyFromReals` rejects "
        "`ConstrainedStateSpaceStateType`), so no start or goal can be given.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
