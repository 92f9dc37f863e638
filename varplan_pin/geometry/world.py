"""Distances between the robot's links and the obstacles, with gradients in q.

:class:`CollisionWorld` is the entry point of the planner, the verification
and the benchmarks. It composes the parts, each in its own module:

* :class:`~varplan_pin.geometry.collision_model.CollisionModel`
  (``world.geometry``): the exact and optimiser geometry, the checked pairs and
  everything derived from them, fixed once built;
* :class:`~varplan_pin.geometry.workspace.Workspace` (``world.workspace``):
  the Pinocchio and Coal data the parts share;
* :class:`~varplan_pin.geometry.broad_phase.BroadPhase` (``world.broad_phase``):
  yes-or-no collision checks of configurations;
* :class:`~varplan_pin.geometry.distances.SignedDistances`
  (``world.signed_distances``): distances and gradients for the optimiser;
* :class:`~varplan_pin.geometry.certification.Certifier` (``world.certifier``):
  certified bounds and exact answers for the verification.

The methods and attributes below delegate to them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from varplan_pin.geometry.broad_phase import BroadPhase
from varplan_pin.geometry.certification import Certifier
from varplan_pin.geometry.collision_model import (
    EPA_TOLERANCE,
    GJK_TOLERANCE,
    NEAR_CONTACT,
    CollisionModel,
    PairInfo,
)
from varplan_pin.geometry.distances import SignedDistances, barrier_hits
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.geometry.workspace import Workspace
from varplan_pin.robots.robot import Robot

__all__ = [
    "EPA_TOLERANCE",
    "GJK_TOLERANCE",
    "NEAR_CONTACT",
    "CollisionWorld",
    "PairInfo",
]


def _geometry_attribute(name: str, doc: str) -> property:
    """A read-only property of :class:`CollisionWorld` that reads ``world.geometry.<name>``."""
    return property(lambda world: getattr(world.geometry, name), doc=doc)


def _workspace_attribute(name: str, doc: str) -> property:
    """A property of :class:`CollisionWorld` that reads and replaces ``world.workspace.<name>``."""
    return property(
        lambda world: getattr(world.workspace, name),
        lambda world, value: setattr(world.workspace, name, value),
        doc=doc,
    )


class CollisionWorld:
    """The robot's links against obstacles and against each other.

    Args:
        robot: The robot (its collision geometry and disabled pairs).
        obstacles: Fixed obstacles (attached to the world).
        convex_hulls: Use convex hulls of robot meshes in the optimiser
            geometry (exact geometry is never convexified).

    Attributes:
        geometry: The collision model (geometry, pairs, bounds, extensions).
        workspace: The Pinocchio and Coal data the parts share.
        broad_phase: Boolean collision queries.
        signed_distances: The optimiser's distances and gradients.
        certifier: Certified bounds and exact checks for the verification.
    """

    def __init__(self, robot: Robot, obstacles: list[Obstacle], convex_hulls: bool = True):
        self.geometry = CollisionModel(robot, obstacles, convex_hulls)
        self._build_query_parts()

    def _build_query_parts(self) -> None:
        self.workspace = Workspace(self.geometry)
        self.broad_phase = BroadPhase(self.geometry, self.workspace)
        self.signed_distances = SignedDistances(self.geometry, self.workspace)
        self.certifier = Certifier(
            self.geometry, self.workspace, self.broad_phase, self.signed_distances
        )

    def reset_warm_starts(self) -> None:
        """Answer the next queries as a newly built world would.

        Coal starts each pair's GJK from the separating direction of its last
        query, so distances depend, at the level of rounding, on the queries
        before. The planner calls this at the start of every plan: a query
        planned as the n-th in a :class:`~varplan_pin.planning.Planner` then
        gives the same path as planned alone. The fixed geometry (models,
        hulls, pairs, bounds) is kept; the Coal data and the batch of pair
        queries are rebuilt (cheap next to a plan).
        """
        self.geometry.build_batch()
        self._build_query_parts()

    robot = _geometry_attribute("robot", "The robot.")
    model = _geometry_attribute("model", "The robot's Pinocchio model.")
    exact_model = _geometry_attribute("exact_model", "Exact geometry (meshes as meshes).")
    opt_model = _geometry_attribute("opt_model", "Optimiser geometry (hulls of the meshes).")
    num_robot_geometries = _geometry_attribute(
        "num_robot_geometries", "Robot geometries, numbered before the obstacles."
    )
    pairs = _geometry_attribute("pairs", "Checked pairs, geometry indices (P, 2).")
    pair_info = _geometry_attribute("pair_info", "Names of each pair, list of PairInfo (P,).")
    skipped_pairs = _geometry_attribute(
        "skipped_pairs",
        "Every pair not checked (self and robot-obstacle), with its reason, by name pair.",
    )
    num_pairs = _geometry_attribute("num_pairs", "Number of checked pairs P.")
    parent_joint = _geometry_attribute("parent_joint", "Parent joint of each geometry (G,).")
    support_mask = _geometry_attribute(
        "support_mask", "``mask[j, v]``: 1 if velocity ``v`` moves joint ``j``'s body (J, nv)."
    )
    local_centres = _geometry_attribute(
        "local_centres", "Bounding-sphere centres in each geometry's frame (G, 3) [m]."
    )
    radii = _geometry_attribute("radii", "Bounding-sphere radii (G,) [m].")
    pair_radius = _geometry_attribute("pair_radius", "Sum of each pair's radii (P,) [m].")
    centres_in_joint = _geometry_attribute(
        "centres_in_joint", "Sphere centres in the parent joint's frame (G, 3) [m]."
    )
    moving_joints = _geometry_attribute("moving_joints", "Joints that carry geometry (M,).")
    world_aabb_lo = _geometry_attribute("world_aabb_lo", "Obstacles' world AABB minima (G, 3) [m].")
    world_aabb_hi = _geometry_attribute("world_aabb_hi", "Obstacles' world AABB maxima (G, 3) [m].")
    obstacle_pair = _geometry_attribute("obstacle_pair", "Whether pair k is robot-obstacle (P,).")
    lever = _geometry_attribute("lever", "Motion bound of geometry g per unit q_v (nv, G) [m/rad].")
    pair_lever = _geometry_attribute("pair_lever", "Closing bound per unit q_v (nv, P) [m/rad].")
    pair_has_mesh = _geometry_attribute("pair_has_mesh", "Whether a pair has a mesh (P,).")
    distance_queries = _geometry_attribute(
        "distance_queries", 'Who answers the optimiser\'s queries: "c++ batch" or "python loop".'
    )
    data = _workspace_attribute("data", "Pinocchio data of the single-configuration queries.")
    opt_data = _workspace_attribute("opt_data", "Coal data of the optimiser geometry.")
    exact_data = _workspace_attribute("exact_data", "Coal data of the exact geometry.")

    @property
    def _batch(self):
        """The batched Coal queries, or None (tests set None to force the Python loop)."""
        return self.geometry.batch

    @_batch.setter
    def _batch(self, value) -> None:
        self.geometry.batch = value

    @property
    def _kernel(self):
        return self.geometry.kernel

    @property
    def _moving_list(self) -> list[int]:
        return self.geometry.moving_list

    def _sample_data(self, count: int) -> list:
        return self.signed_distances.sample_data(count)

    def _gather_placements(self, qs: np.ndarray) -> np.ndarray:
        return self.workspace.joint_placements(qs)

    def _sphere_lower_bounds(self, qs: np.ndarray) -> np.ndarray:
        return self.workspace.sphere_lower_bounds(qs)

    def _sphere_bounds_current(self) -> np.ndarray:
        return self.workspace.sphere_bounds_current()

    def _hull_pool(self) -> pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager:
        return self.broad_phase.hull_pool()

    def _first_hull_hit(self, qs: np.ndarray, begin: int) -> int:
        return self.broad_phase.first_hull_hit(qs, begin)

    # ------------------------------------------------------------ broad phase
    def in_collision(self, q: np.ndarray) -> bool:
        """True if ``q`` collides on the exact geometry; see :meth:`BroadPhase.in_collision`."""
        return self.broad_phase.in_collision(q)

    def hull_collisions(self, qs: np.ndarray) -> np.ndarray:
        """Hull collision of each configuration (S,); see :meth:`BroadPhase.hull_collisions`."""
        return self.broad_phase.hull_collisions(qs)

    def any_in_collision(self, qs: np.ndarray, chunk: int = 1) -> bool:
        """True if a configuration of ``qs`` collides; see :meth:`BroadPhase.any_in_collision`."""
        return self.broad_phase.any_in_collision(qs, chunk)

    def first_in_collision(self, qs: np.ndarray, chunk: int = 1) -> int:
        """First colliding configuration or -1; see :meth:`BroadPhase.first_in_collision`."""
        return self.broad_phase.first_in_collision(qs, chunk)

    def first_collision_function(self) -> Callable[[np.ndarray], int]:
        """:meth:`first_in_collision` for repeated calls; see
        :meth:`BroadPhase.first_collision_function`."""
        return self.broad_phase.first_collision_function()

    # -------------------------------------------------------------- distances
    def distances(
        self,
        qs: np.ndarray,
        activation_distance: float = np.inf,
        gradient: bool = True,
        lower_bounds: np.ndarray | None = None,
        bounds_out: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Dense distances (S, P) [m] and gradients; see :meth:`SignedDistances.distances`."""
        return self.signed_distances.distances(
            qs, activation_distance, gradient, lower_bounds, bounds_out
        )

    def distance_hits(
        self,
        qs: np.ndarray,
        activation_distance: float = np.inf,
        gradient: bool = True,
        lower_bounds: np.ndarray | None = None,
        bounds_out: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple | None]:
        """Distances (S, P) [m] and sparse gradients; see :meth:`SignedDistances.distance_hits`."""
        return self.signed_distances.distance_hits(
            qs, activation_distance, gradient, lower_bounds, bounds_out
        )

    def barrier_hits(self, qs: np.ndarray, *args, **kwargs) -> tuple[np.ndarray, tuple] | None:
        """The distances' barrier in one compiled call, or None without the extensions.

        The arguments after ``qs`` are those of
        :func:`varplan_pin.geometry.distances.barrier_hits`.
        """
        return barrier_hits(self.geometry, qs, *args, **kwargs)

    def propagated_bounds(
        self, bounds: np.ndarray, qs_then: np.ndarray, qs_now: np.ndarray
    ) -> np.ndarray:
        """Bounds moved to ``qs_now`` [m]; see :meth:`SignedDistances.propagated_bounds`."""
        return self.signed_distances.propagated_bounds(bounds, qs_then, qs_now)

    # ---------------------------------------------------------- verification
    def clearance_bounds(self, q: np.ndarray, needed: np.ndarray) -> tuple[np.ndarray, bool]:
        """Certified bounds (P,) [m] at ``q``; see :meth:`Certifier.clearance_bounds`."""
        return self.certifier.clearance_bounds(q, needed)

    def clearance_bounds_many(
        self, qs: np.ndarray, needed: np.ndarray, exact_below: float = NEAR_CONTACT
    ) -> tuple[np.ndarray, np.ndarray]:
        """Certified bounds (S, P) [m]; see :meth:`Certifier.clearance_bounds_many`."""
        return self.certifier.clearance_bounds_many(qs, needed, exact_below)

    def clear_by(self, q: np.ndarray, margin: float) -> bool:
        """Whether every checked pair at ``q`` is over ``margin`` [m] > 0 apart (exact geometry)."""
        needed = np.full((1, self.num_pairs), 2.0 * margin)
        bounds, colliding = self.clearance_bounds_many(
            np.asarray(q, dtype=float)[None], needed, exact_below=2.0 * margin
        )
        return not colliding[0] and bool(np.min(bounds, initial=np.inf) > margin)

    def full_bounds_many(self, qs: np.ndarray, below: float = np.inf) -> np.ndarray:
        """Every pair's hull distance (S, P) [m]; see :meth:`Certifier.full_bounds_many`."""
        return self.certifier.full_bounds_many(qs, below)

    def hull_distances_many(self, qs: np.ndarray, wanted: np.ndarray) -> np.ndarray:
        """Optimiser-geometry distances (S, P) [m]; see :meth:`Certifier.hull_distances_many`."""
        return self.certifier.hull_distances_many(qs, wanted)

    def exact_distances_many(self, qs: np.ndarray, wanted: np.ndarray) -> np.ndarray:
        """Exact-geometry distances (S, P) [m]; see :meth:`Certifier.exact_distances_many`."""
        return self.certifier.exact_distances_many(qs, wanted)

    def exact_min_distance(self, q: np.ndarray) -> tuple[float, int]:
        """Smallest exact distance [m] and its pair; see :meth:`Certifier.exact_min_distance`."""
        return self.certifier.exact_min_distance(q)

    def colliding_pairs(self, q: np.ndarray) -> list[PairInfo]:
        """Pairs in collision at ``q``; see :meth:`Certifier.colliding_pairs`."""
        return self.certifier.colliding_pairs(q)
