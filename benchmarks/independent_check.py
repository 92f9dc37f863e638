"""Re-check every found path of a MotionBenchMaker run with a second collision library.

``varplan bench mbm`` reports a path as ``found`` only when its own certifier
has proven the whole continuous path collision-free on the exact geometry
(Pinocchio kinematics, Coal distances). This script checks the same paths
again with code that shares none of that:

* the robot: ``robots/mbm_panda/panda.urdf`` read by yourdfpy (joints, limits,
  collision mesh file names; ``package://`` resolved against
  ``robots/mbm_panda``), its collision meshes read by trimesh and turned into
  python-fcl ``BVHModel`` triangle meshes (not convex hulls);
* forward kinematics: a batched product of the URDF joints' origins and axis
  rotations, checked against yourdfpy's own forward kinematics
  (``update_cfg`` / ``get_transform``) when a worker starts;
* self pairs: every pair of links with collision geometry, except the pairs
  the SRDF (``robots/mbm_panda/panda.srdf``) declares ``disable_collisions``
  and the links joined by one URDF joint;
* obstacles: boxes and cylinders built from ``scenes/mbm_panda_problems.json.gz``
  directly (full side lengths; cylinder axis along local z);
* collision: fcl ``DynamicAABBTreeCollisionManager`` broad phase, robot against
  obstacles and, per link, the link against a manager of the links it may touch;
  requests without contacts (the contacts and their depths are computed only
  for a configuration found in collision);
* the path: densified so that consecutive checked configurations differ by at
  most ``--step`` (0.005 rad) in every joint; our B-splines evaluated with
  ``scipy.interpolate.BSpline`` on their clamped uniform knots, peers'
  polylines interpolated linearly;
* joint limits (the URDF's) on every checked configuration, and for our
  B-splines on the control points too (the spline lies in their convex hull);
* ends: the start configuration within 1e-6 rad; the goal configuration within
  1e-3 rad (config mode, and peers in both modes), or in pose mode the
  ``panda_hand`` frame at the problem's goal configuration within 1 mm and
  1e-3 rad.

A *false success* is a path that varplan reports found and verified but that
fails any of these checks. For our paths the script also reports the smallest
fcl distance between the robot and the obstacles on the checked
configurations: exactly their minimum, though the distance is queried only
where a bound on the robot's motion since the last query
(:meth:`IndependentPanda.motion_bound`) lets a configuration come closer
than the smallest distance so far.

A peer's path (written once, under the first goal mode, by ``varplan bench
mbm``) is listed under every goal mode, as the benchmark's summary does, and
checked once.

Usage::

    varplan bench mbm --goal both --peers ompl --workers 2 \\
        --out /tmp/fcl/bench.jsonl --paths /tmp/fcl/paths.jsonl
    python benchmarks/independent_check.py --records /tmp/fcl/bench.jsonl \\
        --paths /tmp/fcl/paths.jsonl --page docs/bench_independent.md --workers 2
"""

from __future__ import annotations

import argparse
import datetime
import gzip
import importlib.metadata
import itertools
import json
import logging
import multiprocessing
import os
import platform
import shlex
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import fcl
import numpy as np
import trimesh
import yourdfpy
from scipy.interpolate import BSpline
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parent.parent
ROBOT_FOLDER = ROOT / "robots" / "mbm_panda"
URDF_FILE = ROBOT_FOLDER / "panda.urdf"
SRDF_FILE = ROBOT_FOLDER / "panda.srdf"
PROBLEMS_FILE = ROOT / "scenes" / "mbm_panda_problems.json.gz"
GOAL_FRAME = "panda_hand"

STEP = 0.005  # [rad] largest joint change between consecutive checked configurations
START_TOLERANCE = 1e-6  # [rad]
GOAL_JOINT_TOLERANCE = 1e-3  # [rad]
GOAL_POSITION_TOLERANCE = 1e-3  # [m]
GOAL_ANGLE_TOLERANCE = 1e-3  # [rad]
LIMIT_TOLERANCE = 1e-9  # [rad] rounding of a spline evaluated at a bound
FK_TOLERANCE = 1e-9  # [m] batched kinematics against yourdfpy's
MAX_CONTACTS = 1000  # contacts asked for on a configuration found in collision


def is_ours(method: str) -> bool:
    """Whether a record's method is one of varplan_pin's backends (else a peer planner)."""
    return method in ("al", "ipopt") or method.startswith("casadi:")


# yourdfpy warns on every update_cfg that the fixed finger joint's mimic is not actuated.
logging.getLogger("yourdfpy").setLevel(logging.ERROR)


# ------------------------------------------------------------------ the robot
def resolve_package(filename: str, folder: Path = ROBOT_FOLDER) -> str:
    """A URDF mesh name as a file: ``package://X`` is ``folder / X``."""
    prefix = "package://"
    name = filename[len(prefix) :] if filename.startswith(prefix) else filename
    return str(folder / name)


def _rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices about the unit ``axis`` by ``angles`` [rad] (Rodrigues), (S, 3, 3)."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


@dataclass
class LinkGeometry:
    """One collision element of a link: its mesh and its placement in the link frame."""

    link: str
    origin: np.ndarray  # (4, 4) collision origin in the link frame
    mesh: trimesh.Trimesh
    geometry: fcl.BVHModel
    obj: fcl.CollisionObject
    radius: float  # [m] farthest vertex from the link frame's origin


