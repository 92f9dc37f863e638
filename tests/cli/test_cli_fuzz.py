"""Fuzz the command line: mutated inputs never end in a traceback.

The law, for any mutation of a shipped scene file (a key renamed or dropped, a
value replaced by another type or value, bytes of the file changed): ``varplan
plan`` run in-process exits with 0 or 1 (a result, written) or 2 (bad input,
one line, nothing written), and raises nothing else. The same law holds for
mutations focused on the fields added since 0.1.0 (regions, goal sets,
path constraints, attachments), and for mutated result files read by
``verify``, ``export``, ``show`` and ``table``.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import shutil
import tempfile
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from varplan_pin.cli import main

ROOT = Path(__file__).resolve().parents[2]
SCENES = sorted((ROOT / "scenes").glob("*.yaml"))

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e18, 0.0, 1e-300, 10**9, "many", "", "ipopt", "paper"]),
    st.text(max_size=6),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)


def _paths(node, prefix=()):
    """Every key path of a parsed YAML tree."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, (*prefix, index))


@st.composite
def mutated_scene(draw):
    source = draw(st.sampled_from(SCENES))
    text = source.read_text()
    kind = draw(st.sampled_from(["value", "key", "drop", "bytes"]))
    if kind == "bytes":
        raw = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 4))):
            raw[draw(st.integers(0, len(raw) - 1))] = draw(st.integers(0, 255))
        return source, bytes(raw)
    data = yaml.safe_load(text)
    paths = [p for p in _paths(data) if p]
    path = draw(st.sampled_from(paths))
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    leaf = path[-1]
    if kind == "value":
        parent[leaf] = draw(values)
    elif kind == "drop":
        del parent[leaf]
    elif isinstance(parent, dict):
        parent[draw(st.text(min_size=1, max_size=8))] = parent.pop(leaf)
    else:
        parent[leaf] = {draw(st.text(min_size=1, max_size=8)): parent[leaf]}
    return source, yaml.safe_dump(data).encode()


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(case=mutated_scene())
def test_mutated_scenes_exit_0_1_or_2_and_write_only_results(tmp_path_factory, case):
    source, content = case
    folder = tmp_path_factory.mktemp("fuzz")
    # Relative robot paths (../robots/...) keep working from the copy.
    shutil.copytree(ROOT / "robots", folder / "robots", dirs_exist_ok=True)
    (folder / "scenes").mkdir()
    scene = folder / "scenes" / source.name
    scene.write_bytes(content)
    out = folder / "result.json"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = main(["plan", str(scene), "--out", str(out), "--time-limit", "1"])
        except SystemExit as exc:  # argparse's own usage errors
            code = exc.code
    assert code in (0, 1, 2), stderr.getvalue()
    assert "Traceback" not in stderr.getvalue()
    if code == 2:
        assert not out.exists()
        lines = [line for line in stderr.getvalue().splitlines() if line.strip()]
        assert len(lines) == 1, stderr.getvalue()
    else:
        assert out.exists()


# ------------------------------------------------- the fields beyond 0.1.0's
# Scenes using every kind of field: regions, goal sets (any_of), path
# constraints and attachments. The mutations go to those fields.
def _field_scenes() -> list[tuple[str, dict, tuple]]:
    planar = yaml.safe_load((ROOT / "scenes" / "planar_three_obstacles.yaml").read_text())
    carry = yaml.safe_load((ROOT / "scenes" / "carry_upright.yaml").read_text())
    region = {
        "region": {
            "xyz": [30.0, 10.0, 0.0],
            "position": {"ball": 1.0},
            "orientation": {"cone": {"axis": "z", "half_angle": 0.5}},
        }
    }
    box_region = {"region": {"xyz": [30.0, 10.0, 0.0], "position": {"box": [1, 1, 0]}}}
    any_of = {
        "any_of": [
            {"position": [30.0, 10.0, 0.0]},
            {"position": [31.0, 12.0, 0.0]},
            box_region,
        ]
    }
    out = []
    for name, goal in (("region", region), ("any_of", any_of)):
        data = json.loads(json.dumps(planar))
        data["task"]["goal"] = goal
        out.append((f"planar_{name}.yaml", data, ("task", "goal")))
    out.append(("carry_constraints.yaml", carry, ("task", "path_constraints")))
    out.append(("carry_attached.yaml", carry, ("attached",)))
    return out


FIELD_SCENES = _field_scenes()


