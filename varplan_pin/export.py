"""Timed trajectories out (CSV, JSON, ROS 2 JointTrajectory); saved results back in.

Export, at a fixed control rate (see :meth:`Trajectory.sample_times`: times
``k / rate_hz`` and the duration last):

* ``csv``: a header ``time, <joint>_pos..., <joint>_vel..., <joint>_acc...``
  (all positions, then all velocities, then all accelerations, each group in
  joint order), one row per sample, floats with 17 significant digits;
* ``json``: ``{"joint_names", "times", "positions", "velocities",
  "accelerations", "duration", "rate_hz", "method"}`` with (S, N) nested lists;
* ``ros``: the fields of ROS 2 ``trajectory_msgs/msg/JointTrajectory`` as
  JSON (:func:`to_ros_joint_trajectory`). JSON is valid YAML, so the file can
  be given to ``ros2 topic pub`` or ``rosidl_runtime_py.set_message_fields``.

Units: seconds, and rad (rad/s, rad/s^2) for revolute joints, m for prismatic.

Back in: :func:`load_result_for_scene` reads a result JSON and its scene YAML
and checks that they fit; :func:`reverify` re-runs the planner's acceptance
test (exact-geometry collision check, joint limits, end errors) so that a
saved path can be verified and re-timed without planning again.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from .collision import CollisionWorld
from .errors import InputError
from .metrics import verify_path
from .options import PlannerOptions
from .result import Result
from .scene import Scene, load_scene
from .timing import Trajectory

FORMATS = ("csv", "json", "ros")
DEFAULT_RATE_HZ = 100.0


# ------------------------------------------------------------------- export
def trajectory_samples(traj: Trajectory, rate_hz: float = DEFAULT_RATE_HZ) -> dict[str, Any]:
    """The JSON form: names, times [s] and (S, N) positions, velocities, accelerations."""
    times, q, qd, qdd = traj.sample(rate_hz)
    return {
        "joint_names": list(traj.joint_names),
        "times": times.tolist(),
        "positions": q.tolist(),
        "velocities": qd.tolist(),
        "accelerations": qdd.tolist(),
        "duration": traj.duration,
        "rate_hz": float(rate_hz),
        "method": traj.method,
    }


def csv_header(joint_names: list[str]) -> list[str]:
    """``time``, then ``<joint>_pos`` for every joint, then ``_vel``, then ``_acc``."""
    return ["time"] + [f"{n}_{kind}" for kind in ("pos", "vel", "acc") for n in joint_names]


def write_csv(traj: Trajectory, path: str | Path, rate_hz: float = DEFAULT_RATE_HZ) -> Path:
    """Write the sampled trajectory as CSV (see :func:`csv_header`)."""
    times, q, qd, qdd = traj.sample(rate_hz)
    out = _prepare(path)
    rows = np.column_stack([times, q, qd, qdd])
    with out.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(csv_header(traj.joint_names))
        writer.writerows([[f"{v:.17g}" for v in row] for row in rows])
    return out


def read_csv(path: str | Path) -> dict[str, Any]:
    """Read a file written by :func:`write_csv` into the JSON form's arrays."""
    try:
        with Path(path).open(newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader)
            values = np.array([[float(v) for v in row] for row in reader if row], dtype=float)
    except (OSError, StopIteration, ValueError) as exc:
        raise InputError(f"not a trajectory CSV ({exc})", source=str(path)) from None
    if (len(header) - 1) % 3 or header[0] != "time":
        raise InputError(f"unexpected header {header}", source=str(path))
    n = (len(header) - 1) // 3
    names = [h.removesuffix("_pos") for h in header[1 : n + 1]]
    if header != csv_header(names):
        raise InputError(f"unexpected header {header}", source=str(path))
    values = values.reshape(-1, 1 + 3 * n)
    return {
        "joint_names": names,
        "times": values[:, 0],
        "positions": values[:, 1 : n + 1],
        "velocities": values[:, n + 1 : 2 * n + 1],
        "accelerations": values[:, 2 * n + 1 :],
    }


def write_json(traj: Trajectory, path: str | Path, rate_hz: float = DEFAULT_RATE_HZ) -> Path:
    """Write :func:`trajectory_samples` as JSON."""
    out = _prepare(path)
    out.write_text(json.dumps(trajectory_samples(traj, rate_hz), indent=1))
    return out