class IndependentPanda:
    """The benchmark's Panda from its URDF and SRDF, on python-fcl, without varplan_pin.

    Attributes:
        urdf: The yourdfpy model (scene graph built, meshes not loaded by it).
        joint_names: The actuated joints, in the URDF's order (the path's columns).
        lower, upper: Their limits [rad].
        links: Collision elements, in the URDF's link order.
        self_pairs: Pairs of link names checked against each other.
    """

    def __init__(self, urdf_file: Path = URDF_FILE, srdf_file: Path = SRDF_FILE) -> None:
        folder = Path(urdf_file).parent
        self.urdf = yourdfpy.URDF.load(
            str(urdf_file),
            build_scene_graph=True,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
            filename_handler=lambda name: resolve_package(name, folder),
        )
        self.joint_names = list(self.urdf.actuated_joint_names)
        limits = [self.urdf.joint_map[name].limit for name in self.joint_names]
        self.lower = np.array([lim.lower for lim in limits], dtype=float)
        self.upper = np.array([lim.upper for lim in limits], dtype=float)
        self.base = self.urdf.base_link
        self._chain = self._joint_order()
        self.links = self._load_geometry(folder)
        self.self_pairs = self._self_pairs(Path(srdf_file))
        by_link = {g.link: g for g in self.links}
        # One manager per link of the partners it is checked against: whatever
        # the broad phase reports there is a pair to check, no filtering needed.
        self.partners: list[tuple[LinkGeometry, list[LinkGeometry], object]] = []
        for geom in self.links:
            others = [
                by_link[b]
                for a, b in sorted(self.self_pairs)
                if a == geom.link and b in by_link and b != geom.link
            ]
            if others:
                manager = fcl.DynamicAABBTreeCollisionManager()
                manager.registerObjects([o.obj for o in others])
                manager.setup()
                self.partners.append((geom, others, manager))
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        self.manager.registerObjects([g.obj for g in self.links])
        self.manager.setup()
        self.by_geometry = {id(g.geometry): g.link for g in self.links}

    # -------------------------------------------------------------- kinematics
    def _joint_order(self) -> list:
        """The URDF's joints parents first (breadth first from the base link)."""
        children: dict[str, list] = {}
        for joint in self.urdf.robot.joints:
            children.setdefault(joint.parent, []).append(joint)
        order, frontier = [], [self.base]
        while frontier:
            link = frontier.pop(0)
            for joint in children.get(link, []):
                order.append(joint)
                frontier.append(joint.child)
        return order

    def link_transforms(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Every link's placement in the base frame at each configuration, (S, 4, 4) each.

        Args:
            q: Configurations (S, N) [rad], columns in :attr:`joint_names`' order.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        count = len(q)
        frames = {self.base: np.broadcast_to(np.eye(4), (count, 4, 4))}
        column = {name: i for i, name in enumerate(self.joint_names)}
        for joint in self._chain:
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
            local = np.broadcast_to(origin, (count, 4, 4)).copy()
            if joint.type in ("revolute", "continuous"):
                rotation = _rotations(np.asarray(joint.axis, dtype=float), q[:, column[joint.name]])
                local[:, :3, :3] = origin[:3, :3] @ rotation
            elif joint.type == "prismatic":
                axis = np.asarray(joint.axis, dtype=float)
                local[:, :3, 3] = origin[:3, 3] + (q[:, column[joint.name]][:, None] * axis) @ (
                    origin[:3, :3].T
                )
            elif joint.type != "fixed":
                raise ValueError(f"joint type {joint.type!r} of {joint.name} is not handled")
            frames[joint.child] = frames[joint.parent] @ local
        return frames

    def frame(self, q: np.ndarray, link: str = GOAL_FRAME) -> np.ndarray:
        """The placement of ``link`` at one configuration (4, 4)."""
        return self.link_transforms(np.asarray(q, dtype=float)[None])[link][0]

    def check_kinematics(self, configurations: np.ndarray) -> float:
        """Largest difference between the batched kinematics and yourdfpy's own [m or -].

        Raises:
            RuntimeError: They differ by more than :data:`FK_TOLERANCE`.
        """
        mine = self.link_transforms(configurations)
        worst = 0.0
        for i, q in enumerate(np.atleast_2d(configurations)):
            self.urdf.update_cfg(q)
            for link in mine:
                theirs = self.urdf.get_transform(link, self.base)
                worst = max(worst, float(np.max(np.abs(theirs - mine[link][i]))))
        if worst > FK_TOLERANCE:
            raise RuntimeError(f"forward kinematics differ from yourdfpy's by {worst:.2e}")
        return worst

    # -------------------------------------------------------------- geometry
    def _load_geometry(self, folder: Path) -> list[LinkGeometry]:
        out = []
        for link in self.urdf.robot.links:
            for collision in link.collisions:
                mesh_spec = collision.geometry.mesh
                if mesh_spec is None:
                    raise ValueError(f"{link.name}: only mesh collision geometry is handled")
                file = resolve_package(mesh_spec.filename, folder)
                mesh = trimesh.load(file, force="mesh", process=False)
                vertices = np.asarray(mesh.vertices, dtype=float)
                if mesh_spec.scale is not None:
                    vertices = vertices * np.asarray(mesh_spec.scale, dtype=float)
                faces = np.asarray(mesh.faces, dtype=np.int64)
                model = fcl.BVHModel()
                model.beginModel(len(faces), len(vertices))
                model.addSubModel(vertices, faces)
                model.endModel()
                origin = (
                    np.eye(4)
                    if collision.origin is None
                    else np.asarray(collision.origin, dtype=float)
                )
                obj = fcl.CollisionObject(model, fcl.Transform())
                shown = trimesh.Trimesh(vertices, faces, process=False)
                placed = vertices @ origin[:3, :3].T + origin[:3, 3]
                radius = float(np.max(np.linalg.norm(placed, axis=1)))
                out.append(LinkGeometry(link.name, origin, shown, model, obj, radius))
        return out

    def _self_pairs(self, srdf_file: Path) -> set[tuple[str, str]]:
        """Pairs ``(a, b)``, ``a < b``, of links with geometry checked against each other."""
        names = sorted({g.link for g in self.links})
        disabled = {tuple(sorted((j.parent, j.child))) for j in self.urdf.robot.joints}
        root = ET.parse(srdf_file).getroot()
        for item in root.iter("disable_collisions"):
            disabled.add(tuple(sorted((item.get("link1"), item.get("link2")))))
        return {pair for pair in itertools.combinations(names, 2) if pair not in disabled}

    def motion_bound(self, frames: dict[str, np.ndarray]) -> np.ndarray:
        """Cumulative bound on how far any robot point has moved, sample 0 to each sample [m].

        Between two placements ``(R, t)`` and ``(R', t')`` of a link, a point at
        ``|v| <= radius`` from its origin moves at most
        ``|t' - t| + 2 sin(theta / 2) radius`` with ``theta`` the angle of
        ``R^T R'`` (``2 sin(theta / 2) = sqrt(3 - trace(R^T R'))``); the largest
        over the links, summed step by step. A distance to the obstacles falls
        by no more than that.
        """
        steps = np.zeros(len(next(iter(frames.values()))) - 1)
        for geom in self.links:
            placed = frames[geom.link] @ geom.origin
            moved = np.linalg.norm(np.diff(placed[:, :3, 3], axis=0), axis=1)
            rotation = placed[:, :3, :3]
            trace = np.einsum("sij,sij->s", rotation[:-1], rotation[1:])
            chord = np.sqrt(np.clip(3.0 - trace, 0.0, None))
            steps = np.maximum(steps, moved + chord * geom.radius)
        return np.concatenate([[0.0], np.cumsum(steps)])

    def place(self, frames: dict[str, np.ndarray], i: int) -> None:
        """Move every collision object to configuration ``i`` of ``frames``."""
        for geom in self.links:
            placement = frames[geom.link][i] @ geom.origin
            geom.obj.setTransform(fcl.Transform(placement[:3, :3], placement[:3, 3]))
        self.manager.update()
        for _, _, manager in self.partners:
            manager.update()


# ------------------------------------------------------------------ obstacles
@dataclass
class Obstacles:
    """A problem's boxes and cylinders as fcl objects in a broad-phase manager."""

    names: list[str]
    objects: list
    manager: object
    by_geometry: dict[int, str] = field(default_factory=dict)
    # Per obstacle: (kind, rotation, centre, sizes): "box" with half extents,
    # "cylinder" with (radius, half length); for the depth of points inside.
    solids: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)

    def depth_inside(self, k: int, points: np.ndarray) -> float:
        """How deep the deepest of ``points`` lies inside obstacle ``k`` [m] (0 if none does)."""
        kind, rotation, centre, sizes = self.solids[k]
        local = (np.asarray(points, dtype=float) - centre) @ rotation
        if kind == "box":
            margin = sizes - np.abs(local)
        else:
            radius, half_length = sizes
            margin = np.stack(
                [radius - np.linalg.norm(local[:, :2], axis=1), half_length - np.abs(local[:, 2])],
                axis=1,
            )
        depth = np.min(margin, axis=1)
        return float(max(0.0, depth.max())) if len(depth) else 0.0


