"""Saved results back in: a result JSON against its scene, re-verified and re-timed.

:func:`load_result_for_scene` reads a result JSON and its scene YAML and checks
that they fit; :func:`reverify` re-runs the planner's acceptance test
(exact-geometry collision check, joint limits, end errors) so that a saved path
can be verified and re-timed without planning again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.options import PlannerOptions
from varplan_pin.geometry.verification import constraint_reasons, verify_path
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.result import Result
from varplan_pin.scene import Scene, load_scene
from varplan_pin.trajectory.export import DEFAULT_RATE_HZ, export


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
    # A path slightly outside the joint limits is for the verification to
    # report; one a whole joint range beyond them is not a path of this robot
    # (and its dense check would take hours).
    lo, hi = scene.robot.lower, scene.robot.upper
    span = np.where(np.isfinite(hi - lo), hi - lo, np.inf)
    far = np.argwhere((p < lo - span) | (p > hi + span))
    if far.size:
        i, j = (int(k) for k in far[0])
        raise InputError(
            f"{p[i, j]:.6g} at [{i}, {j}] is more than a joint range outside the limits "
            f"[{lo[j]:.6g}, {hi[j]:.6g}] of joint {names[j]!r}",
            source,
            "control_points",
        )
    return result, scene


def reverify(result: Result, scene: Scene, world: CollisionWorld | None = None) -> tuple[bool, str]:
    """Re-run the planner's acceptance test on a saved result in ``scene``.

    As in :meth:`varplan_pin.planning.Planner.plan`:
    :func:`~varplan_pin.geometry.verification.verify_path`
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
    ver = verify_path(
        world,
        result.path,
        options.check_step,
        robot.lower,
        robot.upper,
        path_constraints=scene.path_constraints,
    )
    start_err = scene.start.position_error(robot, p[0])
    goal_err = scene.goal.position_error(robot, p[-1])
    h0 = scene.start.error(robot, p[0])
    h1 = scene.goal.error(robot, p[-1])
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
    reasons += constraint_reasons(ver, scene.path_constraints, robot, result.path)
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
    from varplan_pin.trajectory.timing import plot_trajectory, time_parameterize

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
