"""benchmarks/independent_check.py: the second-library check of benchmark paths.

The check must flag a robot that touches a box, pass one that is far from
everything, evaluate our B-splines as varplan_pin does, and see in a whole
benchmark path what varplan_pin's certifier saw.
"""

from __future__ import annotations

import importlib.util
import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fcl")

from varplan_pin.bench.mbm import get_problem, mbm_robot  # noqa: E402
from varplan_pin.bench.records import run_problem, split_path  # noqa: E402
from varplan_pin.core.bspline import BSplinePath  # noqa: E402

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "independent_check.py"


def _load():
    spec = importlib.util.spec_from_file_location("independent_check", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


ic = _load()


@pytest.fixture(scope="module")
def robot():
    return ic.IndependentPanda()


def _problem(boxes=(), start=None):
    """A problem-file entry with the given boxes ``(size, position)``."""
    return {
        "box": [
            {"name": f"box{i}", "size": list(size), "position": list(pos),
             "orientation_quat_xyzw": [0.0, 0.0, 0.0, 1.0]}
            for i, (size, pos) in enumerate(boxes)
        ],
        "cylinder": [],
        "sphere": [],
        "start": list(start if start is not None else np.zeros(9)),
        "goals": [list(np.zeros(7))],
    }  # fmt: skip


def test_spline_evaluation_agrees_with_varplan_pins_bspline():
    rng = np.random.default_rng(0)
    points = rng.uniform(-2.0, 2.0, (14, 7))
    s = np.linspace(0.0, 1.0, 333)
    for order in (2, 3, 4, 5):
        ours = ic.bspline(points, order)(s)
        np.testing.assert_allclose(ours, BSplinePath(points, order)(s), rtol=0, atol=1e-12)
    q = ic.densify_spline(ic.bspline(points, 4))
    assert np.max(np.abs(np.diff(q, axis=0))) <= ic.STEP
    # Clamped: the ends are the first and last control points.
    np.testing.assert_allclose(q[[0, -1]], points[[0, -1]], atol=1e-12)


def test_polyline_is_densified_within_the_step_through_every_waypoint():
    waypoints = np.array([[0.0] * 7, [0.3] + [0.0] * 6, [0.3, -0.2] + [0.1] * 5])
    q = ic.densify_polyline(waypoints)
    assert np.max(np.abs(np.diff(q, axis=0))) <= ic.STEP + 1e-15
    for w in waypoints:
        assert np.min(np.max(np.abs(q - w), axis=1)) < 1e-15


def test_kinematics_agree_with_yourdfpy_and_with_varplan_pins_tool_frame(robot):
    rng = np.random.default_rng(1)
    qs = rng.uniform(robot.lower, robot.upper, (6, 7))
    assert robot.check_kinematics(qs) <= ic.FK_TOLERANCE
    reference = mbm_robot()  # only as a reference for the frame's convention
    for q in qs:
        placement = reference.tool_placement(q)
        frame = robot.frame(q)
        np.testing.assert_allclose(frame[:3, 3], placement.translation, atol=1e-12)
        np.testing.assert_allclose(frame[:3, :3], placement.rotation, atol=1e-12)


def test_self_pairs_leave_out_joined_links_and_the_srdfs_pairs(robot):
    joined = {tuple(sorted((j.parent, j.child))) for j in robot.urdf.robot.joints}
    assert not joined & robot.self_pairs
    assert ("panda_link5", "panda_link6") not in robot.self_pairs  # joint6
    assert ("panda_link0", "panda_link2") not in robot.self_pairs  # SRDF "Never"
    assert ("panda_hand", "panda_link0") in robot.self_pairs
    links = {g.link for g in robot.links}
    assert all(a in links and b in links and a < b for a, b in robot.self_pairs)
    # The same pairs as varplan_pin's robot checks (its geometries are "<link>_<index>").
    reference = mbm_robot()
    names = [g.name for g in reference.collision_model.geometryObjects]
    checked = {
        tuple(sorted((a.rsplit("_", 1)[0], b.rsplit("_", 1)[0])))
        for a, b in itertools.combinations(names, 2)
        if tuple(sorted((a, b))) not in reference.disabled_pairs
    }
    assert checked == robot.self_pairs


def test_hand_in_a_box_is_flagged_with_its_pair_and_a_far_box_is_not(robot):
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    hand = robot.frame(q)
    centre = hand[:3, 3] + hand[:3, :3] @ [0.0, 0.0, 0.05]
    frames = robot.link_transforms(q[None])
    robot.place(frames, 0)
    inside = ic.problem_obstacles(_problem([((0.12, 0.12, 0.12), centre)]))
    assert ic.colliding(robot, inside)
    found = {(a, b): (depth, vertex) for a, b, depth, vertex in ic.contacts(robot, inside)}
    assert ("panda_hand", "box0") in found
    # Some hand vertex lies inside the 6 cm half-side box, no deeper than its half side.
    depth, vertex = found[("panda_hand", "box0")]
    assert 0.0 < vertex <= 0.06 and depth > 0.0
    far = ic.problem_obstacles(_problem([((0.2, 0.2, 0.2), (2.0, 2.0, 2.0))]))
    assert not ic.colliding(robot, far)
    distance, _ = ic.clearance(robot, far)
    # The box's nearest corner is 1.9 m from the origin along each axis; the
    # robot reaches no farther than about 1 m from its base.
    assert 1.0 < distance < np.linalg.norm([1.9, 1.9, 1.9])


def test_a_planned_path_is_confirmed_and_a_line_through_a_box_is_a_false_success(robot):
    problem = get_problem("table_pick", 1)
    record, line = split_path(
        run_problem(problem, goal="config", method="al", time_limit=10.0, keep_path=True)
    )
    assert record["verified"] and line["kind"] == "bspline"
    result = ic.check_path({**line, "goals": ["config"]})
    assert result["collision_free"] and result["limits_ok"], result
    assert result["ends"]["config"]["ends_ok"]
    assert result["largest_step"] <= ic.STEP
    # Exactly the smallest distance of a query at every sample, with fewer queries.
    every = ic.check_path({**line, "goals": ["config"]}, every_distance=True)
    assert result["min_distance"] == every["min_distance"] > 0.0
    assert result["distance_queries"] < every["distance_queries"] == every["samples"]
    # box:1's straight line from start to goal collides: a record claiming it
    # verified is a false success, named with its pair.
    blocked = get_problem("box", 1)
    fake = {"family": "box", "index": 1, "goal": "config", "method": "fake",
            "found": True, "verified": True}  # fmt: skip
    task = {**fake, "kind": "polyline", "waypoints": [blocked.start, blocked.goal],
            "goals": ["config"]}  # fmt: skip
    checked = ic.check_path(task)
    assert not checked["collision_free"] and checked["deepest"][2] > 0.0
    table = ic.summarize([fake, {**record, "found": True}], [checked, result])
    assert [name for name, _ in table[("fake", "config")]["false"]] == ["box:1"]
    assert table[("al", "config")]["false"] == []
    assert table[("al", "config")]["verified_confirmed"] == 1


def test_a_peers_record_stands_under_every_goal_mode_of_ours():
    lines = [
        {"family": "box", "index": 1, "goal": g, "method": m}
        for g, m in itertools.product(["pose", "config"], ["al"])
    ] + [{"family": "box", "index": 1, "goal": "pose", "method": "ompl"}]
    listed = ic.listed_under_every_mode(lines)
    assert [(r["method"], r["goal"]) for r in listed] == [
        ("al", "pose"),
        ("al", "config"),
        ("ompl", "pose"),
        ("ompl", "config"),
    ]