def _placement(position, quat_xyzw) -> fcl.Transform:
    rotation = Rotation.from_quat(np.asarray(quat_xyzw, dtype=float)).as_matrix()
    return fcl.Transform(rotation, np.asarray(position, dtype=float))


def problem_obstacles(problem: dict) -> Obstacles:
    """The obstacles of one problem of the problem file (boxes: full sides; cylinders: z axis)."""
    names, objects, geometries, solids = [], [], {}, []

    def solid(kind: str, item: dict, sizes) -> tuple:
        rotation = Rotation.from_quat(np.asarray(item["orientation_quat_xyzw"], dtype=float))
        centre = np.asarray(item["position"], dtype=float)
        return kind, rotation.as_matrix(), centre, np.asarray(sizes, dtype=float)

    for box in problem["box"]:
        shape = fcl.Box(*(float(v) for v in box["size"]))
        objects.append(
            fcl.CollisionObject(shape, _placement(box["position"], box["orientation_quat_xyzw"]))
        )
        names.append(box["name"])
        geometries[id(shape)] = box["name"]
        solids.append(solid("box", box, np.asarray(box["size"], dtype=float) / 2.0))
    for cyl in problem["cylinder"]:
        shape = fcl.Cylinder(float(cyl["radius"]), float(cyl["length"]))
        objects.append(
            fcl.CollisionObject(shape, _placement(cyl["position"], cyl["orientation_quat_xyzw"]))
        )
        names.append(cyl["name"])
        geometries[id(shape)] = cyl["name"]
        solids.append(solid("cylinder", cyl, (float(cyl["radius"]), float(cyl["length"]) / 2.0)))
    if problem.get("sphere"):
        raise ValueError("spheres are not handled (the problem file has none)")
    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(objects)
    manager.setup()
    # Keep the shapes alive with the objects (the ids above are theirs).
    return Obstacles(names, objects, manager, geometries, solids)


