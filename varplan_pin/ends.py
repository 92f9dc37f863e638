"""End conditions: what is prescribed at ``s = 0`` and ``s = 1``.

The paper prescribes only the tool's Cartesian position at each end (free end
configurations, Sec. 5.2). A real robot often starts where it is
(:class:`Configuration`) or must reach a grasp (:class:`Pose`). Each condition
is an equality ``h(q) = 0`` on the end control point with its Jacobian.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .kinematics_kernel import kernel_for
from .robot import Robot


class EndCondition(ABC):
    """Equality constraint ``h(q) = 0`` on one end configuration."""

    @property
    @abstractmethod
    def size(self) -> int:
        """Number of equations."""

    @abstractmethod
    def residual(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        """``h(q)`` (shape (size,)); units [m] or [rad]."""

    @abstractmethod
    def jacobian(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        """``dh/dq`` (shape (size, N))."""

    @abstractmethod
    def to_dict(self) -> dict:
        """JSON-friendly form, the inverse of :func:`end_from_dict`."""

    @property
    def kernel_target(self) -> tuple[int, np.ndarray] | None:
        """``(kind, target)`` of this condition for the compiled kinematics
        (:mod:`varplan_pin.kinematics_kernel`; kind 0: position, 1: pose),
        or None when it has no compiled form."""
        return None

    def residual_and_jacobian(self, robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(h(q), dh/dq)`` together (one kinematics pass where possible)."""
        spec = self.kernel_target
        kernel = kernel_for(robot) if spec is not None else None
        if kernel is not None:  # the same calls, compiled
            kind, target = spec
            q = np.asarray(q, dtype=float)
            return kernel.residual_and_jacobian(kind, robot.tool_frame_id, target, q)
        return self._python_residual_and_jacobian(robot, q)

    def _python_residual_and_jacobian(self, robot: Robot, q: np.ndarray) -> tuple:
        return self.residual(robot, q), self.jacobian(robot, q)

    def residual_scale(self, length_scale: float) -> np.ndarray:
        """Factors applied to the residual rows by the problem's scaling."""
        return np.ones(self.size)

    def jacobian_differences(self, robot: Robot, q: np.ndarray, step: float) -> np.ndarray:
        """``J(q + step e_i) - J(q - step e_i)`` for every joint ``i``, (N, size, N).

        Divided by ``2 step``, the central-difference derivatives of the
        Jacobian (the problem's curvature term).
        """
        q = np.asarray(q, dtype=float)
        spec = self.kernel_target
        kernel = kernel_for(robot) if spec is not None else None
        if kernel is not None:  # the same Jacobians, compiled
            kind, target = spec
            return kernel.jacobian_differences(kind, robot.tool_frame_id, target, q, step)
        out = np.empty((q.size, self.size, q.size))
        for i in range(q.size):
            dq = np.zeros(q.size)
            dq[i] = step
            out[i] = self.jacobian(robot, q + dq) - self.jacobian(robot, q - dq)
        return out

    def position_error(self, robot: Robot, q: np.ndarray) -> float:
        """Tool position error [m] (for configurations: of the tool point)."""
        return float(np.linalg.norm(self.target_position(robot) - robot.tool_position(q)))

    @abstractmethod
    def target_position(self, robot: Robot) -> np.ndarray:
        """Where the tool point must be [m]."""


@dataclass(frozen=True)
class Position(EndCondition):
    """The tool point at ``target`` [m]; the configuration is free."""

    target: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", np.asarray(self.target, dtype=float).reshape(3))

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

    def residual_scale(self, length_scale: float) -> np.ndarray:
        return np.full(3, 1.0 / length_scale)

    def to_dict(self) -> dict:
        return {"position": self.target.tolist()}


@dataclass(frozen=True)
class Pose(EndCondition):
    """The tool frame at ``target`` (position [m] and orientation).

    The residual is ``log6(target^-1 * oMtool)`` (6 equations, [m] and [rad]).
    """

    target: pin.SE3
    # The target as a 4 x 4 matrix, for the compiled kinematics.
    target_matrix: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "target_matrix", np.array(self.target.homogeneous))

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

    def _python_residual_and_jacobian(self, robot: Robot, q: np.ndarray) -> tuple:
        q = np.asarray(q, dtype=float)
        frame = robot.tool_frame_id
        pin.computeJointJacobians(robot.model, robot.data, q)
        # The tool frame only (IK calls this tens of thousands of times a plan).
        pin.updateFramePlacement(robot.model, robot.data, frame)
        error = self.target.actInv(robot.data.oMf[frame])
        j_local = pin.getFrameJacobian(robot.model, robot.data, frame, pin.LOCAL)
        j_local = np.asarray(j_local).reshape(6, robot.model.nv)  # (6,) when nv == 1
        return pin.log6(error).vector, pin.Jlog6(error) @ j_local

    def target_position(self, robot: Robot) -> np.ndarray:
        return self.target.translation.copy()

    def residual_scale(self, length_scale: float) -> np.ndarray:
        return np.concatenate([np.full(3, 1.0 / length_scale), np.ones(3)])

    def to_dict(self) -> dict:
        quat = pin.Quaternion(self.target.rotation)
        return {
            "pose": {
                "xyz": self.target.translation.tolist(),
                "quat_xyzw": [quat.x, quat.y, quat.z, quat.w],
            }
        }


@dataclass(frozen=True)
class Configuration(EndCondition):
    """A fixed end configuration ``q`` [rad or m]."""

    q: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", np.asarray(self.q, dtype=float).ravel())

    @property
    def size(self) -> int:
        return self.q.size

    def residual(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return np.asarray(q, dtype=float) - self.q

    def jacobian(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return np.eye(self.q.size)

    def target_position(self, robot: Robot) -> np.ndarray:
        return robot.tool_position(self.q)

    def to_dict(self) -> dict:
        return {"configuration": self.q.tolist()}


def end_from_dict(data: dict) -> EndCondition:
    """Inverse of :meth:`EndCondition.to_dict` (input already validated)."""
    if "position" in data:
        return Position(np.asarray(data["position"], dtype=float))
    if "configuration" in data:
        return Configuration(np.asarray(data["configuration"], dtype=float))
    pose = data["pose"]
    x, y, z, w = pose["quat_xyzw"]
    rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
    return Pose(pin.SE3(rotation, np.asarray(pose["xyz"], dtype=float)))
