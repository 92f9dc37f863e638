"""Fuzz the command line: mutated shipped scenes never end in a traceback.

The law, for any mutation of a shipped scene file (a key renamed or dropped, a
value replaced by another type or value, bytes of the file changed): ``varplan
plan`` run in-process exits with 0 or 1 (a result, written) or 2 (bad input,
one line, nothing written), and raises nothing else.
"""

from __future__ import annotations

import contextlib
import io
import shutil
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
