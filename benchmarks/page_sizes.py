"""Size and render cost of the HTML page of a plan, for UR10 and Baxter.

Usage::

    python benchmarks/page_sizes.py [--out DIR] [--no-render]

plans one query for the UR10 and one for Baxter's left arm (example-robot-data;
Baxter from its URDF through Pinocchio, as a user would), writes each page
with and without ghosts, and prints its size, the display triangles it
stores, and, where Chromium is installed, what headless Chromium took to
draw it (wall-clock and CPU time of the browser; the wall-clock time means
something only on a quiet machine) with the share of the screenshot that is
not background.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

import varplan_pin as vp
from varplan_pin import viz
from varplan_pin.robots.example_robots import load_example_robot, robots_folder
from varplan_pin.viz.browser import find_chromium, screenshot


def ur10_query():
    """A UR10 moving its arm around a block."""
    robot = load_example_robot("ur10")
    block = vp.Obstacle.box("block", [0.3, 0.3, 0.6], pin.SE3(np.eye(3), np.array([0.7, 0.3, 0.3])))
    start = np.array([0.0, -1.2, 1.2, -1.5, -1.57, 0.0])
    goal = np.array([1.2, -1.2, 1.2, -1.5, -1.57, 0.0])
    return vp.Planner(robot, [block]), start, goal


def baxter_query():
    """Baxter's left arm over a table, the rest of the robot locked."""
    folder = robots_folder()
    description = folder / "baxter_description"
    model, collision, visual = pin.buildModelsFromUrdf(
        str(description / "urdf" / "baxter.urdf"), package_dirs=[str(folder.parent.parent)]
    )
    arm = {f"left_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")}
    robot = vp.Robot.from_pinocchio(
        model,
        collision,
        visual,
        tool_frame="left_gripper",
        srdf=description / "srdf" / "baxter_manipulation.srdf",
        locked_joints={name: 0.0 for name in list(model.names)[1:] if name not in arm},
        name="baxter",
    )
    table = vp.Obstacle.box(
        "table", [0.6, 0.8, 0.05], pin.SE3(np.eye(3), np.array([0.9, 0.4, -0.25]))
    )
    start = np.array([0.0, -0.5, 0.0, 1.0, 0.0, 0.5, 0.0])
    goal = np.array([0.8, -0.3, -0.5, 1.2, 0.3, 0.8, 0.0])
    return vp.Planner(robot, [table]), start, goal


def stored_triangles(page: Path) -> int:
    """Triangles of every packed mesh in a page (its index arrays)."""
    import base64
    import re

    import umsgpack

    total = 0
    for blob in re.findall(
        r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page.read_text()
    ):
        command = umsgpack.unpackb(base64.b64decode(blob))
        if command.get("type") != "set_object":
            continue
        for geometry in command["object"].get("geometries", []):
            index = geometry.get("data", {}).get("index")
            if index is not None:
                total += (
                    len(index["array"].data) // np.dtype(index["type"][:-5].lower()).itemsize // 3
                )
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None, help="folder for the pages")
    parser.add_argument("--no-render", action="store_true", help="sizes only")
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="varplan-pages-"))
    out.mkdir(parents=True, exist_ok=True)
    chromium = None if args.no_render else find_chromium()
    print(f"pages in {out}")
    print(f"{'page':<22} {'MB':>6} {'triangles':>10} {'wall s':>7} {'CPU s':>6} {'drawn':>6}")
    for name, query in (("ur10", ur10_query), ("baxter", baxter_query)):
        planner, start, goal = query()
        result = planner.plan(vp.Configuration(start), vp.Configuration(goal), seed=0)
        assert result.found, f"{name}: {result.reason}"
        for ghosts in (True, False):
            label = f"{name}{'' if ghosts else '_no_ghosts'}"
            page = viz.write_html(result, planner, out / f"{label}.html", ghosts=ghosts)
            row = f"{label:<22} {page.stat().st_size / 1e6:6.2f} {stored_triangles(page):10d}"
            if chromium is not None:
                shot = screenshot(page, out / f"{label}.png", chromium=chromium)
                row += f" {shot.wall_s:7.1f} {shot.cpu_s:6.1f} {drawn_share(shot.path):6.1%}"
            print(row, flush=True)


def drawn_share(png: Path) -> float:
    """The share of a screenshot's pixels that are drawn: :func:`varplan_pin.viz.browser.drawn`."""
    from varplan_pin.viz.browser import drawn

    return float(drawn(png).mean())


if __name__ == "__main__":
    main()
