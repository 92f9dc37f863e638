"""Scene files: every shipped scene loads; every kind of mistake is named precisely."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import PLANAR8, PLANAR_SCENE, SCENES

from varplan_pin.core.errors import InputError
from varplan_pin.core.meshes import bvh_arrays, mesh_stats
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Configuration, EndCondition, Pose, Position, end_from_dict
from varplan_pin.geometry.obstacles import SHAPES, Obstacle
from varplan_pin.robots.robot import Robot
from varplan_pin.scene import Scene, load_scene, scene_from_dict

SCENE_FILES = sorted(SCENES.glob("*.yaml"))

TETRAHEDRON_STL = """solid tet
facet normal 0 0 -1
 outer loop
  vertex 0 0 0
  vertex 0 1 0
  vertex 1 0 0
 endloop
endfacet
facet normal 0 -1 0
 outer loop
  vertex 0 0 0
  vertex 1 0 0
  vertex 0 0 1
 endloop
endfacet
facet normal -1 0 0
 outer loop
  vertex 0 0 0
  vertex 0 0 1
  vertex 0 1 0
 endloop
endfacet
facet normal 1 1 1
 outer loop
  vertex 1 0 0
  vertex 0 1 0
  vertex 0 0 1
 endloop
endfacet
endsolid tet
"""


# ------------------------------------------------------------ shipped scenes
def test_there_are_scenes():
    assert PLANAR_SCENE in SCENE_FILES


@pytest.fixture(scope="module", params=SCENE_FILES, ids=[p.stem for p in SCENE_FILES])
def shipped(request):
    return request.param, load_scene(request.param)


def check_end(end: EndCondition, robot: Robot):
    assert isinstance(end, EndCondition)
    if isinstance(end, Configuration):
        assert end.q.shape == (robot.num_joints,)
        assert robot.within_limits(end.q)
    elif isinstance(end, Position):
        assert end.target.shape == (3,) and np.all(np.isfinite(end.target))
    else:
        assert isinstance(end, Pose)
        rotation = end.target.rotation
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-9)
    # The target is within the chain's reach of its first joint: the task is not absurd.
    pin.forwardKinematics(robot.model, robot.data, pin.neutral(robot.model))
    first_joint = robot.data.oMi[1].translation
    assert np.linalg.norm(end.target_position(robot) - first_joint) <= robot.reach + 1e-6
    # Round trip through the JSON form.
    again = end_from_dict(end.to_dict())
    assert type(again) is type(end)
    np.testing.assert_allclose(again.target_position(robot), end.target_position(robot), atol=1e-9)


def test_shipped_scene_loads(shipped):
    path, scene = shipped
    assert isinstance(scene, Scene)
    assert scene.source == str(path)
    assert isinstance(scene.name, str) and scene.name
    assert isinstance(scene.description, str)
    # Robot
    robot = scene.robot
    assert isinstance(robot, Robot)
    assert robot.num_joints >= 1 and robot.model.nq == robot.model.nv
    assert np.all(robot.lower < robot.upper)
    assert len(robot.collision_model.geometryObjects) >= 1
    # Obstacles
    names = [o.name for o in scene.obstacles]
    assert len(set(names)) == len(names)
    for obstacle in scene.obstacles:
        assert isinstance(obstacle, Obstacle)
        assert obstacle.type in SHAPES
        assert isinstance(obstacle.geometry(), coal.CollisionGeometry)
        assert np.all(np.isfinite(obstacle.placement.homogeneous))
    # Task
    check_end(scene.start, robot)
    check_end(scene.goal, robot)
    # Options are valid and survive a round trip.
    assert isinstance(scene.options, PlannerOptions)
    again = PlannerOptions.from_dict(scene.options.to_dict(), str(path))
    assert again == scene.options


def test_planar_scene_content(planar_scene):
    scene = planar_scene
    assert scene.name == "planar_three_obstacles"
    assert scene.robot.num_joints == 8
    np.testing.assert_allclose(scene.robot.tool_position(np.zeros(8)), [54.0, 0.0, 0.0])
    assert [o.name for o in scene.obstacles] == ["between", "above", "below"]
    assert all(o.type == "cylinder" for o in scene.obstacles)
    centres = {o.name: o.placement.translation for o in scene.obstacles}
    np.testing.assert_allclose(centres["between"], [37.0, 19.0, 0.0])
    radii = {o.name: o.params["radius"] for o in scene.obstacles}
    assert radii == {"between": 3.0, "above": 4.0, "below": 3.5}
    assert isinstance(scene.start, Position) and isinstance(scene.goal, Position)
    np.testing.assert_allclose(scene.start.target, [40.0, 30.0, 0.0])
    np.testing.assert_allclose(scene.goal.target, [30.0, 10.0, 0.0])
    assert scene.options.num_control_points == 12
    assert scene.options.clearance == 0.2
    assert scene.options.activation_distance == 3.0


# ------------------------------------------------------------- valid variants
def base_scene() -> dict:
    return {
        "name": "test",
        "robot": {"dh": str(PLANAR8)},
        "obstacles": [
            {"name": "ball", "type": "sphere", "radius": 1.0, "xyz": [20.0, 20.0, 0.0]},
            {"name": "crate", "type": "box", "size": [2.0, 2.0, 2.0], "xyz": [10.0, -20.0, 0.0]},
        ],
        "task": {"start": {"position": [40.0, 30.0, 0.0]}, "goal": {"position": [30.0, 10.0, 0.0]}},
        "planner": {"num_control_points": 8},
    }


def write(tmp_path, data, name="scene.yaml"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def test_minimal_variant_loads(tmp_path):
    scene = load_scene(write(tmp_path, base_scene()))
    assert scene.name == "test"
    assert scene.options.num_control_points == 8
    assert scene.options.order == PlannerOptions().order  # defaults fill the rest


def test_every_obstacle_type_and_end_kind(tmp_path):
    (tmp_path / "tet.stl").write_text(TETRAHEDRON_STL)
    data = base_scene()
    data["obstacles"] = [
        {"name": "b", "type": "box", "size": [1, 2, 3], "xyz": [1, 2, 3], "rpy": [0.1, 0.2, 0.3]},
        {"name": "s", "type": "sphere", "radius": 0.5},
        {"name": "c", "type": "cylinder", "radius": 0.5, "length": 2.0, "quat_xyzw": [0, 0, 1, 1]},
        {"name": "k", "type": "capsule", "radius": 0.5, "length": 2.0},
        {"name": "m", "type": "mesh", "file": "tet.stl", "scale": [2, 2, 2]},
    ]
    data["task"] = {
        "start": {"configuration": [0.1] * 8},
        "goal": {"pose": {"xyz": [30.0, 10.0, 0.0], "rpy": [0.0, 0.0, 0.5]}},
    }
    scene = load_scene(write(tmp_path, data))
    kinds = {o.name: o for o in scene.obstacles}
    assert isinstance(kinds["b"].geometry(), coal.Box)
    np.testing.assert_allclose(2 * kinds["b"].geometry().halfSide, [1, 2, 3])
    np.testing.assert_allclose(kinds["b"].placement.rotation, pin.rpy.rpyToMatrix(0.1, 0.2, 0.3))
    assert isinstance(kinds["s"].geometry(), coal.Sphere)
    np.testing.assert_allclose(kinds["s"].placement.translation, 0.0)
    assert isinstance(kinds["c"].geometry(), coal.Cylinder)
    # quat (0, 0, 1, 1) normalised: a quarter turn about z.
    np.testing.assert_allclose(kinds["c"].placement.rotation @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    assert isinstance(kinds["k"].geometry(), coal.Capsule)
    mesh = kinds["m"].geometry()
    assert mesh.num_tris == 4
    assert kinds["m"].params["file"] == str((tmp_path / "tet.stl").resolve())
    assert isinstance(scene.start, Configuration)
    np.testing.assert_allclose(scene.start.q, 0.1)
    assert isinstance(scene.goal, Pose)
    np.testing.assert_allclose(scene.goal.target.translation, [30.0, 10.0, 0.0])
    # Obstacles survive their JSON form.
    again = scene_from_dict(
        {**data, "obstacles": [o.to_dict() for o in scene.obstacles]}, base=tmp_path
    )
    for a, b in zip(scene.obstacles, again.obstacles, strict=True):
        assert (a.name, a.type) == (b.name, b.type)
        assert a.placement.isApprox(b.placement, 1e-12)


def test_inline_dh_table_and_tool_offset(tmp_path):
    data = base_scene()
    data["robot"] = {
        "dh": {"width": 0.1, "joints": [{"a": 1.0}, {"a": 1.0}]},
        "tool": {"offset": [0.5, 0.0, 0.0]},
    }
    data["task"] = {"start": {"position": [2.0, 0.5, 0]}, "goal": {"position": [0.0, 2.0, 0]}}
    scene = load_scene(write(tmp_path, data))
    assert scene.robot.num_joints == 2
    np.testing.assert_allclose(scene.robot.tool_position([0.0, 0.0]), [2.5, 0.0, 0.0])
    # A tool on another frame: the end of link 1 (its frame turns with joint 1).
    data["robot"]["tool"] = {"frame": "link1", "offset": [1.0, 0.0, 0.0]}
    scene = load_scene(write(tmp_path, data, "other_tool.yaml"))
    np.testing.assert_allclose(
        scene.robot.tool_position([0.5, 1.0]), [np.cos(0.5), np.sin(0.5), 0.0], atol=1e-12
    )


def test_example_robot_scene(tmp_path):
    data = base_scene()
    data["robot"] = {"example": "ur5"}
    data["obstacles"] = []
    data["task"] = {"start": {"configuration": [0.0] * 6}, "goal": {"position": [0.4, 0.2, 0.3]}}
    scene = load_scene(write(tmp_path, data))
    assert scene.robot.name == "ur5" and scene.obstacles == []


def test_empty_obstacle_list_and_planner(tmp_path):
    data = base_scene()
    data["obstacles"] = None
    data["planner"] = None
    scene = load_scene(write(tmp_path, data))
    assert scene.obstacles == []
    assert scene.options == PlannerOptions()


# -------------------------------------------------------------- error cases
def mutate(change):
    data = base_scene()
    change(data)
    return data


def _set(path, value):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return change


def _delete(path):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return change


ERROR_CASES = {
    "missing robot": (_delete(["robot"]), ["robot", "missing"]),
    "missing task": (_delete(["task"]), ["task"]),
    "missing goal": (_delete(["task", "goal"]), ["task.goal"]),
    "top-level typo": (_set(["obstacle"], []), ["obstacle", "unknown"]),
    "robot typo": (_set(["robot", "tol"], {}), ["robot", "tol"]),
    "two robot kinds": (_set(["robot", "example"], "panda"), ["robot", "exactly one"]),
    "no robot kind": (_set(["robot"], {}), ["robot", "exactly one"]),
    "unknown example": (_set(["robot"], {"example": "r2d2"}), ["robot.example", "r2d2", "panda"]),
    "example tool frame": (
        _set(["robot"], {"example": "ur5", "tool": {"frame": "nope"}}),
        ["robot.tool.frame", "nope"],
    ),
    "dh tool frame": (_set(["robot", "tool"], {"frame": "nope"}), ["robot.tool.frame", "nope"]),
    "tool offset length": (_set(["robot", "tool"], {"offset": [0, 0]}), ["robot.tool.offset"]),
    "missing dh file": (_set(["robot"], {"dh": "nowhere.yaml"}), ["robot.dh", "nowhere.yaml"]),
    "bad inline dh": (
        _set(["robot"], {"dh": {"width": 1.0, "joints": [{"a": "x"}]}}),
        ["robot.dh", "joints[0].a"],
    ),
    "unknown obstacle type": (
        _set(["obstacles", 0, "type"], "sphear"),
        ["obstacles[0].type", "sphear"],
    ),
    "missing obstacle type": (_delete(["obstacles", 0, "type"]), ["obstacles[0].type"]),
    "obstacle field typo": (_set(["obstacles", 0, "raduis"], 1.0), ["obstacles[0]", "raduis"]),
    "missing radius": (_delete(["obstacles", 0, "radius"]), ["obstacles[0].radius", "missing"]),
    "negative box size": (
        _set(["obstacles", 1, "size"], [2.0, -1.0, 2.0]),
        ["obstacles[1].size[1]"],
    ),
    "zero radius": (_set(["obstacles", 0, "radius"], 0.0), ["obstacles[0].radius"]),
    "radius not a number": (
        _set(["obstacles", 0, "radius"], "big"),
        ["obstacles[0].radius", "big"],
    ),
    "boolean radius": (_set(["obstacles", 0, "radius"], True), ["obstacles[0].radius"]),
    "rpy and quat": (
        _set(
            ["obstacles", 0],
            {"type": "sphere", "radius": 1, "rpy": [0, 0, 0], "quat_xyzw": [0, 0, 0, 1]},
        ),
        ["obstacles[0]", "rpy"],
    ),
    "zero quaternion": (
        _set(["obstacles", 0, "quat_xyzw"], [0, 0, 0, 0]),
        ["obstacles[0].quat_xyzw"],
    ),
    "duplicate names": (_set(["obstacles", 1, "name"], "ball"), ["obstacles", "ball", "duplicate"]),
    "obstacles not a list": (_set(["obstacles"], {"a": 1}), ["obstacles"]),
    "wrong vector length": (
        _set(["task", "goal", "position"], [30.0, 10.0]),
        ["task.goal.position"],
    ),
    "wrong xyz length": (_set(["obstacles", 1, "xyz"], [1, 2, 3, 4]), ["obstacles[1].xyz"]),
    "two end kinds": (
        _set(["task", "start"], {"position": [40, 30, 0], "configuration": [0] * 8}),
        ["task.start", "exactly one"],
    ),
    "unknown end kind": (_set(["task", "start"], {"place": [1, 2, 3]}), ["task.start", "place"]),
    "pose without xyz": (
        _set(["task", "start"], {"pose": {"rpy": [0, 0, 0]}}),
        ["task.start.pose.xyz"],
    ),
    "configuration too short": (
        _set(["task", "start"], {"configuration": [0.0] * 7}),
        ["task.start.configuration", "8"],
    ),
    "configuration outside limits": (
        _set(["task", "start"], {"configuration": [0, 0, 4.0, 0, 0, 0, 0, 0]}),
        ["task.start.configuration[2]", "limits"],
    ),
    "unknown planner option": (
        _set(["planner", "num_controlpoints"], 5),
        ["planner", "num_controlpoints"],
    ),
    "out-of-range option": (
        _set(["planner", "num_control_points"], 1),
        ["planner.num_control_points"],
    ),
    "fewer points than order": (
        _set(["planner"], {"num_control_points": 4, "order": 5}),
        ["planner.num_control_points"],
    ),
    "negative clearance": (_set(["planner", "clearance"], -0.1), ["planner.clearance"]),
    "activation below clearance": (
        _set(["planner"], {"clearance": 0.5, "activation_distance": 0.4}),
        ["planner.activation_distance"],
    ),
    "unknown measure": (_set(["planner", "measure"], "volume"), ["planner.measure", "volume"]),
    "float where int needed": (_set(["planner", "order"], 4.5), ["planner.order"]),
    "bad joint weights": (_set(["planner", "joint_weights"], [1, -1]), ["planner.joint_weights"]),
    "planner not a mapping": (_set(["planner"], [1, 2]), ["planner"]),
    "description not text": (_set(["description"], 5), ["description"]),
}


@pytest.mark.parametrize("case", sorted(ERROR_CASES))
def test_error_names_file_and_field(tmp_path, case):
    change, fragments = ERROR_CASES[case]
    path = write(tmp_path, mutate(change))
    with pytest.raises(InputError) as info:
        load_scene(path)
    message = str(info.value)
    assert str(path) in message, message
    for fragment in fragments:
        assert fragment in message, message


def test_malformed_yaml(tmp_path):
    path = write(tmp_path, "robot: {dh: planar8.yaml\ntask: [")
    with pytest.raises(InputError) as info:
        load_scene(path)
    message = str(info.value)
    assert str(path) in message and "YAML" in message
    assert "\n" not in message  # one line, for the CLI


def test_scene_must_be_a_mapping(tmp_path):
    path = write(tmp_path, "- just\n- a list\n")
    with pytest.raises(InputError, match="mapping") as info:
        load_scene(path)
    assert str(path) in str(info.value)


def test_missing_scene_file(tmp_path):
    path = tmp_path / "absent.yaml"
    with pytest.raises(InputError) as info:
        load_scene(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("radius: 1.0, xyz: [20.0, 20.0, .nan]", "obstacles[0].xyz[2]"),
        ("radius: 1.0, xyz: [.inf, 20.0, 0.0]", "obstacles[0].xyz[0]"),
        ("radius: .nan", "obstacles[0].radius"),
        ("radius: -.inf", "obstacles[0].radius"),
    ],
)
def test_nan_and_infinity_are_rejected(tmp_path, text, field):
    yaml_text = f"""
