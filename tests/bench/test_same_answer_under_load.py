"""The same seed gives the same answer whatever the machine is doing.

Budgets that shape an answer are counts (samples, IK starts, evaluations,
attempts); the wall clock is only a safety net. One MotionBenchMaker problem
per family is planned twice, once as it comes and once beside four extra
CPU-bound processes (CI runs the suite on two workers already), and the
control points must agree bit for bit.
"""

from __future__ import annotations

import subprocess
import sys

from varplan_pin.bench.mbm import families, iter_problems, problem_scene
from varplan_pin.scene import plan

BUSY = "while True: pass"


def _answers():
    out = {}
    for family in families():
        problem = next(iter_problems([family], per_family=1))
        result = plan(problem_scene(problem, "pose"), seed=0)
        assert not result.solver_stats["time_limit_reached"], problem.name
        out[problem.name] = (result.found, result.control_points.tobytes())
    return out


def test_same_control_points_alone_and_beside_busy_processes():
    quiet = _answers()
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(4)]
    try:
        loaded = _answers()
    finally:
        for process in busy:
            process.kill()
        for process in busy:
            process.wait()
    assert len(quiet) == 7
    assert loaded == quiet