def load_problems(path: Path = PROBLEMS_FILE) -> dict[tuple[str, int], dict]:
    """Every problem of the problem file by ``(family, index)``."""
    with gzip.open(path, "rt") as stream:
        data = json.load(stream)
    return {
        (family, int(p["index"])): p
        for family, problems in data["problems"].items()
        for p in problems
    }


# ------------------------------------------------------------------ paths
def clamped_uniform_knots(num_control_points: int, order: int) -> np.ndarray:
    """``order`` knots at 0 and at 1, the inner knots evenly spaced in between."""
    inner = np.linspace(0.0, 1.0, num_control_points - order + 2)[1:-1]
    return np.concatenate([np.zeros(order), inner, np.ones(order)])


def bspline(control_points: np.ndarray, order: int) -> BSpline:
    """The clamped uniform B-spline of ``order`` (degree ``order - 1``) on [0, 1]."""
    points = np.asarray(control_points, dtype=float)
    return BSpline(clamped_uniform_knots(len(points), order), points, order - 1, extrapolate=False)


def densify_spline(spline: BSpline, step: float = STEP, start: int = 101) -> np.ndarray:
    """Configurations along ``spline``, consecutive ones at most ``step`` apart in every joint.

    Starts from ``start`` evenly spaced parameters and splits every interval
    whose ends differ by more than ``step`` into as many equal parts as needed,
    until none does (the spline is smooth: a split of ``m`` parts brings an
    interval's change down by about ``m``).
    """
    s = np.linspace(0.0, 1.0, start)
    q = spline(s)
    while True:
        change = np.max(np.abs(np.diff(q, axis=0)), axis=1)
        if change.max() <= step:
            break
        parts = np.maximum(1, np.ceil(change / step * 1.05).astype(int))
        pieces = [
            np.linspace(a, b, m + 1)[:-1] for a, b, m in zip(s[:-1], s[1:], parts, strict=True)
        ]
        s = np.concatenate([*pieces, [1.0]])
        q = spline(s)
    if not np.all(np.isfinite(q)):
        raise ValueError("the spline is not finite on [0, 1]")
    return q


def densify_polyline(waypoints: np.ndarray, step: float = STEP) -> np.ndarray:
    """The polyline's configurations, each segment cut so no joint moves more than ``step``."""
    w = np.asarray(waypoints, dtype=float)
    pieces = []
    for a, b in zip(w[:-1], w[1:], strict=True):
        parts = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        t = np.linspace(0.0, 1.0, parts + 1)[:-1, None]
        pieces.append(a + t * (b - a))
    pieces.append(w[-1:])
    return np.vstack(pieces)


# ------------------------------------------------------------------ the check
def _first_collision(o1, o2, data) -> bool:
    """Broad-phase callback: narrow phase on a candidate pair, stop at the first collision."""
    if not data.done and fcl.collide(o1, o2, data.request, data.result):
        data.done = True
    return data.done


FREE_REQUEST = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)


def colliding(robot: IndependentPanda, obstacles: Obstacles) -> bool:
    """Whether the placed robot touches an obstacle or itself (a checked self pair)."""
    data = fcl.CollisionData(FREE_REQUEST, fcl.CollisionResult())
    obstacles.manager.collide(robot.manager, data, _first_collision)
    if data.done:
        return True
    for geom, _, manager in robot.partners:
        manager.collide(geom.obj, data, _first_collision)
        if data.done:
            return True
    return False


def contacts(robot: IndependentPanda, obstacles: Obstacles) -> list[tuple]:
    """Every colliding pair of the placed robot, with two measures of its depth [m].

    Returns:
        ``(link, other, contact_depth, vertex_depth)`` per colliding pair.
        ``contact_depth`` is fcl's deepest contact: per triangle, how far the
        triangle must move to leave the other body, so it bounds from above
        how deep the link's surface reaches into an obstacle (a long triangle
        crossing the obstacle's face overstates it). ``vertex_depth`` is how
        deep the link's deepest mesh vertex lies inside the obstacle, a bound
        from below (None for a self pair).
    """
    request = fcl.CollisionRequest(num_max_contacts=MAX_CONTACTS, enable_contact=True)
    out = []
    for geom in robot.links:
        for k, (obj, name) in enumerate(zip(obstacles.objects, obstacles.names, strict=True)):
            result = fcl.CollisionResult()
            if fcl.collide(geom.obj, obj, request, result):
                depth = max((c.penetration_depth for c in result.contacts), default=0.0)
                rotation, translation = geom.obj.getRotation(), geom.obj.getTranslation()
                points = np.asarray(geom.mesh.vertices) @ rotation.T + translation
                out.append((geom.link, name, float(depth), obstacles.depth_inside(k, points)))
    for geom, others, _ in robot.partners:
        for other in others:
            result = fcl.CollisionResult()
            if fcl.collide(geom.obj, other.obj, request, result):
                depth = max((c.penetration_depth for c in result.contacts), default=0.0)
                out.append((geom.link, other.link, float(depth), None))
    return out


