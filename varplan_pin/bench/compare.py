"""Method I (both backends) against Method II on scenes, over several seeds.

Reproduces the layout of the paper's Tables 1-3: the decrease in path length
from Method II to Method I, split into the choice of end configurations
``(opt_II - len_I) / len_II`` and monotonic optimality ``(len_II - opt_II) /
len_II``, each as the median over seeds with its range.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from varplan_pin.bench.provenance import header
from varplan_pin.core.files import write_text
from varplan_pin.planning.method_ii import plan_method_ii
from varplan_pin.planning.result import Result
from varplan_pin.scene import load_scene, plan

# Published figures (Tables 1-3 of the paper): lengths [rad] and decreases [%].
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
        scene.planner(), scene.start, scene.goal, seed=seed, name=scene.name, source=scene.source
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
    for path in scene_files:
        scene = load_scene(path)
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


def markdown(rows: list[Row]) -> str:
    """Per-method table and the Table 1-3 split, medians [min, max] over seeds."""
    out = [
        "| scene | method | found | path length [rad] | optimal length [rad] | curvature max "
        "| curvature mean | min distance [m] | time [s] | iterations | evaluations |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    scenes = list(dict.fromkeys(r.scene for r in rows))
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
    out += [
        "",
        "| scene | decrease II -> I (al) | end configurations [%] | monotonic optimality [%] "
        "| total [%] | paper: ends / monotonic / total [%] |",
        "|---|---|---|---|---|---|",
    ]
    for scene in scenes:
        split = decrease_split(rows, scene)
        paper = PAPER.get(scene)
        ref = f"{paper['ends']} / {paper['monotonic']} / {paper['total']}" if paper else "-"
        if split is None:
            out.append(f"| {scene} | - | - | - | - | {ref} |")
            continue
        ends, mono, total = split
        out.append(
            f"| {scene} | median over seeds | {_median_range(ends, '{:.1f}')} "
            f"| {_median_range(mono, '{:.1f}')} | {_median_range(total, '{:.1f}')} | {ref} |"
        )
    return "\n".join(out)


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
    rows: list[Row], out_dir: str | Path, figures: list[Path] | None = None
) -> tuple[Path, Path]:
    """Write ``compare.json`` (all rows) and ``compare.md`` (the tables, then
    the Method I against II ``figures`` of seed 0, linked)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    js, md = out / "compare.json", out / "compare.md"
    write_text(js, json.dumps([r.__dict__ for r in rows], indent=1), "the comparison")
    text = header() + "\n" + markdown(rows) + "\n"
    if figures:
        text += "\n## Method I (al) against Method II, seed 0\n\n"
        for path in figures:
            relative = Path(path).resolve().relative_to(out.resolve())
            text += f"![{Path(path).stem}]({relative.as_posix()})\n\n"
    write_text(md, text, "the comparison")
    return js, md
