"""Scenes: a robot, obstacles, a task and planner options, from one YAML file.

Format (every field checked; unknown fields are errors)::

    name: planar_three_obstacles
    description: what came from the paper and what was chosen
    robot:                       # exactly one of dh / urdf / example
      dh: ../robots/planar8.yaml # DH table, relative to this file
      # urdf: path.urdf          # with optional srdf:, package_dirs:, locked_joints:
      # example: panda           # a robot of example-robot-data
      tool: {frame: tool, offset: [0, 0, 0]}   # optional
    obstacles:
      - {name: o1, type: box, size: [2, 2, 2], xyz: [1, 2, 0], rpy: [0, 0, 0]}
      - {type: sphere, radius: 1.0, xyz: [0, 0, 0]}
      - {type: cylinder, radius: 0.5, length: 3.0, xyz: [0, 0, 0]}
      - {type: capsule, radius: 0.5, length: 3.0, xyz: [0, 0, 0]}
      - {type: mesh, file: part.stl, scale: [1, 1, 1], xyz: [0, 0, 0]}
    task:
      start: {position: [40, 30, 0]}  # or {configuration: [...]}
      goal: {position: [30, 10, 0]}   # or {pose: {xyz: [...], rpy: [...]}}
    planner: {num_control_points: 12, clearance: 0.2}   # PlannerOptions

Lengths are in metres, angles in radians. Cylinders and capsules lie along
their local z axis; ``length`` excludes a capsule's caps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import FieldReader, placement_from_data
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import EndCondition, end_from_data
from varplan_pin.geometry.obstacles import SHAPES, Obstacle
from varplan_pin.robots.dh import (
    TOOL_FRAME,
    chain_from_dict,
    chain_to_robot,
    chain_to_urdf,
    load_dh_file,
)
from varplan_pin.robots.example_robots import load_example_robot
from varplan_pin.robots.robot import Robot
from varplan_pin.scene.scene import Scene


def _obstacle(r: FieldReader, data: Any, index: int, base: Path) -> Obstacle:
    where = f"obstacles[{index}]"
    if not isinstance(data, dict):
        raise r.error(where, f"expected a mapping, got {data!r}")
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in SHAPES:
        raise r.error(f"{where}.type", f"expected one of {sorted(SHAPES)}, got {kind!r}")
    allowed = {"name", "type", "xyz", "rpy", "quat_xyzw", "color", *SHAPES[kind]}
    if kind == "mesh":
        allowed.add("scale")
    r.mapping(data, where, allowed, set(SHAPES[kind]))
    params: dict[str, Any] = {}
    if kind == "box":
        params["size"] = r.vector(data["size"], f"{where}.size", 3, positive=True).tolist()
    if kind in ("sphere", "cylinder", "capsule"):
        params["radius"] = r.number(data["radius"], f"{where}.radius", positive=True)
    if kind in ("cylinder", "capsule"):
        params["length"] = r.number(data["length"], f"{where}.length", positive=True)
    if kind == "mesh":
        path = r.path(data["file"], f"{where}.file", base)
        params["file"] = str(path)
        params["scale"] = r.vector(data.get("scale", [1, 1, 1]), f"{where}.scale", 3, True).tolist()
    name = data.get("name", f"obstacle{index}")
    if not isinstance(name, str) or not name:
        raise r.error(f"{where}.name", f"expected a non-empty string, got {name!r}")
    obstacle = Obstacle(
        name=name, type=kind, params=params, placement=placement_from_data(r, data, where)
    )
    if kind == "mesh":
        try:
            geometry = obstacle.geometry()
            if geometry.num_tris == 0:
                raise ValueError("no triangles")
        except Exception as exc:  # Coal raises bare exceptions on unreadable meshes
            raise r.error(f"{where}.file", f"cannot load mesh {params['file']!r} ({exc})") from None
    return obstacle


def _end(r: FieldReader, data: Any, where: str, robot: Robot) -> EndCondition:
    return end_from_data(data, robot, r.source, where)


def _in_scene(r: FieldReader, exc: InputError, where: str) -> InputError:
    """``exc`` (raised while building the robot) re-attributed to the scene file."""
    # Keep the whole message (it contains ": " itself), minus its own prefix.
    text = str(exc)
    for part in (exc.source, exc.field):
        if part and text.startswith(f"{part}: "):
            text = text[len(part) + 2 :]
    return r.error("robot.tool.frame" if exc.field == "tool.frame" else where, text)


def _robot(r: FieldReader, data: Any, base: Path) -> Robot:
    allowed = {"dh", "urdf", "srdf", "example", "tool", "package_dirs", "locked_joints"}
    r.mapping(data, "robot", allowed)
    kinds = [k for k in ("dh", "urdf", "example") if k in data]
    if len(kinds) != 1:
        raise r.error("robot", f"give exactly one of dh, urdf, example; got {sorted(data)}")
    tool = r.mapping(data.get("tool", {}), "robot.tool", {"frame", "offset"})
    offset = r.vector(tool["offset"], "robot.tool.offset", 3) if "offset" in tool else None
    frame = tool.get("frame")
    if frame is not None and not isinstance(frame, str):
        raise r.error("robot.tool.frame", f"expected a frame name, got {frame!r}")
    if "example" in data:
        name = data["example"]
        if not isinstance(name, str):
            raise r.error("robot.example", f"expected a robot name, got {name!r}")
        try:
            return load_example_robot(name, frame, offset)
        except InputError as exc:
            raise _in_scene(r, exc, "robot.example") from None
    if "dh" in data:
        if isinstance(data["dh"], dict):
            chain = chain_from_dict(data["dh"], source=f"{r.source}: robot.dh")
        else:
            chain = load_dh_file(r.path(data["dh"], "robot.dh", base))
        if frame is None and offset is None:
            return chain_to_robot(chain)
        # A fresh model: the default robot's model already carries the tool frame.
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
            raise _in_scene(r, exc, "robot.dh") from None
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


def scene_from_dict(data: Any, source: str = "<scene>", base: Path | None = None) -> Scene:
    """Validate a scene mapping (the parsed YAML) into a :class:`Scene`."""
    r = FieldReader(source)
    base = base or Path.cwd()
    r.mapping(
        data,
        "",
        {"name", "description", "robot", "obstacles", "task", "planner"},
        {"robot", "task"},
    )
    robot = _robot(r, data["robot"], base)
    obstacles_data = data.get("obstacles", []) or []
    if not isinstance(obstacles_data, list):
        raise r.error("obstacles", f"expected a list, got {obstacles_data!r}")
    obstacles = [_obstacle(r, o, i, base) for i, o in enumerate(obstacles_data)]
    names = [o.name for o in obstacles]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise r.error("obstacles", f"duplicate obstacle name(s) {duplicates}")
    task = r.mapping(data["task"], "task", {"start", "goal"}, {"start", "goal"})
    options = PlannerOptions.from_dict(data.get("planner", {}) or {}, source)
    if options.joint_weights is not None and len(options.joint_weights) != robot.num_joints:
        raise r.error(
            "planner.joint_weights",
            f"{len(options.joint_weights)} weights for {robot.num_joints} joints",
        )
    description = data.get("description", "")
    if not isinstance(description, str):
        raise r.error("description", f"expected text, got {description!r}")
    return Scene(
        name=str(data.get("name", Path(source).stem)),
        robot=robot,
        obstacles=obstacles,
        start=_end(r, task["start"], "task.start", robot),
        goal=_end(r, task["goal"], "task.goal", robot),
        options=options,
        description=description,
        source=source,
    )


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene YAML file (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"cannot read scene ({exc.strerror})", source=str(path)) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InputError(f"malformed YAML ({exc})".replace("\n", " "), source=str(path)) from None
    return scene_from_dict(data, source=str(path), base=path.parent.resolve())
