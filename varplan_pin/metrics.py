"""Measures of a path (SPEC section 7) and its verification on exact geometry."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bspline import BSplinePath
from .collision import CollisionWorld

FINE_SAMPLES = 4001


def path_length(qs: np.ndarray) -> float:
    """Total joint movement ``sum_j int |q_j'| ds`` of a densely sampled path [rad]."""
    return float(np.abs(np.diff(qs, axis=0)).sum())


def l2_length(qs: np.ndarray) -> float:
    """Euclidean arc length ``int |q'| ds`` in joint space [rad]."""
    return float(np.linalg.norm(np.diff(qs, axis=0), axis=1).sum())


def monotonic_optimum(q_start: np.ndarray, q_goal: np.ndarray) -> float:
    """Least total joint movement between two configurations, ``sum_j |dq_j|`` [rad]."""
    return float(np.abs(np.asarray(q_goal) - np.asarray(q_start)).sum())


def curvature(path: BSplinePath, s: np.ndarray) -> np.ndarray:
    """Joint-space curvature (Eq. 13): ``|q'' - (u . q'') u| / |q'|^2``, ``u = q'/|q'|``.

    Zero where the path does not move (``|q'| = 0``).
    """
    d1, d2 = path(s, 1), path(s, 2)
    speed = np.linalg.norm(d1, axis=1)
    safe = np.where(speed > 1e-12, speed, 1.0)
    u = d1 / safe[:, None]
    normal = d2 - np.sum(u * d2, axis=1)[:, None] * u
    return np.where(speed > 1e-12, np.linalg.norm(normal, axis=1) / safe**2, 0.0)


def check_parameters(path: BSplinePath, max_step: float) -> np.ndarray:
    """Parameters ``s`` at which no joint moves more than ``max_step`` between neighbours.

    Walks a fine sampling and keeps a sample whenever the accumulated movement
    of some joint since the last kept one would exceed ``max_step``; since the
    accumulated movement bounds the displacement, consecutive kept
    configurations differ by at most ``max_step`` in every joint.
    """
    s = np.linspace(0.0, 1.0, FINE_SAMPLES)
    qs = path(s)
    steps = np.abs(np.diff(qs, axis=0))
    if np.max(steps, initial=0.0) > max_step:
        # Very fast path: refine the fine grid until one step is small enough.
        factor = int(np.ceil(np.max(steps) / max_step)) + 1
        s = np.linspace(0.0, 1.0, (FINE_SAMPLES - 1) * factor + 1)
        steps = np.abs(np.diff(path(s), axis=0))
    keep = [0]
    accumulated = np.zeros(steps.shape[1])
    for i, step in enumerate(steps, start=1):
        if np.any(accumulated + step > max_step):
            keep.append(i - 1)
            accumulated = np.zeros_like(accumulated)
        accumulated += step
    if keep[-1] != len(s) - 1:
        keep.append(len(s) - 1)
    return s[np.unique(keep)]


@dataclass
class Verification:
    """Outcome of the dense exact-geometry check.

    Attributes:
        collision_free: No checked configuration collides.
        within_limits: Every checked configuration respects the joint limits.
        s: Checked parameters.
        configurations: Checked configurations (S, N).
        min_distance: Smallest exact distance at each checked configuration [m].
        first_collision: Parameter and pair names of the first collision, if any.
        colliding_s: Parameters of every colliding checked configuration.
    """

    collision_free: bool
    within_limits: bool
    s: np.ndarray
    configurations: np.ndarray
    min_distance: np.ndarray
    first_collision: tuple[float, str, str] | None
    colliding_s: np.ndarray


def verify_path(
    world: CollisionWorld,
    path: BSplinePath,
    max_step: float,
    lower: np.ndarray,
    upper: np.ndarray,
) -> Verification:
    """Check ``path`` densely on the exact geometry (meshes as meshes)."""
    s = check_parameters(path, max_step)
    qs = path(s)
    dmin = np.empty(len(s))
    colliding = np.zeros(len(s), dtype=bool)
    first = None
    for i, q in enumerate(qs):
        dmin[i], _ = world.exact_min_distance(q)
        colliding[i] = world.in_collision(q)
        if first is None and colliding[i]:
            pair = world.colliding_pairs(q)[0]
            first = (float(s[i]), pair.name_a, pair.name_b)
    within = bool(np.all(qs >= lower - 1e-9) and np.all(qs <= upper + 1e-9))
    return Verification(first is None, within, s, qs, dmin, first, s[colliding])
