"""The YAML input loader: PyYAML's safe values, minus duplicate keys, deep
nesting and alias bombs (each refused in one line naming the file and line)."""

from __future__ import annotations

import time

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from varplan_pin.core.errors import InputError
from varplan_pin.core.yaml_input import MAX_DEPTH, MAX_VALUES, load_yaml


def test_a_duplicate_key_is_refused_naming_both_lines():
    text = "name: a\nrobot: {dh: x.yaml}\nname: b\n"
    with pytest.raises(
        InputError, match=r"f.yaml: .*line 3: duplicate key 'name' \(first at line 1\)"
    ):
        load_yaml(text, "f.yaml")
    with pytest.raises(InputError, match="duplicate key 'b'"):
        load_yaml("a: {b: 1, c: 2, b: 3}\n", "f.yaml")


def test_merge_keys_may_still_be_overridden():
    data = load_yaml("base: &b {x: 1, y: 2}\nc:\n  <<: *b\n  x: 3\n", "f.yaml")
    assert data["c"] == {"x": 3, "y": 2}


@pytest.mark.parametrize("depth", [MAX_DEPTH + 1, 5000])
def test_deep_nesting_is_refused_without_recursion_error(depth):
    for text in ("[" * depth + "]" * depth, "a: " + "{b: " * depth + "1" + "}" * depth):
        with pytest.raises(InputError, match=f"nested more than {MAX_DEPTH} levels"):
            load_yaml(text, "deep.yaml")


def test_nesting_up_to_the_cap_loads():
    value = load_yaml("[" * MAX_DEPTH + "]" * MAX_DEPTH, "f.yaml")
    for _ in range(MAX_DEPTH - 1):
        (value,) = value
    assert value == []


def test_an_alias_bomb_is_refused_before_it_is_expanded():
    # Nine levels of ten aliases: 10**9 strings once expanded, 300 bytes of text.
    parts = ["&a [x,x,x,x,x,x,x,x,x,x]"]
    parts += [f"&{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 10) + "]" for i in range(8)]
    text = "name: [" + ", ".join(parts) + "]\n"
    assert len(text) < 400
    t0 = time.process_time()
    with pytest.raises(InputError, match=f"more than {MAX_VALUES} values"):
        load_yaml(text, "lol.yaml")
    assert time.process_time() - t0 < 5.0  # nothing was expanded (the walk is over 9 nodes)


def test_a_few_shared_aliases_load():
    data = load_yaml("a: &p [1, 2, 3]\nb: *p\nc: *p\n", "f.yaml")
    assert data["b"] == data["c"] == [1, 2, 3]


def test_a_recursive_alias_is_refused():
    with pytest.raises(InputError, match="refers to a collection containing it"):
        load_yaml("a: &x [1, *x]\n", "f.yaml")


@pytest.mark.parametrize(
    "text",
    ["a: [1, 2\n", "a: !!python/object:os.system x\n", "a: \x07\n", "n: " + "9" * 5000 + "\n"],
    ids=["unclosed", "python tag", "control character", "5000 digits"],
)
def test_malformed_yaml_is_one_input_error(text):
    with pytest.raises(InputError) as info:
        load_yaml(text, "bad.yaml")
    assert str(info.value).startswith("bad.yaml: ")
    assert "\n" not in str(info.value)


# PyYAML's own loader is the reference for everything the checks let through.
plain = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=False)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=4)
    ),
    max_leaves=20,
)


@settings(max_examples=80, deadline=None)
@given(value=plain)
def test_documents_without_duplicates_load_as_pyyaml_loads_them(value):
    text = yaml.safe_dump(value)
    assert load_yaml(text, "f.yaml") == yaml.safe_load(text)
