"""Hostile input: each case ends with exit 2 and one line naming file, field and
value, or, for a task that cannot be done, with a result (exit 1, a reason
naming the cause). Never a traceback, and a result file only for a result."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
import yaml

from varplan_pin.cli import main

ROOT = Path(__file__).resolve().parents[2]
PLANAR = ROOT / "scenes" / "planar_three_obstacles.yaml"


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def scene_file(tmp_path: Path, change) -> Path:
    data = yaml.safe_load(PLANAR.read_text())
    data["robot"]["dh"] = str(ROOT / "robots" / "planar8.yaml")
    change(data)
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def one_error_line(err: str, *fragments: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.mark.parametrize(
    ("change", "fragments"),
    [
        (
            lambda d: d.update(planner={"num_control_points": 10000}),
            ["planner.num_control_points", "10000"],
        ),
        (
            lambda d: d.update(planner={"collision_samples": 1000000}),
            ["planner.collision_samples", "1000000"],
        ),
        (
            lambda d: d.update(planner={"solver_options": {"max_outer": "many"}}),
            ["planner.solver_options.max_outer", "'many'"],
        ),
        (
            lambda d: d.update(planner={"solver_options": {"max_outterr": 5}}),
            ["max_outterr", "did you mean 'max_outer'"],
        ),
        (
            lambda d: d["obstacles"][0].update(xyz=[1e308, 0, 0]),
            ["obstacles[0].xyz[0]", "'between'", "1e+308"],
        ),
        (lambda d: d["obstacles"][0].update(xyz=[1e18, 0, 0]), ["obstacles[0].xyz[0]", "1e+18"]),
        (
            lambda d: d.update(obstacels=d.pop("obstacles")),
            ["obstacels", "did you mean 'obstacles'"],
        ),
        (lambda d: d.update(planner={"solver": "nope"}), ["planner.solver", "'nope'"]),
    ],
)
def test_bad_scene_values_exit_2_in_one_line(tmp_path, change, fragments):
    path = scene_file(tmp_path, change)
    out = tmp_path / "result.json"
    code, _, err = run("plan", str(path), "--out", str(out))
    assert code == 2
    one_error_line(err, str(path), *fragments)
    assert not out.exists()


@pytest.mark.parametrize(
    "content",
    [bytes(range(256)) * 2, "name: scène_café\n".encode("latin-1")],
    ids=["random bytes", "latin-1"],
)
def test_a_scene_that_is_not_utf8_exits_2(tmp_path, content):
    path = tmp_path / "scene.yaml"
    path.write_bytes(content)
    code, _, err = run("plan", str(path))
    assert code == 2
    one_error_line(err, str(path), "not UTF-8")


def test_the_api_raises_input_error_on_non_utf8(tmp_path):
    from varplan_pin import InputError, load_scene

    path = tmp_path / "scene.yaml"
    path.write_bytes("name: scène\n".encode("latin-1"))
    with pytest.raises(InputError, match="not UTF-8"):
        load_scene(path)


def test_out_is_checked_before_planning(tmp_path):
    folder = tmp_path / "a_folder"
    folder.mkdir()
    code, out, err = run("plan", str(PLANAR), "--out", str(folder))
    assert code == 2 and "found" not in out
    one_error_line(err, "--out", "a_folder")
    code, out, err = run("plan", str(PLANAR), "--out", "/proc/nowhere/result.json")
    assert code == 2 and "found" not in out
    one_error_line(err, "--out")


@pytest.mark.parametrize("command", ["verify", "export"])
def test_non_finite_results_exit_2(tmp_path, command):
    good = tmp_path / "good.json"
    assert run("plan", str(PLANAR), "--out", str(good))[0] == 0
    data = json.loads(good.read_text())
    data["control_points"][2][1] = float("inf")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    extra = ["--out", str(tmp_path / "t.csv"), "--no-verify"] if command == "export" else []
    code, _, err = run(command, str(bad), *extra)
    assert code == 2
    one_error_line(err, str(bad), "control_points", "inf")


def test_a_start_point_inside_an_obstacle_is_a_result_naming_it(tmp_path):
    path = scene_file(
        tmp_path, lambda d: d["task"].update(start={"position": d["obstacles"][0]["xyz"]})
    )
    out = tmp_path / "result.json"
    code, printed, _ = run("plan", str(path), "--out", str(out))
    assert code == 1 and out.exists()
    assert "inside obstacle 'between'" in printed


def test_a_start_configuration_in_collision_names_the_pair(tmp_path):
    from varplan_pin.bench.mbm import get_problem, problem_scene

    scene = problem_scene(get_problem("box", 1), "config")
    world = scene.planner().world
    rng = __import__("numpy").random.default_rng(0)
    q = next(
        q
        for q in (scene.robot.random_configuration(rng) for _ in range(500))
        if world.in_collision(q)
    )
    from varplan_pin import Configuration, plan

    result = plan(scene, start=Configuration(q), seed=0)
    assert not result.found
    assert "start configuration is in collision" in result.reason
    assert "collides with" in result.reason


def test_a_garbage_mesh_is_one_line(tmp_path):
    mesh = tmp_path / "junk.stl"
    mesh.write_bytes(b"solid junk\n this is not\n a mesh\n" * 10)
    path = scene_file(
        tmp_path,
        lambda d: d["obstacles"].append({"name": "junk", "type": "mesh", "file": str(mesh)}),
    )
    code, _, err = run("plan", str(path))
    assert code == 2
    one_error_line(err, str(path), "obstacles[3].file", "'junk'")


def test_a_yaml_error_inside_a_dh_table_is_one_line(tmp_path):
    table = tmp_path / "arm.yaml"
    table.write_text("width: 1\njoints:\n  - {a: 1\n  - {a: 2}\n")
    path = scene_file(tmp_path, lambda d: d["robot"].update(dh=str(table)))
    code, _, err = run("plan", str(path))
    assert code == 2
    one_error_line(err, str(table))
