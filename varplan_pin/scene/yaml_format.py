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

from varplan_pin import data
from varplan_pin.constraints import path_constraints_from_data
from varplan_pin.core.errors import InputError, library_message
from varplan_pin.core.fields import (
    MAX_COORDINATE,
    FieldReader,
    placement_from_data,
    read_text_file,
)
from varplan_pin.core.options import PlannerOptions
from varplan_pin.core.yaml_input import load_yaml
from varplan_pin.ends import EndCondition, end_from_data
from varplan_pin.geometry.obstacles import SHAPES, Obstacle
from varplan_pin.planning.planner import check_collision_size
from varplan_pin.robots.robot import Robot
from varplan_pin.robots.sources import robot_from_data
from varplan_pin.scene.scene import Scene
from varplan_pin.solvers import BACKENDS


def _obstacle(
    r: FieldReader, data: Any, index: int, base: Path, section: str = "obstacles"
) -> Obstacle:
    where = f"{section}[{index}]"
    if not isinstance(data, dict):
        raise r.error(where, f"expected a mapping, got {data!r}")
    if isinstance(data.get("name"), str) and data["name"]:
        r = FieldReader(r.source, f"obstacle {data['name']!r}: ")  # errors name it too
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in SHAPES:
        raise r.error(f"{where}.type", f"expected one of {sorted(SHAPES)}, got {kind!r}")
    allowed = {"name", "type", "xyz", "rpy", "quat_xyzw", "color", *SHAPES[kind]}
    if kind == "mesh":
        allowed.add("scale")
    r.mapping(data, where, allowed, set(SHAPES[kind]))
    params: dict[str, Any] = {}
    big = MAX_COORDINATE
    if kind == "box":
        params["size"] = r.vector(data["size"], f"{where}.size", 3, True, big).tolist()
    if kind in ("sphere", "cylinder", "capsule"):
        params["radius"] = r.number(data["radius"], f"{where}.radius", True, big)
    if kind in ("cylinder", "capsule"):
        params["length"] = r.number(data["length"], f"{where}.length", True, big)
    if kind == "mesh":
        path = r.path(data["file"], f"{where}.file", base)
        params["file"] = str(path)
        scale = r.vector(data.get("scale", [1, 1, 1]), f"{where}.scale", 3, True, big)
        params["scale"] = scale.tolist()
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
            raise r.error(
                f"{where}.file",
                f"cannot load mesh {params['file']!r} ({library_message(exc)})",
            ) from None
    return obstacle


def _end(r: FieldReader, data: Any, where: str, robot: Robot) -> EndCondition:
    return end_from_data(data, robot, r.source, where)


def scene_from_dict(data: Any, source: str = "<scene>", base: Path | None = None) -> Scene:
    """Validate a scene mapping (the parsed YAML) into a :class:`Scene`."""
    r = FieldReader(source)
    base = base or Path.cwd()
    r.mapping(
        data,
        "",
        {"name", "description", "robot", "attached", "obstacles", "task", "planner"},
        {"robot", "task"},
    )
    robot = robot_from_data(data["robot"], source, base)
    # Payloads fixed to the tool frame (placements in that frame), as links.
    attached_data = data.get("attached", []) or []
    if not isinstance(attached_data, list):
        raise r.error("attached", f"expected a list, got {attached_data!r}")
    attached = [_obstacle(r, o, i, base, "attached") for i, o in enumerate(attached_data)]
    for i, payload in enumerate(attached):
        try:
            robot = robot.with_attached(payload.name, payload.geometry(), payload.placement)
        except InputError as error:
            raise r.error(f"attached[{i}].name", str(error)) from None
    obstacles_data = data.get("obstacles", []) or []
    if not isinstance(obstacles_data, list):
        raise r.error("obstacles", f"expected a list, got {obstacles_data!r}")
    check_collision_size(robot, len(obstacles_data), source)  # before any mesh is read
    obstacles = [_obstacle(r, o, i, base) for i, o in enumerate(obstacles_data)]
    names = [o.name for o in obstacles]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise r.error("obstacles", f"duplicate obstacle name(s) {duplicates}")
    task = r.mapping(data["task"], "task", {"start", "goal", "path_constraints"}, {"start", "goal"})
    options = PlannerOptions.from_dict(data.get("planner", {}) or {}, source)
    backend = BACKENDS.get(options.solver)
    if backend is None:
        raise r.error(
            "planner.solver", f"unknown solver {options.solver!r}; registered: {sorted(BACKENDS)}"
        )
    backend.check_options(options.solver_options, source, "planner.solver_options")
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
        attached=tuple(attached),
        path_constraints=path_constraints_from_data(
            task.get("path_constraints", []) or [], robot, source, "task.path_constraints"
        ),
    )


PACKAGED_PREFIX = "paper:"


def packaged_scenes() -> dict[str, Path]:
    """The scenes shipped with the package, by name (``paper:<name>``)."""
    return data.paper_scenes()


def packaged_scene_path(name: str) -> Path:
    """The file of the packaged scene ``name`` (its file stem, or a unique prefix).

    Raises:
        InputError: No packaged scene, or several, match ``name``.
    """
    scenes = packaged_scenes()
    if name in scenes:
        return scenes[name]
    matches = [stem for stem in scenes if stem.startswith(name)] if name else []
    if len(matches) == 1:
        return scenes[matches[0]]
    names = ", ".join(PACKAGED_PREFIX + s for s in scenes)
    why = f"ambiguous ({', '.join(matches)})" if matches else "unknown"
    raise InputError(
        f"{why} packaged scene {PACKAGED_PREFIX + name!r}; packaged: {names}", field="scene"
    )


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene YAML file (see the module docstring).

    Args:
        path: A file, or ``paper:<name>`` for a scene shipped with the
            package (``varplan scenes`` lists them; a unique prefix of the
            name is enough, e.g. ``paper:planar``).
    """
    if isinstance(path, str) and path.startswith(PACKAGED_PREFIX):
        path = packaged_scene_path(path[len(PACKAGED_PREFIX) :])
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a scene file", source=str(path))
    text = read_text_file(path, "scene")
    data = load_yaml(text, str(path))
    return scene_from_dict(data, source=str(path), base=path.parent.resolve())
