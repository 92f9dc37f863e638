"""Pages of robots with mesh files (example-robot-data): small, each mesh once, drawn.

One UR10 plan (about 2 s) feeds the page tests; Baxter (its URDF through
Pinocchio, as a user loads it) is drawn along a straight joint-space path,
which needs no planning. The headless Chromium render is skipped when no
Chromium is installed.
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import trimesh
from page_reader import commands, robot_object

import varplan_pin as vp
from varplan_pin.core.errors import InputError
from varplan_pin.planning.result import Result
from varplan_pin.robots.example_robots import load_example_robot, robots_folder
from varplan_pin.scene import Scene
from varplan_pin.viz import show, write_html
from varplan_pin.viz.browser import drawn, find_chromium, screenshot
from varplan_pin.viz.display_mesh import (
    DISPLAY_FACES,
    GHOST_FACES,
    geometry_object_parts,
    shape_parts,
)

CHROMIUM = find_chromium()
UR10_PAGE_BYTES = 5_000_000
BAXTER_PAGE_BYTES = 10_000_000


@pytest.fixture(scope="module")
def ur10():
    robot = load_example_robot("ur10")
    block = vp.Obstacle.box("block", [0.3, 0.3, 0.6], pin.SE3(np.eye(3), np.array([0.7, 0.3, 0.3])))
    planner = vp.Planner(robot, [block])
    start = np.array([0.0, -1.2, 1.2, -1.5, -1.57, 0.0])
    goal = np.array([1.2, -1.2, 1.2, -1.5, -1.57, 0.0])
    result = planner.plan(vp.Configuration(start), vp.Configuration(goal), seed=0)
    assert result.found, result.reason
    return planner, result


@pytest.fixture(scope="module")
def ur10_page(ur10, tmp_path_factory):
    planner, result = ur10
    return write_html(result, planner, tmp_path_factory.mktemp("ur10") / "ur10.html")


def straight_result(robot, start: np.ndarray, goal: np.ndarray, name: str) -> Result:
    """A result along the straight joint-space segment (order 4, 6 control points)."""
    s = np.linspace(0.0, 1.0, 11)
    return Result(
        True,
        "",
        name,
        "al",
        robot.joint_names,
        4,
        np.linspace(start, goal, 6),
        s,
        np.linspace(start, goal, 11),
    )


@pytest.fixture(scope="module")
def baxter():
    folder = robots_folder()
    description = folder / "baxter_description"
    model, collision, visual = pin.buildModelsFromUrdf(
        str(description / "urdf" / "baxter.urdf"), package_dirs=[str(folder.parent.parent)]
    )
    arm = {f"left_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")}
    return vp.Robot.from_pinocchio(
        model,
        collision,
        visual,
        tool_frame="left_gripper",
        locked_joints={name: 0.0 for name in list(model.names)[1:] if name not in arm},
        name="baxter",
    )


def _meshes(node: dict):
    """Every Mesh under a three.js object node."""
    if node["type"] == "Mesh":
        yield node
    for child in node.get("children", []):
        yield from _meshes(child)


def _faces(geometry: dict) -> int:
    index = geometry["data"]["index"]
    return (
        len(index["array"].data) // np.dtype(index["type"][: -len("Array")].lower()).itemsize // 3
    )


# ------------------------------------------------------------------- pages
def test_ur10_page_is_small_and_stores_each_mesh_once(ur10, ur10_page):
    planner, result = ur10
    assert ur10_page.stat().st_size <= UR10_PAGE_BYTES
    drawn_commands = commands(ur10_page.read_text())
    robot = robot_object(drawn_commands)
    geometries = {g["uuid"]: g for g in robot["geometries"]}
    assert len(geometries) == len(robot["geometries"])  # each stored once
    arm, ghosts = robot["object"]["children"]
    used = {m["geometry"] for m in _meshes(robot["object"])}
    assert used == set(geometries)  # each used, none missing

    # Packed binary arrays, not lists of numbers nor mesh files embedded as they are.
    for command in drawn_commands:
        for geometry in command.get("object", {}).get("geometries", []):
            assert not geometry["type"].startswith("_meshfile")
    for geometry in geometries.values():
        attributes = geometry["data"]["attributes"]
        assert attributes["position"]["type"] == "Float32Array"
        assert attributes["normal"]["type"] == "Int8Array" and attributes["normal"]["normalized"]
        assert not isinstance(attributes["position"]["array"], list)

    # Every ghost reuses the same meshes: one per moving link, coarser than the arm's.
    visuals = planner.robot.visual_model.geometryObjects
    moving = [g.name for g in visuals if g.parentJoint > 0]
    assert len(moving) < len(visuals)  # the base does not move: it has no ghost
    assert len(ghosts["children"]) == len(result.control_points)
    first = [m["geometry"] for m in _meshes(ghosts["children"][0])]
    for ghost in ghosts["children"]:
        assert [m["geometry"] for m in _meshes(ghost)] == first
        assert sorted({m["name"].rsplit("_", 1)[0] for m in _meshes(ghost)}) == sorted(moving)
    arm_faces = {
        link["name"]: sum(_faces(geometries[m["geometry"]]) for m in _meshes(link))
        for link in arm["children"]
    }
    # The decimation stops a few triangles above its target on some parts.
    assert max(arm_faces.values()) <= 1.05 * DISPLAY_FACES
    ghost_faces = {}
    for mesh in _meshes(ghosts["children"][0]):
        link = mesh["name"].rsplit("_", 1)[0]
        ghost_faces[link] = ghost_faces.get(link, 0) + _faces(geometries[mesh["geometry"]])
    assert all(ghost_faces[link] < arm_faces[link] for link in ghost_faces)
    assert sum(ghost_faces.values()) <= 0.5 * sum(arm_faces[link] for link in ghost_faces)
    assert min(ghost_faces.values()) <= GHOST_FACES

    # The arm keeps the mesh files' colours (none of them Pinocchio's default grey).
    materials = {m["uuid"]: m["color"] for m in robot["materials"]}
    colours = {materials[m["material"]] for m in _meshes(arm)}
    assert len(colours) >= 3 and int(0.9 * 255) * 0x010101 not in colours


def test_pages_from_a_planner_a_robot_or_a_scene_draw_the_same_robot(ur10, ur10_page, tmp_path):
    planner, result = ur10
    from_robot = write_html(result, planner.robot, tmp_path / "r.html", obstacles=planner.obstacles)
    a, b = commands(ur10_page.read_text()), commands(from_robot.read_text())
    assert robot_object(a) == robot_object(b)  # the same page: uuids come from names
    objects_b = {c["path"]: c["object"] for c in b if c["type"] == "set_object"}
    assert [c["object"] for c in a if c["path"] == "/meshcat/obstacles/block"] == [
        objects_b["/meshcat/obstacles/block"]
    ]
    # A robot alone: nothing else.
    bare = commands(write_html(result, planner.robot, tmp_path / "bare.html").read_text())
    assert not any(c["path"].startswith("/meshcat/obstacles") for c in bare)


def _triad_origin(drawn_commands, label: str) -> np.ndarray:
    """Where the frame ``targets/<label>/0`` is: the origin of its x box's placement."""
    (command,) = [
        c
        for c in drawn_commands
        if c["type"] == "set_transform" and c["path"] == f"/meshcat/targets/{label}/0/x"
    ]
    matrix = np.reshape(command["matrix"], (4, 4), order="F")
    (box,) = [
        c
        for c in drawn_commands
        if c["type"] == "set_object" and c["path"] == f"/meshcat/targets/{label}/0/x"
    ]
    length = box["object"]["geometries"][0]["width"]  # the box along x: the frame's length
    return matrix[:3, 3] - 0.5 * length * matrix[:3, 0]


