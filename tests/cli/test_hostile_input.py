"""Hostile input: each case ends with exit 2 and one line naming file, field and
value, or, for a task that cannot be done, with a result (exit 1, a reason
naming the cause). Never a traceback, and a result file only for a result."""

from __future__ import annotations

import contextlib
import io
import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from varplan_pin.cli import main
from varplan_pin.core.errors import InputError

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


# ----------------------------------------------------------- defects by class
# Each test below stands for a class of defects of hostile input; the docstring
# names the class, the cases are its members.


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    """A result of the planar scene, planned once (mutated copies are made of it)."""
    folder = tmp_path_factory.mktemp("saved")
    out = folder / "result.json"
    code, _, err = run("plan", str(PLANAR), "--out", str(out))
    assert code == 0, err
    return out


def mutated_result(tmp_path: Path, saved: Path, change) -> Path:
    data = json.loads(saved.read_text())
    change(data)
    path = tmp_path / "mutated.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("change", "fragments"),
    [
        (lambda d: d.update(order="4"), ["order", "'4'", "[2, 10]"]),
        (lambda d: d.update(order=2**64), ["order", "18446744073709551616"]),
        (lambda d: d["control_points"][1].__setitem__(0, 10**400), ["control_points", "[1, 0]"]),
        (lambda d: d["control_points"][1].__setitem__(0, 2**64), ["control_points", "[1, 0]"]),
        (lambda d: d["timing"].pop("total_s"), ["timing", "total_s"]),
        (lambda d: d["metrics"].update(path_length="long"), ["metrics.path_length", "'long'"]),
        (lambda d: d.update(joint_names="j"), ["joint_names", "'j'"]),
        (lambda d: d["solver_stats"].update(attempts=-1), ["solver_stats.attempts", "-1"]),
        (lambda d: d.update(extra=1), ["unknown field(s) ['extra']"]),
        (lambda d: d.pop("control_points"), ["control_points", "missing"]),
        (lambda d: d.update(scene_file="/"), ["scene_file", "is a folder"]),
    ],
    ids=lambda v: "" if callable(v) else v[0],
)
@pytest.mark.parametrize("command", ["verify", "export", "table", "show"])
def test_result_files_with_bad_fields_exit_2_in_one_line(
    tmp_path, saved, change, fragments, command
):
    """Result files: every field is checked on reading (type, range, shape),
    for every command that reads one; never a traceback."""
    bad = mutated_result(tmp_path, saved, change)
    out = tmp_path / ("out.csv" if command == "export" else "out.html")
    extra = {"export": ["--out", str(out)], "show": ["--html", str(out)]}.get(command, [])
    code, _, err = run(command, str(bad), *extra)
    if command == "table" and "scene_file" in fragments:
        assert code == 0  # the table needs no scene
        return
    assert code == 2, err
    one_error_line(err, str(bad), *fragments)
    assert not out.exists()


def test_a_result_nested_deeper_than_json_allows_is_one_line(tmp_path):
    bad = tmp_path / "deep.json"
    bad.write_text("[" * 100_000 + "]" * 100_000)
    code, _, err = run("table", str(bad))
    assert code == 2
    one_error_line(err, str(bad), "nested too deeply")


def test_a_table_of_results_missing_optional_measures_prints_blanks(tmp_path, saved):
    """Optional fields may be missing (a result of an older or another writer)."""
    thin = mutated_result(
        tmp_path,
        saved,
        lambda d: (d["metrics"].pop("path_length"), d["solver_stats"].pop("attempts")),
    )
    code, printed, err = run("table", str(thin))
    assert code == 0, err
    row = printed.splitlines()[-1].split("|")
    assert row[3].strip() == "" and row[8].strip() == ""  # path length, attempts
    assert float(row[4]) > 0  # the monotonic optimum is still there


@pytest.mark.parametrize(
    ("change", "fragments"),
    [
        (lambda d: d["obstacles"][0].update(xyz=[2**64, 0, 0]), ["obstacles[0].xyz[0]", "1844"]),
        (lambda d: d["obstacles"][0].update(radius=10**400), ["obstacles[0].radius", "..."]),
        (lambda d: d["planner"].update(clearance=2**64), ["planner.clearance", "1844"]),
        (lambda d: d["planner"].update(seed=2**64), ["planner.seed", "1844"]),
        (lambda d: d["planner"].update(joint_weights=[2**1100] * 8), ["planner.joint_weights"]),
        (
            lambda d: d["planner"].update(solver="ipopt", solver_options={"proximal": 10**400}),
            ["planner.solver_options.proximal"],
        ),
    ],
)
def test_integers_beyond_64_bits_and_floats_range_exit_2(tmp_path, change, fragments):
    """Numbers: Python integers of any size are checked without numpy (which
    raises on integers beyond 64 bits instead of answering)."""
    path = scene_file(tmp_path, change)
    code, _, err = run("plan", str(path))
    assert code == 2, err
    one_error_line(err, str(path), *fragments)


