"""Timed trajectories out: CSV, JSON and ROS 2 JointTrajectory.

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
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.files import atomic_output, write_text
from varplan_pin.trajectory.timing import Trajectory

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
    out = Path(path)
    rows = np.column_stack([times, q, qd, qdd])
    with atomic_output(out, "w", "the trajectory", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(csv_header(traj.joint_names))
        writer.writerows([f"{v:.17g}" for v in row] for row in rows)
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
    text = json.dumps(trajectory_samples(traj, rate_hz), indent=1)
    return write_text(path, text, "the trajectory")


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
    Parent folders are created; the file is written whole or not at all
    (:mod:`varplan_pin.core.files`). Returns the written path.

    Raises:
        InputError: A bad format or rate, or more than
            :data:`~varplan_pin.trajectory.timing.MAX_SAMPLES` samples.
        OutputError: ``path`` cannot be written (it is then unchanged).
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
    text = json.dumps(to_ros_joint_trajectory(traj, rate_hz), indent=1)
    return write_text(path, text, "the trajectory")