def duration_message(t: float) -> dict[str, int]:
    """``builtin_interfaces/Duration`` of ``t`` seconds, rounded to the nanosecond."""
    total = int(round(float(t) * 1e9))
    sec, nanosec = divmod(total, 1_000_000_000)
    return {"sec": int(sec), "nanosec": int(nanosec)}


def to_ros_joint_trajectory(
    traj: Trajectory, rate_hz: float = DEFAULT_RATE_HZ, frame_id: str = ""
) -> dict[str, Any]:
    """The trajectory as the fields of ROS 2 ``trajectory_msgs/msg/JointTrajectory``.

    ``header.stamp`` is zero (a controller then starts the trajectory on
    receipt); ``effort`` is empty; ``time_from_start`` is ``{sec, nanosec}``
    with ``0 <= nanosec < 1e9``.
    """
    times, q, qd, qdd = traj.sample(rate_hz)
    points = [
        {
            "positions": q[i].tolist(),
            "velocities": qd[i].tolist(),
            "accelerations": qdd[i].tolist(),
            "effort": [],
            "time_from_start": duration_message(times[i]),
        }
        for i in range(len(times))
    ]
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
        "joint_names": list(traj.joint_names),
        "points": points,
    }


def export(
    traj: Trajectory,
    path: str | Path,
    fmt: str | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
) -> Path:
    """Write ``traj`` sampled at ``rate_hz`` [Hz] to ``path`` as ``csv``, ``json`` or ``ros``.

    ``fmt=None`` takes the format from the suffix (``.csv`` or ``.json``).
    Parent folders are created. Returns the written path.
    """
    if fmt is None:
        suffix = Path(path).suffix.lower().lstrip(".")
        if suffix not in ("csv", "json"):
            raise InputError(
                f"cannot tell the format from {str(path)!r}; give fmt, one of {list(FORMATS)}",
                None,
                "fmt",
            )
        fmt = suffix
    if fmt not in FORMATS:
        raise InputError(f"{fmt!r} is not a format; expected one of {list(FORMATS)}", None, "fmt")
    traj.sample_times(rate_hz)  # validates rate_hz before anything is written
    if fmt == "csv":
        return write_csv(traj, path, rate_hz)
    if fmt == "json":
        return write_json(traj, path, rate_hz)
    out = _prepare(path)
    out.write_text(json.dumps(to_ros_joint_trajectory(traj, rate_hz), indent=1))
    return out


def _prepare(path: str | Path) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


# ------------------------------------------------------------ loading back
def load_result_for_scene(
    result_json: str | Path | Result, scene_yaml: str | Path | Scene
) -> tuple[Result, Scene]:
    """Read a saved result and the scene it is to be checked in, and check they fit.

    The result must have a path and the scene's robot the same joints (names
    and order). The scene's obstacles and task may differ from those planned
    for: that is how a saved path is re-checked in a changed scene.

    Args:
        result_json: A file written by ``Result.to_json`` (or a Result).
        scene_yaml: A scene file (or a loaded Scene).
    """
    result = result_json if isinstance(result_json, Result) else Result.from_json(result_json)
    scene = scene_yaml if isinstance(scene_yaml, Scene) else load_scene(scene_yaml)
    source = None if isinstance(result_json, Result) else str(result_json)
    p = np.asarray(result.control_points)
    if p.ndim != 2 or p.shape[0] == 0:
        raise InputError(
            f"the result has no path (found={result.found}, reason {result.reason!r})",
            source,
            "control_points",
        )
    names = list(scene.robot.joint_names)
    if list(result.joint_names) != names or p.shape[1] != len(names):
        raise InputError(
            f"the result's joints {list(result.joint_names)} ({p.shape[1]} columns) are not "
            f"the joints {names} of the robot of scene {scene.name!r}",
            source,
            "joint_names",
        )
    try:
        result.path  # noqa: B018  validates the order against the control points
    except ValueError as exc:
        raise InputError(str(exc), source, "order") from None
    return result, scene