def test_frames_at_the_path_ends_or_at_the_given_end_conditions(ur10, ur10_page, tmp_path):
    planner, result = ur10
    robot = planner.robot
    drawn_commands = commands(ur10_page.read_text())
    for label, q in (("start", result.control_points[0]), ("goal", result.control_points[-1])):
        np.testing.assert_allclose(
            _triad_origin(drawn_commands, label), robot.tool_position(q), atol=1e-9
        )

    # Given end conditions: their targets, a Scene's included.
    target = pin.SE3(np.eye(3), robot.tool_position(result.control_points[-1]) + [0.0, 0.0, 0.1])
    page = write_html(result, planner, tmp_path / "goal.html", goal=vp.Pose(target))
    np.testing.assert_allclose(
        _triad_origin(commands(page.read_text()), "goal"), target.translation, atol=1e-9
    )
    scene = Scene("s", robot, planner.obstacles, vp.Configuration(np.zeros(6)), vp.Pose(target))
    page = write_html(result, scene, tmp_path / "scene.html")
    drawn_commands = commands(page.read_text())
    np.testing.assert_allclose(
        _triad_origin(drawn_commands, "start"), robot.tool_position(np.zeros(6)), atol=1e-9
    )
    np.testing.assert_allclose(_triad_origin(drawn_commands, "goal"), target.translation, atol=1e-9)


def test_bad_input_is_an_input_error(ur10, baxter, tmp_path):
    planner, result = ur10
    failed = dataclasses.replace(result, found=False, control_points=np.zeros((0, 6)))
    with pytest.raises(InputError, match="no path"):
        write_html(failed, planner, tmp_path / "x.html")
    with pytest.raises(InputError, match="joints"):
        write_html(result, baxter, tmp_path / "x.html")
    with pytest.raises(InputError, match="Planner, a Scene or a Robot"):
        write_html(result, [planner.robot], tmp_path / "x.html")
    with pytest.raises(InputError, match="no path"):
        show(failed, planner)  # refused before a server is started
    assert not (tmp_path / "x.html").exists()


