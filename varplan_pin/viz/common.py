"""Geometry shared by the meshcat view and the figures (numpy and Pinocchio only)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def check_result(scene, result, metrics: bool = False) -> None:
    """Raise ValueError unless ``result`` is a path (with ``metrics``) for ``scene``'s robot."""
    if result.control_points.size == 0 or (metrics and not result.metrics):
        raise ValueError(f"result for {result.scene!r} has no path ({result.reason})")
    if list(result.joint_names) != scene.robot.joint_names:
        raise ValueError(
            f"result joints {list(result.joint_names)} are not the scene robot's "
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
