"""Export of timed trajectories (CSV, JSON, ROS 2) and re-verification of saved results."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from conftest import SCENES

from varplan_pin.core.errors import InputError
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.result import Result
from varplan_pin.scene import load_scene, plan
from varplan_pin.scene.saved_results import (
    load_result_for_scene,
    parse_limits_option,
    retime_saved_result,
    reverify,
)
from varplan_pin.trajectory.export import (
    csv_header,
    duration_message,
    export,
    read_csv,
    to_ros_joint_trajectory,
)
from varplan_pin.trajectory.timing import time_parameterize

PLANAR = SCENES / "planar_three_obstacles.yaml"
RATE = 100.0


@pytest.fixture(scope="module")
def planar():
    scene = load_scene(PLANAR)
    result = plan(scene, seed=0)
    assert result.found, result.reason
    return scene, result


@pytest.fixture(scope="module")
def traj(planar):
    scene, result = planar
    return time_parameterize(result, scene.robot)


@pytest.fixture(scope="module")
def saved(planar, tmp_path_factory):
    _, result = planar
    path = tmp_path_factory.mktemp("saved") / "planar.json"
    result.to_json(path)
    return path


# ------------------------------------------------------------------- export
def test_csv_round_trip(traj, tmp_path):
    out = export(traj, tmp_path / "deep" / "traj.csv", "csv", RATE)
    lines = out.read_text().splitlines()
    names = traj.joint_names
    assert lines[0] == ",".join(
        ["time"]
        + [f"{n}_pos" for n in names]
        + [f"{n}_vel" for n in names]
        + [f"{n}_acc" for n in names]
    )
    assert lines[0].split(",") == csv_header(names)
    times, q, qd, qdd = traj.sample(RATE)
    assert len(lines) == 1 + len(times)
    back = read_csv(out)
    assert back["joint_names"] == names
    # 17 significant digits: the floats come back bit for bit.
    np.testing.assert_array_equal(back["times"], times)
    np.testing.assert_array_equal(back["positions"], q)
    np.testing.assert_array_equal(back["velocities"], qd)
    np.testing.assert_array_equal(back["accelerations"], qdd)
    assert "-0," not in out.read_text()  # rest is written as 0, not -0


def test_json_round_trip(traj, tmp_path):
    out = export(traj, tmp_path / "traj.json", "json", RATE)
    data = json.loads(out.read_text())
    times, q, qd, qdd = traj.sample(RATE)
    assert data["joint_names"] == traj.joint_names
    np.testing.assert_array_equal(data["times"], times)
    np.testing.assert_array_equal(data["positions"], q)
    np.testing.assert_array_equal(data["velocities"], qd)
    np.testing.assert_array_equal(data["accelerations"], qdd)
    assert data["duration"] == traj.duration and data["rate_hz"] == RATE
    assert data["method"] == "scale"
    assert export(traj, tmp_path / "inferred.json").read_text() == out.read_text()


def test_ros_joint_trajectory(traj, tmp_path):
    msg = to_ros_joint_trajectory(traj, RATE)
    assert set(msg) == {"header", "joint_names", "points"}
    assert msg["header"]["frame_id"] == ""
    assert msg["joint_names"] == traj.joint_names
    times, q, _, _ = traj.sample(RATE)
    assert len(msg["points"]) == len(times)
    stamps = []
    for point in msg["points"]:
        assert set(point) == {
            "positions",
            "velocities",
            "accelerations",
            "effort",
            "time_from_start",
        }
        for key in ("positions", "velocities", "accelerations"):
            assert len(point[key]) == len(traj.joint_names)
            assert all(isinstance(v, float) for v in point[key])
        assert point["effort"] == []
        sec, nanosec = point["time_from_start"]["sec"], point["time_from_start"]["nanosec"]
        assert isinstance(sec, int) and isinstance(nanosec, int)
        assert sec >= 0 and 0 <= nanosec < 1_000_000_000
        stamps.append(sec * 1_000_000_000 + nanosec)
    assert stamps[0] == 0 and np.all(np.diff(stamps) > 0)
    assert abs(stamps[-1] - traj.duration * 1e9) <= 1
    np.testing.assert_array_equal(msg["points"][-1]["positions"], q[-1])
    np.testing.assert_array_equal(msg["points"][0]["velocities"], 0.0)
    np.testing.assert_array_equal(msg["points"][-1]["velocities"], 0.0)
    out = export(traj, tmp_path / "traj_ros.json", "ros", RATE)
    assert json.loads(out.read_text()) == msg


def test_duration_message_carries_the_nanoseconds():
    assert duration_message(0.0) == {"sec": 0, "nanosec": 0}
    assert duration_message(1.5) == {"sec": 1, "nanosec": 500_000_000}
    assert duration_message(2.9999999999) == {"sec": 3, "nanosec": 0}
    assert duration_message(0.01) == {"sec": 0, "nanosec": 10_000_000}


def test_export_errors(traj, tmp_path):
    with pytest.raises(InputError, match="fmt: 'yaml' is not a format"):
        export(traj, tmp_path / "t.yaml", "yaml")
    with pytest.raises(InputError, match="fmt: cannot tell the format"):
        export(traj, tmp_path / "t.txt")
    for rate in (0.0, -5, float("nan")):
        with pytest.raises(InputError, match="rate_hz: "):
            export(traj, tmp_path / "t.csv", "csv", rate)
    assert not (tmp_path / "t.csv").exists()


# -------------------------------------------------------- reload, reverify
def test_saved_result_reloads_reverifies_and_retimes(planar, traj, saved):
    _, result = planar
    loaded, scene = load_result_for_scene(saved, PLANAR)
    np.testing.assert_array_equal(loaded.control_points, result.control_points)
    ok, reason = reverify(loaded, scene)
    assert ok, reason
    assert reason.startswith("verified") and "certified over the whole path" in reason
    again = time_parameterize(loaded, scene.robot)
    assert again.duration == traj.duration


def test_control_points_moved_into_an_obstacle_fail_reverify(planar):
    scene, result = planar
    world = CollisionWorld(scene.robot, scene.obstacles)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        q = scene.robot.random_configuration(rng)
        hits = [p for p in world.colliding_pairs(q) if not p.self_collision]
        if hits:
            break
    else:
        pytest.fail("no configuration in an obstacle found")
    p = result.control_points.copy()
    p[4:8] = q  # four equal control points: a cubic B-spline passes through q
    moved = dataclasses.replace(result, control_points=p)
    np.testing.assert_allclose(moved.path(0.5), q, atol=1e-12)
    ok, reason = reverify(moved, scene, world)
    assert not ok
    assert "collision at s=" in reason
    obstacles = {o.name for o in scene.obstacles}
    assert any(name in reason for name in obstacles), reason


def test_moved_end_fails_reverify(planar):
    scene, result = planar
    p = result.control_points.copy()
    p[-1, 0] += 0.05  # the tool leaves the goal
    ok, reason = reverify(dataclasses.replace(result, control_points=p), scene)
    assert not ok
    assert "end error" in reason


def test_load_errors(planar, saved, tmp_path):
    _, result = planar
    with pytest.raises(InputError, match="joint_names: the result's joints"):
        load_result_for_scene(saved, SCENES / "bars.yaml")  # a 6-joint robot
    empty = dataclasses.replace(result, control_points=np.zeros((0, 8)), found=False)
    empty_path = tmp_path / "empty.json"
    empty.to_json(empty_path)
    with pytest.raises(InputError, match="control_points: the result has no path"):
        load_result_for_scene(empty_path, PLANAR)
    with pytest.raises(InputError, match="cannot read result"):
        load_result_for_scene(tmp_path / "missing.json", PLANAR)
    assert isinstance(load_result_for_scene(result, load_scene(PLANAR))[0], Result)


def test_retime_saved_result(planar, saved, tmp_path):
    scene, result = planar
    out = tmp_path / "traj.csv"
    code, summary = retime_saved_result(saved, PLANAR, out, rate_hz=50.0)
    assert code == 0, summary
    assert "verify     ok" in summary and "duration" in summary
    assert len(read_csv(out)["times"]) == len(
        time_parameterize(result, scene.robot).sample_times(50)
    )
    p = result.control_points.copy()
    p[-1, 0] += 0.05
    bad = tmp_path / "bad.json"
    dataclasses.replace(result, control_points=p).to_json(bad)
    code, summary = retime_saved_result(bad, PLANAR, tmp_path / "never.csv")
    assert code == 1 and "FAILED" in summary
    assert not (tmp_path / "never.csv").exists()


def test_parse_limits_option():
    assert parse_limits_option(None, "--max-velocity") is None
    assert parse_limits_option("1.5", "--max-velocity") == 1.5
    assert parse_limits_option("1,2, 3", "--max-velocity") == [1.0, 2.0, 3.0]
    with pytest.raises(InputError, match="--max-acceleration: 'fast' is invalid"):
        parse_limits_option("fast", "--max-acceleration")