def clearance(robot: IndependentPanda, obstacles: Obstacles) -> tuple[float, str]:
    """fcl's smallest distance between the placed robot and the obstacles [m], and the pair."""
    data = fcl.DistanceData(fcl.DistanceRequest(), fcl.DistanceResult())
    obstacles.manager.distance(robot.manager, data, fcl.defaultDistanceCallback)
    result = data.result
    names = [
        robot.by_geometry.get(id(o), obstacles.by_geometry.get(id(o), "?"))
        for o in (result.o1, result.o2)
    ]
    return float(result.min_distance), " / ".join(names)


def end_errors(
    robot: IndependentPanda, problem: dict, goal: str, method_is_ours: bool, q0, q1
) -> dict:
    """The errors of a path's ends and whether they are within the tolerances."""
    start = np.asarray(problem["start"][: len(robot.joint_names)], dtype=float)
    q_goal = np.asarray(problem["goals"][0][: len(robot.joint_names)], dtype=float)
    out = {"start_error": float(np.max(np.abs(q0 - start)))}
    ok = out["start_error"] <= START_TOLERANCE
    if goal == "pose" and method_is_ours:
        target, reached = robot.frame(q_goal), robot.frame(q1)
        out["position_error"] = float(np.linalg.norm(reached[:3, 3] - target[:3, 3]))
        relative = target[:3, :3].T @ reached[:3, :3]
        out["orientation_error"] = float(Rotation.from_matrix(relative).magnitude())
        ok &= out["position_error"] <= GOAL_POSITION_TOLERANCE
        ok &= out["orientation_error"] <= GOAL_ANGLE_TOLERANCE
    else:
        out["joint_error"] = float(np.max(np.abs(q1 - q_goal)))
        ok &= out["joint_error"] <= GOAL_JOINT_TOLERANCE
    out["ends_ok"] = bool(ok)
    return out


_WORKER: dict = {}


def _init_worker() -> None:
    robot = IndependentPanda()
    problems = load_problems()
    starts = np.array([p["start"][:7] for p in itertools.islice(problems.values(), 0, 700, 50)])
    robot.check_kinematics(starts)
    _WORKER.update(robot=robot, problems=problems)


def check_path(task: dict, step: float = STEP, every_distance: bool = False) -> dict:
    """Check one path (a path line of ``varplan bench mbm --paths``) in every goal mode listed.

    Args:
        task: The path line plus ``goals``, the goal modes whose records share it.
        step: Largest joint change between checked configurations [rad].
        every_distance: Query the distance at every checked configuration
            instead of only where :meth:`IndependentPanda.motion_bound` allows
            a new smallest one (same smallest distance; for tests).

    Returns:
        The path's checked-configuration count and largest step, its first
        collision (sample, pairs, deepest penetration), its joint-limit excesses,
        its clearance (our paths) and, per goal mode, the end errors.
    """
    if not _WORKER:
        _init_worker()
    robot: IndependentPanda = _WORKER["robot"]
    problem = _WORKER["problems"][(task["family"], int(task["index"]))]
    t0 = time.perf_counter()
    ours = task["kind"] == "bspline"
    if ours:
        points = np.asarray(task["control_points"], dtype=float)
        spline = bspline(points, int(task["order"]))
        q = densify_spline(spline, step)
        q0, q1 = spline(0.0), spline(1.0)
        control_excess = float(max(np.max(robot.lower - points), np.max(points - robot.upper)))
    else:
        points = np.asarray(task["waypoints"], dtype=float)
        q = densify_polyline(points, step)
        q0, q1 = points[0], points[-1]
        control_excess = None
    sample_excess = float(max(np.max(robot.lower - q), np.max(q - robot.upper)))
    obstacles = problem_obstacles(problem)
    frames = robot.link_transforms(q)
    # The smallest distance over the samples, exactly, without a distance query
    # at every sample: one at sample i bounds those after it from below by
    # d_i - (motion since i); a sample whose bound is not below the smallest
    # distance so far cannot be the smallest.
    motion = robot.motion_bound(frames) if ours else None
    collisions, first, hits, min_distance, min_pair = [], None, 0, np.inf, ""
    distance_queries, next_query = 0, 0
    for i in range(len(q)):
        robot.place(frames, i)
        if colliding(robot, obstacles):
            hits += 1
            if len(collisions) < 50:  # the depths of the first 50 are enough to report
                collisions.append((i, contacts(robot, obstacles)))
            first = i if first is None else first
        if ours and (every_distance or i >= next_query):
            d, pair = clearance(robot, obstacles)
            distance_queries += 1
            if d < min_distance:
                min_distance, min_pair = d, pair
            threshold = motion[i] + (d - min_distance)
            next_query = max(i + 1, int(np.searchsorted(motion, threshold, side="right")))
    deepest = max(
        (contact for _, found in collisions for contact in found),
        key=lambda c: c[2],
        default=None,
    )
    vertex_depths = [c[3] for _, found in collisions for c in found if c[3] is not None]
    ends = {
        goal: end_errors(robot, problem, goal, ours, np.asarray(q0), np.asarray(q1))
        for goal in task["goals"]
    }
    limits_ok = sample_excess <= LIMIT_TOLERANCE and (
        control_excess is None or control_excess <= LIMIT_TOLERANCE
    )
    return {
        "family": task["family"],
        "index": int(task["index"]),
        "method": task["method"],
        "kind": task["kind"],
        "samples": len(q),
        "largest_step": float(np.max(np.abs(np.diff(q, axis=0)))) if len(q) > 1 else 0.0,
        "colliding_samples": hits,
        "first_collision_s": None if first is None else first / max(1, len(q) - 1),
        "deepest": deepest,
        "deepest_vertex": max(vertex_depths) if vertex_depths else None,
        "collision_free": first is None,
        "sample_limit_excess": sample_excess,
        "control_limit_excess": control_excess,
        "limits_ok": bool(limits_ok),
        "distance_queries": distance_queries,
        "min_distance": float(min_distance) if ours else None,
        "min_distance_pair": min_pair if ours else None,
        "ends": ends,
        "time_s": time.perf_counter() - t0,
    }


