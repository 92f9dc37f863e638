"""Result.metrics: typed, still a mapping, and the JSON of 0.1.0 still loads."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PLANAR_SCENE

from varplan_pin import Result, load_scene, plan
from varplan_pin.planning.result import Metrics


@pytest.fixture(scope="module")
def result():
    return plan(load_scene(PLANAR_SCENE), seed=0)


def test_metrics_are_attributes_and_a_mapping(result):
    m = result.metrics
    assert isinstance(m, Metrics)
    assert m.path_length == m["path_length"] == m.get("path_length")
    assert set(m) >= {"path_length", "l2_length", "min_distance", "curvature_profile"}
    assert dict(m)["l2_length"] == m.l2_length


def test_json_keeps_its_keys_and_round_trips(result, tmp_path):
    path = tmp_path / "r.json"
    result.to_json(path)
    data = json.loads(path.read_text())
    assert set(data["metrics"]) == set(result.metrics)
    again = Result.from_json(path)
    assert again.metrics == result.metrics
    np.testing.assert_array_equal(again.control_points, result.control_points)


def test_a_failed_result_has_empty_metrics():
    empty = Metrics()
    assert len(empty) == 0 and not empty and empty.get("path_length") is None
    with pytest.raises(KeyError):
        empty["path_length"]
    with pytest.raises(KeyError):
        Metrics.from_dict({"path_lenght": 1.0})


def test_a_result_written_by_0_1_0_loads(result, tmp_path):
    """The 0.1.0 JSON: the same keys, metrics as a plain mapping."""
    data = result.to_dict()
    old = dict(data, metrics=dict(data["metrics"]))
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    loaded = Result.from_json(path)
    assert loaded.metrics.path_length == pytest.approx(result.metrics.path_length)
