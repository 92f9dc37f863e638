"""Backends on the same program from the same start: a comparison of solvers.

``varplan compare`` compares planners: each backend inside the whole planner,
with its restarts, refinements and end polishing. Here every backend gets the
identical transcription, the identical initial guess (the straight joint-space
line between the best pair of IK end candidates, drawn once per seed) and one
solve, no restart. What differs is only the NLP solver; each answer is then
checked the planner's way (certified collision check, joint limits, end
errors), without end polishing.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from varplan_pin.bench.provenance import header
from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.files import write_text
from varplan_pin.geometry.verification import verify_path
from varplan_pin.planning.initial_guess import end_candidates, interpolate, ranked_pairs
from varplan_pin.planning.policy import Solves
from varplan_pin.scene import Scene, load_scene
from varplan_pin.solvers import get_backend

DEFAULT_BACKENDS = ("al", "ipopt", "casadi:bonmin")


@dataclass
class SolverRow:
    """One scene, one backend, one seed: one solve.

    Attributes:
        found: The answer passed the planner's checks.
        converged: The backend's own convergence test passed.
        status: The backend's status.
        iterations: The backend's iterations.
        evaluations: Problem evaluations.
        objective: Final objective ``f(x)`` [rad^2].
        violation: Largest violation of the scaled constraints at the answer.
        time_s: Wall time of the solve [s].
        reason: Why the answer failed the checks (empty when found).
    """

    scene: str
    backend: str
    seed: int
    found: bool
    converged: bool
    status: str
    iterations: int
    evaluations: int
    objective: float
    violation: float
    time_s: float
    reason: str = ""


def start_of(scene: Scene, seed: int) -> np.ndarray | None:
    """The common initial guess of ``seed``, or None if an end has no free IK candidate."""
    planner = scene.planner()
    robot, world, options = planner.robot, planner.world, scene.options
    rng = np.random.default_rng(seed)
    wanted = options.ik_candidates
    starts = end_candidates(robot, world, scene.start, rng, wanted_free=wanted)
    free = [q for q, ok in zip(starts.configurations, starts.collision_free, strict=True) if ok]
    goals = end_candidates(robot, world, scene.goal, rng, near=free[:2], wanted_free=wanted)
    if not any(starts.collision_free) or not any(goals.collision_free):
        return None
    i, j = ranked_pairs(starts, goals)[0]
    line = interpolate(
        starts.configurations[i], goals.configurations[j], options.num_control_points
    )
    return line.ravel()


def solve_row(scene: Scene, backend_name: str, seed: int, x0: np.ndarray, time_limit: float):
    """One solve of ``scene``'s program by ``backend_name`` from ``x0``, checked."""
    backend = get_backend(backend_name)
    planner = scene.planner()
    options = scene.options
    problem = planner.problem(scene.start, scene.goal, options)
    # The planner's policy for the backend (its defaults and budget), under
    # the scene's own options when they are for this backend.
    own = options if options.solver == backend_name else options.replace(solver_options={})
    solves = Solves(backend, own)
    t0 = time.perf_counter()
    out = backend.solve(
        problem.evaluator(), x0.copy(), t0 + time_limit, solves.budget(), **solves.solver_options()
    )
    seconds = time.perf_counter() - t0
    p = problem.control_points(out.x)
    robot = planner.robot
    check = verify_path(
        planner.world, BSplinePath(p, options.order), options.check_step, robot.lower, robot.upper
    )
    ends = max(scene.start.error(robot, p[0]), scene.goal.error(robot, p[-1]))
    reasons = []
    if not check.complete:
        reasons.append("check stopped")
    elif not check.collision_free:
        reasons.append(check.collision_reason())
    if not check.within_limits:
        reasons.append("joint limits violated")
    if ends > options.end_tolerance:
        reasons.append(f"end error {ends:.3g}")
    return SolverRow(
        scene=scene.name,
        backend=backend_name,
        seed=seed,
        found=not reasons,
        converged=bool(out.converged),
        status=out.status,
        iterations=int(out.iterations),
        evaluations=int(out.function_evaluations),
        objective=float(problem.objective(out.x)[0]),
        violation=float(out.primal_residual),
        time_s=seconds,
        reason="; ".join(reasons),
    )


def run(
    scene_files: list[str],
    seeds: int = 5,
    backends: list[str] | None = None,
    time_limit: float = 60.0,
    progress=None,
) -> list[SolverRow]:
    """Every backend on every scene and seed, from the same start."""
    names = list(backends or DEFAULT_BACKENDS)
    for name in names:
        get_backend(name)  # SolverNotFound before any solve
    rows = []
    for path in scene_files:
        scene = load_scene(path)
        for seed in range(seeds):
            x0 = start_of(scene, seed)
            for name in names:
                if x0 is None:
                    nan = float("nan")
                    row = SolverRow(
                        scene.name, name, seed, False, False, "no free IK pair", 0, 0, nan, nan, 0.0
                    )
                else:
                    row = solve_row(scene, name, seed, x0, time_limit)
                rows.append(row)
                if progress:
                    progress(row)
    return rows


def markdown(rows: list[SolverRow]) -> str:
    """Medians [min, max] over seeds, per scene and backend."""

    def median_range(values, fmt):
        v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
        if not v.size:
            return "-"
        text = fmt.format(np.median(v))
        return text if v.size == 1 else f"{text} [{fmt.format(v.min())}, {fmt.format(v.max())}]"

    out = [
        "| scene | backend | found | converged | iterations | evaluations | objective "
        "[rad^2] | violation | time [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for scene in dict.fromkeys(r.scene for r in rows):
        for name in dict.fromkeys(r.backend for r in rows if r.scene == scene):
            sel = [r for r in rows if r.scene == scene and r.backend == name]
            out.append(
                f"| {scene} | {name} | {sum(r.found for r in sel)}/{len(sel)} "
                f"| {sum(r.converged for r in sel)}/{len(sel)} "
                f"| {median_range([r.iterations for r in sel], '{:.0f}')} "
                f"| {median_range([r.evaluations for r in sel], '{:.0f}')} "
                f"| {median_range([r.objective for r in sel], '{:.3f}')} "
                f"| {median_range([r.violation for r in sel], '{:.1e}')} "
                f"| {median_range([r.time_s for r in sel], '{:.2f}')} |"
            )
    return "\n".join(out)


def write(rows: list[SolverRow], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``same_start.json`` (all rows) and ``same_start.md`` (the table)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    js, md = out / "same_start.json", out / "same_start.md"
    write_text(js, json.dumps([asdict(r) for r in rows], indent=1), "the comparison")
    write_text(md, header() + "\n" + markdown(rows) + "\n", "the comparison")
    return js, md
