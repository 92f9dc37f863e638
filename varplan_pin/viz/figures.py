"""The paper's figures of a planned path, with matplotlib (no display needed).

:func:`paper_figures` draws, as in the paper's Figs. 3-6:

* (a) the path in the workspace: x-y for a planar scene (every tool position
  at the same z), else a 3-D projection; obstacles outlined in red (the convex
  hull of each shape, exact for primitives), the arm as the polyline of its
  joint origins at each control configuration, the tool trace;
* (b) the minimum robot-obstacle distance along ``s`` (the dense check), with
  the planner's clearance;
* (c) the joint-space curvature along ``s``, with a second result (e.g.
  Method II) dashed;
* (d) the joint motion ``q_j(s)``, control points at their Greville abscissae.

Figures are built with :class:`matplotlib.figure.Figure` (not pyplot), so
nothing depends on the backend or on a display and nothing stays registered.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from varplan_pin.core.files import atomic_output
from varplan_pin.viz.common import check_result, default_view, is_planar, skeleton, surface_points

OBSTACLE_EDGE = "#c81e1e"
OBSTACLE_FACE = "#f2a0a0"
PANELS = ("a", "b", "c", "d")


@dataclass
class Figures:
    """What :func:`paper_figures` / :func:`comparison_figures` drew.

    Attributes:
        paths: Written files, panel by panel then the combined sheet.
        figures: The matplotlib figures by panel (``a``..``d``) and ``all``.
        lines: The plotted data by name: ``min_distance``, ``curvature``,
            ``curvature_other`` (when compared), ``joints`` (one line per
            joint), ``trace`` (tool path in panel a); each a Line2D.
    """

    paths: list[Path] = field(default_factory=list)
    figures: dict = field(default_factory=dict)
    lines: dict = field(default_factory=dict)


def _legend(ax, **options) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", **options)


def _hull_2d(points: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    return points[ConvexHull(points).vertices]


def _hull_faces(points: np.ndarray) -> list[np.ndarray]:
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    return [points[s] for s in hull.simplices]


def _panel_workspace(ax, scene, results, labels, planar: bool) -> dict:
    from matplotlib.patches import Polygon

    robot = scene.robot
    s = np.linspace(0.0, 1.0, 400)
    traces = [robot.tool_positions(r.path(s)) for r in results]
    lines = {}
    if planar:
        for obstacle in scene.obstacles:
            outline = _hull_2d(surface_points(obstacle)[:, :2])
            ax.add_patch(Polygon(outline, closed=True, fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, lw=1.2))
    else:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        for obstacle in scene.obstacles:
            faces = _hull_faces(surface_points(obstacle, 16))
            ax.add_collection3d(
                Poly3DCollection(faces, facecolor=OBSTACLE_FACE, edgecolor="none", alpha=0.35)
            )
            if obstacle.type == "box":  # corner i has bits (x, y, z): edges flip one bit
                c = surface_points(obstacle)
                for i, j in [(i, i ^ b) for i in range(8) for b in (1, 2, 4) if i < i ^ b]:
                    ax.plot(*c[[i, j]].T, color=OBSTACLE_EDGE, lw=0.6)
    dims = slice(0, 2) if planar else slice(0, 3)
    base = robot.model.jointPlacements[1].translation
    for k, (result, trace, label) in enumerate(zip(results, traces, labels, strict=True)):
        style = "-" if k == 0 else "--"
        color = "C0" if k == 0 else "C1"
        p = np.asarray(result.control_points)
        for i, q in enumerate(p):
            arm = np.vstack([base, skeleton(robot, q)])
            end = i in (0, len(p) - 1)
            ax.plot(
                *arm[:, dims].T,
                style,
                color=color,
                lw=1.6 if end else 0.8,
                alpha=0.9 if end else 0.35,
                marker="o",
                ms=2.0,
            )
        (line,) = ax.plot(
            *trace[:, dims].T,
            style,
            color="#108020" if k == 0 else "C1",
            lw=2.0,
            label=f"tool path ({label})" if label else "tool path",
        )
        lines.setdefault("trace", line)
        if k > 0:
            lines[f"trace_{k}"] = line
    first = traces[0]
    ax.plot(*first[0, dims], "k^", ms=7, label="start")
    ax.plot(*first[-1, dims], "ks", ms=6, label="goal")
    if planar:
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    else:
        arms = [skeleton(robot, q) for r in results for q in r.control_points]
        allp = np.vstack([*arms, *traces, *(surface_points(o, 8) for o in scene.obstacles)])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(np.maximum(hi - lo, 1e-3 * np.max(hi - lo)))
        d = default_view(scene, first, planar=False)
        ax.view_init(elev=np.degrees(np.arcsin(d[2])), azim=np.degrees(np.arctan2(d[1], d[0])))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
    _legend(ax, fontsize=7)
    ax.set_title(f"(a) path in the workspace: {scene.name}", fontsize=9)
    return lines


def _panel_distance(ax, results, labels, clearance: float | None) -> dict:
    lines = {}
    for k, (result, label) in enumerate(zip(results, labels, strict=True)):
        prof = result.metrics["min_distance_profile"]
        (line,) = ax.plot(
            prof["s"], prof["d"], "-" if k == 0 else "--", color=f"C{k}", label=label or None
        )
        lines["min_distance" if k == 0 else f"min_distance_{k}"] = line
    if clearance is not None:
        ax.axhline(clearance, color="k", ls=":", lw=1, label="clearance")
    ax.set_xlim(0, 1)
    ax.set_xlabel("s")
    ax.set_ylabel("minimum distance [m]")
    ax.set_title("(b) minimum distance to the obstacles", fontsize=9)
    _legend(ax, fontsize=7)
    return lines


def _panel_curvature(ax, results, labels) -> dict:
    lines = {}
    for k, (result, label) in enumerate(zip(results, labels, strict=True)):
        prof = result.metrics["curvature_profile"]
        (line,) = ax.plot(
            prof["s"], prof["kappa"], "-" if k == 0 else "--", color=f"C{k}", label=label or None
        )
        lines["curvature" if k == 0 else "curvature_other"] = line
    ax.set_xlim(0, 1)
    ax.set_xlabel("s")
    ax.set_ylabel("curvature in joint space [1/rad]")
    ax.set_title("(c) joint-space curvature", fontsize=9)
    _legend(ax, fontsize=7)
    return lines


def _greville(knots: np.ndarray, order: int, count: int) -> np.ndarray:
    return np.array([np.mean(knots[i + 1 : i + order]) for i in range(count)])


def _panel_joints(ax, results, labels) -> dict:
    s = np.linspace(0.0, 1.0, 400)
    joints = []
    for k, result in enumerate(results):
        path = result.path
        q = path(s)
        at = _greville(path.knots, path.order, path.num_control_points)
        for j, name in enumerate(result.joint_names):
            (line,) = ax.plot(
                s,
                q[:, j],
                "-" if k == 0 else "--",
                color=f"C{j % 10}",
                lw=1.2,
                label=name if k == 0 else None,
            )
            ax.plot(
                at,
                path.control_points[:, j],
                "o" if k == 0 else "x",
                color=f"C{j % 10}",
                ms=3,
                alpha=0.7,
            )
            if k == 0:
                joints.append(line)
    ax.set_xlim(0, 1)
    ax.set_xlabel("s")
    ax.set_ylabel("joint value [rad or m]")
    title = "(d) joint motion (markers: control points)"
    if len(results) > 1:
        title += f"; dashed: {labels[1]}"
    ax.set_title(title, fontsize=9)
    _legend(ax, fontsize=6, ncol=2)
    return {"joints": joints}


def _draw(scene, results, labels, compared, out_dir, prefix, formats, dpi) -> Figures:
    """Draw every panel, with all ``results`` in the ``compared`` panels, the first elsewhere."""
    from matplotlib.figure import Figure

    for r in results:
        check_result(scene, r, metrics=True)
    planar = is_planar(scene, results[0])
    clearance = results[0].options.get("clearance")
    out = Figures()
    sheet = Figure(figsize=(11, 8.5), layout="constrained")
    sheet_axes = [
        sheet.add_subplot(2, 2, 1, projection=None if planar else "3d"),
        *(sheet.add_subplot(2, 2, i) for i in (2, 3, 4)),
    ]
    for index, panel in enumerate(PANELS):
        rs, ls = (results, labels) if panel in compared else (results[:1], [""])
        fig = Figure(figsize=(5.5, 4.5) if panel == "a" else (5.5, 3.6), layout="constrained")
        ax = fig.add_subplot(projection=None if planar or panel != "a" else "3d")
        for target in (ax, sheet_axes[index]):
            if panel == "a":
                lines = _panel_workspace(target, scene, rs, ls, planar)
            elif panel == "b":
                lines = _panel_distance(target, rs, ls, clearance)
            elif panel == "c":
                lines = _panel_curvature(target, rs, ls)
            else:
                lines = _panel_joints(target, rs, ls)
            if target is ax:
                out.lines.update(lines)
        out.figures[panel] = fig
    out.figures["all"] = sheet
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, fig in out.figures.items():
        for fmt in formats:
            path = out_dir / f"{prefix}{name}.{fmt}"
            with atomic_output(path, "wb", "the figure") as stream:  # whole or not at all
                fig.savefig(stream, dpi=dpi, format=fmt)
            out.paths.append(path)
    return out


def paper_figures(
    scene,
    result,
    out_dir: str | Path,
    other=None,
    formats: tuple[str, ...] = ("png", "svg"),
    *,
    prefix: str | None = None,
    labels: tuple[str, str] = ("Method I", "Method II"),
    dpi: int = 150,
) -> Figures:
    """Write the paper's four panels (and a 2 x 2 sheet) for ``result``.

    Args:
        scene: The scene the result was planned for.
        result: A found result (with its metrics).
        out_dir: Folder for the files (created).
        other: A second result of the same scene (e.g. Method II), drawn
            dashed in (c) only, as in the paper.
        formats: File formats (matplotlib names).
        prefix: File name prefix; ``"<scene>_"`` by default. Files are
            ``<prefix>{a,b,c,d,all}.<format>``.
        labels: Legend names of ``result`` and ``other`` (used only with ``other``).
        dpi: Resolution of raster formats.

    Returns:
        A :class:`Figures` with the written paths, the figures and the lines.
    """
    prefix = f"{result.scene}_" if prefix is None else prefix
    results = [result] if other is None else [result, other]
    names = [""] if other is None else list(labels)
    return _draw(scene, results, names, {"c"}, out_dir, prefix, formats, dpi)


def comparison_figures(
    scene,
    result_i,
    result_ii,
    out_dir: str | Path,
    formats: tuple[str, ...] = ("png", "svg"),
    *,
    prefix: str | None = None,
    labels: tuple[str, str] = ("Method I", "Method II"),
    dpi: int = 150,
) -> Figures:
    """The four panels with both results in each (``result_ii`` dashed).

    Files are ``<prefix>{a,b,c,d,all}.<format>``, ``"<scene>_compare_"`` by
    default. ``lines`` holds the first result's lines under the names of
    :class:`Figures` and the second's as ``min_distance_1``,
    ``curvature_other``, ``trace_1``.
    """
    prefix = f"{result_i.scene}_compare_" if prefix is None else prefix
    return _draw(
        scene, [result_i, result_ii], list(labels), set(PANELS), out_dir, prefix, formats, dpi
    )
