"""Where a benchmark figure comes from: date, version, machine and command.

Every page a benchmark command writes starts with :func:`header`, so that a
figure always travels with what produced it.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import shlex
import sys
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name (from ``/proc/cpuinfo`` on Linux), or the platform's."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def versions() -> dict[str, str]:
    """Versions of the package and of the libraries that decide its figures."""
    from varplan_pin import __version__

    out = {"varplan_pin": __version__}
    for name in ("pin", "coal", "numpy", "scipy", "casadi", "ompl"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


def machine() -> str:
    """``<cpu model>, <n> cores, <system> <architecture>``."""
    return f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}"


def header(command: list[str] | None = None, workers: int | None = None) -> str:
    """Markdown lines naming the command, date, versions and machine of a run."""
    argv = command if command is not None else ["varplan", *sys.argv[1:]]
    libs = ", ".join(f"{name} {version}" for name, version in versions().items())
    run = f", {workers} worker process(es)" if workers else ""
    return (
        f"_Written by `{shlex.join(argv)}` on {datetime.date.today().isoformat()}; "
        f"{libs}; Python {platform.python_version()}; {machine()}{run}._\n"
    )
