"""Method II baseline and the Table 1-3 comparison."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from varplan_pin.bench.compare import PAPER, Row, decrease_split, markdown, write
from varplan_pin.planning.method_ii import plan_method_ii
from varplan_pin.scene import load_scene

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "planar_three_obstacles.yaml"


def row(method, seed, length, optimum, scene="s", found=True):
    nan = float("nan")
    return Row(scene, method, seed, found, length, optimum, nan, nan, 0.1, 1.0, 1, 1)


def test_decrease_split_adds_up_and_matches_the_paper_definition():
    rows = [row("I-al", 0, 1.0, 1.0), row("II", 0, 4.0, 2.5)]
    ends, mono, total = decrease_split(rows, "s")
    assert ends[0] == pytest.approx(100 * (2.5 - 1.0) / 4.0)
    assert mono[0] == pytest.approx(100 * (4.0 - 2.5) / 4.0)
    assert total[0] == pytest.approx(ends[0] + mono[0])


def test_decrease_split_pairs_seeds_and_skips_failures():
    rows = [
        row("I-al", 0, 1.0, 1.0),
        row("II", 0, 2.0, 2.0),
        row("I-al", 1, 1.0, 1.0),
        row("II", 1, 9.0, 9.0, found=False),
    ]
    ends, _, _ = decrease_split(rows, "s")
    assert len(ends) == 1
    assert decrease_split([row("I-al", 0, 1.0, 1.0)], "s") is None


def test_paper_table_1_3_figures_are_the_published_ones():
    # Tables 2 and 3 are consistent in the paper; Table 1's split is not (SPEC 8).
    for name in ("staggered_cubes", "shelves"):
        p = PAPER[name]
        assert 100 * (p["len_II"] - p["len_I"]) / p["len_II"] == pytest.approx(p["total"], abs=0.01)


def test_markdown_and_files(tmp_path):
    rows = [row("I-al", 0, 1.0, 1.0, scene="shelves"), row("II", 0, 4.0, 2.5, scene="shelves")]
    text = markdown(rows)
    assert "| shelves | I-al | 1/1 |" in text
    assert "4.53 / 59.91 / 64.45" in text
    js, md = write(rows, tmp_path)
    page = md.read_text()
    assert js.exists() and page.startswith("_Written by `") and "| scene |" in page


def test_method_ii_keeps_its_ik_ends_fixed_and_is_verified():
    scene = load_scene(SCENE)
    result = plan_method_ii(scene.planner(), scene.start, scene.goal, seed=0, name=scene.name)
    assert result.found, result.reason
    assert result.options["slope_weight"] == 0.0
    p = result.control_points
    # Fixed ends: the end configurations are IK solutions of the task points.
    assert scene.start.position_error(scene.robot, p[0]) < 1e-6
    assert scene.goal.position_error(scene.robot, p[-1]) < 1e-6
    again = plan_method_ii(scene.planner(), scene.start, scene.goal, seed=0, name=scene.name)
    np.testing.assert_array_equal(again.control_points, p)
