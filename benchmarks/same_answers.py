"""Same seed, same control points: record plans with one version, compare with another.

A refactor must not change what the planner returns. This script plans a fixed
set of problems (MotionBenchMaker pose goals, ``--per-family`` per family, and
the four paper scenes) with seed 0 and a generous time limit, so that the clock
cannot decide an answer, and writes every control point bit for bit (as the
hex of its float64 bytes). ``diff`` then compares two such files.

Usage::

    # in an environment where the old version is installed
    python benchmarks/same_answers.py record --out old.json
    # in one where the new version is installed
    python benchmarks/same_answers.py record --out new.json
    python benchmarks/same_answers.py diff old.json new.json

It imports only names that every version since 0.1.0 provides, trying the
current module layout first.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

PAPER_SCENES = ("planar_three_obstacles", "staggered_cubes", "shelves", "bars")
ROOT = Path(__file__).resolve().parent.parent


def _imports():
    import varplan_pin as vp

    try:
        from varplan_pin.bench.records.mbm import iter_problems, problem_scene
    except ImportError:
        from varplan_pin.bench.mbm import iter_problems, problem_scene
    return vp, iter_problems, problem_scene


def _paper_scene(vp, name: str):
    try:
        return vp.load_scene(f"paper:{name}")
    except Exception:  # versions without packaged scenes
        return vp.load_scene(ROOT / "scenes" / f"{name}.yaml")


def _entry(result, seconds: float) -> dict:
    p = np.ascontiguousarray(np.asarray(result.control_points, dtype=np.float64))
    return {
        "found": bool(result.found),
        "reason": result.reason,
        "shape": list(p.shape),
        "control_points_hex": p.tobytes().hex(),
        "seconds": seconds,
    }


def record(out: Path, per_family: int, time_limit: float, paper: bool) -> None:
    vp, iter_problems, problem_scene = _imports()
    entries: dict[str, dict] = {}
    jobs = [
        (f"mbm:{p.name}", lambda p=p: problem_scene(p, goal="pose"))
        for p in iter_problems(per_family=per_family)
    ]
    if paper:
        jobs += [(f"paper:{n}", lambda n=n: _paper_scene(vp, n)) for n in PAPER_SCENES]
    for label, make in jobs:
        scene = make()
        t0 = time.perf_counter()
        result = vp.plan(scene, seed=0, time_limit=time_limit)
        entries[label] = _entry(result, time.perf_counter() - t0)
        print(
            f"{label:32s} found={result.found!s:5s} {entries[label]['seconds']:.2f} s", flush=True
        )
    version = getattr(vp, "__version__", "?")
    out.write_text(
        json.dumps({"version": version, "time_limit": time_limit, "entries": entries}, indent=1)
    )


def diff(a: Path, b: Path) -> int:
    left = json.loads(a.read_text())["entries"]
    right = json.loads(b.read_text())["entries"]
    different = 0
    for label in sorted(set(left) | set(right)):
        x, y = left.get(label), right.get(label)
        if x is None or y is None:
            print(f"{label}: only in {'the second' if x is None else 'the first'} file")
            different += 1
            continue
        same_bits = x["control_points_hex"] == y["control_points_hex"]
        if same_bits and x["found"] == y["found"]:
            continue
        different += 1
        px = np.frombuffer(bytes.fromhex(x["control_points_hex"])).reshape(x["shape"])
        py = np.frombuffer(bytes.fromhex(y["control_points_hex"])).reshape(y["shape"])
        gap = float(np.max(np.abs(px - py))) if px.shape == py.shape and px.size else float("nan")
        print(
            f"{label}: found {x['found']} -> {y['found']}, shapes {x['shape']} / {y['shape']}, "
            f"largest difference {gap:.3g}"
        )
    print(f"{len(set(left) | set(right)) - different} identical, {different} different")
    return 1 if different else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="plan the fixed set and write the control points")
    rec.add_argument("--out", type=Path, required=True)
    rec.add_argument("--per-family", type=int, default=10)
    rec.add_argument("--time-limit", type=float, default=600.0)
    rec.add_argument("--no-paper", action="store_true", help="skip the paper scenes")
    dif = sub.add_parser("diff", help="compare two recorded files")
    dif.add_argument("a", type=Path)
    dif.add_argument("b", type=Path)
    args = parser.parse_args()
    if args.command == "record":
        record(args.out, args.per_family, args.time_limit, not args.no_paper)
        return 0
    return diff(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
