"""Every collision mesh the planner uses is its file read right.

The planner's geometry (the Coal BVHs in ``robot.collision_model``) is
compared with trimesh reading the same file on its own (faces, merged
vertices, area, volume, bounds within 0.1 %), for hand-written URDFs, for
every shipped mesh and for every collision mesh of example-robot-data's URDFs;
the bounds are also compared with Coal's own loader (which reads vertices
right even where it gets triangles wrong), a reader that shares no code with
trimesh or pycollada.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import ROBOTS, bvh_numbers, numbers_disagree, trimesh_reference

from varplan_pin.core.errors import InputError
from varplan_pin.core.meshes import (
    MESH_SUFFIXES,
    clear_mesh_cache,
    mesh_cache_counts,
    read_mesh,
)
from varplan_pin.robots.collision_meshes import resolve_mesh_uri, urdf_collision_model
from varplan_pin.robots.example_robots import load_example_robot, robots_folder
from varplan_pin.robots.robot import Robot

CUBE = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
CUBE_QUADS = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]


def cube_obj(path: Path) -> Path:
    """A unit cube, one material per face (a file Coal's loader misreads)."""
    lines = ["o cube"] + [f"v {x} {y} {z}" for x, y, z in CUBE]
    for i, quad in enumerate(CUBE_QUADS):
        lines += [f"usemtl m{i}", "f " + " ".join(str(k + 1) for k in quad)]
    path.write_text("\n".join(lines) + "\n")
    return path


def millimetre_dae(path: Path) -> Path:
    """A 10 mm cube in a DAE whose unit is the millimetre (and whose up axis is Y)."""
    import trimesh

    trimesh.creation.box(extents=[10.0, 10.0, 10.0]).export(str(path))
    text = path.read_text()
    text = text.replace("<asset>", '<asset><unit meter="0.001" name="mm"/><up_axis>Y_UP</up_axis>')
    path.write_text(text)
    return path


def arm_urdf(collisions: str) -> str:
    return f"""<robot name="arm">
  <link name="base"/>
  <link name="l1">{collisions}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


def mesh_collision(path: Path) -> str:
    return f'<collision><geometry><mesh filename="{path}"/></geometry></collision>'


def geometry(robot: Robot, name: str) -> pin.GeometryObject:
    return robot.collision_model.geometryObjects[robot.collision_model.getGeometryId(name)]


def collada_unit(path: str) -> float:
    """A DAE's ``<unit meter>`` (1 for other files), read with ElementTree."""
    if not path.lower().endswith(".dae"):
        return 1.0
    for element in ET.parse(path).getroot().iter():
        if element.tag.endswith("}unit") or element.tag == "unit":
            return float(element.get("meter", "1"))
    return 1.0


def check_against_readers(geom: pin.GeometryObject, coal_bounds: bool = True) -> list[str]:
    """Where the planner's BVH of ``geom`` differs from trimesh (and Coal's vertex bounds).

    The planner reads OBJ files with trimesh's code, the reference's, and
    DAE files with pycollada, which trimesh's DAE code also parses with: for
    these, Coal's loader (assimp) checks the bounds too. STL files, a plain
    list of triangles, are left to trimesh (Coal's loader would double the
    time of the walk over example-robot-data's large STL files).
    """
    path, scale = geom.meshPath, np.asarray(geom.meshScale, dtype=float)
    ours = bvh_numbers(geom.geometry)
    problems = numbers_disagree(ours, trimesh_reference(path, scale, collada_unit(path)))
    if coal_bounds and not path.lower().endswith(".stl"):
        loaded = coal.MeshLoader().load(path, scale * collada_unit(path))
        vertices = np.asarray(loaded.vertices()).reshape(-1, 3)
        extent = float(np.max(ours["bounds"][1] - ours["bounds"][0]))
        gap = np.max(np.abs(ours["bounds"] - [vertices.min(axis=0), vertices.max(axis=0)]))
        if gap > 1e-3 * extent:
            problems.append(f"bounds {gap:.3g} m from Coal's vertices")
    return problems


# ----------------------------------------------------------- hand-written URDF
def test_urdf_meshes_are_read_by_the_reader_and_put_where_pinocchio_put_them(tmp_path):
    (tmp_path / "pkg" / "meshes").mkdir(parents=True)
    cube_obj(tmp_path / "pkg" / "meshes" / "cube.obj")
    millimetre_dae(tmp_path / "pkg" / "meshes" / "mm.dae")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        arm_urdf(
            '<collision><geometry><box size="0.1 0.2 0.3"/></geometry></collision>'
            '<collision><origin xyz="0 0 0.5"/><geometry>'
            '<mesh filename="package://pkg/meshes/cube.obj" scale="1 2 3"/></geometry></collision>'
            '<collision><geometry><mesh filename="pkg/meshes/mm.dae" scale="2 2 2"/>'
            "</geometry></collision>"
        )
    )
    robot = Robot.from_urdf_file(urdf, tool_frame="l1", package_dirs=[str(tmp_path)])
    box, cube, dae = (geometry(robot, f"l1_{i}") for i in range(3))
    assert isinstance(box.geometry, coal.Box)
    np.testing.assert_allclose(box.geometry.halfSide, [0.05, 0.1, 0.15])
    assert cube.meshPath == str((tmp_path / "pkg" / "meshes" / "cube.obj").resolve())
    np.testing.assert_allclose(cube.meshScale, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(cube.placement.translation, [0.0, 0.0, 0.5])
    numbers = bvh_numbers(cube.geometry)
    assert (numbers["faces"], numbers["vertices"]) == (12, 8)
    assert numbers["volume"] == pytest.approx(6.0)
    assert check_against_readers(cube, coal_bounds=False) == []
    # The DAE: unit (mm) then the URDF's scale; its Y_UP ignored.
    np.testing.assert_allclose(bvh_numbers(dae.geometry)["bounds"], [[-0.01] * 3, [0.01] * 3])
    assert [(r.geometry, r.action) for r in robot.mesh_report] == [
        ("l1_1", "read"),
        ("l1_2", "read"),
    ]


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "not finite"),
        ("", "no triangles"),
        (None, "not found in the package folders"),
    ],
)
def test_a_bad_urdf_mesh_is_one_line_naming_urdf_link_and_file(tmp_path, content, expected):
    if content is not None:
        (tmp_path / "part.obj").write_text(content)
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        arm_urdf(
            '<collision><geometry><sphere radius="0.1"/></geometry></collision>'
            '<collision><geometry><mesh filename="package://part.obj"/></geometry></collision>'
        )
    )
    with pytest.raises(InputError) as info:
        Robot.from_urdf_file(urdf, tool_frame="l1")
    message = str(info.value)
    assert message.startswith(f"{urdf}: link[l1].collision[1].mesh: ")
    assert "part.obj" in message and expected in message
    assert "\n" not in message and ".cpp" not in message


