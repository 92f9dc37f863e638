"""Fuzz the scene parser: whatever the YAML, only the project's own errors escape."""

from __future__ import annotations

from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from varplan_pin.core.errors import InputError
from varplan_pin.scene import scene_from_dict

ROOT = Path(__file__).resolve().parents[2]
BASE = yaml.safe_load((ROOT / "scenes" / "planar_three_obstacles.yaml").read_text())

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-10, 10),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
PATHS = [
    ("name",),
    ("robot",),
    ("robot", "dh"),
    ("robot", "tool"),
    ("obstacles",),
    ("obstacles", 0),
    ("obstacles", 0, "size"),
    ("obstacles", 0, "type"),
    ("obstacles", 1, "xyz"),
    ("task",),
    ("task", "start"),
    ("task", "goal", "position"),
    ("planner",),
    ("planner", "order"),
    ("planner", "num_control_points"),
    ("planner", "clearance"),
    ("planner", "joint_weights"),
    ("planner", "solver_options"),
    ("description",),
]


def _mutated(path, value):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


@settings(
    max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(path=st.sampled_from(PATHS), value=values)
def test_mutated_scene_fields_raise_only_input_errors(path, value):
    data = _mutated(path, value)
    try:
        scene_from_dict(data, source="fuzz.yaml", base=ROOT / "scenes")
    except InputError as exc:
        assert "fuzz.yaml" in str(exc)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(text=st.text(max_size=200))
def test_arbitrary_yaml_text_raises_only_input_errors(tmp_path_factory, text):
    from varplan_pin.scene import load_scene

    path = tmp_path_factory.mktemp("fuzz") / "scene.yaml"
    path.write_text(text)
    try:
        load_scene(path)
    except InputError as exc:
        assert str(path) in str(exc)
