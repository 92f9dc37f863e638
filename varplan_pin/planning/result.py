"""The result of a plan, its JSON form and its reconstruction as a path."""

from __future__ import annotations

import json
from collections.abc import Iterator, MutableMapping
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import (
    MAX_COORDINATE,
    FieldReader,
    as_finite_float,
    read_text_file,
    short_repr,
)
from varplan_pin.core.files import write_text
from varplan_pin.core.jsonable import to_jsonable
from varplan_pin.core.options import INTEGER_RANGES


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
        """The JSON text of this result; written to ``path`` (whole or not at all) if given.

        Raises:
            OutputError: ``path`` cannot be written; it is then unchanged.
        """
        text = json.dumps(self.to_dict(), indent=1, allow_nan=True)
        if path is not None:
            write_text(path, text, "the result")
        return text

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> Result:
        """A result from its JSON form, every field checked.

        Raises:
            InputError: A missing or unknown field, a value of the wrong type,
                a non-finite or misshapen array, an order outside [2, 10];
                naming ``source``, the field and the value.
        """
        return _checked_result(cls, data, FieldReader(source))

    @classmethod
    def from_json(cls, path: str | Path) -> Result:
        """Read a result written by :meth:`to_json` (see :meth:`from_dict`)."""
        text = read_text_file(path, "result")
        try:
            data = json.loads(text)
        except RecursionError:
            raise InputError("not a varplan result JSON (nested too deeply)", str(path)) from None
        except ValueError as exc:  # JSONDecodeError, or an integer of thousands of digits
            raise InputError(f"not a varplan result JSON ({exc})", source=str(path)) from None
        return cls.from_dict(data, source=str(path))


# ------------------------------------------------------------------ reading
_TEXT_FIELDS = ("reason", "scene", "solver", "scene_file")
_MAPPING_FIELDS = ("solver_stats", "timing", "options")


def _checked_array(r: FieldReader, value: Any, key: str, ndim: int) -> np.ndarray:
    """``value`` as a float array of ``ndim`` dimensions (an empty one reshaped) whose
    entries are finite and at most :data:`MAX_COORDINATE` in size (joint values
    [rad or m], parameters in [0, 1])."""
    if not isinstance(value, list):
        raise r.error(key, f"expected a list, got {short_repr(value)}")
    try:
        array = np.asarray(value, dtype=float)
    except (ValueError, TypeError, OverflowError):  # ragged, text, or 10**400
        where, item = _first_odd_entry(value, ndim)
        raise r.error(
            key, f"expected a {ndim}-D array of numbers; {short_repr(item)} at {where}"
        ) from None
    if array.size == 0:
        array = array.reshape((0,) * ndim)
    if array.ndim != ndim:
        raise r.error(key, f"expected a {ndim}-D array, got shape {array.shape}")
    bad = np.argwhere(~(np.abs(array) <= MAX_COORDINATE))  # NaN and inf included
    if bad.size:
        index = tuple(int(i) for i in bad[0])
        kind = "non-finite" if not np.isfinite(array[index]) else "out-of-range"
        raise r.error(key, f"{kind} value {array[index]} at {list(index)}")
    return array


def _first_odd_entry(value: list, ndim: int) -> tuple[list[int], Any]:
    """The index and value of the first entry of ``value`` that is not a float-range
    number in a regular ``ndim``-D nest (for messages)."""
    rows = value if ndim == 2 else [value]
    width = len(rows[0]) if ndim == 2 and rows and isinstance(rows[0], list) else None
    for i, row in enumerate(rows):
        if ndim == 2 and (not isinstance(row, list) or len(row) != width):
            return [i], row
        for j, item in enumerate(row):
            if (
                isinstance(item, bool)
                or as_finite_float(item) is None
                and not (isinstance(item, float))
            ):
                return ([i, j] if ndim == 2 else [j]), item
    return [], value


def _checked_metrics(r: FieldReader, value: Any) -> Metrics:
    names = set(Metrics._names())
    data = r.mapping(value if value is not None else {}, "metrics", names)
    for key, item in data.items():
        if item is None:
            continue
        if key.endswith("_profile"):
            profile = r.mapping(item, f"metrics.{key}", {"s", "d", "kappa"})
            for name, values in profile.items():
                _checked_numbers(r, values, f"metrics.{key}.{name}")
        elif isinstance(item, bool) or not isinstance(item, int | float):
            raise r.error(f"metrics.{key}", f"expected a number, got {short_repr(item)}")
        elif isinstance(item, int) and as_finite_float(item) is None:  # beyond float's range
            raise r.error(f"metrics.{key}", f"{short_repr(item)} is out of range")
    return Metrics(**{k: (float(v) if isinstance(v, int) else v) for k, v in data.items()})


def _checked_numbers(r: FieldReader, values: Any, where: str) -> None:
    if not isinstance(values, list) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in values
    ):
        raise r.error(where, f"expected a list of numbers, got {short_repr(values)}")


def _checked_result(cls, data: Any, r: FieldReader) -> Result:
    allowed = {f.name for f in fields(cls)}
    required = {
        f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING
    }
    values = dict(r.mapping(data, "", allowed, required))
    if not isinstance(values["found"], bool):
        raise r.error("found", f"expected true or false, got {short_repr(values['found'])}")
    for key in _TEXT_FIELDS:
        if not isinstance(values.get(key, ""), str):
            raise r.error(key, f"expected text, got {short_repr(values[key])}")
    for key in _MAPPING_FIELDS:
        if not isinstance(values.get(key, {}), dict):
            raise r.error(key, f"expected a mapping, got {short_repr(values[key])}")
    names = values["joint_names"]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise r.error("joint_names", f"expected a list of joint names, got {short_repr(names)}")
    low, high = INTEGER_RANGES["order"]
    order = values["order"]
    if isinstance(order, bool) or not isinstance(order, int) or not low <= order <= high:
        raise r.error(
            "order", f"{short_repr(order)} is invalid; expected an integer in [{low}, {high}]"
        )
    seed = values.get("seed", 0)
    low, high = INTEGER_RANGES["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or not low <= seed <= high:
        raise r.error(
            "seed", f"{short_repr(seed)} is invalid; expected an integer in [{low}, {high}]"
        )
    for key, ndim in (("control_points", 2), ("s", 1), ("samples", 2)):
        values[key] = _checked_array(r, values[key], key, ndim)
    points, samples = values["control_points"], values["samples"]
    if points.size and points.shape[1] != len(names):
        raise r.error("control_points", f"{points.shape[1]} columns for {len(names)} joints")
    if points.size and len(points) < order:
        raise r.error(
            "control_points", f"{len(points)} control points for a B-spline of order {order}"
        )
    if samples.size and samples.shape[1] != len(names):
        raise r.error("samples", f"{samples.shape[1]} columns for {len(names)} joints")
    if len(values["s"]) != len(samples):
        raise r.error("s", f"{len(values['s'])} parameters for {len(samples)} samples")
    timing = values.get("timing", {})
    for key, item in timing.items():
        number = as_finite_float(item) if isinstance(item, int | float) else None
        if number is None or number < 0:
            raise r.error(f"timing.{key}", f"expected a time >= 0 [s], got {short_repr(item)}")
    if timing and "total_s" not in timing:
        raise r.error("timing", "missing the total time total_s")
    attempts = values.get("solver_stats", {}).get("attempts", 0)
    if isinstance(attempts, bool) or not isinstance(attempts, int) or attempts < 0:
        raise r.error("solver_stats.attempts", f"expected a count >= 0, got {short_repr(attempts)}")
    values["metrics"] = _checked_metrics(r, values.get("metrics"))
    return cls(**values)
