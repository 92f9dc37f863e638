"""A fixed end configuration (a robot that starts where it is)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import finite_array
from varplan_pin.ends.base import EndCondition

if TYPE_CHECKING:
    from varplan_pin.core.fields import FieldReader
    from varplan_pin.robots.robot import Robot


@dataclass(frozen=True)
class Configuration(EndCondition):
    """A fixed end configuration ``q`` [rad or m]."""

    q: np.ndarray
    key = "configuration"

    def __post_init__(self) -> None:
        q = finite_array(self.q, "Configuration", "q", None)
        if q.ndim != 1 or q.size == 0:
            raise InputError(
                f"expected a 1-D array of joint values, got shape {q.shape}", "Configuration", "q"
            )
        object.__setattr__(self, "q", q)

    def check_for(self, robot: Robot, where: str) -> None:
        """The configuration has the robot's joints and is within its limits."""
        if self.q.size != robot.num_joints:
            raise InputError(
                f"a configuration of {self.q.size} joint values for robot {robot.name!r} "
                f"with {robot.num_joints} joints {robot.joint_names}",
                field=where,
            )
        lo, hi = robot.lower, robot.upper
        outside = np.flatnonzero((self.q < lo - 1e-9) | (self.q > hi + 1e-9))
        if outside.size:
            j = int(outside[0])
            raise InputError(
                f"{self.q[j]} is outside the limits [{lo[j]}, {hi[j]}] of joint "
                f"{robot.joint_names[j]!r}",
                field=f"{where}[{j}]",
            )

    @property
    def size(self) -> int:
        return self.q.size

    def residual(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return np.asarray(q, dtype=float) - self.q

    def jacobian(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return np.eye(self.q.size)

    @property
    def is_linear(self) -> bool:
        return True

    @property
    def fixed_configuration(self) -> np.ndarray:
        return self.q

    def target_position(self, robot: Robot) -> np.ndarray:
        return robot.tool_position(self.q)

    def to_value(self) -> list[float]:
        return self.q.tolist()

    @classmethod
    def from_value(
        cls, reader: FieldReader, value: Any, where: str, robot: Robot | None
    ) -> Configuration:
        if robot is None:
            return cls(reader.vector(value, where, None))
        q = reader.vector(value, where, robot.num_joints)
        lo, hi = robot.lower, robot.upper
        outside = np.flatnonzero((q < lo - 1e-9) | (q > hi + 1e-9))
        if outside.size:
            j = int(outside[0])
            raise reader.error(
                f"{where}[{j}]", f"{q[j]} is outside the joint limits [{lo[j]}, {hi[j]}]"
            )
        return cls(q)
