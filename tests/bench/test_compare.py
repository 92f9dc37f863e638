"""Method II baseline and the Table 1-3 comparison."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from varplan_pin import data
from varplan_pin.bench.compare import PAPER, Row, decrease_split, markdown, write
from varplan_pin.core.errors import InputError
from varplan_pin.planning.method_ii import DEFAULT_BUDGET, MethodIIBudget, plan_method_ii
from varplan_pin.scene import load_scene

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "planar_three_obstacles.yaml"


def row(method, seed, length, optimum, scene="s", found=True, end_pairs=0):
    nan = float("nan")
    return Row(scene, method, seed, found, length, optimum, nan, nan, 0.1, 1.0, 1, 1, end_pairs)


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


def _split_tables(text):
    """The two split tables' rows by scene: (against the paper, without it)."""
    paper_part, _, other_part = text.partition("Method I (al) (the paper")
    if not other_part:
        paper_part, _, other_part = text.partition("Method I (al):")

    def rows_of(part):
        lines = [line for line in part.splitlines() if line.startswith("| ") and "%" not in line]
        return {line.split(" | ")[0][2:]: line for line in lines if " | I-" not in line}

    return rows_of(paper_part.partition("Tables 1-3")[2]), rows_of(other_part)


def test_split_is_set_beside_the_paper_only_where_it_publishes_one():
    scenes = ["planar_three_obstacles", "shelves", "bars", "carry_upright"]
    rows = []
    for scene in scenes:
        rows += [row("I-al", 0, 1.0, 1.0, scene=scene), row("II", 0, 4.0, 2.5, scene, True, 1)]
    with_paper, without = _split_tables(markdown(rows))
    assert set(with_paper) == {"planar_three_obstacles", "shelves"}
    assert set(without) == {"bars", "carry_upright"}
    for scene, line in with_paper.items():
        p = PAPER[scene]
        assert line.endswith(f"| {p['ends']} / {p['monotonic']} / {p['total']} |")
    for line in without.values():  # seeds, ends, monotonic, total: no paper column
        assert line == "| " + line.split(" | ")[0][2:] + " | 1 | 37.5 | 37.5 | 75.0 |"
    assert "the paper publishes no figures for bars" in markdown(rows)
    # Scenes outside the paper alone: no paper table.
    alone = markdown([r for r in rows if r.scene == "carry_upright"])
    assert "Tables 1-3" not in alone and "| carry_upright | 1 |" in alone


def test_the_page_states_method_iis_budget_and_the_pairs_each_seed_used(tmp_path):
    rows = [
        row("I-al", 0, 1.0, 1.0, scene="bars"),
        row("II", 0, 4.0, 2.5, scene="bars", end_pairs=3),
        row("II", 1, 4.0, 2.5, scene="bars", found=False, end_pairs=DEFAULT_BUDGET.end_pairs),
    ]
    _, md = write(rows, tmp_path)
    page = md.read_text()
    assert f"Method II's budget, per seed: {DEFAULT_BUDGET.describe()}" in page
    for count in (DEFAULT_BUDGET.end_pairs, DEFAULT_BUDGET.rrt_samples, DEFAULT_BUDGET.ik_starts):
        assert str(count) in DEFAULT_BUDGET.describe()
    assert f"bars 3, {DEFAULT_BUDGET.end_pairs} (no path)" in page
    assert "budget" not in markdown([r for r in rows if r.method == "I-al"])


@pytest.mark.parametrize("field", ["end_pairs", "ik_starts", "rrt_samples", "restarts"])
def test_a_budget_count_below_its_least_value_is_an_input_error(field):
    with pytest.raises(InputError, match=f"budget.{field}"):
        MethodIIBudget(**{field: -1})
    with pytest.raises(InputError, match=f"budget.{field}"):
        MethodIIBudget(**{field: 2.5})
    with pytest.raises(InputError, match="budget.end_pairs"):
        MethodIIBudget(end_pairs=0)


def test_method_ii_stops_at_its_counts_and_repeats_them():
    """Shelves, seed 4: the first pair of ends fails, the second gives a path."""
    scene = load_scene("paper:shelves")
    planner = scene.planner()

    def run(budget):
        return plan_method_ii(planner, scene.start, scene.goal, seed=4, budget=budget)

    one = run(MethodIIBudget(end_pairs=1))
    usage = one.solver_stats["method_ii"]
    assert not one.found and usage["end_pairs"] == 1, one.reason
    assert one.reason.startswith("no pair of fixed ends of 1 gave a path (pair 1: ")
    assert not one.solver_stats["time_limit_reached"]  # the count stopped it, not the clock
    assert usage["rrt_samples"] <= DEFAULT_BUDGET.rrt_samples
    found = run(DEFAULT_BUDGET)
    usage = found.solver_stats["method_ii"]
    assert found.found and 1 < usage["end_pairs"] <= DEFAULT_BUDGET.end_pairs, found.reason
    assert usage["budget"]["rrt_samples"] == DEFAULT_BUDGET.rrt_samples
    # Counts over every pair: the first pair's solves are in the totals.
    evaluations = found.solver_stats["function_evaluations"]
    assert evaluations > one.solver_stats["function_evaluations"] > 0
    again = run(DEFAULT_BUDGET)
    assert again.solver_stats["method_ii"] == usage
    assert again.solver_stats["function_evaluations"] == evaluations
    np.testing.assert_array_equal(again.control_points, found.control_points)


def test_fewer_rrt_samples_give_a_pair_up_without_optimising():
    scene = load_scene("paper:shelves")
    budget = MethodIIBudget(end_pairs=1, rrt_samples=100)
    result = plan_method_ii(scene.planner(), scene.start, scene.goal, seed=0, budget=budget)
    usage = result.solver_stats["method_ii"]
    assert not result.found and usage["rrt_samples"] == 100 and usage["rrt_seeds_found"] == 0
    assert "no RRT-Connect path in 100 samples" in result.reason
    assert result.solver_stats["function_evaluations"] == 0


def test_a_bad_scene_name_fails_before_any_plan(tmp_path, capsys):
    from varplan_pin.cli import main

    argv = ["compare", "paper:planar", "paper:carry_upright", "--methods", "II", "--no-figures"]
    assert main([*argv, "--out", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert "use scene:carry_upright" in captured.err and "seed 0" not in captured.err
    assert not (tmp_path / "compare.json").exists()


def test_method_ii_takes_options_but_not_restarts_outside_its_budget():
    scene = load_scene(SCENE)
    planner = scene.planner()
    result = plan_method_ii(planner, scene.start, scene.goal, time_limit=30.0, clearance=0.05)
    assert result.found, result.reason
    assert result.options["time_limit"] < 30.0 and result.options["clearance"] == 0.05
    assert result.options["max_restarts"] == DEFAULT_BUDGET.restarts
    with pytest.raises(InputError, match="MethodIIBudget"):
        plan_method_ii(planner, scene.start, scene.goal, max_restarts=3)
    with pytest.raises(InputError, match="unknown option"):
        plan_method_ii(planner, scene.start, scene.goal, no_such_option=1)


@pytest.mark.parametrize("name", data.PAPER_SCENES)
def test_method_ii_finds_four_of_five_seeds_on_each_paper_scene(name):
    """The claim of docs/compare.md: the default budget measures something."""
    scene = load_scene(f"paper:{name}")
    planner = scene.planner()
    found = [plan_method_ii(planner, scene.start, scene.goal, seed=seed).found for seed in range(5)]
    assert sum(found) >= 4, found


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
