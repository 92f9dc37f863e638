"""The ``varplan`` command: output, JSON and the three exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "planar_three_obstacles.yaml"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "varplan_pin", *args], capture_output=True, text=True, timeout=300
    )


def test_plan_found_exit_0_and_json(tmp_path):
    out = tmp_path / "result.json"
    proc = run("plan", str(SCENE), "--out", str(out), "--seed", "0")
    assert proc.returncode == 0, proc.stderr
    assert "found      True" in proc.stdout
    data = json.loads(out.read_text())
    for key in ("found", "reason", "control_points", "samples"):
        assert key in data
    for key in ("path_length", "optimal_length", "min_distance", "start_error", "goal_error"):
        assert isinstance(data["metrics"][key], float)
    assert data["found"] is True
    assert data["metrics"]["min_distance"] > 0
    assert data["timing"]["total_s"] > 0
    assert len(data["samples"][0]) == 8


def test_plan_not_found_exit_1(tmp_path):
    text = SCENE.read_text().replace(
        "goal: {position: [30.0, 10.0, 0.0]}", "goal: {position: [90.0, 0.0, 0.0]}"
    )
    assert "90.0" in text
    scene = tmp_path / "far.yaml"
    scene.write_text(
        text.replace("../robots/planar8.yaml", str(SCENE.parent.parent / "robots" / "planar8.yaml"))
    )
    proc = run("plan", str(scene))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "out of reach" in proc.stdout


def test_bad_input_exit_2_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "robot: {dh: nowhere.yaml}\n"
        "task: {start: {position: [0, 0, 0]}, goal: {position: [1, 0, 0]}}\n"
    )
    proc = run("plan", str(bad))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(bad) in proc.stderr and "robot.dh" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_missing_file_exit_2():
    proc = run("plan", "does/not/exist.yaml")
    assert proc.returncode == 2
    assert "does/not/exist.yaml" in proc.stderr


def test_export_and_verify_a_saved_result(tmp_path):
    result = tmp_path / "result.json"
    assert run("plan", str(SCENE), "--out", str(result)).returncode == 0
    proc = run("verify", str(result))  # the scene file is recorded in the result
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ok: verified")
    out = tmp_path / "traj.csv"
    proc = run("export", str(result), "--scene", str(SCENE), "--out", str(out), "--rate", "50")
    assert proc.returncode == 0, proc.stderr
    assert "duration" in proc.stdout
    assert out.read_text().splitlines()[0].startswith("time,joint1_pos,")
    ros = tmp_path / "traj_ros.json"
    proc = run("export", str(result), "--out", str(ros), "--format", "ros")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(ros.read_text())["points"][-1]["time_from_start"]["sec"] >= 0
    proc = run("export", str(result), "--out", str(out), "--max-velocity", "0")
    assert proc.returncode == 2
    assert "--max-velocity[0]: " in proc.stderr  # the flag, not the library's argument


def test_an_mbm_result_verifies_and_exports_without_naming_its_scene(tmp_path):
    out = tmp_path / "mbm.json"
    assert run("plan", "--mbm", "box:1", "--out", str(out)).returncode == 0
    assert json.loads(out.read_text())["scene_file"] == "mbm:box:1:pose"
    proc = run("verify", str(out))
    assert proc.returncode == 0 and proc.stdout.startswith("ok"), proc.stdout + proc.stderr
    proc = run("export", str(out), "--out", str(tmp_path / "mbm.csv"))
    assert proc.returncode == 0, proc.stderr


def _clearance_of(text: str) -> str:
    """The clearance figures in a plan summary or a verification line."""
    import re

    found = re.search(r"([-0-9.e+]+ m certified over the whole path, [-0-9.e+]+ m exact)", text)
    assert found, text
    return found.group(1)


def test_verify_reports_the_clearance_figures_of_the_plan(tmp_path):
    result = tmp_path / "mbm.json"
    planned = run("plan", "--mbm", "box:1", "--out", str(result))
    assert planned.returncode == 0, planned.stderr
    verified = run("verify", str(result))
    assert verified.returncode == 0, verified.stderr
    assert _clearance_of(planned.stdout) == _clearance_of(verified.stdout)


def test_verify_takes_no_tolerance_from_the_file_it_verifies(tmp_path):
    """A result's own end_tolerance and check_step cannot loosen its check."""
    result = tmp_path / "result.json"
    assert run("plan", "--mbm", "box:1", "--goal", "config", "--out", str(result)).returncode == 0
    data = json.loads(result.read_text())
    data["options"].update(end_tolerance=1e9, check_step=1e3)
    # The goal 9.45 m away: the tool far off its goal configuration.
    far = data["control_points"]
    far[-1] = [v + 1.0 for v in far[-1]]
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(data))
    proc = run("verify", str(tampered))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "end error" in proc.stdout
    proc = run("export", str(tampered), "--out", str(tmp_path / "never.csv"))
    assert proc.returncode == 1 and not (tmp_path / "never.csv").exists()
    # An explicit flag is the user's choice: the check's, not the file's.
    proc = run("verify", str(tampered), "--end-tolerance", "0.5")
    assert "end error" in proc.stdout


def test_joint_limits_are_certified_for_the_continuous_path(tmp_path):
    """A path leaving its limits between two widely spaced checks fails (control points)."""
    result = tmp_path / "result.json"
    assert run("plan", "--mbm", "box:1", "--goal", "config", "--out", str(result)).returncode == 0
    data = json.loads(result.read_text())
    data["options"]["check_step"] = 100.0
    middle = len(data["control_points"]) // 2
    data["control_points"][middle][0] = 5.0  # joint 1 is limited to about [-2.9, 2.9]
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(data))
    proc = run("verify", str(tampered), "--check-step", "0.05")
    assert proc.returncode == 1
    assert "joint limits violated" in proc.stdout and "panda_joint1" in proc.stdout


def test_verify_flags_are_checked():
    proc = run("verify", "nothing.json", "--check-step", "-1")
    assert proc.returncode == 2
    assert "--check-step" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