CARRY = ROOT / "scenes" / "carry_upright.yaml"


def carry_file(tmp_path: Path, change) -> Path:
    data = yaml.safe_load(CARRY.read_text())
    change(data)
    path = tmp_path / "carry.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_an_axis_whose_norm_overflows_is_normalised_exactly(tmp_path):
    """Directions: [1e308, 1e308, 0] is the direction [0.707, 0.707, 0], not a
    division of infinities (which raised) or a zero axis."""
    from varplan_pin import load_scene

    path = carry_file(
        tmp_path,
        lambda d: d["task"]["path_constraints"][0]["axis_cone"].update(
            direction=[1e308, 1e308, 0], axis=[0, 0, -1e308]
        ),
    )
    (constraint,) = load_scene(path).path_constraints
    assert np.allclose(constraint.to_value()["direction"], [0.5**0.5, 0.5**0.5, 0.0])
    assert np.allclose(constraint.to_value()["axis"], [0.0, 0.0, -1.0])
    goal = {"region": {"xyz": [30, 10, 0], "orientation": {"free_axis": [1e308, 0, 1e308]}}}
    region = load_scene(scene_file(tmp_path, lambda d: d["task"].update(goal=goal))).goal
    assert np.allclose(region.to_value()["orientation"]["free_axis"], [0.5**0.5, 0.0, 0.5**0.5])
    pose = {"pose": {"xyz": [30, 10, 0], "quat_xyzw": [1e308, 0, 0, 1e308]}}
    target = load_scene(scene_file(tmp_path, lambda d: d["task"].update(goal=pose))).goal.target
    assert np.allclose(target.rotation, pin.utils.rpyToMatrix(np.pi / 2, 0, 0))


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("name: " + "[" * 5000 + "]" * 5000 + "\n", ["nested more than"]),
        (
            "name: ["
            + ", ".join(
                ["&a [x,x,x,x,x,x,x,x,x,x]"]
                + [f"&{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 10) + "]" for i in range(8)]
            )
            + "]\n",
            ["aliases are expanded"],
        ),
        (PLANAR.read_text() + "name: again\n", ["duplicate key 'name'", "first at line 1"]),
    ],
    ids=["5000 deep", "billion laughs", "duplicate key"],
)
def test_yaml_that_would_exhaust_or_mislead_is_refused(tmp_path, text, fragments):
    """YAML structure: depth, alias expansion and duplicate keys are checked
    by the loader itself (scene files and DH tables)."""
    for name in ("scene.yaml", "table.yaml"):
        path = tmp_path / name
        path.write_text(text.replace("../robots/", str(ROOT / "robots") + "/"))
        if name == "table.yaml":
            table = str(tmp_path / name)
            path = scene_file(tmp_path, lambda d, t=table: d["robot"].update(dh=t))
            source = str(tmp_path / name)
        else:
            source = str(path)
        code, _, err = run("plan", str(path))
        assert code == 2, err
        one_error_line(err, source, *fragments)


def urdf_chain(links: int, collisions_per_link: int = 1) -> str:
    box = '<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>'
    parts = [f'<link name="l{i}">{box * collisions_per_link}</link>' for i in range(links)]
    parts += [
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        '<origin xyz="0.1 0 0"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        for i in range(links - 1)
    ]
    return f'<robot name="chain">{"".join(parts)}</robot>'