def test_mesh_uris_resolve_as_pinocchio_resolves_them(tmp_path, monkeypatch):
    (tmp_path / "a" / "pkg").mkdir(parents=True)
    (tmp_path / "b" / "pkg").mkdir(parents=True)
    for folder in ("a", "b"):
        (tmp_path / folder / "pkg" / "m.stl").write_text("x")
    (tmp_path / "b" / "pkg" / "only_b.stl").write_text("x")
    dirs = [str(tmp_path / "a"), str(tmp_path / "b")]
    assert resolve_mesh_uri("package://pkg/m.stl", dirs) == f"{tmp_path}/a/pkg/m.stl"
    assert resolve_mesh_uri("model://pkg/only_b.stl", dirs) == f"{tmp_path}/b/pkg/only_b.stl"
    assert resolve_mesh_uri("pkg/m.stl", dirs) == f"{tmp_path}/a/pkg/m.stl"
    assert resolve_mesh_uri("file:///x/y.stl", dirs) == "/x/y.stl"
    assert resolve_mesh_uri("/x/y.stl", dirs) == "/x/y.stl"
    assert resolve_mesh_uri("package://pkg/none.stl", dirs) is None
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "b"))
    assert resolve_mesh_uri("package://pkg/only_b.stl", []) == f"{tmp_path}/b/pkg/only_b.stl"
    with pytest.raises(InputError, match="'http' is not handled"):
        resolve_mesh_uri("http://example.org/m.stl", dirs)


# --------------------------------------------------------- a user's GeometryModel
def test_a_users_misread_bvh_is_replaced_by_its_file_and_recorded(tmp_path):
    mesh = cube_obj(tmp_path / "cube.obj")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        arm_urdf(
            f'<collision><geometry><mesh filename="{mesh}" scale="2 2 2"/></geometry></collision>'
        )
    )
    model, collision, visual = pin.buildModelsFromUrdf(str(urdf))  # Coal's loader
    given = collision.geometryObjects[0].geometry
    assert bvh_numbers(given)["vertices"] != 8  # Coal misread it
    # And a BVH built in memory, with no file: kept as given.
    made = coal.BVHModelOBBRSS()
    made.beginModel(1, 3)
    made.addVertices(np.eye(3))
    made.addTriangles(np.array([[0, 1, 2]]))
    made.endModel()
    collision.addGeometryObject(pin.GeometryObject("made", 1, 0, pin.SE3.Identity(), made))
    robot = Robot.from_pinocchio(model, collision, visual, tool_frame="l1")
    fixed = geometry(robot, "l1_0")
    assert check_against_readers(fixed) == []
    assert bvh_numbers(fixed.geometry)["volume"] == pytest.approx(8.0)
    kept = geometry(robot, "made")
    assert kept.geometry.num_tris == 1
    np.testing.assert_array_equal(np.asarray(kept.geometry.vertices()), np.eye(3))
    records = {r.geometry: r for r in robot.mesh_report}
    assert records["l1_0"].action == "replaced" and "vertices instead of 8" in records["l1_0"].note
    assert records["made"].action == "kept"
    # The user's model is not changed.
    assert bvh_numbers(collision.geometryObjects[0].geometry)["vertices"] != 8


