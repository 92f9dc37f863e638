"""A fixed end configuration (a robot that starts where it is)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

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
        object.__setattr__(self, "q", np.asarray(self.q, dtype=float).ravel())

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
