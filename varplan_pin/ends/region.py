"""The tool inside a task-space region: a tolerant position and orientation.

The paper's free ends leave the configuration free and prescribe the tool
point. A region frees more: the point may lie anywhere in a ball or a box,
and the orientation may be exact, free, free about one tool axis, or within
a cone around it. Like the paper's ends these are free ends: the optimiser
moves the end inside the region. The residual is zero inside the region and
measures the distance to it outside, so the end error reported is the
distance to the region ([m] for the position part, [rad] for the angle).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import (
    MAX_COORDINATE,
    as_finite_float,
    axis_from_data,
    checked_placement,
    finite_array,
    placement_from_data,
    unit_vector,
)
from varplan_pin.ends.base import EndCondition

if TYPE_CHECKING:
    from varplan_pin.core.fields import FieldReader
    from varplan_pin.robots.robot import Robot

POSITION_KINDS = ("exact", "ball", "box")
ORIENTATION_KINDS = ("exact", "free", "free_axis", "cone")


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix of ``v``: ``skew(v) @ w == cross(v, w)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass(frozen=True)
class Region(EndCondition):
    """The tool frame in a region around ``placement``.

    Attributes:
        placement: The region's frame: its centre [m] and reference orientation.
        position: ``"exact"`` (the tool point at the centre), ``"ball"``
            (within ``radius`` of it) or ``"box"`` (within ``half_extents``
            along the region frame's axes).
        orientation: ``"exact"`` (the tool frame's orientation is the
            reference), ``"free"``, ``"free_axis"`` (the tool's ``axis`` along
            the reference's same axis; rotation about it free) or ``"cone"``
            (the tool's ``axis`` within ``half_angle`` of the reference's).
        radius: Ball radius [m].
        half_extents: Box half-sizes [m] (three, >= 0).
        axis: Unit axis in the tool frame (for ``free_axis`` and ``cone``).
        half_angle: Cone half-angle [rad], in (0, pi].
    """

    placement: pin.SE3
    position: str = "exact"
    orientation: str = "exact"
    radius: float = 0.0
    half_extents: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    half_angle: float = 0.0
    _axis: np.ndarray = field(init=False, repr=False, compare=False)
    key = "region"

    def __post_init__(self) -> None:
        def bad(name: str, message: str) -> InputError:
            return InputError(message, "Region", name)

        object.__setattr__(
            self, "placement", checked_placement(self.placement, "Region", "placement")
        )
        if self.position not in POSITION_KINDS:
            raise bad("position", f"expected one of {POSITION_KINDS}, got {self.position!r}")
        if self.orientation not in ORIENTATION_KINDS:
            raise bad(
                "orientation", f"expected one of {ORIENTATION_KINDS}, got {self.orientation!r}"
            )
        radius = as_finite_float(self.radius)
        if self.position == "ball" and not (radius is not None and radius > 0):
            raise bad("radius", f"a ball needs a radius > 0, got {self.radius!r}")
        extents = finite_array(self.half_extents, "Region", "half_extents", (3,))
        if self.position == "box" and not np.all(extents >= 0):
            raise bad(
                "half_extents", f"a box needs three half extents >= 0, got {extents.tolist()}"
            )
        axis = finite_array(self.axis, "Region", "axis", (3,))
        unit, norm = unit_vector(axis)
        if self.orientation in ("free_axis", "cone") and not norm > 1e-9:
            raise bad("axis", f"the axis must be a nonzero 3-vector, got {axis.tolist()}")
        angle = as_finite_float(self.half_angle)
        if self.orientation == "cone" and not (angle is not None and 0.0 < angle <= np.pi):
            raise bad(
                "half_angle", f"the cone half-angle must be in (0, pi], got {self.half_angle!r}"
            )
        object.__setattr__(self, "_axis", unit if norm > 0 else axis)

    # ------------------------------------------------------------ the equation
    @property
    def size(self) -> int:
        position = {"exact": 3, "ball": 1, "box": 1}[self.position]
        orientation = {"exact": 3, "free": 0, "free_axis": 3, "cone": 1}[self.orientation]
        return position + orientation

    def residual(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return self.residual_and_jacobian(robot, q)[0]

    def jacobian(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return self.residual_and_jacobian(robot, q)[1]

    def python_residual_and_jacobian(
        self, robot: Robot, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=float)
        jac = robot.tool_jacobian(q)  # LOCAL_WORLD_ALIGNED: linear, then angular [world]
        tool = pin.SE3(robot.data.oMf[robot.tool_frame_id])
        h_p, j_p = self._position_part(tool.translation, jac[:3])
        h_o, j_o = self._orientation_part(tool.rotation, jac[3:])
        return np.concatenate([h_p, h_o]), np.vstack([j_p, j_o])

    def _position_part(self, p: np.ndarray, j_lin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = p - self.placement.translation
        if self.position == "exact":
            return d, j_lin
        if self.position == "ball":
            n = float(np.linalg.norm(d))
            if n <= self.radius:
                return np.zeros(1), np.zeros((1, j_lin.shape[1]))
            return np.array([n - self.radius]), (d / n)[None] @ j_lin
        rotation = self.placement.rotation
        local = rotation.T @ d
        h = np.asarray(self.half_extents, dtype=float)
        excess = local - np.clip(local, -h, h)
        n = float(np.linalg.norm(excess))
        if n == 0.0:
            return np.zeros(1), np.zeros((1, j_lin.shape[1]))
        return np.array([n]), (excess / n)[None] @ rotation.T @ j_lin

    def _orientation_part(
        self, rotation: np.ndarray, j_ang: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        nv = j_ang.shape[1]
        reference = self.placement.rotation
        if self.orientation == "free":
            return np.zeros(0), np.zeros((0, nv))
        if self.orientation == "exact":
            error = reference.T @ rotation
            # log3 of the error; its Jacobian through the local angular velocity.
            return pin.log3(error), pin.Jlog3(error) @ rotation.T @ j_ang
        v = rotation @ self._axis  # the tool's axis [world]
        dv = -skew(v) @ j_ang  # dv/dq: the axis turns with the angular velocity
        if self.orientation == "free_axis":
            return reference.T @ v - self._axis, reference.T @ dv
        b = reference @ self._axis  # the cone's axis [world]
        cosine = float(np.clip(v @ b, -1.0, 1.0))
        angle = float(np.arccos(cosine))
        if angle <= self.half_angle:
            return np.zeros(1), np.zeros((1, nv))
        return np.array([angle - self.half_angle]), -(b @ dv)[None] / np.sin(angle)

    def residual_scale(self, length_scale: float) -> np.ndarray:
        position = {"exact": 3, "ball": 1, "box": 1}[self.position]
        return np.concatenate(
            [np.full(position, 1.0 / length_scale), np.ones(self.size - position)]
        )

    def target_position(self, robot: Robot) -> np.ndarray:
        return self.placement.translation.copy()

    def position_error(self, robot: Robot, q: np.ndarray) -> float:
        """Distance of the tool point from the position region [m]."""
        p = robot.tool_position(q)
        h, _ = self._position_part(p, np.zeros((3, 1)))
        return float(np.linalg.norm(h))

    @property
    def fixes_tool_point(self) -> bool:
        return self.position == "exact"

    @property
    def fixes_tool_placement(self) -> bool:
        return self.position == "exact" and self.orientation == "exact"

    def target_placements(self, robot: Robot) -> list[pin.SE3]:
        return [pin.SE3(self.placement)]

    # ------------------------------------------------------------- data form
    def to_value(self) -> dict:
        quat = pin.Quaternion(self.placement.rotation)
        value: dict[str, Any] = {
            "xyz": self.placement.translation.tolist(),
            "quat_xyzw": [quat.x, quat.y, quat.z, quat.w],
        }
        if self.position == "ball":
            value["position"] = {"ball": float(self.radius)}
        elif self.position == "box":
            value["position"] = {"box": [float(v) for v in self.half_extents]}
        if self.orientation in ("exact", "free"):
            value["orientation"] = self.orientation
        elif self.orientation == "free_axis":
            value["orientation"] = {"free_axis": [float(v) for v in self._axis]}
        else:
            value["orientation"] = {
                "cone": {"axis": [float(v) for v in self._axis], "half_angle": self.half_angle}
            }
        return value

    @classmethod
    def from_value(cls, reader: FieldReader, value: Any, where: str, robot: Robot | None) -> Region:
        allowed = {"xyz", "rpy", "quat_xyzw", "position", "orientation"}
        data = reader.mapping(value, where, allowed, {"xyz"})
        placement = placement_from_data(reader, data, where)
        kwargs: dict[str, Any] = {}
        position = data.get("position", "exact")
        if position != "exact":
            spec = reader.mapping(position, f"{where}.position", {"ball", "box"})
            if len(spec) != 1:
                raise reader.error(f"{where}.position", f"give one of ball, box; got {spec!r}")
            if "ball" in spec:
                radius = reader.number(
                    spec["ball"], f"{where}.position.ball", positive=True, bound=MAX_COORDINATE
                )
                kwargs.update(position="ball", radius=radius)
            else:
                extents = reader.vector(
                    spec["box"], f"{where}.position.box", 3, bound=MAX_COORDINATE
                )
                if np.any(extents < 0):
                    raise reader.error(
                        f"{where}.position.box",
                        f"half extents must be >= 0, got {extents.tolist()}",
                    )
                kwargs.update(position="box", half_extents=tuple(extents.tolist()))
        orientation = data.get("orientation", "exact")
        if orientation in ("exact", "free"):
            kwargs["orientation"] = orientation
        else:
            spec = reader.mapping(orientation, f"{where}.orientation", {"free_axis", "cone"})
            if len(spec) != 1:
                raise reader.error(
                    f"{where}.orientation",
                    f"give exact, free, or one of free_axis, cone; got {orientation!r}",
                )
            if "free_axis" in spec:
                axis = axis_from_data(reader, spec["free_axis"], f"{where}.orientation.free_axis")
                kwargs.update(orientation="free_axis", axis=axis)
            else:
                cone = reader.mapping(
                    spec["cone"],
                    f"{where}.orientation.cone",
                    {"axis", "half_angle"},
                    {"half_angle"},
                )
                axis = axis_from_data(
                    reader, cone.get("axis", "z"), f"{where}.orientation.cone.axis"
                )
                angle_field = f"{where}.orientation.cone.half_angle"
                angle = reader.number(cone["half_angle"], angle_field)
                if not 0.0 < angle <= np.pi:
                    raise reader.error(angle_field, f"{angle!r} is outside (0, pi]")
                kwargs.update(orientation="cone", axis=axis, half_angle=angle)
        return cls(placement, **kwargs)
