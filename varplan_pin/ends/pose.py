"""The tool frame at a given placement (position and orientation)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from varplan_pin.core.fields import checked_placement, placement_from_data
from varplan_pin.ends.base import EndCondition

if TYPE_CHECKING:
    from varplan_pin.core.fields import FieldReader
    from varplan_pin.robots.robot import Robot


@dataclass(frozen=True)
class Pose(EndCondition):
    """The tool frame at ``target`` (position [m] and orientation).

    The residual is ``log6(target^-1 * oMtool)`` (6 equations, [m] and [rad]).
    """

    target: pin.SE3
    # The target as a 4 x 4 matrix, for the compiled kinematics.
    target_matrix: np.ndarray = field(init=False, repr=False, compare=False)
    key = "pose"

    def __post_init__(self) -> None:
        placement = checked_placement(self.target, "Pose", "target")
        object.__setattr__(self, "target", placement)
        object.__setattr__(self, "target_matrix", np.array(placement.homogeneous))

    @property
    def size(self) -> int:
        return 6

    def residual(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return pin.log6(self.target.actInv(robot.tool_placement(q))).vector

    def jacobian(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return self.residual_and_jacobian(robot, q)[1]

    @property
    def kernel_target(self) -> tuple[int, np.ndarray]:
        return 1, self.target_matrix

    @property
    def fixes_tool_placement(self) -> bool:
        return True

    def python_residual_and_jacobian(
        self, robot: Robot, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=float)
        frame = robot.tool_frame_id
        pin.computeJointJacobians(robot.model, robot.data, q)
        # The tool frame only (IK calls this at every Newton step).
        pin.updateFramePlacement(robot.model, robot.data, frame)
        error = self.target.actInv(robot.data.oMf[frame])
        j_local = pin.getFrameJacobian(robot.model, robot.data, frame, pin.LOCAL)
        j_local = np.asarray(j_local).reshape(6, robot.model.nv)  # (6,) when nv == 1
        return pin.log6(error).vector, pin.Jlog6(error) @ j_local

    def target_position(self, robot: Robot) -> np.ndarray:
        return self.target.translation.copy()

    def residual_scale(self, length_scale: float) -> np.ndarray:
        return np.concatenate([np.full(3, 1.0 / length_scale), np.ones(3)])

    def target_placements(self, robot: Robot) -> list[pin.SE3]:
        return [pin.SE3(self.target)]

    def to_value(self) -> dict:
        quat = pin.Quaternion(self.target.rotation)
        return {
            "xyz": self.target.translation.tolist(),
            "quat_xyzw": [quat.x, quat.y, quat.z, quat.w],
        }

    @classmethod
    def from_value(cls, reader: FieldReader, value: Any, where: str, robot: Robot | None) -> Pose:
        data = reader.mapping(value, where, {"xyz", "rpy", "quat_xyzw"}, {"xyz"})
        return cls(placement_from_data(reader, data, where))
