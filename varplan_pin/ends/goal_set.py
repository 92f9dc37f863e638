"""Any one of several end conditions: a goal set.

A symmetric gripper may grasp at any of several poses; a task may accept any
of a few placements. The planner chooses the member and the configuration:
the IK candidates of every member are pooled (tagged by the member they
satisfy), the restarts draw their end pairs from the pool as for a single
condition, and each attempt plans to the member its goal candidate reaches
(:meth:`EndCondition.member_of`). The result names the member reached.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.ends.base import EndCondition
from varplan_pin.ends.position import Position

#: Most members of a goal set: each costs IK starts in every round of the
#: end-candidate search, and a transcription when an attempt plans to it.
MAX_MEMBERS = 1000

if TYPE_CHECKING:
    from varplan_pin.core.fields import FieldReader
    from varplan_pin.robots.robot import Robot


@dataclass(frozen=True)
class GoalSet(EndCondition):
    """Any one of ``members`` (at least one; none of them a goal set)."""

    members: tuple[EndCondition, ...]
    key = "any_of"

    def __post_init__(self) -> None:
        try:
            members = tuple(self.members)
        except TypeError:
            raise InputError(
                f"expected a sequence of end conditions, got {type(self.members).__name__}",
                "GoalSet",
                "members",
            ) from None
        if not members:
            raise InputError("a goal set needs at least one member", "GoalSet", "members")
        if len(members) > MAX_MEMBERS:
            raise InputError(
                f"{len(members)} members; a goal set has at most {MAX_MEMBERS}",
                "GoalSet",
                "members",
            )
        for i, member in enumerate(members):
            if isinstance(member, GoalSet):
                raise InputError(
                    "a goal set's members cannot be goal sets", "GoalSet", f"members[{i}]"
                )
            if not isinstance(member, EndCondition):
                raise InputError(
                    f"expected an end condition (Configuration, Position, Pose, Region), "
                    f"got {type(member).__name__}",
                    "GoalSet",
                    f"members[{i}]",
                )
        object.__setattr__(self, "members", members)

    def check_for(self, robot: Robot, where: str) -> None:
        for i, member in enumerate(self.members):
            member.check_for(robot, f"{where}.members[{i}]")

    def member_of(self, robot: Robot, q: np.ndarray) -> EndCondition:
        """The member ``q`` is nearest to satisfying (the first of ties)."""
        return self.members[self.member_index(robot, q)]

    def member_index(self, robot: Robot, q: np.ndarray) -> int:
        """Index in :attr:`members` of :meth:`member_of`."""
        point = None
        errors = []
        for m in self.members:
            if type(m) is Position:  # the same value as m.error, one kinematics pass for all
                if point is None:
                    point = robot.tool_position(q)
                errors.append(float(np.linalg.norm(point - m.target)))
            else:
                errors.append(m.error(robot, q))
        return int(np.argmin(errors))

    # ------------------------------------------------------------ the equation
    @property
    def size(self) -> int:
        """The members' common size; a transcription takes one member (see module doc)."""
        sizes = {m.size for m in self.members}
        if len(sizes) != 1:
            raise TypeError("the members of this goal set differ in size; plan to one member")
        return sizes.pop()

    def residual(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        """The residual of the member ``q`` is nearest to."""
        return self.member_of(robot, q).residual(robot, q)

    def jacobian(self, robot: Robot, q: np.ndarray) -> np.ndarray:
        return self.member_of(robot, q).jacobian(robot, q)

    def target_position(self, robot: Robot) -> np.ndarray:
        """The first member's target point [m] (for messages)."""
        return self.members[0].target_position(robot)

    def position_error(self, robot: Robot, q: np.ndarray) -> float:
        return float(min(m.position_error(robot, q) for m in self.members))

    def error(self, robot: Robot, q: np.ndarray) -> float:
        return float(min(m.error(robot, q) for m in self.members))

    def target_placements(self, robot: Robot) -> list:
        """Every member's placements, in member order."""
        return [p for m in self.members for p in m.target_placements(robot)]

    # ------------------------------------------------------- inverse kinematics
    def solve_ik(self, robot: Robot, q0: np.ndarray, **options: Any) -> tuple[np.ndarray, bool]:
        """The solution nearest to ``q0`` over the members (solved members first)."""
        best: tuple[float, np.ndarray, bool] | None = None
        for member in self.members:
            fixed = member.fixed_configuration
            q, ok = (
                (fixed.copy(), True) if fixed is not None else member.solve_ik(robot, q0, **options)
            )
            rank = (0.0 if ok else 1.0, float(np.max(np.abs(q - q0))))
            if best is None or rank < best[0]:
                best = (rank, q, ok)
        _, q, ok = best
        return q, ok

    def ik_solutions(
        self, robot: Robot, rng: np.random.Generator, count: int, **options: Any
    ) -> list[np.ndarray]:
        """Every member's solutions, pooled (each member's ``count`` at most).

        A ``deadline`` (``time.perf_counter()`` value) among ``options`` stops
        the search before the next member once passed.
        """
        pooled: list[np.ndarray] = []
        deadline = options.get("deadline")
        for member in self.members:
            if deadline is not None and time.perf_counter() > deadline:
                break
            fixed = member.fixed_configuration
            if fixed is not None:
                pooled.append(fixed.copy())
            else:
                pooled += member.ik_solutions(robot, rng, count, **options)
        return pooled

    def closest_solution(
        self, robot: Robot, q: np.ndarray, reference: np.ndarray, **options: Any
    ) -> np.ndarray:
        """``q`` slid toward ``reference`` along its own member's solutions."""
        member = self.member_of(robot, q)
        if member.fixed_configuration is not None:
            return np.asarray(q, dtype=float)
        return member.closest_solution(robot, q, reference, **options)

    # ------------------------------------------------------------- data form
    @property
    def end_members(self) -> tuple[EndCondition, ...]:
        return self.members

    def to_value(self) -> list[dict]:
        return [m.to_dict() for m in self.members]

    @classmethod
    def from_value(
        cls, reader: FieldReader, value: Any, where: str, robot: Robot | None
    ) -> GoalSet:
        from varplan_pin.ends import end_from_data  # the registry lives in the package

        if not isinstance(value, list | tuple):
            raise reader.error(where, f"expected a list of end conditions, got {value!r}")
        if not value:
            raise reader.error(where, "a goal set needs at least one member; got []")
        if len(value) > MAX_MEMBERS:
            raise reader.error(where, f"{len(value)} members; a goal set has at most {MAX_MEMBERS}")
        members = []
        for i, item in enumerate(value):
            if isinstance(item, dict) and cls.key in item:
                raise reader.error(f"{where}[{i}]", "a goal set's members cannot be goal sets")
            members.append(end_from_data(item, robot, reader.source, f"{where}[{i}]"))
        return cls(tuple(members))
