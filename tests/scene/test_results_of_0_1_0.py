"""Results written by varplan_pin 0.1.0 still load, keep their keys and verify."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

from varplan_pin import Result, load_scene
from varplan_pin.cli import main
from varplan_pin.scene.saved_results import reverify

OLD = Path(__file__).resolve().parents[1] / "data" / "result_0.1.0_planar.json"


def test_a_0_1_0_result_loads_with_its_keys():
    result = Result.from_json(OLD)
    assert result.found
    assert result.metrics.path_length == result.metrics["path_length"] > 0
    again = json.loads(result.to_json())
    original = json.loads(OLD.read_text())
    assert set(again) == set(original)
    assert set(again["metrics"]) == set(original["metrics"])


def test_a_0_1_0_result_verifies_in_its_scene():
    ok, reason = reverify(Result.from_json(OLD), load_scene("paper:planar_three_obstacles"))
    assert ok, reason
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["verify", str(OLD), "--scene", "paper:planar_three_obstacles"])
    assert code == 0, out.getvalue()
