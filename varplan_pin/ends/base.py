"""The end-condition interface: what is prescribed at ``s = 0`` or ``s = 1``.

The paper prescribes only the tool's Cartesian position at each end (free end
configurations, Sec. 5.2). Each condition is an equality ``h(q) = 0`` on the
end control point, and it carries every behaviour the planner needs from it:
residual and Jacobian, inverse kinematics (its solutions and how they slide
toward the other end), whether it fixes the configuration or the tool
placement, and its data form (JSON and YAML). The planner never asks which
kind of condition it holds.

A new kind is one file with a subclass and a call to
:func:`varplan_pin.ends.register_end` (see ``docs/extending.md``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from varplan_pin.kinematics import ik
from varplan_pin.kinematics.kernel import kernel_for

if TYPE_CHECKING:
    from varplan_pin.core.fields import FieldReader
    from varplan_pin.robots.robot import Robot


class EndCondition(ABC):
    """Equality constraint ``h(q) = 0`` on one end configuration.

    Subclasses set :attr:`key` (the field name of their data form, e.g.
    ``"position"``) and implement the abstract methods; the defaults of the
    others suit a condition on the tool that leaves the configuration free.
    """

    #: Field name of the data form: ``{key: value}`` in JSON and YAML.
    key: ClassVar[str] = ""

    # ------------------------------------------------------------ the equation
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
    def target_position(self, robot: Robot) -> np.ndarray:
        """Where the tool point must be [m]."""

    @property
    def kernel_target(self) -> tuple[int, np.ndarray] | None:
        """``(kind, target)`` of this condition for the compiled kinematics
        (:mod:`varplan_pin.kinematics.kernel`; kind 0: position, 1: pose),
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
        return self.python_residual_and_jacobian(robot, q)

    def python_residual_and_jacobian(
        self, robot: Robot, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(h(q), dh/dq)`` without the compiled kinematics."""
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

    @property
    def is_linear(self) -> bool:
        """Whether ``h`` is affine in ``q`` (then it has no curvature term)."""
        return False

    def position_error(self, robot: Robot, q: np.ndarray) -> float:
        """Tool position error [m] (for configurations: of the tool point)."""
        return float(np.linalg.norm(self.target_position(robot) - robot.tool_position(q)))

    def error(self, robot: Robot, q: np.ndarray) -> float:
        """Distance of ``q`` from satisfying the condition, ``|h(q)|`` [m or rad]."""
        return float(np.linalg.norm(self.residual(robot, q)))

    def target_placements(self, robot: Robot) -> list:
        """Where the tool is asked to be, as ``pin.SE3`` placements (for
        viewers): the target point with the world's orientation by default."""
        import pinocchio as pin

        return [pin.SE3(np.eye(3), np.asarray(self.target_position(robot), dtype=float))]

    def check_for(self, robot: Robot, where: str) -> None:
        """Raise :class:`InputError` naming ``where`` if this condition does not
        fit ``robot`` (e.g. a configuration of another length); by default
        every condition fits."""
        return None

    # ------------------------------------------------------------ goal sets
    @property
    def end_members(self) -> tuple[EndCondition, ...]:
        """The conditions a plan may reach: this one (a goal set: its members)."""
        return (self,)

    def member_of(self, robot: Robot, q: np.ndarray) -> EndCondition:
        """The member of :attr:`end_members` that ``q`` reaches (this one)."""
        return self

    # ------------------------------------------------------- what it leaves free
    @property
    def fixed_configuration(self) -> np.ndarray | None:
        """The configuration this condition prescribes, or None when it leaves it free."""
        return None

    @property
    def fixes_tool_point(self) -> bool:
        """Whether every solution puts the tool point at :meth:`target_position`.

        Then a target inside an obstacle makes the end impossible, and the
        planner's reason names that obstacle.
        """
        return self.fixes_tool_placement

    @property
    def fixes_tool_placement(self) -> bool:
        """Whether every solution puts the tool frame at the same placement.

        Then the links rigid with the tool have fixed placements at this end,
        and their obstacle constraints there are constants.
        """
        return False

    # ------------------------------------------------------- inverse kinematics
    def solve_ik(self, robot: Robot, q0: np.ndarray, **options: Any) -> tuple[np.ndarray, bool]:
        """One solution from ``q0``: :func:`varplan_pin.kinematics.ik.solve_ik`."""
        return ik.solve_ik(robot, self, q0, **options)

    def ik_solutions(
        self, robot: Robot, rng: np.random.Generator, count: int, **options: Any
    ) -> list[np.ndarray]:
        """Up to ``count`` distinct solutions: :func:`varplan_pin.kinematics.ik.ik_solutions`."""
        return ik.ik_solutions(robot, self, rng, count, **options)

    def closest_solution(
        self, robot: Robot, q: np.ndarray, reference: np.ndarray, **options: Any
    ) -> np.ndarray:
        """The solution ``q`` slid toward ``reference``:
        :func:`varplan_pin.kinematics.ik.closest_solution`."""
        return ik.closest_solution(robot, self, q, reference, **options)

    # ------------------------------------------------------------- data form
    @abstractmethod
    def to_value(self) -> Any:
        """The JSON-friendly value of :attr:`key` in :meth:`to_dict`."""

    def to_dict(self) -> dict:
        """``{key: value}``, the inverse of :func:`varplan_pin.ends.end_from_dict`."""
        return {self.key: self.to_value()}

    @classmethod
    @abstractmethod
    def from_value(
        cls, reader: FieldReader, value: Any, where: str, robot: Robot | None
    ) -> EndCondition:
        """The condition given by ``value`` (checked; errors name ``where``).

        ``robot`` is None where the data is known to be valid already (a saved
        result) and the checks that need it are skipped.
        """