def test_show_plays_the_plan_in_a_live_viewer(ur10, capsys):
    import urllib.request

    planner, result = ur10
    vis = show(result, planner, fps=5, duration=1.0)
    try:
        assert vis.url() in capsys.readouterr().out
        assert "MeshCat.Viewer" in urllib.request.urlopen(vis.url(), timeout=10).read().decode()
        robot = robot_object(commands(vis.static_html()))
        assert len(robot["object"]["children"][1]["children"]) == len(result.control_points)
    finally:
        vis.window.server_proc.kill()
        vis.window.server_proc.wait(timeout=10)


def test_baxter_page_shares_the_arms_meshes_and_animates_only_what_moves(baxter, tmp_path):
    start = np.zeros(baxter.num_joints)
    goal = np.clip(start + 0.6, baxter.lower, baxter.upper)
    result = straight_result(baxter, start, goal, "baxter")
    page = write_html(result, baxter, tmp_path / "baxter.html")
    assert page.stat().st_size <= BAXTER_PAGE_BYTES
    drawn_commands = commands(page.read_text())
    robot = robot_object(drawn_commands)
    arm, ghosts = robot["object"]["children"]
    links = {link["name"]: link for link in arm["children"]}
    # Both arms are built from the same files: one mesh, referred to twice.
    for part in ("upper_shoulder", "lower_elbow", "wrist"):
        left = [m["geometry"] for m in _meshes(links[f"left_{part}_0"])]
        right = [m["geometry"] for m in _meshes(links[f"right_{part}_0"])]
        assert left == right and left
    # The right arm, the head and the torso are locked: neither animated nor ghosted.
    moving = {g.name for g in baxter.visual_model.geometryObjects if g.parentJoint > 0}
    assert "left_wrist_0" in moving and "right_wrist_0" not in moving
    (animation,) = [c for c in drawn_commands if c["type"] == "set_animation"]
    animated = {t["name"].split(".")[0] for t in animation["animations"][0]["clip"]["tracks"]}
    assert animated == {links[name]["uuid"] for name in moving}
    ghosted = {m["name"].rsplit("_", 1)[0] for m in _meshes(ghosts["children"][0])}
    assert ghosted == moving


# ---------------------------------------------------------- display meshes
def test_display_meshes_are_simplified_but_stay_on_the_surface(ur10):
    """Decimation keeps the shape: the display vertices lie on the surface of
    the file's own triangles, 99 % of them within 1 % of the mesh's size,
    all within 6 % (a thin feature collapsed)."""
    from scipy.spatial import cKDTree

    planner, _ = ur10
    for geometry_object in planner.robot.visual_model.geometryObjects:
        full = geometry_object_parts(geometry_object, max_faces=10**9)
        simple = geometry_object_parts(geometry_object, max_faces=DISPLAY_FACES)
        assert sum(len(p.faces) for p in simple) <= 1.05 * DISPLAY_FACES
        assert len(simple) == len(full)  # every colour kept

        surface = trimesh.util.concatenate(
            [trimesh.Trimesh(p.vertices.astype(float), p.faces, process=False) for p in full]
        )
        vertices = np.asarray(surface.vertices)
        samples, _ = trimesh.sample.sample_surface(surface, 200_000, seed=0)
        size = float(np.linalg.norm(np.ptp(vertices, axis=0)))
        distance, _ = cKDTree(np.vstack([samples, vertices])).query(
            np.vstack([p.vertices for p in simple])
        )
        assert np.quantile(distance, 0.99) <= 0.01 * size, geometry_object.name
        assert distance.max() <= 0.06 * size, geometry_object.name
        for part in simple:  # unit normals, one per vertex
            np.testing.assert_allclose(np.linalg.norm(part.normals, axis=1), 1.0, atol=1e-5)


def test_mesh_files_read_for_display_agree_with_coal(ur10):
    """trimesh (pycollada) and Coal (assimp) read the same triangles from
    each visual file: the same box, to a micrometre."""
    planner, _ = ur10
    for geometry_object in planner.robot.visual_model.geometryObjects:
        parts = geometry_object_parts(geometry_object, max_faces=10**9)
        drawn_vertices = np.vstack([p.vertices for p in parts]).astype(float)
        coal_vertices = np.asarray(geometry_object.geometry.vertices())
        np.testing.assert_allclose(drawn_vertices.min(0), coal_vertices.min(0), atol=1e-6)
        np.testing.assert_allclose(drawn_vertices.max(0), coal_vertices.max(0), atol=1e-6)
        # Each reader drops a few degenerate triangles of its own.
        count = sum(len(p.faces) for p in parts)
        assert count == pytest.approx(geometry_object.geometry.num_tris, rel=1e-3)


