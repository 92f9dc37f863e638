"""Where robots come from, registered in one place.

A source turns the ``robot:`` mapping of a scene file into a
:class:`~varplan_pin.robots.robot.Robot`. The mapping holds exactly one source
key and, for every source, an optional ``tool: {frame, offset}``:

- ``urdf``: a URDF file, with ``srdf``, ``package_dirs`` and ``locked_joints``;
- ``example``: a robot of example-robot-data by name
  (:data:`~varplan_pin.robots.example_robots.EXAMPLE_ROBOTS`);
- ``dh``: a DH table, as a file or inline (:mod:`varplan_pin.robots.dh`).

Pinocchio objects are a fourth source, in Python only:
:meth:`Robot.from_pinocchio <varplan_pin.robots.robot.Robot.from_pinocchio>`.

A new source is a :class:`RobotSource` and a call to :func:`register_robot_source`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import FieldReader
from varplan_pin.robots.dh import TOOL_FRAME, chain_from_dict, chain_to_urdf, load_dh_file
from varplan_pin.robots.example_robots import load_example_robot
from varplan_pin.robots.robot import Robot

#: ``load(reader, data, base, tool_frame, tool_offset) -> Robot``: ``data`` is
#: the whole ``robot:`` mapping, ``base`` the folder relative paths start from.
Loader = Callable[[FieldReader, dict, Path, "str | None", "np.ndarray | None"], Robot]


@dataclass(frozen=True)
class RobotSource:
    """One way to describe a robot in a scene file.

    Attributes:
        key: The field naming this source in ``robot:`` (``urdf``, ...).
        description: One line for the docs and error messages.
        fields: The other fields it accepts beside ``key`` and ``tool``.
        load: Builds the robot (see :data:`Loader`); errors name the field.
    """

    key: str
    description: str
    fields: frozenset[str]
    load: Loader


ROBOT_SOURCES: dict[str, RobotSource] = {}


def register_robot_source(source: RobotSource) -> RobotSource:
    """Make ``source`` usable in scene files under its key."""
    ROBOT_SOURCES[source.key] = source
    return source


def robot_from_data(data: Any, source: str, base: Path, where: str = "robot") -> Robot:
    """The robot described by a scene file's ``robot:`` mapping.

    Args:
        data: The parsed mapping.
        source: The file it came from (named in errors).
        base: Folder that relative paths in it start from.
        where: Its dotted field in the file.

    Raises:
        InputError: Naming the file, the field and the value.
    """
    r = FieldReader(source)
    allowed = {"tool"} | set(ROBOT_SOURCES)
    for s in ROBOT_SOURCES.values():
        allowed |= s.fields
    r.mapping(data, where, allowed)
    kinds = [k for k in ROBOT_SOURCES if k in data]
    if len(kinds) != 1:
        raise r.error(where, f"give exactly one of {', '.join(ROBOT_SOURCES)}; got {sorted(data)}")
    chosen = ROBOT_SOURCES[kinds[0]]
    extra = set(data) - {"tool", chosen.key} - chosen.fields
    if extra:
        raise r.error(where, f"field(s) {sorted(extra)} do not apply to a {chosen.key} robot")
    tool = r.mapping(data.get("tool", {}), f"{where}.tool", {"frame", "offset"})
    offset = r.vector(tool["offset"], f"{where}.tool.offset", 3) if "offset" in tool else None
    frame = tool.get("frame")
    if frame is not None and not isinstance(frame, str):
        raise r.error(f"{where}.tool.frame", f"expected a frame name, got {frame!r}")
    robot = chosen.load(r, data, base, frame, offset)
    if robot.spec is None:
        robot.spec = _absolute(dict(data), base)
    return robot


def _absolute(data: dict, base: Path) -> dict:
    """``data`` with its file paths made absolute (for :meth:`Scene.to_yaml`)."""
    for key in ("urdf", "srdf", "dh"):
        if isinstance(data.get(key), str):
            data[key] = str((base / data[key]).resolve())
    if isinstance(data.get("package_dirs"), list):
        data["package_dirs"] = [str((base / d).resolve()) for d in data["package_dirs"]]
    return data


def _in_file(r: FieldReader, exc: InputError, where: str) -> InputError:
    """``exc`` (raised while building the robot) re-attributed to the scene file."""
    # Keep the whole message (it contains ": " itself), minus its own prefix.
    text = str(exc)
    for part in (exc.source, exc.field):
        if part and text.startswith(f"{part}: "):
            text = text[len(part) + 2 :]
    return r.error("robot.tool.frame" if exc.field == "tool.frame" else where, text)


def _load_example(r: FieldReader, data: dict, base: Path, frame, offset) -> Robot:
    name = data["example"]
    if not isinstance(name, str):
        raise r.error("robot.example", f"expected a robot name, got {name!r}")
    try:
        robot = load_example_robot(name, frame, offset)
    except InputError as exc:
        raise _in_file(r, exc, "robot.example") from None
    return robot


def _load_dh(r: FieldReader, data: dict, base: Path, frame, offset) -> Robot:
    if isinstance(data["dh"], dict):
        chain = chain_from_dict(data["dh"], source=f"{r.source}: robot.dh")
    else:
        chain = load_dh_file(r.path(data["dh"], "robot.dh", base))
    text, lengths = chain_to_urdf(chain)
    try:
        return Robot.from_urdf_string(
            text,
            name=chain.name,
            tool_frame=frame or TOOL_FRAME,
            tool_offset=offset,
            link_lengths=lengths,
            source=chain.name,
        )
    except InputError as exc:
        raise _in_file(r, exc, "robot.dh") from None


def _load_urdf(r: FieldReader, data: dict, base: Path, frame, offset) -> Robot:
    urdf = r.path(data["urdf"], "robot.urdf", base)
    srdf = r.path(data["srdf"], "robot.srdf", base) if "srdf" in data else None
    dirs = data.get("package_dirs", [])
    if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
        raise r.error("robot.package_dirs", f"expected a list of folders, got {dirs!r}")
    locked_data = data.get("locked_joints", {})
    if not isinstance(locked_data, dict):
        raise r.error("robot.locked_joints", f"expected a mapping, got {locked_data!r}")
    locked = {str(k): r.number(v, f"robot.locked_joints.{k}") for k, v in locked_data.items()}
    if frame is None:
        raise r.error("robot.tool.frame", "a URDF robot needs a tool frame")
    return Robot.from_urdf_file(
        urdf,
        tool_frame=frame,
        tool_offset=offset,
        package_dirs=[str(urdf.parent), str(urdf.parent.parent)] + [str(base / d) for d in dirs],
        srdf_path=srdf,
        locked_joints=locked,
    )


register_robot_source(
    RobotSource("dh", "a DH table (file or inline mapping)", frozenset(), _load_dh)
)
register_robot_source(
    RobotSource(
        "urdf",
        "a URDF file",
        frozenset({"srdf", "package_dirs", "locked_joints"}),
        _load_urdf,
    )
)
register_robot_source(
    RobotSource("example", "a robot of example-robot-data by name", frozenset(), _load_example)
)