def test_a_users_bvh_that_agrees_with_its_file_is_kept(tmp_path):
    import trimesh

    path = tmp_path / "box.stl"
    trimesh.creation.box(extents=[0.1, 0.2, 0.3]).export(str(path))
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(arm_urdf(mesh_collision(path)))
    model, collision, visual = pin.buildModelsFromUrdf(str(urdf))
    robot = Robot.from_pinocchio(model, collision, visual, tool_frame="l1")
    assert [(r.geometry, r.action) for r in robot.mesh_report] == [("l1_0", "verified")]


def test_a_users_unreadable_mesh_file_is_refused(tmp_path):
    path = cube_obj(tmp_path / "cube.obj")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(arm_urdf(mesh_collision(path)))
    model, collision, visual = pin.buildModelsFromUrdf(str(urdf))
    path.write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InputError, match=r"collision_model\[l1_0\]\.meshPath: .*cube\.obj.*finite"):
        Robot.from_pinocchio(model, collision, visual, tool_frame="l1")


# ---------------------------------------------------------- the shipped meshes
def test_every_shipped_mesh_is_read_right():
    folder = ROBOTS / "mbm_panda"
    robot = Robot.from_urdf_file(folder / "panda.urdf", tool_frame="panda_hand")
    used = set()
    for geom in robot.collision_model.geometryObjects:
        assert isinstance(geom.geometry, coal.BVHModelBase), geom.name
        assert check_against_readers(geom) == [], geom.meshPath
        used.add(Path(geom.meshPath))
    shipped = {p.resolve() for p in folder.rglob("*") if p.suffix.lower() in MESH_SUFFIXES}
    assert shipped == used  # every shipped mesh file is a collision mesh, and checked
    # link6 (17 materials) is the file Coal's loader misreads.
    link6 = geometry(robot, "panda_link6_0")
    assert bvh_numbers(link6.geometry)["area"] == pytest.approx(0.0987, abs=1e-4)


def test_a_robot_loaded_again_reads_no_mesh_file():
    clear_mesh_cache()
    before = mesh_cache_counts()
    first = load_example_robot("panda")
    between = mesh_cache_counts()
    load_example_robot("panda")
    after = mesh_cache_counts()
    files = {r.file for r in first.mesh_report}
    assert between["reads"] - before["reads"] == len(files) == 9
    assert after["reads"] == between["reads"] and after["hits"] - between["hits"] == 9


# ----------------------------------------------------- example-robot-data
def _erd_folders() -> list[str]:
    return sorted({p.relative_to(robots_folder()).parts[0] for p in _erd_urdfs()})


def _erd_urdfs() -> list[Path]:
    return sorted(robots_folder().rglob("*.urdf"))


def _collision_uris(text: str) -> list[str]:
    root = ET.fromstring(text)
    return [m.get("filename", "") for m in root.findall("link/collision/geometry/mesh")]


@pytest.mark.parametrize("folder", _erd_folders())
def test_every_example_robot_data_collision_mesh_is_read_right(folder):
    share = robots_folder().parent.parent
    checked: dict[tuple, int] = {}  # (file, scale) -> triangles, each file compared once
    problems, refused = [], []
    for urdf in _erd_urdfs():
        if urdf.relative_to(robots_folder()).parts[0] != folder:
            continue
        text = urdf.read_text()
        if not _collision_uris(text):
            continue
        dirs = [str(urdf.parent), str(urdf.parent.parent), str(share), str(robots_folder())]
        try:
            model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError):
            # Pinocchio cannot read this URDF: its meshes are read on their own.
            for uri in _collision_uris(text):
                path = resolve_mesh_uri(uri, dirs)
                assert path is not None, (urdf, uri)
                read_mesh(path)
            continue
        try:
            collision, _ = urdf_collision_model(model, text, dirs, str(urdf))
        except InputError as exc:  # refused: the message must name a mesh file
            assert any(s in str(exc).lower() for s in MESH_SUFFIXES), str(exc)
            refused.append(str(exc))
            continue
        for geom in collision.geometryObjects:
            if not geom.meshPath or not Path(geom.meshPath).is_file():
                continue
            key = (geom.meshPath, tuple(np.asarray(geom.meshScale)))
            if key in checked:
                assert geom.geometry.num_tris == checked[key]
                continue
            checked[key] = geom.geometry.num_tris
            for problem in check_against_readers(geom):
                problems.append(f"{Path(geom.meshPath).name}: {problem}")
    assert problems == []
    assert refused == []  # none of these files is refused today