# ------------------------------------------------------------------ inputs
def _read_lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def _key(line: dict) -> tuple:
    return (line["family"], int(line["index"]), line["goal"], line["method"])


def listed_under_every_mode(lines: list[dict]) -> list[dict]:
    """Records or path lines with a peer's listed under every goal mode of ours.

    ``varplan bench mbm`` runs a peer once (it plans to the goal configuration
    whatever the mode) and writes it under the first mode; its summary lists
    the same run under every mode, and so does this check.
    """
    modes = list(dict.fromkeys(r["goal"] for r in lines if is_ours(r["method"])))
    out = []
    for line in lines:
        if is_ours(line["method"]) or not modes:
            out.append(line)
        else:
            out += [{**line, "goal": goal} for goal in modes]
    return out


def make_tasks(paths: list[dict]) -> list[dict]:
    """One task per distinct path, with the goal modes it is listed under."""
    tasks: dict[tuple, dict] = {}
    for line in listed_under_every_mode(paths):
        points = line.get("control_points") or line.get("waypoints")
        identity = (line["family"], int(line["index"]), line["method"], json.dumps(points))
        task = tasks.setdefault(identity, {**line, "goals": []})
        task["goals"].append(line["goal"])

    # Longest first, so that the pool does not end on one long path.
    def size(task: dict) -> float:
        p = np.asarray(task.get("control_points") or task.get("waypoints"), dtype=float)
        return float(np.sum(np.max(np.abs(np.diff(p, axis=0)), axis=1))) if len(p) > 1 else 0.0

    return sorted(tasks.values(), key=size, reverse=True)


def run_checks(
    tasks: list[dict], workers: int, step: float = STEP, progress: bool = True
) -> list[dict]:
    """:func:`check_path` on every task, on ``workers`` processes (in this one for 1)."""
    started, done, results = time.perf_counter(), 0, []
    if workers <= 1:
        iterator = (check_path(t, step) for t in tasks)
        pool = None
    else:
        context = multiprocessing.get_context("spawn")
        pool = context.Pool(workers, initializer=_init_worker)
        iterator = pool.imap_unordered(_check_task, [(t, step) for t in tasks], chunksize=1)
    try:
        for result in iterator:
            results.append(result)
            done += 1
            if progress and (done % 50 == 0 or done == len(tasks)):
                rate = done / (time.perf_counter() - started)
                print(
                    f"{done}/{len(tasks)} paths checked ({rate:.1f}/s)", file=sys.stderr, flush=True
                )
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return results


def reuse_checks(path: Path, tasks: list[dict], step: float = STEP) -> list[dict]:
    """The checks of an earlier run (``--json``), the colliding paths' checked again here.

    Raises:
        SystemExit: The file's checks are not those of ``tasks`` (another run's paths).
    """
    results = _read_lines(path)

    def key(item: dict, goals) -> tuple:
        return (item["family"], int(item["index"]), item["method"], tuple(goals))

    by_path = {key(t, t["goals"]): t for t in tasks}
    if sorted(by_path) != sorted(key(r, r["ends"]) for r in results):
        raise SystemExit(f"{path}: its checks are not those of the paths given")
    return [
        r if r["collision_free"] else check_path(by_path[key(r, r["ends"])], step) for r in results
    ]


def _check_task(args: tuple[dict, float]) -> dict:
    return check_path(*args)


# ------------------------------------------------------------------ the page
def versions() -> str:
    names = ("varplan_pin", "python-fcl", "trimesh", "yourdfpy", "numpy", "scipy")
    found = []
    for name in names:
        try:
            found.append(f"{name} {importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            continue
    return ", ".join(found)


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}"


