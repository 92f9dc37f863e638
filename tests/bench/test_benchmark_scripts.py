"""The development benchmark scripts measure what their docstrings say."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_l2_bound_rows_obey_the_straight_line_law():
    """No path is shorter than the straight line between its ends, and the
    reference is a collision-free goal configuration's line."""
    l2_bound = load_script("l2_bound")
    row = l2_bound.measure("bookshelf_small:1", solutions=8, with_plan=True, seeds=2)
    assert row["found"]
    assert np.isfinite(row["reference"]) and row["reference"] > 0.0
    # The planned L2 length is the arc length of dense samples: the line
    # between the ends is a lower bound up to the sampling's rounding.
    assert row["planned"] >= row["line"] - 1e-9
    # The best of two seeds is no longer than the first seed's path.
    assert row["best_planned"] <= row["planned"] + 1e-12


@pytest.mark.parametrize("script", ["l2_bound", "subset_bench"])
def test_unknown_family_is_a_clear_usage_error(script, monkeypatch, capsys):
    module = load_script(script)
    argv = {"l2_bound": ["l2_bound.py"], "subset_bench": ["subset_bench.py", "pose", "1"]}
    monkeypatch.setattr("sys.argv", [*argv[script], "--families", "no_such_family"])
    with pytest.raises(SystemExit) as exit_info:
        module.main()
    assert exit_info.value.code == 2
    assert "no_such_family" in capsys.readouterr().err
