"""Start-up cost: ``import varplan_pin``, its public API, ``varplan --help``, and what dominates.

Prints the median wall time of each command over ``--runs`` fresh processes,
then the ``-X importtime`` entries of ``from varplan_pin import *`` with the largest
cumulative time. Compare against another version by running it in that
version's environment (absolute times vary several-fold with the machine's
load; run both in the same session, alternately)::

    python benchmarks/startup.py --runs 9
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path


def _seconds(command: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--top", type=int, default=15, help="importtime entries to show")
    args = parser.parse_args()
    python = sys.executable
    cli = str(Path(python).parent / "varplan")
    commands = {
        "python -c pass": [python, "-c", "pass"],
        "import varplan_pin": [python, "-c", "import varplan_pin"],
        "the public API": [python, "-c", "from varplan_pin import *"],
        "varplan --help": [cli, "--help"],
    }
    timings: dict[str, list[float]] = {name: [] for name in commands}
    for _ in range(args.runs):  # alternate, so that load changes hit every command
        for name, command in commands.items():
            timings[name].append(_seconds(command))
    for name, values in timings.items():
        print(
            f"{name:20s} median {statistics.median(values):.3f} s  "
            f"(min {min(values):.3f}, max {max(values):.3f}, {args.runs} runs)"
        )
    out = subprocess.run(
        [python, "-X", "importtime", "-c", "from varplan_pin import *"],
        capture_output=True,
        text=True,
        check=True,
    )
    rows = []
    for line in out.stderr.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        _, cumulative_us, name = line.split("|")
        rows.append((int(cumulative_us), name.rstrip()))
    print("\nlargest cumulative import times of the public API [ms]:")
    for cumulative, name in sorted(rows, reverse=True)[: args.top]:
        print(f"{cumulative / 1000:8.1f}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