def reverify(result: Result, scene: Scene, world: CollisionWorld | None = None) -> tuple[bool, str]:
    """Re-run the planner's acceptance test on a saved result in ``scene``.

    As in :func:`varplan_pin.planner.plan`: :func:`~varplan_pin.metrics.verify_path`
    on the exact geometry of ``CollisionWorld(scene.robot, scene.obstacles)``
    (conservative advancement, steps of the result's ``check_step``), the
    joint limits, and both end errors (tool position error and end-condition
    residual) against the result's ``end_tolerance``. Options missing from
    the result are taken from the scene.

    Returns:
        ``(ok, reason)``: ``reason`` lists every failure, or summarises the
        check when it passes.
    """
    result, scene = load_result_for_scene(result, scene)
    options = _result_options(result, scene)
    robot = scene.robot
    world = world or CollisionWorld(robot, scene.obstacles)
    p = np.asarray(result.control_points, dtype=float)
    ver = verify_path(world, result.path, options.check_step, robot.lower, robot.upper)
    start_err = scene.start.position_error(robot, p[0])
    goal_err = scene.goal.position_error(robot, p[-1])
    h0 = float(np.linalg.norm(scene.start.residual(robot, p[0])))
    h1 = float(np.linalg.norm(scene.goal.residual(robot, p[-1])))
    end_err = max(start_err, goal_err, h0, h1)
    reasons = []
    if end_err > options.end_tolerance:
        reasons.append(
            f"end error {end_err:.3g} above {options.end_tolerance} "
            f"(start {max(start_err, h0):.3g}, goal {max(goal_err, h1):.3g})"
        )
    if not ver.collision_free:
        s, a, b = ver.first_collision
        reasons.append(
            f"collision at s={s:.3f} between {a} and {b} "
            f"({len(ver.colliding_s)} of {len(ver.s)} checked configurations)"
        )
    if not ver.within_limits:
        reasons.append("joint limits violated")
    if reasons:
        return False, "; ".join(reasons)
    return True, (
        f"verified in scene {scene.name!r}: {len(ver.s)} configurations checked, "
        f"min distance {float(np.min(ver.min_distance)):.4g} m, end error {end_err:.2e}"
    )


def _result_options(result: Result, scene: Scene) -> PlannerOptions:
    keys = ("check_step", "end_tolerance")
    saved = {k: v for k, v in (result.options or {}).items() if k in keys and v is not None}
    try:
        return scene.options.replace(**saved) if saved else scene.options
    except InputError as exc:
        raise InputError(f"bad saved option ({exc})", result.scene, "options") from None


# --------------------------------------------------------------- command
def parse_limits_option(text: str | None, option: str) -> float | list[float] | None:
    """A command-line limit: ``None``, one number (``"1.5"``) or one per joint (``"1,2,2"``)."""
    if text is None:
        return None
    try:
        values = [float(v) for v in str(text).split(",")]
    except ValueError:
        raise InputError(
            f"{text!r} is invalid; expected a number or comma-separated numbers", None, option
        ) from None
    return values[0] if len(values) == 1 else values


def retime_saved_result(
    result_json: str | Path,
    scene_yaml: str | Path,
    out: str | Path,
    fmt: str | None = None,
    *,
    method: str = "scale",
    rate_hz: float = DEFAULT_RATE_HZ,
    max_velocity: float | list[float] | None = None,
    max_acceleration: float | list[float] | None = None,
    verify: bool = True,
    plot: str | Path | None = None,
) -> tuple[int, str]:
    """Load, re-verify, time and export a saved result: the ``varplan time`` command.

    Returns:
        ``(exit_code, summary)``: 0 when written, 1 when the result fails
        :func:`reverify` (nothing is written). Bad input raises InputError.
    """
    from .timing import plot_trajectory, time_parameterize

    result, scene = load_result_for_scene(result_json, scene_yaml)
    lines = [f"result     {result_json} in scene {scene.name}"]
    if verify:
        ok, reason = reverify(result, scene)
        lines.append(f"verify     {'ok' if ok else 'FAILED'}: {reason}")
        if not ok:
            return 1, "\n".join(lines)
    traj = time_parameterize(result, scene.robot, max_velocity, max_acceleration, method)
    vel, acc = traj.limit_usage()
    lines.append(
        f"timing     {traj.method}: duration {traj.duration:.4f} s, peak velocity "
        f"{100 * vel.max():.1f}% and acceleration {100 * acc.max():.1f}% of the limits"
    )
    written = export(traj, out, fmt, rate_hz)
    lines.append(
        f"wrote      {written} ({len(traj.sample_times(rate_hz))} samples at {rate_hz:g} Hz)"
    )
    if plot:
        lines.append(f"wrote      {plot_trajectory(traj, plot)}")
    return 0, "\n".join(lines)
