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
      - {name: table, type: box, size: [1, 1, 0.1], xyz: [0, 0, -0.05], touch_links: [base_link]}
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
from varplan_pin.core.errors import InputError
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
    allowed = {"name", "type", "xyz", "rpy", "quat_xyzw", "color", "touch_links", *SHAPES[kind]}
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
        name=name,
        type=kind,
        params=params,
        placement=placement_from_data(r, data, where),
        touch_links=_touch_links(r, data, where),
    )
    if kind == "mesh":
        try:
            obstacle.geometry()  # read and checked now (varplan_pin.core.meshes), cached
        except InputError as exc:
            raise r.error(f"{where}.file", str(exc)) from None
    return obstacle


def _touch_links(r: FieldReader, data: dict, where: str) -> tuple[str, ...] | None:
    """The ``touch_links`` list of link names, or None if absent (names checked later)."""
    if "touch_links" not in data:
        return None
    links = data["touch_links"]
    if not isinstance(links, list) or not all(isinstance(x, str) and x for x in links):
        raise r.error(f"{where}.touch_links", f"expected a list of link names, got {links!r}")
    return tuple(links)


def _check_touch_links(r: FieldReader, robot: Robot, obstacles: list[Obstacle]) -> None:
    """Every obstacle's ``touch_links`` names links of ``robot`` that carry collision geometry."""
    for i, obstacle in enumerate(obstacles):
        unknown = robot.unknown_links(obstacle.touch_links or ())
        if unknown:
            raise r.error(
                f"obstacles[{i}].touch_links",
                f"obstacle {obstacle.name!r}: {unknown} are not links with collision geometry; "
                f"links: {list(robot.collision_links)}",
            )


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
        unknown = robot.unknown_links(payload.touch_links or ())
        if unknown:
            raise r.error(
                f"attached[{i}].touch_links",
                f"{unknown} are not links with collision geometry; "
                f"links: {list(robot.collision_links)}",
            )
        try:
            robot = robot.with_attached(
                payload.name, payload.geometry(), payload.placement, payload.touch_links
            )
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
    _check_touch_links(r, robot, obstacles)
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


PAPER_PREFIX = "paper:"  # the paper's scenes (varplan_pin.data.PAPER_SCENES)
SCENE_PREFIX = "scene:"  # every other packaged scene
_GROUPS = {
    PAPER_PREFIX: "the paper's scenes",
    SCENE_PREFIX: "the packaged scenes outside the paper",
}


def _group(prefix: str) -> dict[str, Path]:
    return data.paper_scenes() if prefix == PAPER_PREFIX else data.other_scenes()


def packaged_scenes() -> dict[str, Path]:
    """The scenes shipped with the package, by the names :func:`load_scene` takes.

    The paper's first, as ``paper:NAME`` in the paper's order, then the
    others as ``scene:NAME``: ``{"paper:planar_three_obstacles": Path(...),
    ..., "scene:carry_upright": Path(...)}``.
    """
    return {prefix + name: path for prefix in _GROUPS for name, path in _group(prefix).items()}


def _matches(scenes: dict[str, Path], name: str) -> list[str]:
    """``name`` if it is one of ``scenes``, else the names it is a prefix of."""
    if name in scenes:
        return [name]
    return [stem for stem in scenes if stem.startswith(name)] if name else []


def packaged_scene_path(spec: str) -> Path:
    """The file of the packaged scene ``spec``: ``paper:NAME`` or ``scene:NAME``,
    where NAME is the file stem or a unique prefix of it within its group.

    Raises:
        InputError: No packaged scene of that group, or several, match NAME
            (a name of the other group is pointed to by its own prefix).
    """
    prefix = next((p for p in _GROUPS if spec.startswith(p)), None)
    if prefix is None:
        raise InputError(
            f"expected {' or '.join(p + 'NAME' for p in _GROUPS)}, got {spec!r}", field="scene"
        )
    name = spec[len(prefix) :]
    scenes = _group(prefix)
    matches = _matches(scenes, name)
    if len(matches) == 1:
        return scenes[matches[0]]
    if not matches:
        other = next(p for p in _GROUPS if p != prefix)
        elsewhere = _matches(_group(other), name)
        if len(elsewhere) == 1:
            raise InputError(
                f"{spec!r} is not one of {_GROUPS[prefix]}; use {other + elsewhere[0]}",
                field="scene",
            )
    names = ", ".join(packaged_scenes())
    why = f"ambiguous ({', '.join(prefix + m for m in matches)})" if matches else "unknown"
    raise InputError(f"{why} packaged scene {spec!r}; packaged: {names}", field="scene")


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene YAML file (see the module docstring).

    Args:
        path: A file, or a scene shipped with the package: ``paper:NAME``
            for the paper's scenes, ``scene:NAME`` for the others
            (``varplan scenes`` lists both; a unique prefix of the name is
            enough, e.g. ``paper:planar``).
    """
    if isinstance(path, str) and path.startswith(tuple(_GROUPS)):
        path = packaged_scene_path(path)
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a scene file", source=str(path))
    text = read_text_file(path, "scene")
    data = load_yaml(text, str(path))
    return scene_from_dict(data, source=str(path), base=path.parent.resolve())
