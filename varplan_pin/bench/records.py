"""MotionBenchMaker benchmark: one record per (problem, goal mode, method), and summaries.

A *record* is a flat JSON-able dict (see :data:`RECORD_KEYS`); records are
stored as JSON lines (:func:`write_records`, :func:`read_records`), summarised
per method, goal mode and family (:func:`summarize`) and printed as Markdown
tables (:func:`format_summary`). Many problems are run in parallel by
:func:`varplan_pin.bench.batch.plan_many`.

Methods:

* ``"al"``, ``"ipopt"``: our planner, ``plan(scene, solver=method, ...)``.
* any other name (``"ompl"``): a peer planner from :mod:`varplan_pin.bench.peers`,
  called as ``peer(world, q_start, q_goal, time_limit=..., seed=...)``; a peer
  plans to the problem's goal *configuration* in both goal modes. Its polyline
  is then verified here exactly like our paths (dense exact-geometry check,
  joint limits, end errors).

Missing values (no path, not applicable) are ``None`` (JSON ``null``), never NaN.

Paths: with ``keep_path=True``, :func:`run_problem` also returns the path
under the extra key ``"path"`` (see :func:`path_of`): our B-spline's order
and control points, or a peer's polyline waypoints. :func:`split_path` takes
it off again and makes it one JSON line of its own (:data:`PATH_KEYS`), for
``varplan bench mbm --paths FILE``; the records themselves keep exactly
:data:`RECORD_KEYS`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from varplan_pin.bench.mbm import MBMProblem, problem_scene
from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.errors import InputError
from varplan_pin.core.jsonable import to_jsonable
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Pose
from varplan_pin.geometry.verification import FINE_SAMPLES, l2_length, path_length, verify_path
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots.robot import Robot
from varplan_pin.scene import plan
from varplan_pin.solvers import BACKENDS


def is_ours(method: str) -> bool:
    """Whether ``method`` is one of our solver backends (else a peer planner)."""
    return method in BACKENDS


DEFAULT_TIME_LIMIT = PlannerOptions().time_limit  # [s] the library default
ALL_FAMILIES = "all"

# Every record has exactly these keys (error records too).
RECORD_KEYS = (
    "family",  # str
    "index",  # int
    "goal",  # "pose" | "config"
    "method",  # "al" | "ipopt" | peer name
    "planner",  # str: solver backend, or the peer's planner name
    "seed",  # int
    "time_limit",  # float [s]
    "found",  # bool: the planner says so
    "verified",  # bool: checked collision-free, within limits, ends within tolerance
    "position_error",  # float [m] | None
    "orientation_error",  # float [rad] | None
    "joint_error",  # float [rad] | None (config mode only)
    "start_error",  # float [rad] | None
    "time_s",  # float [s] | None
    "path_length",  # float [rad] | None
    "l2_length",  # float [rad] | None
    "iterations",  # int | None: outer iterations over all solves (None for peers)
    "evaluations",  # int | None: objective/constraint evaluations (None for peers)
    "distance_queries",  # str | None: "c++ batch" or "python loop" (None for peers)
    "reason",  # str
)


# A path line (``varplan bench mbm --paths``) has the record's labels, then the path:
PATH_LABELS = ("family", "index", "goal", "method", "planner", "found", "verified")
PATH_KEYS = (
    *PATH_LABELS,
    "kind",  # "bspline" (ours: clamped uniform B-spline) | "polyline" (peers)
    "order",  # int | None: B-spline order k (degree k - 1); None for a polyline
    "control_points",  # list of configurations [rad] | None (bspline)
    "waypoints",  # list of configurations [rad] | None (polyline)
)


def path_of(kind: str, points: np.ndarray, order: int | None = None) -> dict:
    """The ``kind``-specific part of a path line (:data:`PATH_KEYS`).

    Args:
        kind: ``"bspline"``: ``points`` are control points of the clamped
            uniform B-spline of ``order`` (:class:`~varplan_pin.core.bspline.BSplinePath`);
            ``"polyline"``: ``points`` are waypoints joined by straight segments.
        points: (K, N) configurations [rad].
        order: B-spline order (``"bspline"`` only).
    """
    points = np.asarray(points, dtype=float).tolist()
    return {
        "kind": kind,
        "order": int(order) if kind == "bspline" else None,
        "control_points": points if kind == "bspline" else None,
        "waypoints": points if kind == "polyline" else None,
    }


def split_path(record: dict) -> tuple[dict, dict | None]:
    """``(record without "path", path line or None)`` of a ``keep_path`` record.

    The path line (:data:`PATH_KEYS`) repeats the record's labels
    (:data:`PATH_LABELS`), so it can be matched to its record; it is None
    when the run produced no path (it failed before any solve, or a peer
    found none).
    """
    record = dict(record)
    path = record.pop("path", None)
    if path is None:
        return record, None
    return record, {**{key: record.get(key) for key in PATH_LABELS}, **path}


def _get_peer(name: str):
    """The peer planner ``name`` (imported lazily: peers are optional)."""
    from varplan_pin.bench.peers import get_peer

    peer = get_peer(name)
    return getattr(peer, "plan", peer)


def end_errors(
    robot: Robot, problem: MBMProblem, goal: str, q_start: np.ndarray, q_end: np.ndarray
) -> dict[str, float | None]:
    """Errors of a path's ends against ``problem``.

    * ``start_error``: ``max_j |q_start_j - q(0)_j|`` [rad] (MBM starts are configurations).
    * ``position_error``: distance of the tool point from the goal pose's [m].
    * ``orientation_error``: angle of the tool's rotation from the goal pose's
      [rad], the rotation part of :meth:`Pose.residual` (``log6``); in
      ``pose_set`` mode from the nearer of the goal pose and its rotation by
      pi about the hand's z axis, in ``pose_free_z`` mode the angle between
      the hand's z axis and the goal's.
    * ``joint_error``: ``max_j |q_goal_j - q(1)_j|`` [rad] in ``config`` mode, else None.

    The goal pose is the tool pose at the problem's goal configuration in both
    modes. The position error is the plain distance rather than the linear part
    of ``log6`` (they agree to first order; the distance stays a distance for
    far-off ends).
    """
    q_goal = np.asarray(problem.goal, dtype=float)
    placement = robot.tool_placement(q_goal)
    target = Pose(placement)
    angle = float(np.linalg.norm(target.residual(robot, q_end)[3:]))
    if goal == "pose_set":
        flip = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, np.pi), np.zeros(3))
        flipped = Pose(placement * flip)
        angle = min(angle, float(np.linalg.norm(flipped.residual(robot, q_end)[3:])))
    elif goal == "pose_free_z":
        z_end = robot.tool_placement(q_end).rotation[:, 2]
        angle = float(np.arccos(np.clip(z_end @ placement.rotation[:, 2], -1.0, 1.0)))
    return {
        "position_error": target.position_error(robot, q_end),
        "orientation_error": angle,
        "joint_error": float(np.max(np.abs(q_end - q_goal))) if goal == "config" else None,
        "start_error": float(np.max(np.abs(q_start - np.asarray(problem.start, dtype=float)))),
    }


def _ends_within(errors: dict[str, float | None], goal: str, tolerance: float) -> bool:
    """The acceptance test of the planner on recomputed errors.

    Pose modes: position and orientation errors; config mode: joint and
    position errors; all: the start error.
    """
    keys = ["start_error", "position_error"]
    keys.append("joint_error" if goal == "config" else "orientation_error")
    return all(errors[k] is not None and errors[k] <= tolerance for k in keys)


def failure_record(
    problem: Any,
    reason: str,
    *,
    goal: str = "pose",
    method: str = "al",
    seed: int = 0,
    time_limit: float = DEFAULT_TIME_LIMIT,
    time_s: float | None = None,
    **_ignored: Any,
) -> dict:
    """A record of a run that produced no path (e.g. it raised): not found, not verified."""
    record = dict.fromkeys(RECORD_KEYS)
    record.update(
        family=getattr(problem, "family", None),
        index=getattr(problem, "index", None),
        goal=goal,
        method=method,
        planner=method,
        seed=seed,
        time_limit=time_limit,
        found=False,
        verified=False,
        time_s=time_s,
        reason=reason,
    )
    return record


def run_problem(
    problem: MBMProblem,
    goal: str = "pose",
    method: str = "al",
    seed: int = 0,
    time_limit: float = DEFAULT_TIME_LIMIT,
    keep_path: bool = False,
) -> dict:
    """Plan ``problem`` with ``method`` and measure it: one record (:data:`RECORD_KEYS`).

    Args:
        problem: The benchmark problem.
        goal: ``"pose"`` or ``"config"`` (see :func:`varplan_pin.bench.mbm.problem_scene`).
        method: ``"al"`` / ``"ipopt"`` (our planner) or a peer name (``"ompl"``).
        seed: Seed of the planner.
        time_limit: Planning budget [s].
        keep_path: Also return the path, under the extra key ``"path"``
            (:func:`path_of`; None when there is none); :func:`split_path`
            separates it.

    Returns:
        A JSON-able record. ``found`` is what the planner says; ``verified``
        means collision-free on the exact geometry (:func:`verify_path`),
        within joint limits and ends within ``options.end_tolerance``
        (:func:`end_errors`, recomputed here from the path's end configurations).
        For our planner ``found`` already implies all of it (its verification
        is part of ``plan``), so only the end errors are recomputed, from the
        first and last control points (the B-spline is clamped). Peer
        polylines are verified here. ``time_s`` is the wall time of planning:
        for our planner the whole ``plan`` call (setup, IK, solves, its
        verification); for a peer the collision world's construction and the
        peer's call, *excluding* our verification of its path. Lengths [rad]:
        ``path_length = sum_j int |q_j'|``, ``l2_length = int |q'|``, on 4001
        samples of a spline, exact on a polyline. They are given for every
        path returned, verified or not.
    """
    scene = problem_scene(problem, goal, solver=method if is_ours(method) else "al")
    run = _run_ours if is_ours(method) else _run_peer
    record, path = run(problem, scene, goal, method, seed, time_limit)
    if keep_path:
        record["path"] = path
    return record


def _base(problem: MBMProblem, goal: str, method: str, seed: int, time_limit: float) -> dict:
    return failure_record(
        problem, "", goal=goal, method=method, seed=seed, time_limit=float(time_limit)
    )


def _run_ours(problem, scene, goal, method, seed, time_limit) -> tuple[dict, dict | None]:
    record = _base(problem, goal, method, seed, time_limit)
    t0 = time.perf_counter()
    result = plan(scene, solver=method, seed=seed, time_limit=time_limit)
    record["time_s"] = time.perf_counter() - t0
    record.update(
        planner=result.solver,
        found=bool(result.found),
        iterations=int(result.solver_stats.get("iterations", 0)),
        evaluations=int(result.solver_stats.get("function_evaluations", 0)),
        distance_queries=result.solver_stats.get("distance_queries", ""),
        reason=result.reason,
    )
    p = np.asarray(result.control_points, dtype=float)
    if len(p) == 0:  # failed before any solve: no path
        return record, None
    errors = end_errors(scene.robot, problem, goal, p[0], p[-1])
    record.update(errors)
    metrics = result.metrics
    if "path_length" in metrics and "l2_length" in metrics:
        record["path_length"] = float(metrics["path_length"])
        record["l2_length"] = float(metrics["l2_length"])
    else:
        fine = result.path(np.linspace(0.0, 1.0, FINE_SAMPLES))
        record["path_length"], record["l2_length"] = path_length(fine), l2_length(fine)
    ends_ok = _ends_within(errors, goal, scene.options.end_tolerance)
    record["verified"] = bool(result.found and ends_ok)
    if result.found and not ends_ok:
        record["reason"] = "end errors above the tolerance on recomputation"
    return record, path_of("bspline", p, result.order)


def _run_peer(problem, scene, goal, method, seed, time_limit) -> tuple[dict, dict | None]:
    peer = _get_peer(method)
    record = _base(problem, goal, method, seed, time_limit)
    robot, options = scene.robot, scene.options
    q_start = np.asarray(problem.start, dtype=float)
    q_goal = np.asarray(problem.goal, dtype=float)
    t0 = time.perf_counter()
    world = CollisionWorld(robot, scene.obstacles)
    out = peer(world, q_start, q_goal, time_limit=time_limit, seed=seed)
    record["time_s"] = time.perf_counter() - t0
    record.update(
        planner=str(getattr(out, "planner", method) or method),
        found=bool(out.found),
        reason=str(out.reason or ""),
    )
    waypoints = np.asarray(out.waypoints, dtype=float)
    if not out.found or waypoints.size == 0:
        return record, None
    waypoints = waypoints.reshape(-1, robot.num_joints)
    if len(waypoints) == 1:
        waypoints = np.vstack([waypoints, waypoints])
    errors = end_errors(robot, problem, goal, waypoints[0], waypoints[-1])
    record.update(errors)
    record["path_length"], record["l2_length"] = path_length(waypoints), l2_length(waypoints)
    # An order-2 open-uniform B-spline through the waypoints is the polyline.
    polyline = BSplinePath(waypoints, order=2)
    ver = verify_path(world, polyline, options.check_step, robot.lower, robot.upper)
    reasons = []
    if not _ends_within(errors, goal, options.end_tolerance):
        reasons.append(f"end errors above {options.end_tolerance}")
    if not ver.collision_free:
        reasons.append(ver.collision_reason())
    if not ver.within_limits:
        reasons.append("joint limits violated")
    record["verified"] = not reasons
    if reasons:
        record["reason"] = "; ".join(reasons)
    return record, path_of("polyline", waypoints)


# ------------------------------------------------------------------ summaries
def _stats(records: list[dict]) -> dict:
    """Counts, rates, time and length statistics of one group of records.

    Times: over every record with a time (failures count with their time;
    only records of runs that never reported one, e.g. a lost worker, are
    left out). Lengths: over verified records only. Empty statistics are None.
    """
    n = len(records)
    times = np.array([r["time_s"] for r in records if r.get("time_s") is not None], dtype=float)
    verified = [r for r in records if r.get("verified")]

    def lengths(key: str) -> np.ndarray:
        return np.array([r[key] for r in verified if r.get(key) is not None], dtype=float)

    def central(values: np.ndarray, fn) -> float | None:
        return float(fn(values)) if values.size else None

    out = {
        "n": n,
        "found": sum(bool(r.get("found")) for r in records),
        "verified": len(verified),
        "found_rate": sum(bool(r.get("found")) for r in records) / n if n else None,
        "verified_rate": len(verified) / n if n else None,
        "time_median": central(times, np.median),
        "time_mean": central(times, np.mean),
        "time_p95": central(times, lambda v: np.percentile(v, 95)),
    }
    for key in ("path_length", "l2_length"):
        values = lengths(key)
        out[f"{key}_median"] = central(values, np.median)
        out[f"{key}_mean"] = central(values, np.mean)
    return out


def summarize(records: list[dict]) -> dict:
    """Statistics per method, goal mode and family.

    Returns:
        ``summary[method][goal][family]`` and ``summary[method][goal]["all"]``,
        each a dict with ``n``, ``found``, ``verified`` (counts),
        ``found_rate``, ``verified_rate``, ``time_median``, ``time_mean``,
        ``time_p95`` [s] (all records, failures included; ``p95`` is numpy's
        linearly interpolated 95th percentile), ``path_length_median``,
        ``path_length_mean``, ``l2_length_median``, ``l2_length_mean`` [rad]
        (verified records only; None when there are none). Methods, goal
        modes and families keep the order of their first record.
    """
    groups: dict[str, dict[str, dict[str, list[dict]]]] = {}
    for r in records:
        by_family = groups.setdefault(r["method"], {}).setdefault(r["goal"], {})
        by_family.setdefault(r["family"], []).append(r)
    summary: dict = {}
    for method, by_goal in groups.items():
        for goal, by_family in by_goal.items():
            table = {family: _stats(rs) for family, rs in by_family.items()}
            table[ALL_FAMILIES] = _stats([r for rs in by_family.values() for r in rs])
            summary.setdefault(method, {})[goal] = table
    return summary


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def format_summary(summary: dict) -> str:
    """Markdown tables of :func:`summarize`'s output, one per goal mode.

    One row per family and method (``all`` last): verified successes (rate
    and count), median / mean / 95th-percentile time [s] (failures included),
    median / mean total joint movement and L2 length [rad] of the verified
    paths. Then a line per pair compares them over all families: every other
    backend of ours against the first one, and each of ours against each peer:
    ``other median time / first`` (how many times faster the first is), the
    verified success rates and median L2 lengths.
    """
    goals: list[str] = []
    for by_goal in summary.values():
        goals += [g for g in by_goal if g not in goals]
    header = [
        "family",
        "method",
        "verified",
        "time med [s]",
        "time mean [s]",
        "time p95 [s]",
        "length med [rad]",
        "length mean [rad]",
        "L2 med [rad]",
        "L2 mean [rad]",
    ]
    parts = []
    for goal in goals:
        methods = [m for m in summary if goal in summary[m]]
        families: list[str] = []
        for m in methods:
            families += [f for f in summary[m][goal] if f not in families and f != ALL_FAMILIES]
        families.append(ALL_FAMILIES)
        rows = [header, ["---", "---"] + ["---:"] * (len(header) - 2)]
        for family in families:
            for m in methods:
                st = summary[m][goal].get(family)
                if st is None:
                    continue
                name = f"**{family}**" if family == ALL_FAMILIES else family
                rows.append(
                    [
                        name,
                        m,
                        f"{_fmt(st['verified_rate'], '.1%')} ({st['verified']}/{st['n']})",
                        _fmt(st["time_median"], ".3f"),
                        _fmt(st["time_mean"], ".3f"),
                        _fmt(st["time_p95"], ".3f"),
                        _fmt(st["path_length_median"], ".2f"),
                        _fmt(st["path_length_mean"], ".2f"),
                        _fmt(st["l2_length_median"], ".2f"),
                        _fmt(st["l2_length_mean"], ".2f"),
                    ]
                )
        table = "\n".join("| " + " | ".join(row) + " |" for row in rows)
        lines = [f"### goal: {goal}", "", table, ""]
        ours = [m for m in methods if is_ours(m)]
        peers = [m for m in methods if not is_ours(m)]
        # Every other backend against the first, then every backend against each peer.
        pairs = [(ours[0], other) for other in ours[1:]] if ours else []
        pairs += [(o, peer) for o in ours for peer in peers]
        for o, peer in pairs:
            a, b = summary[o][goal][ALL_FAMILIES], summary[peer][goal][ALL_FAMILIES]
            ta, tb = a["time_median"], b["time_median"]
            speed = f"{tb / ta:.2f}x" if ta and tb is not None else "-"
            la, lb = a["l2_length_median"], b["l2_length_median"]
            length = f"{la / lb:.2f}" if la is not None and lb else "-"
            lines.append(
                f"{o} vs {peer}: median time {peer}/{o} = {speed}; verified "
                f"{_fmt(a['verified_rate'], '.1%')} vs {_fmt(b['verified_rate'], '.1%')}; "
                f"median L2 {o}/{peer} = {length}"
            )
        parts.append("\n".join(lines).rstrip() + "\n")
    parts += _goal_mode_lines(summary, goals)
    return "\n".join(parts)


def _goal_mode_lines(summary: dict, goals: list[str]) -> list[str]:
    """Per method run in several goal modes: each later mode against the first."""
    lines = []
    for method, by_goal in summary.items():
        if not is_ours(method):  # peers plan one way whatever the mode
            continue
        modes = [g for g in goals if g in by_goal]
        for mode in modes[1:]:
            a, b = by_goal[mode][ALL_FAMILIES], by_goal[modes[0]][ALL_FAMILIES]
            ta, tb = a["time_median"], b["time_median"]
            la, lb = a["l2_length_median"], b["l2_length_median"]
            time_ratio = f"{ta / tb:.2f}" if ta is not None and tb else "-"
            length = f"{la / lb:.3f}" if la is not None and lb else "-"
            lines.append(
                f"{method} {mode} vs {modes[0]}: median L2 {mode}/{modes[0]} = {length}; "
                f"median time {mode}/{modes[0]} = {time_ratio}; verified "
                f"{_fmt(a['verified_rate'], '.1%')} vs {_fmt(b['verified_rate'], '.1%')}"
            )
    return ["### goal modes compared\n\n" + "\n".join(lines) + "\n"] if lines else []


# ------------------------------------------------------------------ JSON lines
def write_records(path: str | Path, records: Iterable[dict]) -> list[dict]:
    """Append each record to ``path`` as one JSON line, as it comes; returns them.

    ``records`` may be a generator (e.g. :func:`varplan_pin.bench.batch.plan_many`):
    each line is flushed when written, so an interrupted batch keeps the
    finished records. Non-finite floats are written as ``null``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    with path.open("a") as stream:
        for record in records:
            line = json.dumps(to_jsonable(record, nonfinite_as_none=True), allow_nan=False)
            stream.write(line + "\n")
            stream.flush()
            written.append(record)
    return written


def read_records(path: str | Path) -> list[dict]:
    """The records of a JSON lines file (blank lines skipped)."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise InputError(f"cannot read records ({exc.strerror})", source=str(path)) from None
    records = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"not a JSON record ({exc.msg})", source=f"{path}:{number}") from None
        if not isinstance(record, dict):
            raise InputError("a record must be a JSON object", source=f"{path}:{number}")
        records.append(record)
    return records


__all__ = [
    "PATH_KEYS",
    "RECORD_KEYS",
    "end_errors",
    "failure_record",
    "format_summary",
    "path_of",
    "read_records",
    "run_problem",
    "split_path",
    "summarize",
    "write_records",
]