def failures_of(result: dict, goal: str) -> list[str]:
    """Why a checked path fails in ``goal`` mode (empty if it passes)."""
    reasons = []
    if not result["collision_free"]:
        a, b, depth = (result["deepest"] or ("?", "?", 0.0))[:3]
        vertex = result.get("deepest_vertex")
        inside = "" if vertex is None else f", deepest vertex inside {vertex * 1e3:.2f} mm"
        reasons.append(
            f"collision at {result['colliding_samples']} of {result['samples']} configurations "
            f"from s = {result['first_collision_s']:.3f}: {a} / {b}, "
            f"fcl's deepest contact {depth * 1e3:.2f} mm{inside}"
        )
    if result["sample_limit_excess"] > LIMIT_TOLERANCE:
        reasons.append(
            f"a checked configuration {result['sample_limit_excess']:.2e} rad past a limit"
        )
    excess = result["control_limit_excess"]
    if excess is not None and excess > LIMIT_TOLERANCE:
        reasons.append(f"a control point {excess:.2e} rad past a limit")
    ends = result["ends"][goal]
    if not ends["ends_ok"]:
        errors = ", ".join(f"{k} {v:.2e}" for k, v in ends.items() if k != "ends_ok")
        reasons.append(f"end errors ({errors})")
    return reasons


def summarize(records: list[dict], results: list[dict]) -> dict:
    """Counts per method and goal mode, the false successes and the clearances."""
    by_path = {}
    for r in results:
        for goal in r["ends"]:
            by_path[(r["family"], r["index"], goal, r["method"])] = r
    table: dict = {}
    for record in records:
        key = _key(record)
        row = table.setdefault(
            (record["method"], record["goal"]),
            {
                "n": 0,
                "found": 0,
                "verified": 0,
                "checked": 0,
                "confirmed": 0,
                "verified_confirmed": 0,
                "found_not_verified_confirmed": 0,
                "missing": [],
                "false": [],
                "clearance": [],
            },
        )
        row["n"] += 1
        if not record.get("found"):
            continue
        row["found"] += 1
        row["verified"] += bool(record.get("verified"))
        result = by_path.get(key)
        if result is None:
            row["missing"].append(f"{record['family']}:{record['index']}")
            continue
        row["checked"] += 1
        reasons = failures_of(result, record["goal"])
        passes = not reasons
        row["confirmed"] += passes
        if record.get("verified"):
            row["verified_confirmed"] += passes
            if not passes:
                row["false"].append((f"{record['family']}:{record['index']}", reasons))
        elif passes:
            row["found_not_verified_confirmed"] += 1
        # fcl's distance of a colliding configuration is -1, not a depth: the
        # clearances are those of the paths that pass the collision check.
        if result["min_distance"] is not None and passes and record.get("verified"):
            row["clearance"].append(
                (
                    result["min_distance"],
                    f"{record['family']}:{record['index']}",
                    result["min_distance_pair"],
                )
            )
    return table