@pytest.mark.parametrize(
    ("links", "per_link", "fragment"),
    [(10_000, 1, "10000 <link> elements"), (150, 2, "300 <collision> elements")],
)
def test_urdf_size_is_capped_before_pinocchio_parses_it(tmp_path, links, per_link, fragment):
    """URDF size: links, joints and collision geometries are counted on the
    text first (Pinocchio's parser crashes with SIGSEGV on 10,000 links; the
    self-collision pairs grow with the square of the geometries). Run in a
    child process: a regression would crash the test process otherwise."""
    urdf = tmp_path / "chain.urdf"
    urdf.write_text(urdf_chain(links, per_link))
    scene = scene_file(
        tmp_path, lambda d: d.update(robot={"urdf": str(urdf), "tool": {"frame": "l0"}})
    )
    proc = subprocess.run(
        [sys.executable, "-m", "varplan_pin", "plan", str(scene)], capture_output=True, text=True
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    one_error_line(proc.stderr, str(urdf), fragment)


def test_a_urdf_at_the_cap_loads(tmp_path):
    from varplan_pin.robots.robot import MAX_LINKS, Robot

    robot = Robot.from_urdf_string(urdf_chain(MAX_LINKS), name="chain", tool_frame="l0")
    assert robot.num_joints == MAX_LINKS - 1


def test_a_urdf_that_is_not_utf8_is_one_line(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_bytes('<robot name="café"><link name="l"/></robot>'.encode("latin-1"))
    scene = scene_file(
        tmp_path, lambda d: d.update(robot={"urdf": str(urdf), "tool": {"frame": "l"}})
    )
    code, _, err = run("plan", str(scene))
    assert code == 2
    one_error_line(err, str(urdf), "not UTF-8", "0xe9")


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", "mbm", "--per-family", "-1"],
        ["bench", "mbm", "--workers", "0"],
        ["bench", "mbm", "--workers", "-1"],
        ["compare", str(PLANAR), "--seeds", "-3"],
        ["compare", str(PLANAR), "--seeds", "0"],
        ["plan", str(PLANAR), "--timing", "scale", "--rate", "0"],
        ["plan", str(PLANAR), "--timing", "scale", "--rate", "1e9"],
        ["plan", str(PLANAR), "--rate", "nan"],
        ["plan", str(PLANAR), "--time-limit", "-1"],
        ["plan", str(PLANAR), "--time-limit", "inf"],
        ["plan", str(PLANAR), "--seed", "-1"],
        ["plan", str(PLANAR), "--seed", str(2**64)],
    ],
    ids=lambda argv: " ".join(argv[2:] if argv[0] != "compare" else argv[2:]),
)
def test_bad_counts_and_rates_exit_2_before_any_work(tmp_path, argv):
    """Flags: counts, rates, seeds and time limits are checked by the parser,
    before planning, naming the flag."""
    out = tmp_path / "out"
    code, printed, err = run(*argv, "--out", str(out))
    assert code == 2
    one_error_line(err, f"argument {argv[-2]}")
    assert printed == "" and not out.exists()


def test_library_errors_name_the_flag_not_the_argument(tmp_path, saved):
    """Flags: the library's argument names (``rate_hz``) are shown as the
    flag that set them (``--rate``)."""
    out = tmp_path / "t.csv"
    code, _, err = run("export", str(saved), "--out", str(out), "--max-velocity", "1e-9")
    assert code == 2
    one_error_line(err, "--rate: ", "samples", "at most 200000")
    assert "rate_hz" not in err and not out.exists()


def test_sizes_derived_from_flags_are_capped_before_allocation(tmp_path, saved):
    """Sizes: samples = duration x rate is checked before the samples are
    allocated (--max-velocity 1e-9 asked numpy for hundreds of GiB)."""
    from varplan_pin import Result, load_scene
    from varplan_pin.trajectory.timing import MAX_SAMPLES, time_parameterize

    result = Result.from_json(saved)
    traj = time_parameterize(result, load_scene(PLANAR).robot, max_velocity=1e-9)
    with pytest.raises(InputError, match="rate_hz"):
        traj.sample_times(100.0)
    rate = (MAX_SAMPLES - 2) / traj.duration  # at the cap: allowed
    assert len(traj.sample_times(rate)) <= MAX_SAMPLES


def test_a_derived_output_that_is_a_folder_is_refused_before_planning(tmp_path):
    """Outputs: the trajectory written beside --out is checked like --out."""
    (tmp_path / "x.trajectory.json").mkdir()
    out = tmp_path / "x.json"
    code, printed, err = run("plan", str(PLANAR), "--timing", "scale", "--out", str(out))
    assert code == 2 and "found" not in printed
    one_error_line(err, "--out", "x.trajectory.json", "is a folder")
    assert not out.exists()


