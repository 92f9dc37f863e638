"""Method I (both backends) against Method II on scenes, over several seeds.

Reproduces the layout of the paper's Tables 1-3: the decrease in path length
from Method II to Method I, split into the choice of end configurations
``(opt_II - len_I) / len_II`` and monotonic optimality ``(len_II - opt_II) /
len_II``, each as the median over seeds with its range. The scenes the paper
publishes the split for (:data:`PAPER`) are set beside its figures; every
other scene (``bars``, whose paths the paper shows but whose lengths it does
not give, and scenes that are not the paper's) gets the split alone.
Method II runs with its declared budget in counts
(:data:`~varplan_pin.planning.method_ii.DEFAULT_BUDGET`), which the page
states.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from varplan_pin import data
from varplan_pin.bench.provenance import header
from varplan_pin.core.files import write_text
from varplan_pin.planning.method_ii import DEFAULT_BUDGET, MethodIIBudget, plan_method_ii
from varplan_pin.planning.result import Result
from varplan_pin.scene import load_scene, plan

# Published figures (Tables 1-3 of the paper): lengths [rad] and decreases [%].
# The paper publishes none for its fourth scene, bars (Sec. 6.2.3, Fig. 6).
PAPER = {
    "planar_three_obstacles": {"len_I": 1.040, "len_II": 4.161, "opt_II": 2.603,
                               "ends": 37.56, "monotonic": 37.99, "total": 75.55},
    "staggered_cubes": {"len_I": 3.208, "len_II": 8.807, "opt_II": 5.466,
                        "ends": 25.64, "monotonic": 37.93, "total": 63.57},
    "shelves": {"len_I": 1.849, "len_II": 5.201, "opt_II": 2.085,
                "ends": 4.53, "monotonic": 59.91, "total": 64.45},
}  # fmt: skip

METHODS = {
    "I-al": lambda scene, seed: plan(scene, seed=seed, solver="al"),
    "I-ipopt": lambda scene, seed: plan(scene, seed=seed, solver="ipopt"),
    "II": lambda scene, seed: plan_method_ii(
        scene.planner(),
        scene.start,
        scene.goal,
        seed=seed,
        name=scene.name,
        source=scene.source,
        budget=DEFAULT_BUDGET,
    ),
}


@dataclass
class Row:
    """One scene, one method, one seed."""

    scene: str
    method: str
    seed: int
    found: bool
    path_length: float
    optimal_length: float
    curvature_max: float
    curvature_mean: float
    min_distance: float
    time_s: float
    iterations: int
    evaluations: int
    end_pairs: int = 0  # Method II: pairs of fixed end configurations tried (0: Method I)


def _row(result: Result, method: str, seed: int) -> Row:
    m, st = result.metrics, result.solver_stats
    nan = float("nan")
    return Row(
        scene=result.scene,
        method=method,
        seed=seed,
        found=result.found,
        path_length=m.get("path_length", nan),
        optimal_length=m.get("optimal_length", nan),
        curvature_max=m.get("curvature_max", nan),
        curvature_mean=m.get("curvature_mean", nan),
        min_distance=m.get("min_distance", nan),
        time_s=result.timing.get("total_s", nan),
        iterations=int(st.get("iterations", 0)),
        evaluations=int(st.get("function_evaluations", 0)),
        end_pairs=int(st.get("method_ii", {}).get("end_pairs", 0)),
    )


def run(
    scene_files: list[str],
    seeds: int = 5,
    methods: list[str] | None = None,
    progress=None,
    keep: dict | None = None,
) -> list[Row]:
    """Plan every scene with every method and seed; returns one row each.

    Args:
        progress: Called with each new row (e.g. to advance a progress bar).
        keep: If given, filled with ``(scene name, method, seed) -> (scene, result)``.
    """
    rows = []
    scenes = [load_scene(path) for path in scene_files]  # bad names fail before any plan
    for scene in scenes:
        for method in methods or list(METHODS):
            for seed in range(seeds):
                result = METHODS[method](scene, seed)
                rows.append(_row(result, method, seed))
                if keep is not None:
                    keep[(scene.name, method, seed)] = (scene, result)
                if progress:
                    progress(rows[-1])
    return rows


def _median_range(values: list[float], fmt: str = "{:.3f}") -> str:
    v = np.asarray([x for x in values if np.isfinite(x)])
    if not v.size:
        return "-"
    med = fmt.format(np.median(v))
    if v.size == 1:
        return med
    return f"{med} [{fmt.format(v.min())}, {fmt.format(v.max())}]"


def markdown(rows: list[Row], budget: MethodIIBudget = DEFAULT_BUDGET) -> str:
    """Method II's budget, the per-method table and the Table 1-3 split
    (medians [min, max] over seeds), against the paper where it publishes it."""
    scenes = list(dict.fromkeys(r.scene for r in rows))
    out = _budget_lines(rows, scenes, budget)
    out += [
        "| scene | method | found | path length [rad] | optimal length [rad] | curvature max "
        "| curvature mean | min distance [m] | time [s] | iterations | evaluations |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for scene in scenes:
        for method in dict.fromkeys(r.method for r in rows if r.scene == scene):
            sel = [r for r in rows if r.scene == scene and r.method == method]
            ok = [r for r in sel if r.found]
            out.append(
                f"| {scene} | {method} | {len(ok)}/{len(sel)} "
                f"| {_median_range([r.path_length for r in ok])} "
                f"| {_median_range([r.optimal_length for r in ok])} "
                f"| {_median_range([r.curvature_max for r in ok], '{:.2f}')} "
                f"| {_median_range([r.curvature_mean for r in ok], '{:.2f}')} "
                f"| {_median_range([r.min_distance for r in ok], '{:.4f}')} "
                f"| {_median_range([r.time_s for r in sel], '{:.1f}')} "
                f"| {_median_range([r.iterations for r in sel], '{:.0f}')} "
                f"| {_median_range([r.evaluations for r in sel], '{:.0f}')} |"
            )
    published = [s for s in scenes if s in PAPER]
    others = [s for s in scenes if s not in PAPER]
    columns = "| end configurations [%] | monotonic optimality [%] | total [%] |"
    if published:
        out += [
            "",
            "Decrease in path length from Method II to Method I (al), against the paper's "
            "Tables 1-3:",
            "",
            f"| scene | seeds {columns} paper: ends / monotonic / total [%] |",
            "|---|---|---|---|---|---|",
        ]
        for scene in published:
            p = PAPER[scene]
            paper = f"{p['ends']} / {p['monotonic']} / {p['total']}"
            out.append(f"| {scene} | {_split_cells(rows, scene)} {paper} |")
    if others:
        unpublished = [s for s in others if s in data.PAPER_SCENES]
        note = (
            f" (the paper publishes no figures for {', '.join(unpublished)})" if unpublished else ""
        )
        out += [
            "",
            f"Decrease in path length from Method II to Method I (al){note}:",
            "",
            f"| scene | seeds {columns}",
            "|---|---|---|---|---|",
        ]
        out += [f"| {scene} | {_split_cells(rows, scene)}" for scene in others]
    return "\n".join(out)


def _budget_lines(rows: list[Row], scenes: list[str], budget: MethodIIBudget) -> list[str]:
    """Method II's budget, and the pairs of ends each seed tried (if Method II ran)."""
    if not any(r.method == "II" for r in rows):
        return []
    used = []
    for scene in scenes:
        sel = sorted(
            (r for r in rows if r.scene == scene and r.method == "II"), key=lambda r: r.seed
        )
        pairs = ", ".join(f"{r.end_pairs}" + ("" if r.found else " (no path)") for r in sel)
        used.append(f"{scene} {pairs}")
    return [
        f"Method II's budget, per seed: {budget.describe()} (`varplan_pin/planning/method_ii.py`).",
        "",
        f"Pairs of ends it tried, seed by seed: {'; '.join(used)}.",
        "",
    ]


