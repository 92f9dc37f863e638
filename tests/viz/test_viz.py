"""Views of a planned path: the paper's figures and the meshcat page.

One plan of the planar scene (about 2 s) feeds every test; the headless
Chromium render is skipped when no Chromium is installed. The pages of
example-robot-data robots are tested in test_pages.py.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import box, cylinder, sphere
from page_reader import commands, hexcolor, robot_object

from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.planning.result import Result
from varplan_pin.scene import load_scene, plan
from varplan_pin.viz import comparison_figures, paper_figures, serve, static_html
from varplan_pin.viz.browser import drawn, find_chromium, screenshot
from varplan_pin.viz.common import surface_points
from varplan_pin.viz.meshcat_view import GHOST_COLOR, OBSTACLE_COLOR, ROBOT_COLOR

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenes" / "planar_three_obstacles.yaml"
CHROMIUM = find_chromium()


@pytest.fixture(scope="module")
def planned():
    scene = load_scene(SCENE)
    result = plan(scene, seed=0)
    assert result.found, result.reason
    return scene, result


def _variant(result: Result, factor: float) -> Result:
    """A copy of ``result`` with its profiles scaled: a stand-in second method."""
    m = result.metrics
    metrics = dict(m)
    metrics["min_distance_profile"] = {
        "s": m["min_distance_profile"]["s"],
        "d": [factor * d for d in m["min_distance_profile"]["d"]],
    }
    metrics["curvature_profile"] = {
        "s": m["curvature_profile"]["s"],
        "kappa": [factor * k for k in m["curvature_profile"]["kappa"]],
    }
    return dataclasses.replace(result, metrics=metrics)


def _written(paths) -> None:
    for path in paths:
        data = Path(path).read_bytes()
        assert len(data) > 2000, path
        if path.suffix == ".png":
            assert data.startswith(b"\x89PNG"), path
        elif path.suffix == ".svg":
            assert b"<svg" in data[:2000], path


# ------------------------------------------------------------------ figures
def test_paper_figures_are_written_and_plot_the_result(planned, tmp_path):
    scene, result = planned
    out = paper_figures(scene, result, tmp_path)
    names = sorted(p.name for p in out.paths)
    expected = [f"planar_three_obstacles_{k}.{f}" for k in "abcd" for f in ("png", "svg")]
    assert names == sorted(
        expected + ["planar_three_obstacles_all.png", "planar_three_obstacles_all.svg"]
    )
    _written(out.paths)
    m = result.metrics

    # (b) minimum distance: the clearance check's profile, its minimum
    # between the certified clearance and the exact minimum at the samples.
    d = out.lines["min_distance"]
    assert m["min_distance"] <= np.min(d.get_ydata()) <= m["min_distance_sampled"]
    np.testing.assert_allclose(d.get_xdata(), m["min_distance_profile"]["s"])
    np.testing.assert_allclose(d.get_ydata(), m["min_distance_profile"]["d"])
    clearance = [ln for ln in out.figures["b"].axes[0].lines if ln.get_label() == "clearance"]
    assert clearance and clearance[0].get_ydata()[0] == pytest.approx(scene.options.clearance)

    # (c) curvature profile, its maximum the metric; no comparison without `other`.
    k = out.lines["curvature"]
    np.testing.assert_allclose(k.get_ydata(), m["curvature_profile"]["kappa"])
    assert np.max(k.get_ydata()) == pytest.approx(m["curvature_max"], rel=1e-12)
    assert "curvature_other" not in out.lines
    assert len(out.figures["c"].axes[0].lines) == 1

    # (d) one line per joint, from the first to the last control configuration.
    joints = out.lines["joints"]
    assert [ln.get_label() for ln in joints] == result.joint_names
    p = result.control_points
    for j, line in enumerate(joints):
        y = line.get_ydata()
        assert y[0] == pytest.approx(p[0, j], abs=1e-9)
        assert y[-1] == pytest.approx(p[-1, j], abs=1e-9)
        np.testing.assert_allclose(y, result.path(line.get_xdata())[:, j])

    # (a) planar scene: an x-y plot, the tool trace from start to goal, and
    # the three round obstacles outlined where they are.
    ax = out.figures["a"].axes[0]
    assert ax.name == "rectilinear"
    trace = out.lines["trace"]
    x, y = trace.get_xdata(), trace.get_ydata()
    assert (x[0], y[0]) == pytest.approx((40.0, 30.0), abs=1e-3)
    assert (x[-1], y[-1]) == pytest.approx((30.0, 10.0), abs=1e-3)
    assert len(ax.patches) == len(scene.obstacles) == 3
    for patch, obstacle in zip(ax.patches, scene.obstacles, strict=True):
        xy = patch.get_xy()
        centre = 0.5 * (xy.min(axis=0) + xy.max(axis=0))
        np.testing.assert_allclose(centre, obstacle.placement.translation[:2], atol=0.02)
        assert 0.5 * np.ptp(xy[:, 0]) == pytest.approx(obstacle.params["radius"], rel=0.01)
    # The arm is drawn at every control configuration (2 extra lines: start, goal).
    assert len(ax.lines) == len(p) + 1 + 2


def test_other_result_is_dashed_in_panel_c_only(planned, tmp_path):
    scene, result = planned
    other = _variant(result, 2.0)
    out = paper_figures(scene, result, tmp_path, other=other, formats=("png",), prefix="x_")
    assert sorted(p.name for p in out.paths) == [f"x_{k}.png" for k in ("a", "all", "b", "c", "d")]
    _written(out.paths)
    dashed = out.lines["curvature_other"]
    assert dashed.get_linestyle() == "--"
    np.testing.assert_allclose(dashed.get_ydata(), other.metrics["curvature_profile"]["kappa"])
    assert out.lines["curvature"].get_linestyle() == "-"
    assert [ln.get_label() for ln in out.figures["c"].axes[0].lines] == ["Method I", "Method II"]
    # (b) stays the first result's alone (plus the clearance line).
    assert len(out.figures["b"].axes[0].lines) == 2


def test_comparison_figures_draw_both_results_in_every_panel(planned, tmp_path):
    scene, result = planned
    other = _variant(result, 0.5)
    out = comparison_figures(scene, result, other, tmp_path, formats=("png",))
    assert len(out.paths) == 5 and all("_compare_" in p.name for p in out.paths)
    _written(out.paths)
    np.testing.assert_allclose(
        out.lines["min_distance_1"].get_ydata(), other.metrics["min_distance_profile"]["d"]
    )
    assert out.lines["min_distance_1"].get_linestyle() == "--"
    shown = np.min(out.lines["min_distance"].get_ydata())
    assert result.metrics["min_distance"] <= shown <= result.metrics["min_distance_sampled"]
    assert "curvature_other" in out.lines and "trace_1" in out.lines


def test_spatial_scene_gets_a_3d_workspace_panel(tmp_path):
    scene = load_scene(ROOT / "scenes" / "staggered_cubes.yaml")
    robot = scene.robot
    q0 = np.zeros(robot.num_joints)
    q1 = np.clip(q0 + 0.5, robot.lower, robot.upper)
    s = np.linspace(0.0, 1.0, 11)
    metrics = {
        "min_distance_profile": {"s": s.tolist(), "d": (0.3 + s).tolist()},
        "curvature_profile": {"s": s.tolist(), "kappa": np.zeros(11).tolist()},
    }
    result = Result(
        True,
        "",
        scene.name,
        "al",
        robot.joint_names,
        4,
        np.linspace(q0, q1, 6),
        s,
        np.linspace(q0, q1, 11),
        metrics,
    )
    out = paper_figures(scene, result, tmp_path, formats=("png",))
    assert out.figures["a"].axes[0].name == "3d"
    _written(out.paths)


def test_figures_refuse_a_result_without_a_path(planned, tmp_path):
    scene, result = planned
    failed = dataclasses.replace(result, control_points=np.zeros((0, 8)), metrics={})
    with pytest.raises(ValueError, match="no path"):
        paper_figures(scene, failed, tmp_path)
    with pytest.raises(ValueError, match="no path"):
        static_html(scene, failed, tmp_path / "x.html")


# ------------------------------------------------------------------ meshcat
# The only absolute URLs in meshcat's bundle are XML namespace names, which
# load nothing.
NAMESPACES = {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg"}


def test_static_html_is_self_contained_and_holds_the_motion(planned, tmp_path):
    scene, result = planned
    path = static_html(scene, result, tmp_path / "sub" / "planar.html", fps=10, duration=3.0)
    html = path.read_text()
    assert "MeshCat.Viewer" in html and len(html) > 500_000  # the viewer is embedded
    assert set(re.findall(r"https?://[^\s\"'<>()\\]+", html)) <= NAMESPACES
    assert not re.search(r"<script[^>]*\ssrc\s*=", html)
    assert not re.search(r"<link[^>]*\shref\s*=", html)
    assert "@import" not in html

    drawn_commands = commands(html)
    objects = {c["path"]: c for c in drawn_commands if c["type"] == "set_object"}
    obstacles = [p for p in objects if p.startswith("/meshcat/obstacles/")]
    assert sorted(p.rsplit("/", 1)[1] for p in obstacles) == sorted(o.name for o in scene.obstacles)
    for p in obstacles:
        assert objects[p]["object"]["materials"][0]["color"] == hexcolor(OBSTACLE_COLOR)
        placement = scene.obstacles[[o.name for o in scene.obstacles].index(p.rsplit("/")[-1])]
        matrix = np.reshape(objects[p]["object"]["object"]["matrix"], (4, 4), order="F")
        np.testing.assert_allclose(matrix, placement.placement.homogeneous, atol=1e-12)
    assert "/meshcat/trace" in objects

    # The arm: a group per visual geometry, in the robot colour (a DH robot
    # is made of primitives); a ghost per control point, faint.
    robot = robot_object(drawn_commands)
    materials = {m["uuid"]: m for m in robot["materials"]}
    arm, ghosts = robot["object"]["children"]
    links = [g.name for g in scene.robot.visual_model.geometryObjects]
    assert [link["name"] for link in arm["children"]] == links
    for link in arm["children"]:
        for mesh in link["children"]:
            assert materials[mesh["material"]]["color"] == hexcolor(ROBOT_COLOR)
            assert materials[mesh["material"]]["opacity"] == 1.0
    assert len(ghosts["children"]) == len(result.control_points)
    for ghost in ghosts["children"]:
        assert len(ghost["children"]) == len(links)  # every planar link moves
        for mesh in ghost["children"]:
            material = materials[mesh["material"]]
            assert material["color"] == hexcolor(GHOST_COLOR)
            assert material["opacity"] == pytest.approx(GHOST_COLOR[3])

    # The animation: every link, fps * duration + 1 frames, ending at the
    # goal configuration; tracks name the arm's link groups by uuid.
    (animation,) = [c for c in drawn_commands if c["type"] == "set_animation"]
    (clip,) = animation["animations"]
    assert clip["path"] == "/meshcat/robot/<object>" and clip["clip"]["fps"] == 10
    tracks = {t["name"]: t for t in clip["clip"]["tracks"]}
    model, data = scene.robot.model, scene.robot.model.createData()
    gdata = scene.robot.visual_model.createData()
    pin.forwardKinematics(model, data, result.path(1.0))
    pin.updateGeometryPlacements(model, data, scene.robot.visual_model, gdata)
    for i, link in enumerate(arm["children"]):
        position = tracks[f"{link['uuid']}.position"]
        assert len(position["keys"]) == 31
        np.testing.assert_allclose(
            position["keys"][-1]["value"], gdata.oMg[i].translation, atol=1e-5
        )
    assert len(tracks) == 2 * len(links)


def test_static_html_draws_every_obstacle_type(planned, tmp_path):
    trimesh = pytest.importorskip("trimesh")
    scene, result = planned
    stl = tmp_path / "part.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=2.0).export(stl)
    far = pin.SE3(np.eye(3), np.array([-20.0, -20.0, 0.0]))
    obstacles = [
        box("b", [2, 2, 2], [-10, 0, 0]),
        sphere("s", 1.5, [-10, 10, 0]),
        cylinder("c", 1.0, 4.0, [-10, 20, 0], rpy=(1.0, 0.0, 0.0)),
        Obstacle("k", "capsule", {"radius": 1.0, "length": 3.0}, far),
        Obstacle(
            "m",
            "mesh",
            {"file": str(stl), "scale": [1.0, 1.0, 1.0]},
            pin.SE3(np.eye(3), np.array([-20.0, 0.0, 0.0])),
        ),
    ]
    html = static_html(
        dataclasses.replace(scene, obstacles=obstacles), result, tmp_path / "all.html", ghosts=False
    )
    drawn_commands = commands(html.read_text())
    objects = {c["path"]: c for c in drawn_commands if c["type"] == "set_object"}
    for obstacle in obstacles:
        obj = objects[f"/meshcat/obstacles/{obstacle.name}"]["object"]
        assert obj["materials"][0]["color"] == hexcolor(OBSTACLE_COLOR)
        # The drawn triangles span the shape: its surface points' box, in its frame.
        (geometry,) = obj["geometries"]
        vertices = np.frombuffer(geometry["data"]["attributes"]["position"]["array"].data, "<f4")
        vertices = vertices.reshape(-1, 3).astype(float)
        placement = obstacle.placement
        local = (surface_points(obstacle, 48) - placement.translation) @ placement.rotation
        np.testing.assert_allclose(vertices.min(axis=0), local.min(axis=0), atol=0.02)
        np.testing.assert_allclose(vertices.max(axis=0), local.max(axis=0), atol=0.02)
    assert robot_object(drawn_commands)["object"]["children"][1]["children"] == []  # no ghosts


@pytest.mark.skipif(CHROMIUM is None, reason="needs chromium")
def test_headless_chromium_renders_the_page(planned, tmp_path):
    from PIL import Image
    from scipy import ndimage

    scene, result = planned
    page = static_html(scene, result, tmp_path / "planar.html")
    shot = screenshot(page, tmp_path / "shot.png", timeout_s=120)
    rgb = np.asarray(Image.open(shot.path).convert("RGB")).astype(int)
    assert rgb.shape == (600, 800, 3)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    assert drawn(shot.path).mean() > 0.02 and len(np.unique(rgb.reshape(-1, 3), axis=0)) > 50

    red = (r > 90) & (r > 2 * g) & (r > 2 * b)
    blue = (b > 90) & (b > 1.6 * r) & (b > 1.15 * g)
    assert red.mean() > 0.005, f"obstacle colour on {red.mean():.2%} of the pixels"
    assert blue.mean() > 0.005, f"robot colour on {blue.mean():.2%} of the pixels"
    labels, count = ndimage.label(red)
    sizes = np.bincount(labels.ravel())[1:]
    assert np.sum(sizes > 200) >= len(scene.obstacles)  # the three red discs, apart


def test_serve_starts_meshcats_server_and_prints_the_url(planned, capsys):
    import urllib.request

    scene, result = planned
    vis = serve(scene, result, fps=5, duration=1.0)
    try:
        url = vis.url()
        assert url.startswith("http://127.0.0.1:")
        assert url in capsys.readouterr().out
        page = urllib.request.urlopen(url, timeout=10).read().decode()
        assert "MeshCat.Viewer" in page
        drawn_commands = commands(vis.static_html())
        objects = {c["path"] for c in drawn_commands if c["type"] == "set_object"}
        assert "/meshcat/obstacles/between" in objects
        assert len(robot_object(drawn_commands)["object"]["children"][1]["children"]) == len(
            result.control_points
        )
    finally:
        vis.window.server_proc.kill()
        vis.window.server_proc.wait(timeout=10)


def test_page_shows_goal_set_frames_the_member_reached_and_the_cone(tmp_path):
    """A goal set's frames (the reached member solid, the other faint) and a
    path constraint's cone are drawn."""
    from varplan_pin.ends import GoalSet, Pose

    scene = load_scene(ROOT / "scenes" / "carry_upright.yaml")
    tool = scene.robot.tool_placement
    result = plan(scene, seed=0)
    assert result.found, result.reason
    reached = Pose(tool(result.control_points[-1]))
    other = Pose(pin.SE3(reached.target.rotation, reached.target.translation + 0.3))
    goal_set = GoalSet((other, reached))
    with_set = dataclasses.replace(scene, goal=goal_set)
    result.solver_stats["goal_member"] = 1  # the member its end reaches
    html = static_html(with_set, result, tmp_path / "set.html", ghosts=False)
    objects = {c["path"]: c for c in commands(html.read_text()) if c["type"] == "set_object"}

    def opacity(member):
        material = objects[f"/meshcat/targets/goal/{member}/z"]["object"]["materials"][0]
        return material["opacity"]

    assert opacity(1) == 1.0 and opacity(0) < 0.5
    assert "/meshcat/targets/start/0/x" in objects
    cone = objects["/meshcat/constraints/0"]["object"]["geometries"][0]
    assert cone["radiusBottom"] == 0.0 and cone["radiusTop"] > 0.0
