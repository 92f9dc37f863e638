"""The full MotionBenchMaker run of two versions at the same time, with ratios.

Usage::

    python benchmarks/versus_base.py v0.1.0            # a git ref: built in a worktree
    python benchmarks/versus_base.py --base-tree DIR   # a tree whose extensions are built

Runs ``python -m varplan_pin bench mbm --goal both --workers 1`` for the base
and for the working tree side by side (one process each: this machine has
two cores, and side by side both see the same drift of the machine's speed),
with the same explicit time limit for both (``--time-limit``, default 60 s,
so that neither's tail is clipped). Then prints, per goal mode, both
versions' verified share, time median / p95 / p99 / max and median L2
length, and the ratios head / base. Name the machine beside the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _stats(records: list[dict]) -> dict:
    t = np.array([r["time_s"] for r in records])
    l2 = np.array([r["l2_length"] for r in records if r.get("verified")])
    return {
        "n": len(records),
        "verified": sum(bool(r.get("verified")) for r in records),
        "median": float(np.median(t)),
        "p95": float(np.percentile(t, 95)),
        "p99": float(np.percentile(t, 99)),
        "max": float(t.max()),
        "l2": float(np.median(l2)) if l2.size else float("nan"),
    }


def _tree_name(tree: Path) -> str:
    """The commit a base tree holds (``git rev-parse``), or its path."""
    out = subprocess.run(
        ["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    )
    return out.stdout.strip() if out.returncode == 0 else f"the tree {tree}"


def _require_extensions(name: str, tree: Path) -> None:
    """Stop unless every C++ source of ``tree``'s package has its built module.

    Without them a version runs its pure-Python paths (the same answers, far
    slower), and the ratios would compare builds, not versions. A build
    needs pybind11 and the Coal, Eigen and Pinocchio headers in this
    environment (``pip install pybind11 cmeel-eigen``).
    """
    package = tree / "varplan_pin"
    missing = [
        str(source.relative_to(tree))
        for source in package.rglob("_*.cpp")
        if not source.stem.endswith("_core")
        and not source.stem.endswith("_model")
        and not list(source.parent.glob(f"{source.stem}.*.so"))
    ]
    if missing:
        raise SystemExit(
            f"{name}: no built module for {', '.join(missing)} in {tree}; build it with "
            "`python setup.py build_ext --inplace` there (needs pybind11 and cmeel-eigen)"
        )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", nargs="?", help="git ref of the base version")
    parser.add_argument("--base-tree", type=Path, help="a tree of the base with built extensions")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--families", default=None, help="comma-separated (default: all)")
    parser.add_argument("--per-family", type=int, default=None)
    parser.add_argument("--out", type=Path, default=Path("out/versus_base"))
    parser.add_argument("--page", type=Path, default=None, help="also write the table here")
    args = parser.parse_args()
    if (args.base is None) == (args.base_tree is None):
        parser.error("give a git ref or --base-tree")
    args.out = args.out.resolve()  # the runs' working folder is a temporary one
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        base = args.base_tree
        if base is None:
            known = subprocess.run(
                ["git", "-C", str(ROOT), "rev-parse", "--verify", "-q", f"{args.base}^{{commit}}"],
                capture_output=True,
            )
            if known.returncode:
                print(
                    f"versus_base: base: git ref {args.base!r} is not in {ROOT} (a tag needs "
                    "`git fetch --tags`; or give a commit, or --base-tree)",
                    file=sys.stderr,
                )
                return 2
            base = Path(tmp) / "base"
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "add", "-q", str(base), args.base], check=True
            )
            subprocess.run(
                [sys.executable, "setup.py", "-q", "build_ext", "--inplace"],
                cwd=base,
                check=True,
                capture_output=True,
            )
        try:
            for name, tree in (("base", base), ("head", ROOT)):
                _require_extensions(name, tree)
            runs = {}
            for name, tree in (("base", base), ("head", ROOT)):
                command = [
                    sys.executable,
                    "-m",
                    "varplan_pin",
                    "bench",
                    "mbm",
                    "--goal",
                    "both",
                    "--workers",
                    "1",
                    "--time-limit",
                    str(args.time_limit),
                    "--out",
                    str(args.out / f"{name}.jsonl"),
                ]
                if args.families:
                    command += ["--families", args.families]
                if args.per_family:
                    command += ["--per-family", str(args.per_family)]
                runs[name] = subprocess.Popen(
                    command,
                    cwd=tmp,
                    env={**os.environ, "PYTHONPATH": str(tree)},
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                    text=True,
                )
            for name, run in runs.items():
                _, err = run.communicate()
                if run.returncode:
                    raise SystemExit(f"{name} run failed: {err[-2000:]}")
        finally:
            if args.base_tree is None:
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                    check=False,
                )
    records = {
        name: [json.loads(line) for line in (args.out / f"{name}.jsonl").read_text().splitlines()]
        for name in ("base", "head")
    }
    lines = [
        "| goal | version | verified | median [s] | p95 [s] | p99 [s] | max [s] "
        "| L2 median [rad] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for goal in ("pose", "config"):
        stats = {}
        for name, recs in records.items():
            ours = [r for r in recs if r["goal"] == goal and r["method"] == "al"]
            stats[name] = s = _stats(ours)
            lines.append(
                f"| {goal} | {name} | {s['verified']}/{s['n']} | {s['median']:.3f} | "
                f"{s['p95']:.3f} | {s['p99']:.3f} | {s['max']:.3f} | {s['l2']:.3f} |"
            )
        b, h = stats["base"], stats["head"]
        lines.append(
            f"| {goal} | head / base | | {h['median'] / b['median']:.2f} | "
            f"{h['p95'] / b['p95']:.2f} | {h['p99'] / b['p99']:.2f} | {h['max'] / b['max']:.2f} | "
            f"{h['l2'] / b['l2']:.4f} |"
        )
    table = "\n".join(lines)
    print(table)
    if args.page:
        from varplan_pin.bench.provenance import header

        base_name = args.base or _tree_name(args.base_tree)
        args.page.write_text(
            "# This version against a base, full MotionBenchMaker\n\n"
            + header(["python", "benchmarks/versus_base.py", *sys.argv[1:]])
            + f"\nBase: {base_name}. Both versions ran side by side, one process each, "
            f"with a {args.time_limit:g} s time limit; ratios are head / base.\n\n" + table + "\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