@pytest.mark.parametrize("command", ["export", "plan", "show"])
def test_an_output_that_is_an_input_is_refused(tmp_path, saved, command):
    """Outputs: writing over the command's own input is refused."""
    copy = tmp_path / "result.json"
    copy.write_bytes(saved.read_bytes())
    scene = tmp_path / "scene.yaml"
    scene.write_text(PLANAR.read_text().replace("../robots/", str(ROOT / "robots") + "/"))
    argv = {
        "export": ["export", str(copy), "--out", str(copy), "--format", "json"],
        "plan": ["plan", str(scene), "--out", str(scene)],
        "show": ["show", str(copy), "--html", str(copy)],
    }[command]
    before = (copy.read_bytes(), scene.read_bytes())
    code, _, err = run(*argv)
    assert code == 2
    one_error_line(err, "is an input of this command")
    assert (copy.read_bytes(), scene.read_bytes()) == before


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("command", ["plan", "export", "show", "plan-timing"])
def test_a_full_disk_is_one_line(tmp_path, saved, command):
    """Writes: a failed write (full disk) is one line, exit 2; files are
    written to a temporary file and renamed (tests/core/test_files.py checks
    that a failed write leaves the previous file)."""
    argv = {
        "plan": ["plan", str(PLANAR), "--out", "/dev/full"],
        "export": ["export", str(saved), "--out", "/dev/full", "--format", "csv"],
        "show": ["show", str(saved), "--html", "/dev/full"],
        "plan-timing": [
            "plan",
            str(PLANAR),
            "--out",
            str(tmp_path / "r.json"),
            "--timing",
            "scale",
            "--html",
            "/dev/full",
        ],
    }[command]
    code, _, err = run(*argv)
    assert code == 2
    one_error_line(err, "/dev/full: cannot write", "No space left on device")


def test_a_goal_set_of_1000_unreachable_members_names_the_closest_one():
    """Goal sets: the IK over many members is bounded by counts (the rounds
    are shared among the members), and the reason names the member the tool
    came closest to, with its distance (the arm reaches 54 m; member 537 is
    6 m beyond it, the others 46 m and more)."""
    from varplan_pin import Position, load_scene, plan
    from varplan_pin.ends import GoalSet

    scene = load_scene(PLANAR)
    members = [Position([100.0 + i, 0.0, 0.0]) for i in range(1000)]
    members[537] = Position([60.0, 0.0, 0.0])
    result = plan(scene, goal=GoalSet(tuple(members)), time_limit=60)
    assert not result.found
    assert "goal is out of reach" in result.reason
    assert "member 537, the closest of 1000 of the 1000 members" in result.reason
    distance = float(result.reason.split("found is ")[1].split(" m")[0])
    assert 6.0 <= distance < 7.0, result.reason
    assert not result.solver_stats.get("time_limit_reached")  # counts ended it, not the clock


def test_a_goal_set_search_stops_at_the_time_limit():
    from varplan_pin import Position, load_scene, plan
    from varplan_pin.ends import GoalSet

    scene = load_scene(PLANAR)
    members = tuple(Position([100.0 + i, 0.0, 0.0]) for i in range(1000))
    result = plan(scene, goal=GoalSet(members), time_limit=0.3)
    assert not result.found
    assert result.reason.startswith(
        "time limit of 0.3 s reached during the goal's IK; no IK solution of the goal was found"
    )
    assert "out of reach" not in result.reason  # the search was cut short: no verdict
    # The clock is a safety net: checked before every IK start (a loaded
    # machine may add a little).
    assert result.timing["total_s"] < 0.3 + 2.0


def test_a_start_outside_a_path_constraint_names_the_constraint():
    """Messages: a start that violates a path constraint is reported as such,
    not as a collision."""
    from varplan_pin import Configuration, load_scene, plan

    scene = load_scene(CARRY)
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 0.6, 0.785])  # hand tilted 56 deg
    assert not scene.planner().world.in_collision(q)
    result = plan(scene, start=Configuration(q), time_limit=10)
    assert not result.found
    assert "start configuration is outside path constraint 0 (axis_cone)" in result.reason
    assert "55.63 deg" in result.reason and "collision" not in result.reason


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (b"solid junk\n this is not\n a mesh\n" * 10, "not a mesh"),
        (b"", "not a mesh"),
    ],
)
def test_a_bad_mesh_is_one_clean_line(tmp_path, content, fragment):
    """Messages: a bad mesh file is named with what is wrong, and no
    library's own source location (Coal's "From file: .../assimp.cpp, at
    line 91") is shown."""
    mesh = tmp_path / "part.stl"
    mesh.write_bytes(content)
    path = scene_file(
        tmp_path,
        lambda d: d["obstacles"].append({"name": "part", "type": "mesh", "file": str(mesh)}),
    )
    code, _, err = run("plan", str(path))
    assert code == 2
    one_error_line(err, str(path), "obstacles[3].file", fragment)
    for noise in ("From file", ".cpp", "in function", "at line", "Hint"):
        assert noise not in err