def _mutate(draw, data, paths):
    path = draw(st.sampled_from(paths))
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    leaf = path[-1]
    kind = draw(st.sampled_from(["value", "key", "drop"]))
    if kind == "value":
        parent[leaf] = draw(values)
    elif kind == "drop":
        del parent[leaf]
    elif isinstance(parent, dict):
        parent[draw(st.text(min_size=1, max_size=8))] = parent.pop(leaf)
    else:
        parent[leaf] = {draw(st.text(min_size=1, max_size=8)): parent[leaf]}


@st.composite
def mutated_field(draw):
    name, original, prefix = draw(st.sampled_from(FIELD_SCENES))
    data = json.loads(json.dumps(original))
    for _ in range(draw(st.integers(1, 2))):
        paths = [p for p in _paths(data) if p[: len(prefix)] == prefix]
        if not paths:
            break
        _mutate(draw, data, paths)
    return name, yaml.safe_dump(data).encode()


def run_cli(argv: list[str]) -> tuple[int, str]:
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own usage errors
            code = exc.code
    return code, stderr.getvalue()


def assert_promise(code: int, err: str, outputs: list[Path]) -> None:
    """Exit 0, 1 or 2; on 2 one line on stderr and no output file; never a traceback."""
    assert code in (0, 1, 2), err
    assert "Traceback" not in err
    if code == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1, err
        assert not [p for p in outputs if p.exists()], err


@settings(
    max_examples=20,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(case=mutated_field())
def test_mutated_regions_goal_sets_constraints_and_attachments(tmp_path_factory, case):
    name, content = case
    folder = tmp_path_factory.mktemp("fields")
    shutil.copytree(ROOT / "robots", folder / "robots", dirs_exist_ok=True)
    (folder / "scenes").mkdir()
    scene = folder / "scenes" / name
    scene.write_bytes(content)
    out = folder / "result.json"
    code, err = run_cli(["plan", str(scene), "--out", str(out), "--time-limit", "0.5"])
    assert_promise(code, err, [out])
    if code != 2:
        assert out.exists()


# ------------------------------------------------------------ result files
@functools.cache
def saved_result() -> Path:
    """A result of the planar scene, planned once for the result fuzz."""
    out = Path(tempfile.mkdtemp(prefix="varplan_fuzz_")) / "result.json"
    code, err = run_cli(
        ["plan", str(ROOT / "scenes" / "planar_three_obstacles.yaml"), "--out", str(out)]
    )
    assert code == 0, err
    return out


@st.composite
def mutated_result(draw):
    text = saved_result().read_text()
    kind = draw(st.sampled_from(["value", "key", "drop", "bytes"]))
    if kind == "bytes":
        raw = bytearray(text.encode())
        for _ in range(draw(st.integers(1, 4))):
            raw[draw(st.integers(0, len(raw) - 1))] = draw(st.integers(0, 255))
        return bytes(raw)
    data = json.loads(text)
    # The arrays are long: their first rows only, so that the other fields
    # are drawn as often.
    paths = [p for p in _paths(data) if p and all(not isinstance(k, int) or k <= 2 for k in p)]
    _mutate_one(draw, data, draw(st.sampled_from(paths)), kind)
    return json.dumps(data).encode()


def _mutate_one(draw, data, path, kind):
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    leaf = path[-1]
    if kind == "value":
        parent[leaf] = draw(values)
    elif kind == "drop":
        del parent[leaf]
    elif isinstance(parent, dict):
        parent[draw(st.text(min_size=1, max_size=8))] = parent.pop(leaf)
    else:
        parent[leaf] = {draw(st.text(min_size=1, max_size=8)): parent[leaf]}


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(content=mutated_result(), command=st.sampled_from(["verify", "export", "show", "table"]))
def test_mutated_results_exit_0_1_or_2_and_write_only_on_success(
    tmp_path_factory, content, command
):
    folder = tmp_path_factory.mktemp("results")
    bad = folder / "result.json"
    bad.write_bytes(content)
    out = folder / ("trajectory.csv" if command == "export" else "page.html")
    scene = str(ROOT / "scenes" / "planar_three_obstacles.yaml")
    argv = {
        "verify": ["verify", str(bad), "--scene", scene],
        "export": ["export", str(bad), "--scene", scene, "--out", str(out)],
        "show": ["show", str(bad), "--scene", scene, "--html", str(out)],
        "table": ["table", str(bad), str(saved_result())],
    }[command]
    code, err = run_cli(argv)
    assert_promise(code, err, [out])
    if command in ("export", "show") and code == 0:
        assert out.exists()
