"""Robots of example-robot-data, by name.

The ``example-robot-data`` wheel ships only data (no Python module) under its
install prefix: ``cmeel.prefix/share/example-robot-data/robots``. URDF mesh
URIs ``package://example-robot-data/robots/...`` resolve against the ``share``
folder above it.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from varplan_pin.core.errors import InputError
from varplan_pin.robots.robot import Robot


@dataclass(frozen=True)
class ExampleRobot:
    """Where one robot's files are and how to plan for it.

    Attributes:
        urdf: URDF path relative to the ``robots`` folder.
        srdf: SRDF path relative to the ``robots`` folder, or None.
        tool_frame: Frame of the tool point.
        tool_offset: Tool point in ``tool_frame`` [m].
        locked_joints: Joints not planned, with their locked value.
    """

    urdf: str
    srdf: str | None
    tool_frame: str
    tool_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    locked_joints: dict[str, float] = field(default_factory=dict)


EXAMPLE_ROBOTS: dict[str, ExampleRobot] = {
    "panda": ExampleRobot(
        urdf="panda_description/urdf/panda.urdf",
        srdf="panda_description/srdf/panda.srdf",
        tool_frame="panda_hand_tcp",
        # The fingers are not planned: locked half open.
        locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
    ),
    "ur3": ExampleRobot(
        urdf="ur_description/urdf/ur3_robot.urdf",
        srdf=None,
        tool_frame="tool0",
    ),
    "ur5": ExampleRobot(
        urdf="ur_description/urdf/ur5_robot.urdf",
        srdf="ur_description/srdf/ur5.srdf",
        tool_frame="tool0",
    ),
    "ur10": ExampleRobot(
        urdf="ur_description/urdf/ur10_robot.urdf",
        srdf=None,
        tool_frame="tool0",
    ),
    "kinova": ExampleRobot(
        urdf="kinova_description/robots/kinova.urdf",
        srdf="kinova_description/srdf/kinova.srdf",
        tool_frame="j2s6s200_end_effector",
    ),
    "xarm7": ExampleRobot(
        urdf="xarm_description/urdf/xarm7.urdf",
        srdf=None,
        tool_frame="link_eef",
    ),
    "z1": ExampleRobot(
        urdf="z1_description/urdf/z1.urdf",
        srdf=None,
        tool_frame="link06",
        # The gripper is not planned (its SRDF arm group is joint1..joint6): locked closed.
        locked_joints={"jointGripper": 0.0},
    ),
}


@cache
def robots_folder() -> Path:
    """The ``share/example-robot-data/robots`` folder of the installed wheel."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise InputError(
            "example-robot-data is not installed; `pip install example-robot-data`"
        ) from None
    folder = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not folder.is_dir():
        raise InputError(f"example-robot-data has no robots folder at {folder}")
    return folder


def load_example_robot(
    name: str,
    tool_frame: str | None = None,
    tool_offset: tuple[float, float, float] | None = None,
) -> Robot:
    """Load a robot of example-robot-data by name (see :data:`EXAMPLE_ROBOTS`)."""
    if name not in EXAMPLE_ROBOTS:
        raise InputError(
            f"unknown example robot {name!r}; available: {sorted(EXAMPLE_ROBOTS)}",
            field="robot.example",
        )
    entry = EXAMPLE_ROBOTS[name]
    folder = robots_folder()
    urdf = folder / entry.urdf
    robot = Robot.from_urdf_file(
        urdf,
        name=name,
        tool_frame=tool_frame or entry.tool_frame,
        tool_offset=tool_offset if tool_offset is not None else entry.tool_offset,
        package_dirs=[str(folder.parent.parent)],
        srdf_path=folder / entry.srdf if entry.srdf else None,
        locked_joints=entry.locked_joints,
    )
    tool: dict = {"frame": robot.tool_frame}
    if tool_offset is not None:
        tool["offset"] = [float(v) for v in tool_offset]
    robot.spec = {"example": name, "tool": tool}  # its name, not its URDF file
    return robot