def test_a_folder_is_not_reported_as_missing(tmp_path):
    path = scene_file(
        tmp_path, lambda d: d["obstacles"].append({"type": "mesh", "file": str(tmp_path)})
    )
    code, _, err = run("plan", str(path))
    assert code == 2
    one_error_line(err, "obstacles[3].file", "is a folder")
    assert "does not exist" not in err


def test_an_hsl_linear_solver_that_is_not_installed_is_refused(tmp_path):
    """Solver options: a linear solver Ipopt cannot load is refused when the
    scene loads (Ipopt stopped at once with Invalid_Option, and the plan went
    on with a garbage iteration count); mumps, shipped with CasADi, is fine."""
    pytest.importorskip("casadi")
    from varplan_pin.solvers.ipopt_ import linear_solver_problem

    if linear_solver_problem("ma57") is None:
        pytest.skip("an HSL library is installed here")
    for options, field in (
        ({"ipopt.linear_solver": "ma57"}, "planner.solver_options.ipopt.linear_solver"),
        ({"ipopt_options": {"linear_solver": "ma27"}}, "ipopt_options.linear_solver"),
        ({"ipopt.linear_solver": "nonsense"}, "planner.solver_options.ipopt.linear_solver"),
    ):
        path = scene_file(
            tmp_path,
            lambda d, o=options: d.update(planner={"solver": "ipopt", "solver_options": o}),
        )
        code, printed, err = run("plan", str(path))
        assert code == 2 and printed == "", err
        one_error_line(err, str(path), field)
    assert "HSL" in linear_solver_problem("ma57") and "mumps" in linear_solver_problem("ma57")
    assert linear_solver_problem("mumps") is None


def test_a_robot_without_collision_geometry_among_obstacles_is_refused(tmp_path):
    """Certification: a robot with no collision geometry cannot be checked
    against obstacles (it planned through a table without a word); without
    obstacles it plans."""
    urdf = tmp_path / "ghost.urdf"
    urdf.write_text(urdf_chain(3, collisions_per_link=0))
    path = scene_file(
        tmp_path, lambda d: d.update(robot={"urdf": str(urdf), "tool": {"frame": "l2"}})
    )
    code, _, err = run("plan", str(path))
    assert code == 2
    one_error_line(err, "robot", "no collision geometry", "3 obstacle(s)")
    free = scene_file(
        tmp_path,
        lambda d: d.update(
            robot={"urdf": str(urdf), "tool": {"frame": "l2"}},
            obstacles=[],
            task={"start": {"configuration": [0.0, 0.0]}, "goal": {"configuration": [0.5, 0.5]}},
        ),
    )
    code, _, err = run("plan", str(free))
    assert code == 0, err


