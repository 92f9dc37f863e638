"""The MotionBenchMaker loader: problems, scenes, goals, and one whole plan per mode."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from varplan_pin import InputError, plan
from varplan_pin.bench import mbm
from varplan_pin.bench.records import PATH_KEYS, RECORD_KEYS
from varplan_pin.cli import main
from varplan_pin.ends import Configuration, Pose
from varplan_pin.geometry.world import CollisionWorld


def test_the_problem_set_has_seven_families_of_one_hundred():
    problems = mbm.load_problems()
    assert sorted(problems) == [
        "bookshelf_small",
        "bookshelf_tall",
        "bookshelf_thin",
        "box",
        "cage",
        "table_pick",
        "table_under_pick",
    ]
    assert all(len(family) == 100 for family in problems.values())
    assert [p.index for p in problems["box"]] == list(range(1, 101))
    # The source marks exactly one problem invalid; iter_problems skips it.
    invalid = [p.name for family in problems.values() for p in family if not p.valid]
    assert invalid == ["table_pick:41"]
    assert len(list(mbm.iter_problems())) == 699


def test_the_robot_is_the_benchmarks_seven_joint_panda():
    robot = mbm.mbm_robot()
    assert robot.num_joints == 7
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    # Its limits are wider than example-robot-data's: joint 1 reaches 2.9671 rad.
    assert robot.upper[0] == pytest.approx(2.9671)
    assert robot.tool_frame == "panda_hand"


@pytest.mark.parametrize("family", ["bookshelf_small", "cage", "table_under_pick"])
def test_scene_obstacles_and_ends(family):
    problem = mbm.get_problem(family, 3)
    scene = mbm.problem_scene(problem, "pose")
    assert len(scene.obstacles) == len(problem.boxes) + len(problem.cylinders)
    name, size, position, quat = problem.boxes[0]
    box = scene.obstacles[0]
    assert box.type == "box" and box.params["size"] == list(size)
    np.testing.assert_allclose(box.placement.translation, position)
    x, y, z, w = quat
    np.testing.assert_allclose(
        box.placement.rotation, pin.Quaternion(w, x, y, z).normalized().matrix(), atol=1e-12
    )
    assert isinstance(scene.start, Configuration)
    np.testing.assert_allclose(scene.start.q, problem.start)
    # Pose mode: the goal is the hand pose at the goal configuration.
    assert isinstance(scene.goal, Pose)
    q_goal = np.array(problem.goal)
    np.testing.assert_allclose(scene.goal.residual(scene.robot, q_goal), 0.0, atol=1e-12)
    config = mbm.problem_scene(problem, "config")
    assert isinstance(config.goal, Configuration)
    np.testing.assert_allclose(config.goal.q, q_goal)


@pytest.mark.parametrize("family", sorted(mbm.load_problems()))
def test_start_and_goal_are_collision_free_on_the_exact_geometry(family):
    for problem in list(mbm.iter_problems([family]))[:3]:
        scene = mbm.problem_scene(problem, "config")
        world = CollisionWorld(scene.robot, scene.obstacles)
        assert not world.in_collision(np.array(problem.start)), problem.name
        assert not world.in_collision(np.array(problem.goal)), problem.name


def test_bad_specs_name_the_problem():
    with pytest.raises(InputError, match="FAMILY:INDEX"):
        mbm.parse_spec("box")
    with pytest.raises(InputError, match="unknown benchmark family 'boxes'"):
        mbm.parse_spec("boxes:1")
    with pytest.raises(InputError, match=r"no problem 0 in 'box'; indices run 1\.\.100"):
        mbm.parse_spec("box:0")
    with pytest.raises(InputError, match="goal mode"):
        mbm.problem_scene(mbm.get_problem("box", 1), "joint")
    with pytest.raises(InputError, match="unknown benchmark family"):
        list(mbm.iter_problems(["nope"]))


@pytest.mark.parametrize("goal", ["pose", "config"])
def test_a_benchmark_problem_plans_to_a_verified_path(goal):
    problem = mbm.get_problem("table_pick", 1)
    scene = mbm.problem_scene(problem, goal)
    result = plan(scene, seed=0)
    assert result.found, result.reason
    p = result.control_points
    np.testing.assert_allclose(p[0], problem.start, atol=1e-9)
    if goal == "config":
        np.testing.assert_allclose(p[-1], problem.goal, atol=1e-9)
    else:
        assert np.linalg.norm(scene.goal.residual(scene.robot, p[-1])) < 1e-3
    # Re-verify independently: the certified check on the exact meshes.
    from varplan_pin.geometry.verification import verify_path

    world = CollisionWorld(scene.robot, scene.obstacles)
    ver = verify_path(world, result.path, 0.01, scene.robot.lower, scene.robot.upper)
    assert ver.collision_free and ver.within_limits
    # Far shorter than a detour: within 1.5x the straight joint-space line.
    straight = float(np.linalg.norm(np.array(problem.goal) - np.array(problem.start)))
    if goal == "config":
        assert result.metrics["l2_length"] <= 1.5 * straight


def test_cli_plans_a_benchmark_problem(tmp_path, capsys):
    out = tmp_path / "r.json"
    code = main(["plan", "--mbm", "table_pick:1", "--goal", "config", "--out", str(out)])
    assert code == 0, capsys.readouterr()
    data = json.loads(out.read_text())
    assert data["found"] and data["scene"] == "mbm_table_pick_1_config"
    assert main(["plan", "--mbm", "box:0"]) == 2
    assert "indices run 1..100" in capsys.readouterr().err
    assert main(["plan"]) == 2


def test_cli_bench_writes_json_lines_and_a_summary(tmp_path, capsys):
    pytest.importorskip("ompl")
    out, summary = tmp_path / "bench.jsonl", tmp_path / "summary.md"
    paths = tmp_path / "paths.jsonl"
    args = ["bench", "mbm", "--families", "table_pick", "--per-family", "1", "--goal", "both"]
    args += ["--peers", "ompl", "--workers", "1", "--out", str(out), "--summary", str(summary)]
    assert main([*args, "--paths", str(paths)]) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    # One path line per record with a path, matching it; the records keep their keys.
    path_lines = [json.loads(line) for line in paths.read_text().splitlines()]
    assert all(tuple(r) == RECORD_KEYS for r in lines)
    assert [tuple(p) for p in path_lines] == [PATH_KEYS] * len(path_lines)
    assert [(p["method"], p["goal"]) for p in path_lines] == [
        (r["method"], r["goal"]) for r in lines if r["position_error"] is not None
    ]
    problem = mbm.get_problem("table_pick", 1)
    for p in path_lines:
        points = np.asarray(p["control_points"] or p["waypoints"])
        assert p["kind"] == ("bspline" if p["method"] == "al" else "polyline")
        assert points.shape[1] == 7 and np.allclose(points[0], problem.start, atol=1e-6)
    # Ours in both modes, the peer once (it plans to the goal configuration).
    assert [(r["method"], r["goal"]) for r in lines] == [
        ("al", "pose"),
        ("al", "config"),
        ("ompl", "pose"),
    ]
    for r in lines:
        assert r["family"] == "table_pick" and r["index"] == 1
        assert r["time_s"] > 0 and isinstance(r["verified"], bool)
    assert lines[0]["verified"] and lines[0]["l2_length"] > 0
    text = summary.read_text()
    assert "### goal: pose" in text and "### goal: config" in text
    assert text.count("al vs ompl") == 2


def test_cli_bench_runs_on_a_local_dask_cluster(tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "bench.jsonl"
    args = ["bench", "mbm", "--families", "box", "--per-family", "2", "--goal", "config"]
    args += ["--dask", "local", "--workers", "2", "--time-limit", "10", "--out", str(out)]
    assert main(args) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(r["family"], r["index"]) for r in lines] == [("box", 1), ("box", 2)]
    assert all(r["method"] == "al" and r["time_s"] > 0 for r in lines)


def test_a_goal_pose_reached_by_few_ik_starts_gets_a_collision_free_solution():
    """bookshelf_small 89, pose goal: 300 quick random IK starts find only colliding
    solutions; the patient second round finds free ones, and the plan succeeds."""
    from varplan_pin.planning.initial_guess import end_candidates

    problem = mbm.get_problem("bookshelf_small", 89)
    scene = mbm.problem_scene(problem, "pose")
    world = CollisionWorld(scene.robot, scene.obstacles)
    rng = np.random.default_rng(0)
    goals = end_candidates(scene.robot, world, scene.goal, rng, near=[scene.start.q])
    free = [q for q, ok in zip(goals.configurations, goals.collision_free, strict=True) if ok]
    assert free
    for q in free:
        assert not world.in_collision(q)
        assert np.linalg.norm(scene.goal.residual(scene.robot, q)) < 1e-6


def test_goal_candidates_include_the_branch_nearest_to_the_start():
    """bookshelf_tall 35, pose goal: the goal pose has a collision-free solution
    3.07 rad from the start (the best of 192 slid IK solutions), which four
    uniform IK starts missed (nearest 3.60 rad). Starts drawn around the start
    configuration find it, and the candidates are distinct solutions."""
    from varplan_pin.planning.initial_guess import SAME_SOLUTION, end_candidates

    scene = mbm.problem_scene(mbm.get_problem("bookshelf_tall", 35), "pose")
    world = CollisionWorld(scene.robot, scene.obstacles)
    goals = end_candidates(
        scene.robot, world, scene.goal, np.random.default_rng(0), near=[scene.start.q]
    )
    free = [q for q, ok in zip(goals.configurations, goals.collision_free, strict=True) if ok]
    nearest = min(float(np.linalg.norm(q - scene.start.q)) for q in free)
    assert nearest < 3.1
    for i, a in enumerate(free):
        assert not world.in_collision(a)
        assert np.linalg.norm(scene.goal.residual(scene.robot, a)) < 1e-6
        for b in free[i + 1 :]:
            assert np.max(np.abs(a - b)) >= SAME_SOLUTION
