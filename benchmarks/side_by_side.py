"""Development benchmark: two commits on the same problems, at the same time.

Usage::

    python benchmarks/side_by_side.py BASE_REF MODE [--start K] [--count N] [--options JSON]

checks ``BASE_REF`` out into a temporary git worktree, builds its C++
extensions in place, then runs ``benchmarks/subset_bench.py MODE N OPTIONS
--start K --workers 1`` for the base and for the working tree at the same
time, one process each (this machine has two cores). Code changes cannot be
interleaved in one process as ``ab_bench.py`` interleaves options, and this
machine's speed drifts by tens of percent within minutes; two runs side by
side see the same drift. Prints both summaries and the median of the
per-problem time ratios (working tree / base).

Requires the working tree's ``.venv`` (the base runs with it too, with its own
source first on ``PYTHONPATH``).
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base")
    parser.add_argument("mode", choices=["pose", "config"])
    parser.add_argument("--start", type=int, default=2)
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--options", default='{"time_limit": 60}')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "-q", str(base), args.base], check=True
        )
        try:
            subprocess.run(
                [sys.executable, "setup.py", "-q", "build_ext", "--inplace"],
                cwd=base,
                check=True,
                capture_output=True,
            )
            outs = {name: Path(tmp) / f"{name}.jsonl" for name in ("base", "head")}
            runs = {}
            for name, tree in (("base", base), ("head", ROOT)):
                command = [
                    sys.executable,
                    str(tree / "benchmarks" / "subset_bench.py"),
                    args.mode,
                    str(args.count),
                    args.options,
                    "--start",
                    str(args.start),
                    "--workers",
                    "1",
                    "--out",
                    str(outs[name]),
                ]
                runs[name] = subprocess.Popen(
                    command,
                    cwd=tmp,
                    env={**os.environ, "PYTHONPATH": str(tree)},
                    stdout=subprocess.PIPE,
                    text=True,
                )
            for name, run in runs.items():
                text, _ = run.communicate()
                if run.returncode:
                    raise SystemExit(f"{name} run failed")
                print(f"{name} ({args.base if name == 'base' else 'working tree'}):\n{text}")
            rows = {
                n: {r["spec"]: r for r in map(json.loads, outs[n].read_text().splitlines())}
                for n in outs
            }
            ratios = [rows["head"][k]["time"] / rows["base"][k]["time"] for k in rows["base"]]
            print(f"median of the per-problem time ratios head/base: {np.median(ratios):.3f}")
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False
            )


if __name__ == "__main__":
    main()
