"""Checked field access: numbers of any size, overflow-free directions, paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import (
    FieldReader,
    as_finite_float,
    axis_from_data,
    short_repr,
    unit_vector,
)


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (2**64, float(2**64)),
        (-(2**80), -float(2**80)),
        (10**400, None),  # beyond float's range: not a finite float
        (float("nan"), None),
        (float("inf"), None),
        (True, None),
        ("1", None),
        (np.float32(1.5), 1.5),
        (np.int64(7), 7.0),
    ],
)
def test_as_finite_float(value, expected):
    assert as_finite_float(value) == expected


@pytest.mark.parametrize("value", [2**64, 10**400, 10**5000], ids=["2**64", "10**400", "10**5000"])
def test_numbers_too_large_are_input_errors_naming_the_field(value):
    r = FieldReader("scene.yaml")
    with pytest.raises(InputError, match=r"^scene.yaml: a.b\[0\]: ") as info:
        r.number(value, "a.b[0]", bound=1e6)
    assert len(str(info.value)) < 200  # the value is shortened, not printed in full


def test_the_direction_of_a_huge_vector_is_exact():
    unit, norm = unit_vector(np.array([1e308, 1e308, 0.0]))
    assert np.allclose(unit, [math.sqrt(0.5), math.sqrt(0.5), 0.0], rtol=0, atol=1e-15)
    assert norm == pytest.approx(math.sqrt(2.0) * 1e308, rel=1e-15)  # numpy's norm gives inf
    with np.errstate(over="ignore"):
        assert np.linalg.norm(np.array([1e308, 1e308, 0.0])) == math.inf
    axis = axis_from_data(FieldReader("f"), [1e308, 1e308, 0], "axis")
    assert np.allclose(axis, [math.sqrt(0.5), math.sqrt(0.5), 0.0])


@settings(max_examples=100, deadline=None)
@given(
    v=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3).filter(
        lambda v: max(abs(x) for x in v) > 1e-3
    ),
    exponent=st.integers(-300, 300),
)
def test_unit_vectors_do_not_depend_on_the_scale(v, exponent):
    """The direction of ``v * 2**k`` is the direction of ``v`` for any k in
    float's range (powers of two scale exactly), and its norm is 1."""
    v = np.array(v)
    unit, _ = unit_vector(v)
    scaled, _ = unit_vector(v * 2.0**exponent)
    assert np.allclose(scaled, unit, rtol=0, atol=1e-15)
    assert abs(np.linalg.norm(unit) - 1.0) < 1e-15
    assert np.allclose(unit, v / np.linalg.norm(v), atol=1e-15)


def test_a_folder_is_named_as_a_folder(tmp_path):
    r = FieldReader("scene.yaml")
    with pytest.raises(InputError, match="is a folder; expected a file"):
        r.path(".", "obstacles[0].file", tmp_path)
    with pytest.raises(InputError, match="does not exist"):
        r.path("nothing.stl", "obstacles[0].file", tmp_path)


def test_short_repr_does_not_build_huge_strings():
    shared = ["x"] * 10
    for _ in range(8):
        shared = [shared] * 10  # 10**9 leaves if printed in full
    assert len(short_repr(shared)) <= 80
    assert "digits" in short_repr(10**5000)