robot: {{dh: {PLANAR8}}}
obstacles:
  - {{name: ball, type: sphere, {text}}}
task:
  start: {{position: [40.0, 30.0, 0.0]}}
  goal: {{position: [30.0, 10.0, 0.0]}}
"""
    path = write(tmp_path, yaml_text)
    with pytest.raises(InputError) as info:
        load_scene(path)
    message = str(info.value)
    assert str(path) in message and field in message and "finite" in message


def test_nan_in_task_is_rejected(tmp_path):
    text = f"""
robot: {{dh: {PLANAR8}}}
task:
  start: {{position: [40.0, 30.0, 0.0]}}
  goal: {{position: [30.0, .nan, 0.0]}}
"""
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_scene(path)
    assert str(path) in str(info.value) and "task.goal.position[1]" in str(info.value)


def test_nan_planner_option_is_rejected(tmp_path):
    text = yaml.safe_dump(base_scene()) + "\n"
    text = text.replace("planner:\n", "planner:\n  clearance: .nan\n")
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_scene(path)
    assert str(path) in str(info.value) and "planner.clearance" in str(info.value)


def test_nonexistent_mesh_file(tmp_path):
    data = base_scene()
    data["obstacles"] = [{"name": "part", "type": "mesh", "file": "missing_part.stl"}]
    path = write(tmp_path, data)
    with pytest.raises(InputError) as info:
        load_scene(path)
    message = str(info.value)
    assert str(path) in message and "obstacles[0].file" in message and "missing_part.stl" in message


def test_unreadable_mesh_file(tmp_path):
    (tmp_path / "junk.stl").write_text("this is not a mesh\n")
    data = base_scene()
    data["obstacles"] = [{"name": "part", "type": "mesh", "file": "junk.stl"}]
    path = write(tmp_path, data)
    with pytest.raises(InputError) as info:
        load_scene(path)
    message = str(info.value)
    assert str(path) in message and "obstacles[0].file" in message


MATERIAL_PER_FACE_CUBE = (
    "o cube\n"
    + "".join(f"v {x} {y} {z}\n" for x in (0, 1) for y in (0, 1) for z in (0, 1))
    + "".join(
        f"usemtl m{i}\nf {a} {b} {c} {d}\n"
        for i, (a, b, c, d) in enumerate(
            [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
        )
    )
)


def test_a_mesh_obstacle_is_read_by_the_mesh_reader(tmp_path):
    """A cube with a material per face (which Coal's own loader misreads) is a cube."""
    (tmp_path / "cube.obj").write_text(MATERIAL_PER_FACE_CUBE)
    data = base_scene()
    data["obstacles"] = [{"name": "part", "type": "mesh", "file": "cube.obj", "scale": [2, 1, 1]}]
    (obstacle,) = load_scene(write(tmp_path, data)).obstacles
    vertices, triangles = bvh_arrays(obstacle.geometry())
    assert len(triangles) == 12 and len(vertices) == 8
    assert mesh_stats(vertices, triangles).volume == pytest.approx(2.0)
    # A point 0.25 m out of each face's centre is 0.25 m from the mesh.
    centre = np.array([1.0, 0.5, 0.5])
    for axis, half in ((0, 1.0), (1, 0.5), (2, 0.5)):
        for sign in (-1.0, 1.0):
            point = centre.copy()
            point[axis] += sign * (half + 0.25)
            result = coal.DistanceResult()
            coal.distance(
                obstacle.geometry(),
                coal.Transform3s(),
                coal.Sphere(1e-9),
                coal.Transform3s(np.eye(3), point),
                coal.DistanceRequest(),
                result,
            )
            assert result.min_distance == pytest.approx(0.25, abs=1e-6)
    direct = Obstacle.mesh("part", tmp_path / "cube.obj", scale=[2, 1, 1])
    assert direct.geometry() is obstacle.geometry()  # one reading, shared


def test_a_mesh_obstacle_with_a_nan_vertex_is_one_line_naming_field_and_file(tmp_path):
    (tmp_path / "nan.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    data = base_scene()
    data["obstacles"] = [{"name": "part", "type": "mesh", "file": "nan.obj"}]
    path = write(tmp_path, data)
    with pytest.raises(InputError) as info:
        load_scene(path)
    message = str(info.value)
    assert message.startswith(f"{path}: obstacles[0].file: obstacle 'part': ")
    assert "nan.obj" in message and "not finite" in message and "\n" not in message
    with pytest.raises(InputError, match="nan.obj.*not finite"):
        Obstacle.mesh("part", tmp_path / "nan.obj")


def test_relative_paths_resolve_against_the_scene_file(tmp_path):
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm.yaml").write_text(PLANAR8.read_text())
    (tmp_path / "scenes").mkdir()
    data = base_scene()
    data["robot"] = {"dh": "../robots/arm.yaml"}
    scene = load_scene(write(tmp_path / "scenes", data))
    assert scene.robot.num_joints == 8
