"""The tool point at a given position; the configuration is free (the paper's ends)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import MAX_COORDINATE, finite_array
from varplan_pin.ends.base import EndCondition

if TYPE_CHECKING:
    from varplan_pin.core.fields import FieldReader
    from varplan_pin.robots.robot import Robot


@dataclass(frozen=True)
class Position(EndCondition):
    """The tool point at ``target`` [m]; the configuration is free."""

    target: np.ndarray
    key = "position"

    def __post_init__(self) -> None:
        target = finite_array(self.target, "Position", "target", (3,))
        if np.any(np.abs(target) > MAX_COORDINATE):
            raise InputError(
                f"{target.tolist()} is out of range; expected at most {MAX_COORDINATE:g} m in size",
                "Position",
                "target",
            )
        object.__setattr__(self, "target", target)

    @property
    def size(self) -> int:
        return 3

    def residual(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return robot.tool_position(q) - self.target

    def jacobian(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return robot.tool_jacobian(q)[:3]

    @property
    def kernel_target(self) -> tuple[int, np.ndarray]:
        return 0, self.target

    def target_position(self, robot: Robot) -> np.ndarray:
        return self.target

    @property
    def fixes_tool_point(self) -> bool:
        return True

    def residual_scale(self, length_scale: float) -> np.ndarray:
        return np.full(3, 1.0 / length_scale)

    def to_value(self) -> list[float]:
        return self.target.tolist()

    @classmethod
    def from_value(
        cls, reader: FieldReader, value: Any, where: str, robot: Robot | None
    ) -> Position:
        return cls(reader.vector(value, where, 3, bound=MAX_COORDINATE))
