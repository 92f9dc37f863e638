"""Saved results back in: a result JSON against its scene, re-verified and re-timed.

:func:`load_result_for_scene` reads a result JSON and its scene YAML and checks
that they fit; :func:`reverify` re-runs the planner's acceptance test
(exact-geometry collision check, joint limits, end errors) so that a saved path
can be verified and re-timed without planning again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.options import MIN_GAP, PlannerOptions
from varplan_pin.geometry.verification import (
    Clearance,
    certify_clearance,
    clearance_words,
    constraint_reasons,
    verify_path,
)
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.result import Result
from varplan_pin.scene import Scene, load_scene
from varplan_pin.trajectory.export import DEFAULT_RATE_HZ, export

DEFAULT_OPTIONS = PlannerOptions()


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


@dataclass(frozen=True)
class VerifierTolerances:
    """What a saved path is held to: the verifier's own figures, never the file's.

    A result file is data to be checked, so nothing in it may loosen its
    check. The defaults are the planner's defaults; a caller (the CLI's
    flags) may choose others explicitly.

    Attributes:
        check_step: Largest joint step [rad] between the first checked
            configurations (the certification refines between them).
        end_tolerance: Largest end error accepted [m] (tool position error
            and end-condition residual at both ends).
        safety_margin: Gap [m] every checked pair must keep over the whole
            path; 0 asks for a gap above 1e-5 m, as the planner does.
    """

    check_step: float = DEFAULT_OPTIONS.check_step
    end_tolerance: float = DEFAULT_OPTIONS.end_tolerance
    safety_margin: float = DEFAULT_OPTIONS.safety_margin

    def __post_init__(self) -> None:
        # The planner's option checks, each error naming the flag that sets it.
        for name in ("check_step", "end_tolerance", "safety_margin"):
            value = getattr(self, name)
            try:
                DEFAULT_OPTIONS.replace(**{name: value})
            except InputError as exc:
                expected = str(exc).rpartition("expected ")[2]
                flag = "--" + name.replace("_", "-")
                raise InputError(f"{value!r} is invalid; expected {expected}", field=flag) from None


@dataclass(frozen=True)
class Reverification:
    """The outcome of :func:`reverify_result`.

    Attributes:
        ok: Whether the path passes.
        reason: Every failure, or a summary of the check when it passes.
        clearance: The path's clearance (when collision-free), the figures
            ``varplan plan`` reports for the same path.
    """

    ok: bool
    reason: str
    clearance: Clearance | None = None


def reverify(
    result: Result,
    scene: Scene,
    world: CollisionWorld | None = None,
    tolerances: VerifierTolerances | None = None,
) -> tuple[bool, str]:
    """:func:`reverify_result` as ``(ok, reason)``."""
    outcome = reverify_result(result, scene, world, tolerances)
    return outcome.ok, outcome.reason


def reverify_result(
    result: Result,
    scene: Scene,
    world: CollisionWorld | None = None,
    tolerances: VerifierTolerances | None = None,
) -> Reverification:
    """Re-run the planner's acceptance test on a saved result in ``scene``.

    As in :meth:`varplan_pin.planning.Planner.plan`:
    :func:`~varplan_pin.geometry.verification.verify_path` on the exact
    geometry of ``CollisionWorld(scene.robot, scene.obstacles)`` over the
    whole continuous path, the joint limits on the control points (which
    bound the whole path), the scene's path constraints, and both end errors
    (tool position error and end-condition residual). The tolerances are
    ``tolerances`` (the verifier's defaults when None), never the result's
    own options: a file cannot loosen its own check.

    Returns:
        The outcome, with the clearance figures of a collision-free path.
    """
    result, scene = load_result_for_scene(result, scene)
    tolerances = tolerances or VerifierTolerances()
    robot = scene.robot
    world = world or CollisionWorld(robot, scene.obstacles)
    p = np.asarray(result.control_points, dtype=float)
    path = result.path
    ver = verify_path(
        world,
        path,
        tolerances.check_step,
        robot.lower,
        robot.upper,
        min_clearance=max(MIN_GAP, tolerances.safety_margin),
        path_constraints=scene.path_constraints,
    )
    start_err = scene.start.position_error(robot, p[0])
    goal_err = scene.goal.position_error(robot, p[-1])
    h0 = scene.start.error(robot, p[0])
    h1 = scene.goal.error(robot, p[-1])
    end_err = max(start_err, goal_err, h0, h1)
    reasons = []
    if not np.isfinite(end_err) or end_err > tolerances.end_tolerance:
        reasons.append(
            f"end error {end_err:.3g} m above {tolerances.end_tolerance:g} m "
            f"(start {max(start_err, h0):.3g}, goal {max(goal_err, h1):.3g})"
        )
    if not ver.collision_free:
        reasons.append(
            f"{ver.collision_reason()} "
            f"({len(ver.colliding_s)} of {len(ver.s)} checked configurations)"
        )
    if not ver.within_limits:
        reasons.append(_limits_reason(p, robot))
    reasons += constraint_reasons(ver, scene.path_constraints, robot, path)
    if reasons:
        return Reverification(False, "; ".join(reasons))
    clearance = certify_clearance(world, path)
    return Reverification(
        True,
        f"verified in scene {scene.name!r}: {len(ver.s)} configurations checked, "
        f"{clearance_words(clearance.certified, clearance.sampled)}, end error {end_err:.2e} m",
        clearance,
    )


def _limits_reason(control_points: np.ndarray, robot) -> str:
    """Which joint's control points leave its limits, and by how much."""
    over = np.maximum(control_points - robot.upper, robot.lower - control_points)
    j = int(np.argmax(np.max(over, axis=0)))
    return (
        f"joint limits violated: joint {robot.joint_names[j]!r} reaches "
        f"{float(control_points[np.argmax(over[:, j]), j]):.4g} outside "
        f"[{robot.lower[j]:.4g}, {robot.upper[j]:.4g}] (control points bound the whole path)"
    )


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
    tolerances: VerifierTolerances | None = None,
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
        ok, reason = reverify(result, scene, tolerances=tolerances)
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