def write_page(
    page: Path,
    command: list[str],
    robot: IndependentPanda,
    records,
    results,
    table,
    wall_s,
    workers,
    inputs: str = "",
) -> None:
    """Write the Markdown page: provenance, the shares table, false successes, clearances.

    Args:
        page: The file to write.
        command: The command line that ran the check (for the header).
        robot: The checked robot (its meshes' triangle counts and self pairs are listed).
        records: The benchmark records (a peer's under every goal mode).
        results: :func:`check_path`'s results.
        table: :func:`summarize`'s output.
        wall_s: Wall time of the checks [s] (None: they were read from a file).
        workers: Worker processes used.
        inputs: A line naming the input files.
    """
    samples = sum(r["samples"] for r in results)
    largest = max((r["largest_step"] for r in results), default=0.0)
    cpu = sum(r["time_s"] for r in results)
    lines = [
        f"_Written by `{shlex.join(command)}` on {datetime.date.today().isoformat()}; "
        f"{versions()}; Python {platform.python_version()}; {machine()}"
        + (f", {workers} worker process(es)" if wall_s is not None else "")
        + "._",
        "",
        "# Independent check of the MotionBenchMaker paths",
        "",
        "Every path that a `varplan bench mbm --paths` run found, checked again with a second",
        "collision library and code that shares nothing with varplan_pin's certifier",
        "(`benchmarks/independent_check.py`; its docstring says how): the URDF, its forward",
        "kinematics and mesh names through yourdfpy, the collision meshes read by trimesh as",
        "python-fcl triangle meshes (BVHModel, not convex hulls), fcl broad-phase managers for",
        "robot-obstacle and self collision (SRDF `disable_collisions` and links joined by one",
        "joint excluded), obstacles built from the problem file, the URDF's joint limits, and",
        f"configurations at most {STEP} rad apart in every joint. A *false success* is a path",
        "that varplan reports found and verified and that fails any of these checks.",
        "",
        f"- Inputs: {inputs}",
        f"- Paths checked: {len(results)} distinct ({sum(len(r['ends']) for r in results)} records;"
        " a peer's path stands under both goal modes and is checked once)",
        f"- Checked configurations: {samples}; largest joint change between consecutive ones "
        f"{largest:.5f} rad",
        (
            f"- Time: {wall_s:.0f} s wall on {workers} worker process(es) "
            f"({cpu:.0f} s of checking summed over the paths)"
            if wall_s is not None
            else f"- Time: the checks were read from an earlier run's `--json` file; "
            f"checking took {cpu:.0f} s there, summed over the paths"
        ),
        f"- Robot: {len(robot.links)} collision meshes, "
        + ", ".join(f"{g.link} {len(g.mesh.faces)}" for g in robot.links)
        + f" triangles; {len(robot.self_pairs)} self pairs checked",
        f"- Ends: start within {START_TOLERANCE:g} rad; goal configuration within "
        f"{GOAL_JOINT_TOLERANCE:g} rad (config mode and peers), or the `{GOAL_FRAME}` frame "
        f"within {GOAL_POSITION_TOLERANCE * 1e3:g} mm and {GOAL_ANGLE_TOLERANCE:g} rad (pose mode)",
        "",
        "## Verified shares, recomputed",
        "",
        "| method | goal | problems | found | verified (varplan) | found, passing the independent "
        "check | verified, failing it (false successes) | verified share (varplan) | "
        "verified share (independent) |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for (method, goal), row in table.items():
        lines.append(
            f"| {method} | {goal} | {row['n']} | {row['found']} | {row['verified']} | "
            f"{row['confirmed']} | {len(row['false'])} | {row['verified'] / row['n']:.1%} | "
            f"{row['verified_confirmed'] / row['n']:.1%} |"
        )
    lines += [
        "",
        "The independent share counts the paths that varplan verified and that pass the",
        "independent check too. Paths found but not verified by varplan that pass it anyway:",
        ", ".join(f"{m} {g} {row['found_not_verified_confirmed']}" for (m, g), row in table.items())
        + ".",
        "",
        "## False successes",
        "",
        "Depths: fcl's deepest contact (how far a triangle must move to leave the obstacle)",
        "bounds from above how deep the link's surface reaches into the obstacle, and a long",
        "triangle across the obstacle's face overstates it; the link's deepest mesh vertex",
        "inside the obstacle bounds it from below.",
        "",
    ]
    any_false = False
    for (method, goal), row in table.items():
        for name, reasons in row["false"]:
            any_false = True
            lines.append(f"- {method} {goal} `{name}`: " + "; ".join(reasons))
        for name in row["missing"]:
            lines.append(
                f"- {method} {goal} `{name}`: found, but its path is missing from the paths file"
            )
    if not any_false:
        lines.append("None.")
    lines += [
        "",
        "## Clearance of our paths",
        "",
        "The smallest fcl distance between the robot and the obstacles over the checked",
        "configurations of each path that varplan verified and that passes the independent",
        "check [mm]: its distribution over the paths. (The false successes above collide.)",
        "",
        "| method | goal | paths | min | 1st percentile | median | smallest at |",
        "| --- | --- | ---: | ---: | ---: | ---: | --- |",
    ]
    for (method, goal), row in table.items():
        if not row["clearance"]:
            continue
        values = np.array([c[0] for c in row["clearance"]]) * 1e3
        low = min(row["clearance"])
        lines.append(
            f"| {method} | {goal} | {len(values)} | {values.min():.2f} | "
            f"{np.percentile(values, 1):.2f} | {np.median(values):.2f} | `{low[1]}` ({low[2]}) |"
        )
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", required=True, help="records of `varplan bench mbm --out`")
    parser.add_argument("--paths", required=True, help="paths of `varplan bench mbm --paths`")
    parser.add_argument("--page", required=True, help="Markdown page to write")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument(
        "--step", type=float, default=STEP, help=f"largest joint step [rad] (default {STEP})"
    )
    parser.add_argument("--json", default=None, help="also write every path's check as JSON lines")
    parser.add_argument(
        "--checks",
        default=None,
        help="read the checks from this --json file instead of checking every path again "
        "(the paths that collided are checked again, for their depths)",
    )
    args = parser.parse_args(argv)
    for name in ("records", "paths"):
        if not Path(getattr(args, name)).is_file():
            parser.error(f"--{name}: no file {getattr(args, name)!r}")
    records = listed_under_every_mode(_read_lines(Path(args.records)))
    paths = [p for p in _read_lines(Path(args.paths)) if p.get("found")]
    tasks = make_tasks(paths)
    started = time.perf_counter()
    if args.checks:
        results = reuse_checks(Path(args.checks), tasks, args.step)
        wall = None
    else:
        results = run_checks(tasks, args.workers, args.step)
        wall = time.perf_counter() - started
    if args.json:
        Path(args.json).write_text("".join(json.dumps(r) + "\n" for r in results))
    table = summarize(records, results)
    command = [
        "python",
        "benchmarks/independent_check.py",
        *(argv if argv is not None else sys.argv[1:]),
    ]
    inputs = (
        f"`{args.records}` ({len(records)} records, a peer's under every goal mode), "
        f"`{args.paths}` ({len(paths)} found paths)"
    )
    write_page(
        Path(args.page),
        command,
        IndependentPanda(),
        records,
        results,
        table,
        wall,
        args.workers,
        inputs,
    )
    for (method, goal), row in table.items():
        print(
            f"{method} {goal}: {row['n']} problems, {row['found']} found, "
            f"{row['verified']} verified, {row['confirmed']} pass the independent check, "
            f"{len(row['false'])} false successes"
        )
    samples = sum(r["samples"] for r in results)
    took = "" if wall is None else f" in {wall:.0f} s"
    print(f"checked {samples} configurations{took}; wrote {args.page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
