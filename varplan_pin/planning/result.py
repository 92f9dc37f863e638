"""The result of a plan, its JSON form and its reconstruction as a path."""

from __future__ import annotations

import json
from collections.abc import Iterator, MutableMapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import read_text_file
from varplan_pin.core.jsonable import to_jsonable


@dataclass
class Metrics(MutableMapping):
    """Measures of a planned path; None where the result has no path.

    Also a mapping of the measures it has (``metrics["path_length"]``,
    ``metrics.get("l2_length")``, ``dict(metrics)``), the form of a result's
    JSON.

    Attributes:
        path_length: Total joint movement ``sum_j int |q_j'| ds`` [rad].
        optimal_length: Least total joint movement between the path's end
            configurations, ``sum_j |q_j(1) - q_j(0)|`` [rad] (monotonic optimum).
        l2_length: Euclidean arc length in joint space ``int |q'| ds`` [rad].
        curvature_max: Largest joint-space curvature (Eq. 13) [1/rad].
        curvature_mean: Mean joint-space curvature over 201 samples [1/rad].
        min_distance: Certified clearance [m]: a lower bound of every
            checked pair's exact distance (links and obstacles, links and
            links; meshes as meshes) over the whole continuous path.
        min_distance_sampled: The smallest exact distance [m] found at the
            checked configurations (the true minimum lies between the two).
        start_error: Tool position error at ``s = 0`` [m].
        goal_error: Tool position error at ``s = 1`` [m].
        action: The objective's action ``1/2 int q'^T W q' ds`` [rad^2].
        min_distance_profile: ``{"s": [...], "d": [...]}``: at each checked
            parameter, a certified lower bound of the smallest pair distance
            [m] (as tight as the check needed there).
        curvature_profile: ``{"s": [...], "kappa": [...]}`` [1/rad].
    """

    path_length: float | None = None
    optimal_length: float | None = None
    l2_length: float | None = None
    curvature_max: float | None = None
    curvature_mean: float | None = None
    min_distance: float | None = None
    min_distance_sampled: float | None = None
    start_error: float | None = None
    goal_error: float | None = None
    action: float | None = None
    min_distance_profile: dict[str, list[float]] | None = None
    curvature_profile: dict[str, list[float]] | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any] | Metrics | None) -> Metrics:
        """From the mapping form (unknown keys are errors)."""
        if isinstance(data, Metrics):
            return data
        names = {f.name for f in fields(cls)}
        unknown = set(data or {}) - names
        if unknown:
            raise KeyError(f"unknown metrics {sorted(unknown)}")
        return cls(**dict(data or {}))

    # Mapping view: the measures that are set.
    def __getitem__(self, key: str) -> Any:
        value = getattr(self, key, None) if key in self._names() else None
        if value is None:
            raise KeyError(key)
        return value

    def __setitem__(self, key: str, value: Any) -> None:
        if key not in self._names():
            raise KeyError(f"unknown metric {key!r}")
        setattr(self, key, value)

    def __delitem__(self, key: str) -> None:
        self[key]  # KeyError if unset
        setattr(self, key, None)

    def __iter__(self) -> Iterator[str]:
        return (name for name in self._names() if getattr(self, name) is not None)

    def __len__(self) -> int:
        return sum(1 for _ in self)

    @classmethod
    def _names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def to_dict(self) -> dict[str, Any]:
        return to_jsonable(dict(self))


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
        metrics: Path measures with their units (:class:`Metrics`; empty
            without a path).
        solver_stats: Iterations, evaluations, residuals, attempts.
        timing: ``total_s`` and its parts [s].
        seed: Seed used.
        options: The planner options used.
        scene_file: The scene planned in: its file (absolute path), or
            ``mbm:FAMILY:INDEX:GOAL`` for a MotionBenchMaker problem; empty
            for a scene built in Python.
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
    metrics: Metrics = field(default_factory=Metrics)
    solver_stats: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    seed: int = 0
    options: dict[str, Any] = field(default_factory=dict)
    scene_file: str = ""

    def __post_init__(self) -> None:
        # A mapping (a result's JSON form, dataclasses.replace).
        self.metrics = Metrics.from_dict(self.metrics)

    @property
    def path(self) -> BSplinePath:
        """The planned path ``q(s)``."""
        return BSplinePath(self.control_points, self.order)

    def trajectory(self, robot=None, **kwargs):
        """This path timed within joint limits.

        See :func:`varplan_pin.trajectory.timing.time_parameterize`.
        """
        # Imported on use: scipy.interpolate is slow to import.
        from varplan_pin.trajectory.timing import trajectory

        return trajectory(self, robot, **kwargs)

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["metrics"] = self.metrics.to_dict()
        return to_jsonable(data)

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=1, allow_nan=True)
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Result:
        """A result from its JSON form; non-finite or misshapen arrays are input errors."""
        values = dict(data)
        for key, ndim in (("control_points", 2), ("s", 1), ("samples", 2)):
            array = np.asarray(values[key], dtype=float)
            if array.size == 0:
                array = array.reshape((0,) * ndim)
            if array.ndim != ndim:
                raise InputError(f"expected a {ndim}-D array, got shape {array.shape}", field=key)
            bad = np.argwhere(~np.isfinite(array))
            if bad.size:
                index = tuple(int(i) for i in bad[0])
                raise InputError(f"non-finite value {array[index]} at {list(index)}", field=key)
            values[key] = array
        points = values["control_points"]
        if points.size and points.shape[1] != len(values["joint_names"]):
            raise InputError(
                f"{points.shape[1]} columns for {len(values['joint_names'])} joints",
                field="control_points",
            )
        return cls(**values)

    @classmethod
    def from_json(cls, path: str | Path) -> Result:
        """Read a result written by :meth:`to_json`."""
        text = read_text_file(path, "result")
        try:
            data = json.loads(text)
            return cls.from_dict(data)
        except InputError as exc:
            raise InputError(str(exc), source=str(path)) from None
        except (ValueError, TypeError, KeyError, AttributeError) as exc:
            raise InputError(f"not a varplan result JSON ({exc})", source=str(path)) from None
