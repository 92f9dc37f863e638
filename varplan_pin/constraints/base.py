"""The path-constraint interface: a condition that holds along the whole path.

A path constraint is ``g(q) <= 0`` at every configuration of the path. It
enters the transcription at the collision samples (one inequality per
sample, beside the obstacle constraints) and is certified the way collisions
are (:func:`varplan_pin.geometry.verification.verify_path`): its margin at
checked configurations, and a bound on how fast the margin can change along
the path from the joint-speed bounds, certify whole intervals; intervals
where the margin is thin are refined, down to a stated tolerance. A path is
``found`` only if every constraint holds over the whole path within that
tolerance; a violation makes the planner refine there, as a collision does.

A new kind is one file with a subclass and a call to
:func:`varplan_pin.constraints.register_path_constraint`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

if TYPE_CHECKING:
    from varplan_pin.core.fields import FieldReader
    from varplan_pin.ends import EndCondition
    from varplan_pin.robots.robot import Robot


class PathConstraint(ABC):
    """``g(q) <= 0`` along the path; ``margin = -g`` for the certification."""

    #: Field name of the data form: ``{key: value}`` in a scene's ``task.path_constraints``.
    key: ClassVar[str] = ""

    @abstractmethod
    def values_and_gradients(self, robot: Robot, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g`` at each configuration of ``qs`` (S,) and ``dg/dq`` (S, N)."""

    def margins(self, robot: Robot, qs: np.ndarray) -> np.ndarray:
        """How far inside the tolerated set each configuration is, (S,): the
        certification accepts a configuration when its margin is >= 0."""
        return self.tolerance_margin - self.values_and_gradients(robot, qs)[0]

    @property
    @abstractmethod
    def tolerance_margin(self) -> float:
        """How far past ``g = 0`` the verification accepts ``g``, in ``g``'s units."""

    @abstractmethod
    def rate_bound(self, robot: Robot, joint_speeds: np.ndarray) -> np.ndarray:
        """Bounds on ``|d margin / ds|`` for joint-speed bounds ``joint_speeds``
        (K, N) [rad or m per unit s]: one per row, (K,)."""

    @abstractmethod
    def describe(self, robot: Robot, q: np.ndarray) -> str:
        """The constraint's state at ``q``, for a reason (e.g. "tool z 12.1 deg
        from [0, 0, 1], limit 10 deg")."""

    def ik_end(self, robot: Robot, end: EndCondition) -> EndCondition:
        """An end condition whose solutions satisfy ``end`` and this constraint,
        for the IK of the end candidates (``end`` itself by default; the
        candidates are then filtered by the constraint)."""
        return end

    def glyph(self) -> dict | None:
        """What a viewer draws for this constraint, or None: e.g.
        ``{"cone": {"direction": (3,), "half_angle": rad}}``."""
        return None

    def measure(self, robot: Robot, qs: np.ndarray) -> np.ndarray:
        """The constrained quantity at each configuration, in its natural unit
        (e.g. the tilt [rad]); for reports."""
        return self.values_and_gradients(robot, qs)[0]

    @abstractmethod
    def to_value(self) -> Any:
        """The JSON-friendly value of :attr:`key`."""

    def to_dict(self) -> dict:
        return {self.key: self.to_value()}

    @classmethod
    @abstractmethod
    def from_value(
        cls, reader: FieldReader, value: Any, where: str, robot: Robot | None
    ) -> PathConstraint:
        """The constraint given by ``value`` (checked; errors name ``where``)."""