def _split_cells(rows: list[Row], scene: str) -> str:
    """The seeds paired and the three decreases of ``scene``, as table cells."""
    split = decrease_split(rows, scene)
    if split is None:
        return "0 | - | - | - |"
    ends, mono, total = split
    return (
        f"{len(ends)} | {_median_range(ends, '{:.1f}')} | {_median_range(mono, '{:.1f}')} "
        f"| {_median_range(total, '{:.1f}')} |"
    )


def decrease_split(rows: list[Row], scene: str):
    """Per seed: (ends, monotonic, total) decrease [%] from Method II to Method I (al)."""
    by_seed_i = {r.seed: r for r in rows if r.scene == scene and r.method == "I-al" and r.found}
    by_seed_ii = {r.seed: r for r in rows if r.scene == scene and r.method == "II" and r.found}
    seeds = sorted(set(by_seed_i) & set(by_seed_ii))
    if not seeds:
        return None
    ends, mono, total = [], [], []
    for s in seeds:
        len_i, len_ii = by_seed_i[s].path_length, by_seed_ii[s].path_length
        opt_ii = by_seed_ii[s].optimal_length
        ends.append(100 * (opt_ii - len_i) / len_ii)
        mono.append(100 * (len_ii - opt_ii) / len_ii)
        total.append(100 * (len_ii - len_i) / len_ii)
    return ends, mono, total


def write(
    rows: list[Row],
    out_dir: str | Path,
    figures: list[Path] | None = None,
    budget: MethodIIBudget = DEFAULT_BUDGET,
) -> tuple[Path, Path]:
    """Write ``compare.json`` (all rows) and ``compare.md`` (Method II's
    ``budget``, the tables, then the Method I against II ``figures`` of seed
    0, linked)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    js, md = out / "compare.json", out / "compare.md"
    write_text(js, json.dumps([r.__dict__ for r in rows], indent=1), "the comparison")
    text = header() + "\n" + markdown(rows, budget) + "\n"
    if figures:
        text += "\n## Method I (al) against Method II, seed 0\n\n"
        for path in figures:
            relative = Path(path).resolve().relative_to(out.resolve())
            text += f"![{Path(path).stem}]({relative.as_posix()})\n\n"
    write_text(md, text, "the comparison")
    return js, md