def test_collision_geometry_is_never_simplified(ur10, tmp_path):
    planner, result = ur10
    collision = planner.robot.collision_model.geometryObjects

    def triangles():
        return [
            (g.geometry.num_tris, np.asarray(g.geometry.vertices()).tobytes())
            for g in collision
            if isinstance(g.geometry, coal.BVHModelBase)
        ]

    before = triangles()
    write_html(result, planner, tmp_path / "p.html", max_faces=50, ghost_faces=10)
    assert triangles() == before and before


def _stl(path: Path, mesh) -> Path:
    mesh.export(path)
    return path


def test_a_file_that_disagrees_with_its_geometry_is_drawn_from_the_geometry(tmp_path):
    """A display file spanning another box than the geometry Pinocchio loaded
    (e.g. other units) is not trusted: the geometry itself is drawn."""
    cube = _stl(tmp_path / "cube.stl", trimesh.creation.box(extents=[1.0, 1.0, 1.0]))
    ball = _stl(tmp_path / "ball.stl", trimesh.creation.icosphere(radius=2.0))
    geometry = coal.MeshLoader().load(str(cube), np.ones(3))
    for path, trusted in ((cube, True), (ball, False)):
        obj = pin.GeometryObject("g", 0, pin.SE3.Identity(), geometry)
        obj.meshPath = str(path)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            parts = geometry_object_parts(obj)
        vertices = np.vstack([p.vertices for p in parts])
        np.testing.assert_allclose(np.ptp(vertices, axis=0), [1.0, 1.0, 1.0], atol=1e-6)
        assert any("does not span" in str(w.message) for w in caught) != trusted


def test_unreadable_file_and_every_primitive_are_drawn(tmp_path):
    garbage = tmp_path / "broken.stl"
    garbage.write_bytes(b"solid nothing\nthis is not an stl file\n")
    geometry = coal.MeshLoader().load(
        str(_stl(tmp_path / "cube.stl", trimesh.creation.box(extents=[0.2, 0.4, 0.6]))), np.ones(3)
    )
    obj = pin.GeometryObject("g", 0, pin.SE3.Identity(), geometry)
    obj.meshPath = str(garbage)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parts = geometry_object_parts(obj)
    np.testing.assert_allclose(
        np.ptp(np.vstack([p.vertices for p in parts]), axis=0), [0.2, 0.4, 0.6]
    )

    # Each primitive spans its own box (Coal's conventions: centred, axis z).
    shapes = {
        "box": (coal.Box(0.2, 0.4, 0.6), [0.2, 0.4, 0.6]),
        "sphere": (coal.Sphere(0.3), [0.6, 0.6, 0.6]),
        "cylinder": (coal.Cylinder(0.1, 0.5), [0.2, 0.2, 0.5]),
        "capsule": (coal.Capsule(0.1, 0.5), [0.2, 0.2, 0.7]),
        "cone": (coal.Cone(0.1, 0.5), [0.2, 0.2, 0.5]),
        "ellipsoid": (coal.Ellipsoid(0.1, 0.2, 0.3), [0.2, 0.4, 0.6]),
    }
    for name, (shape, extent) in shapes.items():
        vertices = np.vstack([p.vertices for p in shape_parts(shape)]).astype(float)
        np.testing.assert_allclose(np.ptp(vertices, axis=0), extent, rtol=0.02, err_msg=name)
        np.testing.assert_allclose(
            0.5 * (vertices.min(0) + vertices.max(0)), 0.0, atol=0.01, err_msg=name
        )


# ----------------------------------------------------------------- browser
@pytest.mark.skipif(CHROMIUM is None, reason="needs chromium")
def test_ur10_page_draws_in_headless_chromium(ur10_page, tmp_path):
    """Drawn within the page's first 10 s: the obstacle red, the arm's dark
    parts and the ghosts' blue on screen, not a blank canvas."""
    from PIL import Image

    shot = screenshot(ur10_page, tmp_path / "ur10.png", virtual_time_ms=10_000, timeout_s=120)
    rgb = np.asarray(Image.open(shot.path).convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    assert drawn(shot.path).mean() > 0.05
    red = (r > 150) & (g < 80) & (b < 80)
    dark = rgb.max(axis=2) < 90
    blue = (b > 120) & (b > 1.4 * r) & (b > 1.1 * g)
    for name, mask in (("obstacle", red), ("arm", dark), ("ghost", blue)):
        assert mask.mean() > 0.003, f"{name} colour on {mask.mean():.2%} of the pixels"
