"""Boolean collision queries: is a configuration, or a batch of them, in collision.

The RRT's edge checks and the IK's free-configuration tests ask only yes or
no. The hulls of a whole batch go through a broad phase first (the hulls
contain their meshes, so a configuration they clear is collision-free); a
configuration they flag is confirmed on the exact geometry.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from varplan_pin.geometry.collision_model import CollisionModel
from varplan_pin.geometry.workspace import Workspace


class BroadPhase:
    """Collision checks of configurations on the exact geometry, through the hulls.

    Args:
        geometry: The collision model.
        workspace: The data shared with the other query parts.
    """

    def __init__(self, geometry: CollisionModel, workspace: Workspace):
        self.geometry = geometry
        self.workspace = workspace
        self._hull_manager = None  # see hull_pool
        self._exact_manager = None  # see _exact_flag

    def in_collision(self, q: np.ndarray) -> bool:
        """True if any pair collides on the exact geometry (meshes as meshes).

        Same answer as a full exact check, faster: pairs whose bounding
        spheres (obstacle AABBs) are apart cannot collide, and hulls that do
        not touch contain meshes that do not; only pairs whose hulls touch
        are checked on the meshes.
        """
        return self.any_in_collision(np.asarray(q, dtype=float)[None])

    def hull_collisions(self, qs: np.ndarray) -> np.ndarray:
        """Whether each configuration of ``qs`` (S, N) collides on the optimiser
        (convex-hull) geometry, (S,) bool: a conservative check (the hulls
        contain the meshes), through the broad phase of :meth:`hull_pool`."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if not self._usable():
            model, gm = self.geometry.model, self.geometry.opt_model
            data, gd = self.workspace.data, self.workspace.opt_data
            return np.array([pin.computeCollisions(model, data, gm, gd, q, True) for q in qs])
        return self._hull_flags(qs, stop_at_first=False)

    def _usable(self) -> bool:
        # The pool does not know disabled geometries; with no pair it has nothing to do.
        return not self.geometry.any_disabled and bool(len(self.geometry.pairs))

    def _hull_flags(self, qs: np.ndarray, stop_at_first: bool) -> np.ndarray:
        """Hull collision of each configuration of ``qs`` (S, N) by the broad phase, (S,).

        With ``stop_at_first`` the call returns at the first colliding
        configuration: the later ones are reported False.
        """
        block = np.asfortranarray(qs.T)
        pool = self.hull_pool()
        return np.asarray(pin.computeCollisionsInParallel(1, pool, block, True, stop_at_first))

    def first_hull_hit(self, qs: np.ndarray, begin: int, exact: bool = False) -> int:
        """Index in ``qs`` of the first configuration of ``qs[begin:]`` whose hulls collide, or -1.

        Through the extensions when both are built: kinematics of the batch
        in one call, then sphere and oriented-box culling and Coal's boolean
        test of the remaining pairs, stopping at the first collision. The
        same answers as the broad phase (tests compare them), and faster on
        the RRT's short edges (``benchmarks/micro_bench.py``). With
        ``exact``, a hull collision counts only when the meshes inside
        collide too (the extensions only): the exact-geometry answer.
        """
        batch, kernel = self.geometry.batch, self.geometry.kernel
        if batch is not None and kernel is not None:
            joints = kernel.joint_placements(qs[begin:], self.geometry.moving_list)
            hit = batch.first_collision(joints, exact)
            return -1 if hit < 0 else begin + hit
        if exact:
            raise ValueError("the exact check of first_hull_hit needs the extensions")
        hits = np.flatnonzero(self._hull_flags(qs[begin:], stop_at_first=True))
        return begin + int(hits[0]) if hits.size else -1

    def hull_pool(self):
        """Pinocchio's broad phase (a dynamic AABB tree) over the optimiser geometry.

        Built on first use. It checks a batch of configurations in one C++
        call, far cheaper a configuration than the Python-level sphere
        culling; the hulls contain their meshes, so a configuration it
        clears is collision-free on the exact geometry too.
        """
        if self._hull_manager is None:
            self._hull_manager = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(
                self.geometry.model, self.geometry.opt_model, 1
            )
        return self._hull_manager

    def _exact_flag(self, q: np.ndarray) -> bool:
        """Exact-geometry collision of ``q`` through the broad phase of the exact model.

        The check of a configuration the hull broad phase flagged: cheaper
        than sphere culling, hulls, then meshes (the fallback of
        :meth:`first_in_collision`), with the same answers.
        """
        if self._exact_manager is None:
            self._exact_manager = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(
                self.geometry.model, self.geometry.exact_model, 1
            )
        block = np.asfortranarray(np.asarray(q, dtype=float)[:, None])
        flags = pin.computeCollisionsInParallel(1, self._exact_manager, block, True, True)
        return bool(flags[0])

    def _near_pairs_collide(self, near: np.ndarray) -> bool:
        """Whether any of the pairs ``near`` collides at the kinematics in ``workspace.data``.

        Hulls first: hulls that do not touch contain meshes that do not; only
        pairs whose hulls touch are checked on the meshes.
        """
        model, data = self.geometry.model, self.workspace.data
        gm, gd = self.geometry.opt_model, self.workspace.opt_data
        pin.updateGeometryPlacements(model, data, gm, gd)
        collide = pin.computeCollision
        touching = [k for k in near.tolist() if collide(gm, gd, k)]
        if not touching:
            return False
        if not self.geometry.pair_has_mesh[touching].all():
            return True  # primitives only: the optimiser geometry is exact
        em, ed = self.geometry.exact_model, self.workspace.exact_data
        pin.updateGeometryPlacements(model, data, em, ed)
        return any(collide(em, ed, k) for k in touching)

    def first_collision_function(self) -> Callable[[np.ndarray], int]:
        """:meth:`first_in_collision` as a function of ``qs`` (S, N) alone, for repeated calls.

        The same answers; with the extensions it is the two compiled calls
        (kinematics, then hulls and meshes) without the checks around them:
        the RRT's edge checks call it thousands of times a plan. Take it anew
        after the geometry's batch is rebuilt
        (:meth:`~varplan_pin.geometry.world.CollisionWorld.reset_warm_starts`).
        """
        batch, kernel = self.geometry.batch, self.geometry.kernel
        if not (self._usable() and batch is not None and kernel is not None):
            return self.first_in_collision
        moving = self.geometry.moving_list
        placements, first_collision = kernel.joint_placements, batch.first_collision

        def first(qs: np.ndarray) -> int:
            hit = first_collision(placements(qs, moving), True)
            return -1 if hit < 0 else int(hit)

        return first

    def any_in_collision(self, qs: np.ndarray, chunk: int = 1) -> bool:
        """True if any configuration of ``qs`` (S, N) collides, in the order given.

        The exact-geometry answer; see :meth:`first_in_collision`.
        """
        return self.first_in_collision(qs, chunk) >= 0

    def first_in_collision(self, qs: np.ndarray, chunk: int = 1) -> int:
        """Index of the first configuration of ``qs`` (S, N) that collides, or -1.

        The exact-geometry answer. The hulls of the whole batch go through
        Pinocchio's broad phase in one call that stops at the first hull
        collision (see :meth:`hull_pool`); only that configuration is then
        checked on the meshes. Robots with disabled geometries take the
        Python path instead: sphere bounds of a chunk of configurations at
        once, chunks growing geometrically from ``chunk``.
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if self._usable() and self.geometry.batch is not None and self.geometry.kernel is not None:
            # Hulls, then the meshes of the pairs whose hulls collide, in one
            # C++ call.
            return self.first_hull_hit(qs, 0, exact=True)
        if self._usable():
            # Hull collisions in C++ first; a flagged configuration is only a
            # candidate (hulls are larger than meshes): confirm it on the
            # exact geometry, and resume after it if it was a false alarm.
            begin = 0
            while begin < len(qs):
                first = self.first_hull_hit(qs, begin)
                if first < 0:
                    return -1
                if self._exact_flag(qs[first]):
                    return first
                begin = first + 1
            return -1
        begin, size = 0, max(1, int(chunk))
        while begin < len(qs):
            block = qs[begin : begin + size]
            bounds_of_block = self.workspace.sphere_lower_bounds(block)
            for i, (q, bounds) in enumerate(zip(block, bounds_of_block, strict=True)):
                near = np.flatnonzero(bounds <= 0.0)
                if not near.size:
                    continue
                pin.forwardKinematics(self.geometry.model, self.workspace.data, q)
                if self._near_pairs_collide(near):
                    return begin + i
            begin += len(block)
            size *= 2
        return -1
