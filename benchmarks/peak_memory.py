"""Peak resident memory of a command and of every process it starts.

Usage::

    python benchmarks/peak_memory.py -- varplan bench mbm --goal both --workers 2 --out /tmp/m.jsonl

``/usr/bin/time`` reports the largest single process it waited for, and
misses the workers a forkserver starts (they are not its children). This
samples ``/proc`` every ``--interval`` seconds instead: for every process
in the command's process tree (the forkserver's workers included: they
descend from the command) it keeps the high-water mark of its resident set
(``VmHWM``), and it tracks the sum of the resident sets (``VmRSS``) of all of
them at each sample. Prints, in MiB: the largest process, each process's
peak with its command line, and the largest sum; with ``--page`` it also
writes them, with the command, date, versions and machine, as a markdown
page.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            fields = dict(
                line.split(":", 1) for line in status.read_text().splitlines() if ":" in line
            )
        except OSError:
            continue
        tree.setdefault(int(fields["PPid"]), []).append(int(fields["Pid"]))
    return tree


def _descendants(root: int) -> list[int]:
    tree, out, todo = _children(), [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += tree.get(pid, [])
    return out


def _memory(pid: int) -> tuple[int, int, str] | None:
    """(VmHWM, VmRSS) [KiB] and the command line of ``pid``, or None if gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return None
    values = {}
    for line in status.splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmHWM", "VmRSS"):
            values[key] = int(rest.split()[0])
    if "VmHWM" not in values:
        return None
    return values["VmHWM"], values.get("VmRSS", 0), cmdline.strip()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--interval", type=float, default=0.2)
    parser.add_argument("--page", type=Path, default=None, help="also write the figures here")
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the command after --")
    run = subprocess.Popen(command)
    peaks: dict[int, tuple[int, str]] = {}
    largest_sum = 0
    while run.poll() is None:
        total = 0
        for pid in _descendants(run.pid):
            sample = _memory(pid)
            if sample is None:
                continue
            hwm, rss, cmdline = sample
            total += rss
            if hwm > peaks.get(pid, (0, ""))[0]:
                peaks[pid] = (hwm, cmdline)
        largest_sum = max(largest_sum, total)
        time.sleep(args.interval)
    mib = 1024.0
    ranked = sorted(peaks.items(), key=lambda item: -item[1][0])
    print(f"exit code {run.returncode}")
    for pid, (hwm, cmdline) in ranked:
        print(f"{hwm / mib:8.1f} MiB  pid {pid}  {cmdline[:120]}")
    largest = max((h for h, _ in peaks.values()), default=0) / mib
    print(f"largest process: {largest:.1f} MiB")
    print(f"largest sum of resident sets: {largest_sum / mib:.1f} MiB")
    if args.page:
        from varplan_pin.bench.provenance import header

        rows = "".join(f"| {hwm / mib:.1f} | `{cmdline[:100]}` |\n" for _, (hwm, cmdline) in ranked)
        args.page.write_text(
            "# Peak memory of a run\n\n"
            + header(["python", "benchmarks/peak_memory.py", *sys.argv[1:]])
            + f"\nThe command exited with code {run.returncode}. Resident sets sampled "
            f"every {args.interval:g} s over the command's process tree (the "
            "forkserver's workers included).\n\n"
            f"- largest process: {largest:.1f} MiB\n"
            f"- largest sum of resident sets: {largest_sum / mib:.1f} MiB\n\n"
            "| peak resident set [MiB] | process |\n|---|---|\n" + rows
        )
    return run.returncode


if __name__ == "__main__":
    sys.exit(main())
