"""Path constraints, one kind per module, registered by the key of their data form.

- :class:`AxisCone`: a tool axis within a cone around a world direction.

A new kind subclasses :class:`PathConstraint` and calls
:func:`register_path_constraint`; scene files and the planner then accept it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from varplan_pin.constraints.axis_cone import AxisCone
from varplan_pin.constraints.base import PathConstraint
from varplan_pin.core.fields import FieldReader

if TYPE_CHECKING:
    from varplan_pin.robots.robot import Robot

PATH_CONSTRAINTS: dict[str, type[PathConstraint]] = {}


def register_path_constraint(cls: type[PathConstraint]) -> type[PathConstraint]:
    """Make ``cls`` readable from data under its :attr:`PathConstraint.key`."""
    if not cls.key:
        raise ValueError(f"{cls.__name__} has no key")
    if PATH_CONSTRAINTS.get(cls.key, cls) is not cls:
        raise ValueError(f"path-constraint key {cls.key!r} is taken by {PATH_CONSTRAINTS[cls.key]}")
    PATH_CONSTRAINTS[cls.key] = cls
    return cls


register_path_constraint(AxisCone)


def path_constraints_from_data(
    data: Any,
    robot: Robot | None = None,
    source: str | None = None,
    where: str = "path_constraints",
) -> tuple[PathConstraint, ...]:
    """The constraints written as a list of ``{key: value}`` (a scene's
    ``task.path_constraints``); errors name the file, field and value."""
    reader = FieldReader(source)
    if not isinstance(data, list):
        raise reader.error(where, f"expected a list of path constraints, got {data!r}")
    out = []
    for i, item in enumerate(data):
        here = f"{where}[{i}]"
        reader.mapping(item, here, set(PATH_CONSTRAINTS))
        if len(item) != 1:
            raise reader.error(
                here, f"give exactly one of {', '.join(PATH_CONSTRAINTS)}; got {item!r}"
            )
        ((key, value),) = item.items()
        out.append(PATH_CONSTRAINTS[key].from_value(reader, value, f"{here}.{key}", robot))
    return tuple(out)


__all__ = [
    "PATH_CONSTRAINTS",
    "AxisCone",
    "PathConstraint",
    "path_constraints_from_data",
    "register_path_constraint",
]
