"""What a view shows, and geometry shared by the meshcat view and the figures."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError


@dataclass(frozen=True)
class Shown:
    """What a view of a plan draws besides the path itself.

    Attributes:
        robot: The robot planned for (:class:`~varplan_pin.robots.robot.Robot`).
        obstacles: The obstacles (:class:`~varplan_pin.geometry.obstacles.Obstacle`).
        start: The start condition, or None (the path's first configuration is shown).
        goal: The goal condition, or None (the path's last configuration is shown).
        path_constraints: Conditions along the path, drawn as glyphs.
    """

    robot: object
    obstacles: tuple = ()
    start: object = None
    goal: object = None
    path_constraints: tuple = ()


def shown(
    planner,
    obstacles: Sequence | None = None,
    start=None,
    goal=None,
    path_constraints: Sequence | None = None,
) -> Shown:
    """What to draw, from a Planner, a Scene or a Robot.

    Args:
        planner: A :class:`~varplan_pin.planning.planner.Planner` (its robot
            and obstacles), a :class:`~varplan_pin.scene.Scene` (also its end
            conditions and path constraints) or a
            :class:`~varplan_pin.robots.robot.Robot`.
        obstacles: Obstacles drawn instead of the planner's or scene's (the
            only ones with a Robot).
        start: Start condition drawn (a Scene's by default).
        goal: Goal condition drawn (a Scene's by default).
        path_constraints: Path constraints drawn (a Scene's by default).

    Raises:
        InputError: ``planner`` is none of these.
    """
    from varplan_pin.planning.planner import Planner
    from varplan_pin.robots.robot import Robot
    from varplan_pin.scene import Scene

    if isinstance(planner, Scene):
        start = planner.start if start is None else start
        goal = planner.goal if goal is None else goal
        if path_constraints is None:
            path_constraints = planner.path_constraints
    elif not isinstance(planner, Planner | Robot):
        raise InputError(
            f"expected a Planner, a Scene or a Robot to draw the result with, "
            f"not {type(planner).__name__}",
            field="planner",
        )
    robot = planner if isinstance(planner, Robot) else planner.robot
    if obstacles is None:
        obstacles = () if isinstance(planner, Robot) else planner.obstacles
    return Shown(robot, tuple(obstacles), start, goal, tuple(path_constraints or ()))


def check_result(scene, result, metrics: bool = False) -> None:
    """Raise InputError unless ``result`` is a path (with ``metrics``) for ``scene``'s robot."""
    if result.control_points.size == 0 or (metrics and not result.metrics):
        raise InputError(f"result for {result.scene!r} has no path ({result.reason})")
    if list(result.joint_names) != scene.robot.joint_names:
        raise InputError(
            f"result joints {list(result.joint_names)} are not the robot's "
            f"{scene.robot.joint_names}"
        )


def is_planar(scene, result, tol: float = 1e-6) -> bool:
    """True if every checked tool position has the same z (within ``tol`` x reach)."""
    z = scene.robot.tool_positions(result.samples)[:, 2]
    return bool(np.ptp(z) <= tol * scene.robot.reach)


def skeleton(robot, q: np.ndarray) -> np.ndarray:
    """World positions (J + 1, 3) of the joint origins and of the tool point at ``q``."""
    pin.forwardKinematics(robot.model, robot.data, np.asarray(q, dtype=float))
    points = [robot.data.oMi[j].translation.copy() for j in range(1, robot.model.njoints)]
    points.append(robot.tool_position(q))
    return np.array(points)


def surface_points(obstacle, resolution: int = 24) -> np.ndarray:
    """Points (P, 3) on an obstacle's surface in the world [m] (mesh vertices for meshes).

    Their convex hull is the shape itself for every primitive.
    """
    p, n = obstacle.params, resolution
    u = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    if obstacle.type == "box":
        half = 0.5 * np.asarray(p["size"], dtype=float)
        local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    elif obstacle.type in ("sphere", "capsule"):
        r = float(p["radius"])
        half = 0.5 * float(p.get("length", 0.0))
        v = np.linspace(0.0, np.pi, n // 2 + 1)
        uu, vv = np.meshgrid(u, v)
        ball = r * np.stack([np.cos(uu) * np.sin(vv), np.sin(uu) * np.sin(vv), np.cos(vv)], -1)
        ball = ball.reshape(-1, 3)
        local = np.vstack([ball + [0, 0, half], ball - [0, 0, half]]) if half else ball
    elif obstacle.type == "cylinder":
        r, half = float(p["radius"]), 0.5 * float(p["length"])
        ring = np.stack([r * np.cos(u), r * np.sin(u), np.zeros(n)], -1)
        local = np.vstack([ring + [0, 0, half], ring - [0, 0, half]])
    else:
        geom = obstacle.geometry()  # a Coal BVH, already scaled
        local = np.asarray(geom.vertices(), dtype=float).reshape(-1, 3)
    placement = obstacle.placement
    return local @ placement.rotation.T + placement.translation


def default_view(scene, trace: np.ndarray, planar: bool) -> np.ndarray:
    """Unit direction from the scene towards the camera.

    From above for a planar scene; otherwise from behind the robot base,
    obliquely, towards the obstacles.
    """
    if planar:
        direction = np.array([0.0, -0.002, 1.0])
    else:
        base = scene.robot.model.jointPlacements[1].translation
        targets = [o.placement.translation for o in scene.obstacles] or list(trace)
        h = (base - np.mean(targets, axis=0))[:2]
        norm = np.linalg.norm(h)
        h = h / norm if norm > 1e-9 else np.array([1.0, -1.0]) / np.sqrt(2)
        direction = np.array([h[0] - 0.6 * h[1], h[1] + 0.6 * h[0], 0.8])
    return direction / np.linalg.norm(direction)
