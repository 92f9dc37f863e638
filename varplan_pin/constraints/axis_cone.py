"""A tool axis kept within a cone along the whole path (carry a glass upright)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from varplan_pin.constraints.base import PathConstraint
from varplan_pin.core.fields import axis_from_data
from varplan_pin.ends import Region
from varplan_pin.ends.region import skew

if TYPE_CHECKING:
    from varplan_pin.core.fields import FieldReader
    from varplan_pin.ends import EndCondition
    from varplan_pin.robots.robot import Robot

DEFAULT_TOLERANCE = np.radians(0.5)  # [rad] accepted past the half-angle by the verification


@dataclass(frozen=True)
class AxisCone(PathConstraint):
    """The tool's ``axis`` within ``half_angle`` of the world ``direction``.

    ``g(q) = cos(half_angle) - v . b``, with ``v`` the tool axis and ``b`` the
    direction in the world frame (unit vectors): ``g <= 0`` exactly inside
    the cone, and smooth everywhere. The verification accepts tilts up to
    ``half_angle + tolerance``. The margin ``v . b - cos(half_angle +
    tolerance)`` changes along the path at most as fast as the tool axis
    turns, ``|d(v . b)/ds| <= |omega| <= sum_j |dq_j/ds|`` (unit joint axes;
    prismatic joints turn nothing, and counting them keeps the bound valid).

    Attributes:
        axis: Unit axis in the tool frame.
        direction: Unit direction in the world frame.
        half_angle: Largest angle between them [rad], in (0, pi].
        tolerance: Accepted excess of the verification [rad], >= 0.
    """

    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    half_angle: float = np.radians(10.0)
    tolerance: float = DEFAULT_TOLERANCE
    _a: np.ndarray = field(init=False, repr=False, compare=False)
    _b: np.ndarray = field(init=False, repr=False, compare=False)
    key = "axis_cone"

    def __post_init__(self) -> None:
        for name, slot in (("axis", "_a"), ("direction", "_b")):
            v = np.asarray(getattr(self, name), dtype=float)
            n = float(np.linalg.norm(v)) if v.shape == (3,) else 0.0
            if not (np.isfinite(n) and n > 1e-9):
                raise ValueError(f"{name} must be a nonzero finite 3-vector, got {v!r}")
            object.__setattr__(self, slot, v / n)
        if not 0.0 < self.half_angle <= np.pi:
            raise ValueError(f"half_angle must be in (0, pi], got {self.half_angle!r}")
        if not (np.isfinite(self.tolerance) and self.tolerance >= 0):
            raise ValueError(f"tolerance must be >= 0, got {self.tolerance!r}")

    def values_and_gradients(self, robot: Robot, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        g = np.empty(len(qs))
        grads = np.empty((len(qs), robot.num_joints))
        limit = np.cos(self.half_angle)
        for i, q in enumerate(qs):
            jac = robot.tool_jacobian(q)  # angular rows [world]
            rotation = robot.data.oMf[robot.tool_frame_id].rotation
            v = rotation @ self._a
            g[i] = limit - v @ self._b
            # dv/dq = -[v]x J_w, so dg/dq = b^T [v]x J_w.
            grads[i] = self._b @ skew(v) @ jac[3:]
        return g, grads

    @property
    def tolerance_margin(self) -> float:
        return float(np.cos(self.half_angle) - np.cos(min(self.half_angle + self.tolerance, np.pi)))

    def rate_bound(self, robot: Robot, joint_speeds: np.ndarray) -> np.ndarray:
        return np.sum(np.abs(np.atleast_2d(joint_speeds)), axis=1)

    def tilt(self, robot: Robot, qs: np.ndarray) -> np.ndarray:
        """Angle between the tool axis and the direction at each configuration [rad]."""
        g, _ = self.values_and_gradients(robot, qs)
        return np.arccos(np.clip(np.cos(self.half_angle) - g, -1.0, 1.0))

    def measure(self, robot: Robot, qs: np.ndarray) -> np.ndarray:
        return self.tilt(robot, qs)

    def glyph(self) -> dict:
        return {"cone": {"direction": self._b.copy(), "half_angle": float(self.half_angle)}}

    def ik_end(self, robot: Robot, end: EndCondition) -> EndCondition:
        """A tool-point end becomes that point with the axis in the cone
        (:class:`~varplan_pin.ends.Region`); other ends stay as they are."""
        if end.fixed_configuration is not None or end.fixes_tool_placement:
            return end
        if not end.fixes_tool_point:
            return end
        # A reference frame whose ``axis`` is ``direction``: the Region's cone.
        rotation = pin.Quaternion.FromTwoVectors(self._a, self._b).matrix()
        reference = pin.SE3(rotation, np.asarray(end.target_position(robot), dtype=float))
        return Region(
            reference, orientation="cone", axis=tuple(self._a), half_angle=self.half_angle
        )

    def describe(self, robot: Robot, q: np.ndarray) -> str:
        tilt = float(self.tilt(robot, q)[0])
        return (
            f"tool axis {np.round(self._a, 3).tolist()} at {np.degrees(tilt):.2f} deg from "
            f"{np.round(self._b, 3).tolist()} (limit {np.degrees(self.half_angle):.2f} deg)"
        )

    def to_value(self) -> dict:
        return {
            "axis": self._a.tolist(),
            "direction": self._b.tolist(),
            "half_angle": float(self.half_angle),
            "tolerance": float(self.tolerance),
        }

    @classmethod
    def from_value(
        cls, reader: FieldReader, value: Any, where: str, robot: Robot | None
    ) -> AxisCone:
        data = reader.mapping(
            value, where, {"axis", "direction", "half_angle", "tolerance"}, {"half_angle"}
        )
        axis = axis_from_data(reader, data.get("axis", "z"), f"{where}.axis")
        direction = axis_from_data(reader, data.get("direction", "z"), f"{where}.direction")
        angle = reader.number(data["half_angle"], f"{where}.half_angle")
        if not 0.0 < angle <= np.pi:
            raise reader.error(f"{where}.half_angle", f"{angle!r} is outside (0, pi]")
        tolerance = DEFAULT_TOLERANCE
        if "tolerance" in data:
            tolerance = reader.number(data["tolerance"], f"{where}.tolerance")
            if tolerance < 0:
                raise reader.error(
                    f"{where}.tolerance", f"expected a number >= 0, got {tolerance!r}"
                )
        return cls(axis, direction, angle, tolerance)
