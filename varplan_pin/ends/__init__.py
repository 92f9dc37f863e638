"""End conditions, one kind per module, registered by the key of their data form.

- :class:`Position`: the tool point at a position (the paper's free ends);
- :class:`Pose`: the tool frame at a placement;
- :class:`Configuration`: a fixed configuration;
- :class:`Region`: the tool in a task-space region (a ball or box of
  positions; an exact, free, free-axis or cone orientation);
- :class:`GoalSet`: any one of several of these.

A new kind subclasses :class:`EndCondition` and calls :func:`register_end`;
scene files, result files and the planner then accept it with no other change.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import FieldReader
from varplan_pin.ends.base import EndCondition
from varplan_pin.ends.configuration import Configuration
from varplan_pin.ends.goal_set import GoalSet
from varplan_pin.ends.pose import Pose
from varplan_pin.ends.position import Position
from varplan_pin.ends.region import Region

if TYPE_CHECKING:
    from varplan_pin.robots.robot import Robot

END_CONDITIONS: dict[str, type[EndCondition]] = {}


def register_end(cls: type[EndCondition]) -> type[EndCondition]:
    """Make ``cls`` readable from data under its :attr:`EndCondition.key`.

    Usable as a class decorator. Raises ``ValueError`` if the key is empty or
    taken by another class.
    """
    if not cls.key:
        raise ValueError(f"{cls.__name__} has no key")
    if END_CONDITIONS.get(cls.key, cls) is not cls:
        raise ValueError(f"end-condition key {cls.key!r} is taken by {END_CONDITIONS[cls.key]}")
    END_CONDITIONS[cls.key] = cls
    return cls


for _cls in (Position, Pose, Configuration, Region, GoalSet):
    register_end(_cls)


def end_from_data(
    data: Any, robot: Robot | None = None, source: str | None = None, where: str = "end"
) -> EndCondition:
    """The condition written as ``{key: value}`` (a scene's ``task.start``, ...).

    Args:
        data: The parsed mapping.
        robot: The robot, for the checks that need it (joint count, limits).
        source: File the data came from, named in errors.
        where: Dotted field of ``data`` in that file, named in errors.

    Raises:
        InputError: Naming the file, the field and the value.
    """
    reader = FieldReader(source)
    reader.mapping(data, where, set(END_CONDITIONS))
    if len(data) != 1:
        raise reader.error(where, f"give exactly one of {', '.join(END_CONDITIONS)}; got {data!r}")
    ((key, value),) = data.items()
    return END_CONDITIONS[key].from_value(reader, value, f"{where}.{key}", robot)


def check_end(end: Any, robot: Robot, where: str) -> EndCondition:
    """``end`` if it is an end condition that fits ``robot``.

    Raises:
        InputError: Naming ``where`` (``"start"``, ``"goal"``): not an
            :class:`EndCondition` (a bare array is not one: wrap it as
            ``Configuration(q)`` or ``Position(xyz)``), or a condition that
            does not fit the robot (:meth:`EndCondition.check_for`).
    """
    if not isinstance(end, EndCondition):
        hint = ""
        if isinstance(end, list | tuple) or hasattr(end, "shape"):
            hint = "; wrap joint values as Configuration(q) and a tool point as Position(xyz)"
        raise InputError(
            f"expected an end condition ({', '.join(c.__name__ for c in END_CONDITIONS.values())})"
            f", got {type(end).__name__}{hint}",
            field=where,
        )
    end.check_for(robot, where)
    return end


def end_from_dict(data: dict) -> EndCondition:
    """Inverse of :meth:`EndCondition.to_dict`."""
    return end_from_data(data)


__all__ = [
    "END_CONDITIONS",
    "Configuration",
    "EndCondition",
    "GoalSet",
    "InputError",
    "check_end",
    "Pose",
    "Position",
    "Region",
    "end_from_data",
    "end_from_dict",
    "register_end",
]
