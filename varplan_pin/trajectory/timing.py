"""Time parameterisation: from a path ``q(s)`` to a trajectory ``q(t)``.

A planned path ``q(s)``, ``s in [0, 1]``, says where the joints go, not when.
A time scaling ``s(t)``, ``t in [0, T]``, non-decreasing from ``s(0) = 0`` to
``s(T) = 1``, makes it a trajectory ``q(t) = q(s(t))`` with

* velocity ``q_dot = q'(s) s_dot``,
* acceleration ``q_ddot = q''(s) s_dot^2 + q'(s) s_ddot``,

(primes are derivatives in ``s``, dots in ``t``). :func:`time_parameterize`
chooses ``s(t)`` so that every joint stays within its velocity limit
``|q_dot_j| <= vmax_j`` [rad/s] and acceleration limit ``|q_ddot_j| <= amax_j``
[rad/s^2], starting and ending at rest. Two methods:

``"scale"`` (default, no extra dependency)
    The quintic profile ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = t / T``,
    which has zero velocity and acceleration at both ends. Velocities scale as
    ``1 / T`` and accelerations as ``1 / T^2``, so the smallest admissible
    duration is the closed form ``T = max(max_j V_j, sqrt(max_j A_j))``, with
    ``V_j`` and ``A_j`` the peak velocity and acceleration of joint ``j`` at
    ``T = 1`` divided by its limit, taken over a dense grid of ``tau``: the
    worst joint meets its limit exactly. Smooth (C2 in time), but not
    time-optimal.

``"toppra"`` (optional, ``pip install toppra``)
    Time-optimal path parameterisation by reachability analysis (Pham and
    Pham, IEEE T-RO 2018) with joint velocity and acceleration constraints, on
    the B-spline itself (wrapped as a toppra geometric path). ``s_ddot`` is
    constant between grid points (``s_dot^2`` linear in ``s``), so ``q(t)`` is
    exactly the planned path; accelerations jump at grid points (bang-bang).
    TOPP-RA imposes the constraints at its grid points only; the result is
    then checked on a grid 32 times finer and, if some joint exceeds a limit
    there, slowed down uniformly (``t -> c t``) until none does.

Defaults: the velocity limits are the robot model's ``velocityLimit`` (from the
URDF; generated DH robots have 2.0 rad/s); the acceleration limits are
``DEFAULT_ACCELERATION_FACTOR = 2`` times the velocity limits per second
(``amax_j = 2 vmax_j`` [rad/s^2], full speed in half a second).

Limits are checked on dense grids, not certified between grid points; the
excess there is of the order of the squared grid spacing (below 1e-6 relative
on the shipped scenes).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.errors import InputError, VarplanError
from varplan_pin.core.files import atomic_output


class PlannedPath(Protocol):
    """What timing needs of a planner's result (a :class:`~varplan_pin.planning.Result`).

    Spelled out here so that this layer, below the planner, does not import it.
    """

    found: bool
    reason: str
    scene: str
    order: int
    joint_names: list[str]
    control_points: np.ndarray

    @property
    def path(self) -> BSplinePath: ...


METHODS = ("scale", "toppra")
DEFAULT_ACCELERATION_FACTOR = 2.0
"""Default ``amax_j = DEFAULT_ACCELERATION_FACTOR * vmax_j`` [rad/s^2]."""
SCALE_GRID_POINTS = 20001
"""Points of the ``tau`` grid on which the ``"scale"`` method meets the limits."""
TOPPRA_GRID_SEGMENTS = 1000
"""Uniform segments of the TOPP-RA grid in ``s`` (the knots are added)."""
TOPPRA_CHECK_SUBDIVISION = 32
"""Each TOPP-RA segment is checked at this many equal time steps."""
#: Most samples a trajectory is exported with (duration x rate + 1): checked
#: before the samples are allocated. At the cap a 7-joint JSON export holds
#: about 100 MB of text.
MAX_SAMPLES = 200_000
TOPPRA_HINT = "pip install toppra (or pip install 'varplan_pin[timing]')"


class TimingError(VarplanError, RuntimeError):
    """The time parameterisation failed (e.g. TOPP-RA found no solution)."""


# ----------------------------------------------------------------- scalings
class TimeScaling(ABC):
    """A non-decreasing map ``s(t)`` from ``[0, duration]`` onto ``[0, 1]``.

    Outside ``[0, duration]`` the motion is at rest: ``s = 0`` before,
    ``s = 1`` after, derivatives zero.
    """

    duration: float

    @abstractmethod
    def __call__(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        """``s``, ``s_dot`` [1/s] or ``s_ddot`` [1/s^2] (``derivative`` 0, 1, 2) at ``t``."""


@dataclass(frozen=True)
class QuinticScaling(TimeScaling):
    """``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = t / duration``.

    Zero velocity and acceleration at both ends; the peak ``s_dot`` is
    ``15 / (8 duration)`` at mid-time.
    """

    duration: float

    @staticmethod
    def profile(tau: np.ndarray, derivative: int = 0) -> np.ndarray:
        """The profile and its derivatives in ``tau`` (for ``duration = 1``)."""
        tau = np.asarray(tau, dtype=float)
        if derivative == 0:
            return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
        if derivative == 1:
            return 30.0 * tau**2 * (1.0 - tau) ** 2
        if derivative == 2:
            return 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative}")

    def __call__(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        T = self.duration
        if T <= 0.0:
            return np.where(t >= 0.0, 1.0, 0.0) if derivative == 0 else np.zeros_like(t)
        inside = (t >= 0.0) & (t <= T)
        tau = np.clip(t / T, 0.0, 1.0)
        value = self.profile(tau, derivative) / T**derivative
        return value if derivative == 0 else np.where(inside, value, 0.0)


@dataclass(frozen=True)
class PiecewiseConstantAcceleration(TimeScaling):
    """``s(t)`` with constant ``s_ddot`` between grid points (TOPP-RA's output).

    Attributes:
        times: Times of the grid points [s], increasing from 0, shape (K+1,).
        s: Path parameters of the grid points, from 0 to 1, shape (K+1,).
        s_dot: Path velocities at the grid points [1/s], >= 0, shape (K+1,).
    """

    times: np.ndarray
    s: np.ndarray
    s_dot: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @property
    def s_ddot(self) -> np.ndarray:
        """Constant path acceleration of each segment [1/s^2], shape (K,)."""
        return np.diff(self.s_dot) / np.diff(self.times)

    def stretched(self, factor: float) -> PiecewiseConstantAcceleration:
        """The same motion ``factor`` times slower (``t -> factor t``)."""
        return PiecewiseConstantAcceleration(self.times * factor, self.s, self.s_dot / factor)

    def __call__(self, t: np.ndarray, derivative: int = 0) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        times = self.times
        i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
        tau = np.clip(t, 0.0, times[-1]) - times[i]
        u = self.s_ddot[i]
        if derivative == 0:
            return np.clip(self.s[i] + tau * (self.s_dot[i] + 0.5 * u * tau), 0.0, 1.0)
        inside = (t >= 0.0) & (t <= times[-1])
        if derivative == 1:
            return np.where(inside, np.maximum(self.s_dot[i] + u * tau, 0.0), 0.0)
        if derivative == 2:
            return np.where(inside, u, 0.0)
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative}")


# --------------------------------------------------------------- trajectory
@dataclass(frozen=True)
class Trajectory:
    """A timed joint trajectory ``q(t) = q(s(t))`` on ``t in [0, duration]``.

    Every evaluation method takes a time or an array of times [s]; a scalar
    gives shape (N,), an array of shape (S,) gives (S, N). Before ``t = 0``
    and after ``duration`` the robot rests at the path's ends.

    Attributes:
        path: The path ``q(s)``.
        scaling: The time scaling ``s(t)``.
        joint_names: Joint names, in the column order of every array.
        max_velocity: Velocity limits used [rad/s (m/s for prismatic joints)].
        max_acceleration: Acceleration limits used [rad/s^2 (m/s^2)].
        method: ``"scale"`` or ``"toppra"``.
        info: What limited the motion: ``limiting`` (``"velocity"`` or
            ``"acceleration"``), ``joint``, ``velocity_usage`` and
            ``acceleration_usage`` (peak / limit on the design grid),
            ``grid_points``, and for TOPP-RA ``stretch`` (the uniform
            slow-down after the fine check, 1.0 if none was needed).
    """

    path: BSplinePath
    scaling: TimeScaling
    joint_names: list[str]
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    method: str
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Total time [s]."""
        return float(self.scaling.duration)

    @property
    def num_joints(self) -> int:
        return self.path.num_joints

    def path_parameter(self, t: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """The mapping ``s(t)`` (``derivative=1``: ``s_dot`` [1/s], 2: ``s_ddot`` [1/s^2])."""
        return self.scaling(t, derivative)

    def positions(self, t: np.ndarray | float) -> np.ndarray:
        """Joint positions ``q(s(t))`` [rad or m]."""
        return self.path(self.scaling(t, 0))

    def velocities(self, t: np.ndarray | float) -> np.ndarray:
        """Joint velocities ``q'(s) s_dot`` [rad/s or m/s]."""
        s, sd = self.scaling(t, 0), self.scaling(t, 1)
        return self.path(s, 1) * np.asarray(sd)[..., None] + 0.0  # no -0.0

    def accelerations(self, t: np.ndarray | float) -> np.ndarray:
        """Joint accelerations ``q''(s) s_dot^2 + q'(s) s_ddot`` [rad/s^2 or m/s^2]."""
        s, sd, sdd = self.scaling(t, 0), self.scaling(t, 1), self.scaling(t, 2)
        sd, sdd = np.asarray(sd)[..., None], np.asarray(sdd)[..., None]
        return self.path(s, 2) * sd**2 + self.path(s, 1) * sdd + 0.0

    def sample_times(self, rate_hz: float) -> np.ndarray:
        """Times ``0, 1/rate, 2/rate, ...`` and ``duration`` last (the last step may be shorter).

        A regular time less than 1 microsecond before ``duration`` is dropped,
        so the times are strictly increasing by at least that much.
        """
        rate = _positive_number(rate_hz, "rate_hz")
        T = self.duration
        wanted = T * rate + 1.0  # checked before anything is allocated
        if not wanted <= MAX_SAMPLES:
            raise InputError(
                f"{T:.6g} s sampled at {rate:g} Hz gives {wanted:.4g} samples; at most "
                f"{MAX_SAMPLES} are written: lower the rate or raise the velocity limits",
                None,
                "rate_hz",
            )
        count = int(np.floor(T * rate + 1e-9)) + 1
        times = np.arange(count) / rate
        times = times[times < T - 1e-6]
        return np.append(times, T)

    def sample(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(times, q, qd, qdd)`` at a fixed control rate (see :meth:`sample_times`).

        Shapes (S,), (S, N), (S, N), (S, N); the last sample is at ``duration``.
        """
        times = self.sample_times(rate_hz)
        return times, self.positions(times), self.velocities(times), self.accelerations(times)

    def limit_usage(self, num_samples: int = 2001) -> tuple[np.ndarray, np.ndarray]:
        """Peak ``|qd_j| / vmax_j`` and ``|qdd_j| / amax_j`` per joint on uniform times."""
        t = np.linspace(0.0, self.duration, num_samples)
        vel = np.max(np.abs(self.velocities(t)), axis=0) / self.max_velocity
        acc = np.max(np.abs(self.accelerations(t)), axis=0) / self.max_acceleration
        return vel, acc


# ------------------------------------------------------------------ public
def time_parameterize(
    result_or_path: PlannedPath | BSplinePath,
    robot: Any = None,
    max_velocity: float | np.ndarray | None = None,
    max_acceleration: float | np.ndarray | None = None,
    method: str = "scale",
    *,
    joint_names: list[str] | None = None,
    grid_points: int | None = None,
) -> Trajectory:
    """Time a planned path within joint velocity and acceleration limits, rest to rest.

    Args:
        result_or_path: A :class:`~varplan_pin.planning.result.Result` (with control
            points) or a :class:`~varplan_pin.core.bspline.BSplinePath`.
        robot: The :class:`~varplan_pin.robots.robot.Robot`; its model's
            ``velocityLimit`` is the default ``max_velocity`` and its joint
            names must match the result's. Optional if ``max_velocity`` is given.
        max_velocity: Per-joint velocity limits [rad/s], one number for all
            joints or one per joint, each finite and > 0.
        max_acceleration: Per-joint acceleration limits [rad/s^2], same form;
            default ``DEFAULT_ACCELERATION_FACTOR * max_velocity``.
        method: ``"scale"`` (quintic time scaling, closed-form duration) or
            ``"toppra"`` (time-optimal; needs the optional ``toppra`` package).
        joint_names: Names for a bare path without a robot (default
            ``joint1``, ``joint2``, ...).
        grid_points: Design grid size: ``tau`` points for ``"scale"``
            (default :data:`SCALE_GRID_POINTS`), ``s`` segments for
            ``"toppra"`` (default :data:`TOPPRA_GRID_SEGMENTS`).

    Returns:
        The :class:`Trajectory`. The path is not re-verified here (see
        :func:`varplan_pin.trajectory.export.reverify`).

    Raises:
        InputError: A bad argument (named with its value), or ``toppra``
            requested but not installed.
        TimingError: TOPP-RA found no parameterisation.
    """
    path, names = _path_and_names(result_or_path, robot, joint_names)
    if max_velocity is None:
        vmax = _robot_velocity_limits(robot, names)
    else:
        vmax = _limits(max_velocity, "max_velocity", names)
    if max_acceleration is None:
        amax = DEFAULT_ACCELERATION_FACTOR * vmax
    else:
        amax = _limits(max_acceleration, "max_acceleration", names)
    if method not in METHODS:
        raise InputError(
            f"{method!r} is not a method; expected one of {list(METHODS)}", None, "method"
        )
    if grid_points is not None:
        low = 3 if method == "scale" else 1
        integer = isinstance(grid_points, int | np.integer) and not isinstance(grid_points, bool)
        if not integer or grid_points < low:
            raise InputError(
                f"{grid_points!r} is invalid; expected an integer >= {low}", None, "grid_points"
            )
    toppra = _import_toppra() if method == "toppra" else None
    if _is_static(path):
        return _static(path, names, vmax, amax, method)
    if toppra is not None:
        segments = grid_points or TOPPRA_GRID_SEGMENTS
        scaling, info = _toppra_scaling(toppra, path, vmax, amax, segments)
    else:
        scaling, info = _quintic_scaling(path, vmax, amax, grid_points or SCALE_GRID_POINTS)
    if "joint_index" in info:
        info["joint"] = names[info.pop("joint_index")]
    return Trajectory(path, scaling, list(names), vmax, amax, method, info)


def trajectory(result: PlannedPath, robot: Any = None, **kwargs) -> Trajectory:
    """``Result.trajectory(robot, ...)``: :func:`time_parameterize` of a result."""
    if not _is_result(result):
        raise InputError(f"expected a Result, got {type(result).__name__}", None, "result")
    return time_parameterize(result, robot, **kwargs)


# ------------------------------------------------------------------ methods
def _quintic_scaling(
    path: BSplinePath, vmax: np.ndarray, amax: np.ndarray, grid_points: int
) -> tuple[QuinticScaling, dict]:
    tau = np.linspace(0.0, 1.0, grid_points)
    s = QuinticScaling.profile(tau, 0)
    s1, s2 = QuinticScaling.profile(tau, 1), QuinticScaling.profile(tau, 2)
    d1, d2 = path(s, 1), path(s, 2)
    # Velocity and acceleration for T = 1; they scale as 1/T and 1/T^2.
    v_ratio = np.max(np.abs(d1 * s1[:, None]), axis=0) / vmax
    a_ratio = np.max(np.abs(d2 * s1[:, None] ** 2 + d1 * s2[:, None]), axis=0) / amax
    t_vel, t_acc = float(np.max(v_ratio)), float(np.sqrt(np.max(a_ratio)))
    duration = max(t_vel, t_acc)
    info: dict[str, Any] = {"grid_points": grid_points}
    if duration > 0:
        by_velocity = t_vel >= t_acc
        info["limiting"] = "velocity" if by_velocity else "acceleration"
        info["joint_index"] = int(np.argmax(v_ratio if by_velocity else a_ratio))
        info["velocity_usage"] = float(t_vel / duration)
        info["acceleration_usage"] = float(t_acc**2 / duration**2)
    return QuinticScaling(duration), info


def _toppra_scaling(
    toppra, path: BSplinePath, vmax: np.ndarray, amax: np.ndarray, segments: int
) -> tuple[PiecewiseConstantAcceleration, dict]:
    from toppra import algorithm, constraint

    gridpoints = _toppra_gridpoints(path, segments)
    constraints = [
        constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax])),
        constraint.JointAccelerationConstraint(
            np.column_stack([-amax, amax]),
            discretization_scheme=constraint.DiscretizationType.Interpolation,
        ),
    ]
    instance = algorithm.TOPPRA(
        constraints,
        _ToppraPath.make(toppra, path),
        gridpoints=gridpoints,
        solver_wrapper="seidel",
    )
    _, sd, _ = instance.compute_parameterization(0.0, 0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        raise TimingError(
            f"TOPP-RA found no parameterisation ({instance.problem_data.return_code}); "
            "try method='scale'"
        )
    sd = np.maximum(np.asarray(sd, dtype=float), 0.0)
    sd[0] = sd[-1] = 0.0
    mean = 0.5 * (sd[1:] + sd[:-1])
    if np.any(mean <= 0.0):
        raise TimingError("TOPP-RA returned a parameterisation that stops inside the path")
    times = np.concatenate([[0.0], np.cumsum(np.diff(gridpoints) / mean)])
    scaling = PiecewiseConstantAcceleration(times, gridpoints, sd)
    v_peak, a_peak = _segment_peaks(path, scaling, TOPPRA_CHECK_SUBDIVISION)
    v_ratio, a_ratio = v_peak / vmax, a_peak / amax
    stretch = max(1.0, float(np.max(v_ratio)), float(np.sqrt(np.max(a_ratio))))
    if stretch > 1.0:
        scaling = scaling.stretched(stretch)
        v_ratio, a_ratio = v_ratio / stretch, a_ratio / stretch**2
    by_velocity = np.max(v_ratio) >= np.max(a_ratio)
    info = {
        "grid_points": len(gridpoints),
        "stretch": stretch,
        "limiting": "velocity" if by_velocity else "acceleration",
        "joint_index": int(np.argmax(v_ratio if by_velocity else a_ratio)),
        "velocity_usage": float(np.max(v_ratio)),
        "acceleration_usage": float(np.max(a_ratio)),
    }
    return scaling, info


def _toppra_gridpoints(path: BSplinePath, segments: int) -> np.ndarray:
    """Uniform grid on [0, 1] plus the knots (where ``q''`` may kink or jump)."""
    grid = np.unique(np.concatenate([np.linspace(0.0, 1.0, segments + 1), path.knots]))
    keep = np.concatenate([[True], np.diff(grid) > 1e-9])
    grid = grid[keep]
    grid[-1] = 1.0
    return grid


def _segment_peaks(
    path: BSplinePath, scaling: PiecewiseConstantAcceleration, subdivision: int
) -> tuple[np.ndarray, np.ndarray]:
    """Peak |velocity| and |acceleration| per joint, each segment at equal time steps."""
    dt = np.diff(scaling.times)
    u = scaling.s_ddot
    frac = np.linspace(0.0, 1.0, subdivision + 1)
    tau = dt[:, None] * frac[None, :]  # (K, m+1): both ends of every segment
    s = scaling.s[:-1, None] + tau * (scaling.s_dot[:-1, None] + 0.5 * u[:, None] * tau)
    sd = np.maximum(scaling.s_dot[:-1, None] + u[:, None] * tau, 0.0)
    s, sd = np.clip(s.ravel(), 0.0, 1.0), sd.ravel()
    sdd = np.repeat(u, subdivision + 1)
    d1, d2 = path(s, 1), path(s, 2)
    vel = np.max(np.abs(d1 * sd[:, None]), axis=0)
    acc = np.max(np.abs(d2 * sd[:, None] ** 2 + d1 * sdd[:, None]), axis=0)
    return vel, acc


class _ToppraPath:
    """The B-spline as a ``toppra.interpolator.AbstractGeometricPath`` (built lazily)."""

    _cls = None

    @classmethod
    def make(cls, toppra, path: BSplinePath):
        if cls._cls is None:

            class BSplineGeometricPath(toppra.interpolator.AbstractGeometricPath):
                def __init__(self, spline: BSplinePath):
                    self.spline = spline

                def __call__(self, path_positions, order: int = 0):
                    return self.spline(path_positions, order)

                @property
                def dof(self) -> int:
                    return self.spline.num_joints

                @property
                def path_interval(self) -> np.ndarray:
                    return np.array([0.0, 1.0])

            cls._cls = BSplineGeometricPath
        return cls._cls(path)


def _import_toppra():
    try:
        import toppra
    except ImportError:
        raise InputError(
            f"method 'toppra' needs the optional package toppra, which is not installed: "
            f"{TOPPRA_HINT}; or use method='scale'",
            None,
            "method",
        ) from None
    return toppra


# [rad or m] Control points spread less than this in every joint: a path at
# rest. Motion at the level of rounding noise has no meaningful derivatives
# (hypothesis found control points 0.1 apart by a few ulps, whose timing
# was set by the noise), and no robot resolves it.
STATIC_TOLERANCE = 1e-12


def _is_static(path: BSplinePath) -> bool:
    return bool(np.all(np.ptp(path.control_points, axis=0) <= STATIC_TOLERANCE))


def _static(path, names, vmax, amax, method) -> Trajectory:
    """A path that does not move: zero duration."""
    return Trajectory(path, QuinticScaling(0.0), list(names), vmax, amax, method, {})


# ----------------------------------------------------------------- checking
def _is_result(value: Any) -> bool:
    """Whether ``value`` has a result's path fields (this layer sits below the
    planner's :class:`~varplan_pin.planning.Result` and does not import it)."""
    return all(hasattr(value, name) for name in ("control_points", "order", "joint_names", "found"))


def _path_and_names(
    result_or_path: Any, robot: Any, joint_names: list[str] | None
) -> tuple[BSplinePath, list[str]]:
    if _is_result(result_or_path):
        result = result_or_path
        if result.control_points.size == 0:
            raise InputError(
                f"the result has no path (found={result.found}, reason {result.reason!r})",
                result.scene,
                "control_points",
            )
        path, names = result.path, list(result.joint_names)
        if len(names) != path.num_joints:
            raise InputError(
                f"{len(names)} joint names for {path.num_joints} joints",
                result.scene,
                "joint_names",
            )
    elif isinstance(result_or_path, BSplinePath):
        path = result_or_path
        names = None
    else:
        raise InputError(
            f"expected a Result or a BSplinePath, got {type(result_or_path).__name__}",
            None,
            "result_or_path",
        )
    if robot is not None:
        robot_names = list(robot.joint_names)
        if robot.num_joints != path.num_joints:
            raise InputError(
                f"robot {robot.name!r} has {robot.num_joints} joints, the path {path.num_joints}",
                None,
                "robot",
            )
        if names is not None and names != robot_names:
            raise InputError(
                f"the result's joints {names} are not the robot's {robot_names}", None, "robot"
            )
        names = robot_names
    if names is None:
        names = (
            list(joint_names)
            if joint_names is not None
            else [f"joint{i + 1}" for i in range(path.num_joints)]
        )
        if len(names) != path.num_joints:
            raise InputError(
                f"{len(names)} names for {path.num_joints} joints: {names}", None, "joint_names"
            )
    return path, names


def _limits(value: Any, name: str, names: list[str]) -> np.ndarray:
    """Per-joint limits from one number or one per joint, each finite and > 0."""
    n = len(names)
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            f"{value!r} is invalid; expected a number or {n} numbers (one per joint)", None, name
        ) from None
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise InputError(
            f"expected one number or {n} (one per joint {names}), got {np.shape(value)} "
            f"values: {value!r}",
            None,
            name,
        )
    bad = np.flatnonzero(~(np.isfinite(array) & (array > 0.0)))
    if bad.size:
        j = int(bad[0])
        raise InputError(
            f"{float(array[j])!r} for joint {names[j]!r} is invalid; expected a finite number > 0",
            None,
            f"{name}[{j}]",
        )
    return array


def _robot_velocity_limits(robot: Any, names: list[str]) -> np.ndarray:
    if robot is None:
        raise InputError(
            "no velocity limits: give max_velocity or a robot whose model has velocityLimit",
            None,
            "max_velocity",
        )
    limits = np.asarray(robot.model.velocityLimit, dtype=float).copy()
    bad = np.flatnonzero(~(np.isfinite(limits) & (limits > 0.0)))
    if bad.size:
        j = int(bad[0])
        raise InputError(
            f"the URDF gives joint {names[j]!r} the velocity limit {float(limits[j])!r}; "
            "pass max_velocity explicitly",
            robot.name,
            "robot.model.velocityLimit",
        )
    return limits


def _positive_number(value: Any, name: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(
            f"{value!r} is invalid; expected a finite number > 0", None, name
        ) from None
    if isinstance(value, bool) or not (np.isfinite(number) and number > 0):
        raise InputError(f"{value!r} is invalid; expected a finite number > 0", None, name)
    return number


# ------------------------------------------------------------------ figure
def plot_trajectory(
    traj: Trajectory | list[Trajectory],
    path_png: str | Path,
    max_velocity: float | np.ndarray | None = None,
    *,
    show_acceleration: bool = False,
    title: str | None = None,
) -> Path:
    """Draw positions and velocities against time, velocity limits dashed; write a PNG.

    Matplotlib's Agg canvas is used directly (no pyplot, no global backend).

    Args:
        traj: One trajectory, or several (e.g. ``scale`` and ``toppra``) drawn
            in columns side by side, rows sharing their axis.
        path_png: Output file (parent folders are created).
        max_velocity: Limits to draw [rad/s], one number or one per joint;
            default each trajectory's own ``max_velocity``.
        show_acceleration: Add a third row with the accelerations and their
            limits (``max_acceleration``) dashed.
        title: Figure title (default: none).

    Returns:
        The written path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    trajs = [traj] if isinstance(traj, Trajectory) else list(traj)
    if not trajs or not all(isinstance(tr, Trajectory) for tr in trajs):
        raise InputError("expected a Trajectory or a list of them", None, "traj")
    rows = 3 if show_acceleration else 2
    fig = Figure(figsize=(4.6 * len(trajs) + 1.4, 2.9 * rows + 0.4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, len(trajs), squeeze=False, sharex="col", sharey="row")
    for col, tr in enumerate(trajs):
        vmax = (
            tr.max_velocity
            if max_velocity is None
            else _limits(max_velocity, "max_velocity", tr.joint_names)
        )
        t = np.linspace(0.0, tr.duration, 1001)
        series = [tr.positions(t), tr.velocities(t)]
        limits = [None, (vmax, "velocity limit")]
        labels = ["position [rad]", "velocity [rad/s]"]
        if show_acceleration:
            series.append(tr.accelerations(t))
            limits.append((tr.max_acceleration, "acceleration limit"))
            labels.append("acceleration [rad/s$^2$]")
        for row, (values, limit, label) in enumerate(zip(series, limits, labels, strict=True)):
            ax = axes[row, col]
            for j, name in enumerate(tr.joint_names):
                ax.plot(t, values[:, j], color=f"C{j % 10}", lw=1.4, label=name)
            if limit is not None:
                _limit_lines(ax, *limit)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[0, col].set_title(f"{tr.method}: T = {tr.duration:.3f} s")
        axes[-1, col].set_xlabel("time [s]")
    for row in range(rows):
        handles, names = axes[row, -1].get_legend_handles_labels()
        if row > 0:  # joints are named in the first row's legend
            keep = [i for i, n in enumerate(names) if n.endswith("limit")]
            handles, names = [handles[i] for i in keep], [names[i] for i in keep]
        axes[row, -1].legend(
            handles, names, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize="small"
        )
    if title:
        fig.suptitle(title)
    out = Path(path_png)
    suffix = out.suffix.lstrip(".").lower()
    fmt = suffix if suffix in fig.canvas.get_supported_filetypes() else "png"
    with atomic_output(out, "wb", "the plot") as stream:
        fig.savefig(stream, dpi=110, format=fmt)
    return out


def _limit_lines(ax, limits: np.ndarray, label: str) -> None:
    """Dashed +-limit lines: black if all joints share the limit, else in joint colours."""
    same = bool(np.all(limits == limits[0]))
    for j in range(1) if same else range(len(limits)):
        color = "k" if same else f"C{j % 10}"
        for sign in (1.0, -1.0):
            text = label if j == 0 and sign > 0 else None
            ax.axhline(sign * limits[j], color=color, ls="--", lw=1.0, label=text)