def test_sigterm_stops_the_meshcat_server_of_show_viz(saved):
    """Processes: `show --viz` ended by SIGTERM stops its meshcat server (it
    runs in a session of its own, so the signal did not reach it)."""
    psutil = pytest.importorskip("psutil")
    pytest.importorskip("meshcat")
    proc = subprocess.Popen(
        [sys.executable, "-m", "varplan_pin", "show", str(saved), "--viz"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = ""
        while "meshcat viewer" not in line:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, proc.stderr.read()
        servers = psutil.Process(proc.pid).children(recursive=True)
        assert servers
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 128 + signal.SIGTERM
        _, alive = psutil.wait_procs(servers, timeout=10)
        assert not alive
    finally:
        if proc.poll() is None:
            proc.kill()


def test_the_collision_pairs_are_capped_before_the_world_is_built(tmp_path, monkeypatch):
    """Sizes: candidate pairs = robot pairs + robot geometries x obstacles,
    checked before the collision world (whose memory grows with them) is
    built, for scene files and for the Python API. (The cap is lowered here:
    a scene at the real cap takes thousands of obstacles.)"""
    import varplan_pin.planning.planner as planner_module
    from varplan_pin import Planner, load_scene
    from varplan_pin.geometry.obstacles import Obstacle

    robot = load_scene(PLANAR).robot
    g = robot.collision_model.ngeoms
    cap = g * (g - 1) // 2 + 5 * g  # five obstacles fit, six do not
    monkeypatch.setattr(planner_module, "MAX_CANDIDATE_PAIRS", cap)
    balls = [
        {"name": f"b{i}", "type": "sphere", "radius": 0.1, "xyz": [100.0 + i, 0, 0]}
        for i in range(6)
    ]
    path = scene_file(tmp_path, lambda d: d.update(obstacles=balls))
    code, _, err = run("plan", str(path))
    assert code == 2
    one_error_line(err, str(path), "obstacles", f"{cap + g} candidate", f"at most {cap}")
    obstacles = [
        Obstacle.sphere(f"b{i}", 0.1, pin.SE3(np.eye(3), np.array([100.0 + i, 0, 0])))
        for i in range(6)
    ]
    with pytest.raises(InputError, match="candidate collision pairs"):
        Planner(robot, obstacles)
    assert Planner(robot, obstacles[:5]).world.num_pairs <= cap


def test_an_oversized_input_file_is_refused_before_it_is_read_whole(tmp_path):
    from varplan_pin.core.fields import MAX_TEXT_BYTES

    big = tmp_path / "big.json"
    with big.open("wb") as stream:
        stream.truncate(MAX_TEXT_BYTES + 10)  # sparse: no disk used
    code, _, err = run("table", str(big))
    assert code == 2
    one_error_line(err, str(big), "larger than 64 MiB")


def _api_cases():
    from varplan_pin import Configuration, Pose, Position
    from varplan_pin.ends import GoalSet, Region
    from varplan_pin.geometry.obstacles import Obstacle
    from varplan_pin.robots.robot import Robot

    nan_place = pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.0]))
    skew_place = pin.SE3(np.diag([1.0, 2.0, 1.0]), np.zeros(3))
    urdf = urdf_chain(3)
    return [
        ("Position: target", lambda: Position([1.0, 2.0])),
        ("Position: target", lambda: Position([1.0, np.nan, 2.0])),
        ("Configuration: q", lambda: Configuration([0.0, np.inf])),
        ("Configuration: q", lambda: Configuration(np.zeros((2, 2)))),
        ("Pose: target", lambda: Pose(np.eye(4))),
        ("Pose: target", lambda: Pose(nan_place)),
        ("Pose: target", lambda: Pose(skew_place)),
        ("Region: radius", lambda: Region(pin.SE3.Identity(), position="ball", radius=-1.0)),
        ("Region: placement", lambda: Region(nan_place)),
        ("GoalSet: members[0]", lambda: GoalSet((np.zeros(3),))),
        ("GoalSet: members", lambda: GoalSet(())),
        ("obstacle 'o': placement", lambda: Obstacle("o", "box", {"size": [1, 1, 1]}, nan_place)),
        ("Obstacle: size", lambda: Obstacle.box("o", [1.0, 2.0])),
        ("Obstacle: radius", lambda: Obstacle.sphere("o", float("nan"))),
        (
            "locked_joints.j1",
            lambda: Robot.from_urdf_string(
                urdf, name="c", tool_frame="l0", locked_joints={"j1": float("nan")}
            ),
        ),
        (
            "tool.offset",
            lambda: Robot.from_urdf_string(
                urdf, name="c", tool_frame="l0", tool_offset=[0.0, np.nan, 0.0]
            ),
        ),
    ]


@pytest.mark.parametrize("index", range(16))
def test_the_python_api_raises_input_error_naming_the_argument(index):
    """The Python API: constructors check their arguments (NaN placements were
    reported as collisions; wrong shapes raised ValueError, TypeError or
    AttributeError deep inside)."""
    cases = _api_cases()
    assert len(cases) == 16
    where, make = cases[index]
    with pytest.raises(InputError) as info:
        make()
    assert where in str(info.value)


@pytest.mark.parametrize(
    ("start", "goal", "where"),
    [
        (np.zeros(8), None, "start: expected an end condition"),
        (None, [30.0, 10.0, 0.0], "goal: expected an end condition"),
        ("short", None, "start: a configuration of 3 joint values"),
        ("outside", None, "start[0]: 10.0 is outside the limits"),
    ],
)
def test_plan_checks_its_ends_against_the_robot(start, goal, where):
    from varplan_pin import Configuration, load_scene

    scene = load_scene(PLANAR)
    planner = scene.planner()
    start = {
        "short": Configuration(np.zeros(3)),
        "outside": Configuration(np.full(8, 10.0)),
        None: scene.start,
    }.get(start if isinstance(start, str | type(None)) else "", start)
    with pytest.raises(InputError, match=re.escape(where)):
        planner.plan(start, scene.goal if goal is None else goal)
