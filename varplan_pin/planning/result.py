"""The result of a plan, its JSON form and its reconstruction as a path."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.errors import InputError


@dataclass
class Result:
    """Outcome of :func:`varplan_pin.plan`.

    A result is ``found`` only if the dense exact-geometry check found no
    collision, the path respects the joint limits and both end errors are
    below ``options.end_tolerance``.

    Attributes:
        found: Whether a verified path was found.
        reason: Why not (empty when found), or a note on success.
        scene: Scene name.
        solver: Backend name.
        joint_names: Names of the planned joints, in order.
        order: B-spline order.
        control_points: (n+1, N) control configurations [rad or m].
        s: Parameters of the dense check samples.
        samples: Dense joint configurations (the checked ones), (S, N).
        metrics: Path measures (``path_length`` [rad], ``optimal_length``
            [rad], ``l2_length`` [rad], ``curvature_max``, ``curvature_mean``,
            ``min_distance`` [m], ``start_error``, ``goal_error`` [m], and the
            profiles ``min_distance_profile`` and ``curvature_profile``).
        solver_stats: Iterations, evaluations, residuals, attempts.
        timing: ``total_s`` and its parts [s].
        seed: Seed used.
        options: The planner options used.
        scene_file: The scene file planned in (absolute path), if any.
    """

    found: bool
    reason: str
    scene: str
    solver: str
    joint_names: list[str]
    order: int
    control_points: np.ndarray
    s: np.ndarray
    samples: np.ndarray
    metrics: dict[str, Any] = field(default_factory=dict)
    solver_stats: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    seed: int = 0
    options: dict[str, Any] = field(default_factory=dict)
    scene_file: str = ""

    @property
    def path(self) -> BSplinePath:
        """The planned path ``q(s)``."""
        return BSplinePath(self.control_points, self.order)

    def trajectory(self, robot=None, **kwargs):
        """This path timed within joint limits: :func:`varplan_pin.timing.time_parameterize`."""
        from varplan_pin.trajectory.timing import trajectory

        return trajectory(self, robot, **kwargs)

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        return _jsonable(data)

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=1, allow_nan=True)
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Result:
        values = dict(data)
        for key in ("control_points", "s", "samples"):
            values[key] = np.asarray(values[key], dtype=float)
        return cls(**values)

    @classmethod
    def from_json(cls, path: str | Path) -> Result:
        """Read a result written by :meth:`to_json`."""
        try:
            data = json.loads(Path(path).read_text())
            return cls.from_dict(data)
        except OSError as exc:
            raise InputError(f"cannot read result ({exc.strerror})", source=str(path)) from None
        except (ValueError, TypeError, KeyError) as exc:
            raise InputError(f"not a varplan result JSON ({exc})", source=str(path)) from None


def _jsonable(value: Any, nonfinite_as_none: bool = False) -> Any:
    """``value`` with numpy types turned into Python ones (and NaN / inf into None if asked)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v, nonfinite_as_none) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v, nonfinite_as_none) for v in value]
    if isinstance(value, np.ndarray | np.generic):
        plain = value.tolist()
        return _jsonable(plain, True) if nonfinite_as_none else plain
    if nonfinite_as_none and isinstance(value, float) and not np.isfinite(value):
        return None
    return value
