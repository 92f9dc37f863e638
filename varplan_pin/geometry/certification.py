"""Certified lower bounds on the exact distances, and exact checks, for the verification.

:func:`~varplan_pin.geometry.verification.verify_path` needs, at each sampled
configuration, a lower bound on every pair's exact (mesh) distance that is
at least what the next step needs. Cheap bounds come first, each pair refined
only as far as its need: bounding spheres / obstacle AABBs, then the
optimiser geometry (hulls contain their meshes), then the meshes near
contact.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from varplan_pin.geometry.broad_phase import BroadPhase
from varplan_pin.geometry.collision_model import NEAR_CONTACT, CollisionModel, PairInfo
from varplan_pin.geometry.distances import SignedDistances
from varplan_pin.geometry.workspace import Workspace


class Certifier:
    """Certified bounds and exact-geometry answers for the path verification.

    Args:
        geometry: The collision model.
        workspace: The data shared with the other query parts.
        broad_phase: Answers :meth:`exact_min_distance`'s collision test.
        signed_distances: Answers :meth:`full_bounds_many` without the extension.
    """

    def __init__(
        self,
        geometry: CollisionModel,
        workspace: Workspace,
        broad_phase: BroadPhase,
        signed_distances: SignedDistances,
    ):
        self.geometry = geometry
        self.workspace = workspace
        self.broad_phase = broad_phase
        self.signed_distances = signed_distances

    def clearance_bounds(self, q: np.ndarray, needed: np.ndarray) -> tuple[np.ndarray, bool]:
        """Certified lower bounds on every pair's exact distance at ``q`` [m].

        Cheap bounds first, exact queries only where a cheap bound is below
        ``needed`` (per pair, [m]):

        1. bounding sphere / obstacle AABB distance (no Coal call);
        2. distance between the optimiser geometry (convex hulls contain
           their meshes, so a hull distance never exceeds the mesh distance;
           primitives are exact);
        3. the exact mesh distance (BVH), only for pairs with a mesh whose
           hull distance is below :data:`~varplan_pin.geometry.collision_model.NEAR_CONTACT`.

        Returns:
            ``(bounds, exact_collision)``: bounds of shape (P,); the second
            item is True if a queried pair collides on the exact geometry.
        """
        q = np.asarray(q, dtype=float)
        model, data = self.geometry.model, self.workspace.data
        pin.forwardKinematics(model, data, q)
        bounds = self.workspace.sphere_bounds_current()
        low = np.flatnonzero(bounds < needed)
        if not low.size:
            return bounds, False
        gm, gd = self.geometry.opt_model, self.workspace.opt_data
        pin.updateGeometryPlacements(model, data, gm, gd)
        compute = pin.computeDistance
        hull = np.array([compute(gm, gd, k).min_distance for k in low.tolist()])
        bounds[low] = np.maximum(bounds[low], hull)
        # Meshes only near contact: a smaller step on hull bounds costs less
        # than mesh queries, which cost many hull queries each.
        near = hull <= NEAR_CONTACT
        has_mesh = self.geometry.pair_has_mesh[low]
        refine = low[near & has_mesh].tolist()
        colliding = bool((hull[~has_mesh] <= 0.0).any())
        if refine:
            em, ed = self.geometry.exact_model, self.workspace.exact_data
            pin.updateGeometryPlacements(model, data, em, ed)
            for k in refine:
                d = pin.computeDistance(em, ed, k).min_distance
                if d <= 0.0 or pin.computeCollision(em, ed, k):
                    # Mesh-mesh contacts have no depth in Coal: report 0.
                    colliding = True
                    d = min(d, 0.0)
                bounds[k] = d
        return bounds, colliding

    def clearance_bounds_many(
        self, qs: np.ndarray, needed: np.ndarray, exact_below: float = NEAR_CONTACT
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`clearance_bounds` at every configuration of ``qs`` (S, N).

        Pairs with a mesh whose hull distance is at most ``exact_below`` [m]
        get their exact (mesh) distance (a safety margin larger than
        :data:`~varplan_pin.geometry.collision_model.NEAR_CONTACT` is judged
        on the meshes, not on their hulls).

        ``needed`` is (S, P) or broadcasts to it. The sphere bounds of all
        configurations are computed at once; Coal is called only for the
        pairs below their ``needed``. With the extension, the oriented-box
        gaps of those pairs come first (a pair they clear is not queried: its
        bound is the gap, certified but below its hull distance).

        Returns:
            ``(bounds, exact_collision)`` of shapes (S, P) and (S,).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        geometry, workspace = self.geometry, self.workspace
        joints = workspace.joint_placements(qs)  # serves the spheres and the hull queries
        colliding = np.zeros(len(qs), dtype=bool)
        if geometry.batch is not None:
            # Spheres, then oriented boxes, then hulls, each pair only as far
            # as it needs, in one C++ call.
            need = np.ascontiguousarray(np.broadcast_to(needed, (len(qs), geometry.num_pairs)))
            bounds, queried = geometry.batch.clearance(joints, need)
            at, low_pairs = np.nonzero(~np.isnan(queried))
            hull = queried[at, low_pairs]
            if not at.size:
                return bounds, colliding
        else:
            bounds = geometry.sphere_bounds(geometry.sphere_centres(joints))
            low_mask = bounds < needed
            rows = np.flatnonzero(low_mask.any(axis=1))
            if not rows.size:
                return bounds, colliding
            low_rows, low_pairs = np.nonzero(low_mask[rows])  # grouped by row
            model, data = geometry.model, workspace.data
            gm, gd = geometry.opt_model, workspace.opt_data
            compute, hull = pin.computeDistance, []
            starts = np.searchsorted(low_rows, np.arange(len(rows) + 1)).tolist()
            pairs = low_pairs.tolist()
            for j, i in enumerate(rows.tolist()):
                pin.forwardKinematics(model, data, qs[i])
                pin.updateGeometryPlacements(model, data, gm, gd)
                hull += [compute(gm, gd, k).min_distance for k in pairs[starts[j] : starts[j + 1]]]
            hull = np.array(hull)
            at = rows[low_rows]
            bounds[at, low_pairs] = np.maximum(bounds[at, low_pairs], hull)
        has_mesh = geometry.pair_has_mesh[low_pairs]
        colliding[at[(hull <= 0.0) & ~has_mesh]] = True
        # Meshes only near contact (see clearance_bounds).
        refine = (hull <= exact_below) & has_mesh
        if refine.any():
            model, data = geometry.model, workspace.data
            em, ed = geometry.exact_model, workspace.exact_data
            for i in np.unique(at[refine]).tolist():
                pin.forwardKinematics(model, data, qs[i])
                pin.updateGeometryPlacements(model, data, em, ed)
                for k in low_pairs[refine & (at == i)].tolist():
                    d = pin.computeDistance(em, ed, k).min_distance
                    if d <= 0.0 or pin.computeCollision(em, ed, k):
                        colliding[i] = True  # mesh-mesh contacts have no depth in Coal: report 0
                        d = min(d, 0.0)
                    bounds[i, k] = d
        return bounds, colliding

    def hull_distances_many(self, qs: np.ndarray, wanted: np.ndarray) -> np.ndarray:
        """Optimiser-geometry distances of the ``wanted`` (S, P) entries at ``qs`` (S, N) [m].

        Hull distances for pairs with a mesh (certified lower bounds: the
        hulls contain their meshes), the exact distance otherwise; NaN where
        not wanted. A pair whose bounding spheres are apart by more than
        its hull distance keeps the sphere gap's larger value (both are
        lower bounds).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        wanted = np.asarray(wanted, dtype=bool)
        out = np.full(wanted.shape, np.nan)
        if self.geometry.batch is not None:
            need = np.where(wanted, np.inf, -np.inf)
            bounds, _ = self.geometry.batch.clearance(self.workspace.joint_placements(qs), need)
            out[wanted] = bounds[wanted]
            return out
        model, data = self.geometry.model, self.workspace.data
        gm, gd = self.geometry.opt_model, self.workspace.opt_data
        for i in np.flatnonzero(wanted.any(axis=1)).tolist():
            pin.forwardKinematics(model, data, qs[i])
            pin.updateGeometryPlacements(model, data, gm, gd)
            for k in np.flatnonzero(wanted[i]).tolist():
                out[i, k] = pin.computeDistance(gm, gd, k).min_distance
        return out

    def exact_distances_many(self, qs: np.ndarray, wanted: np.ndarray) -> np.ndarray:
        """Exact-geometry distances (meshes as meshes) of the ``wanted`` (S, P) entries [m].

        NaN where not wanted; at most 0 for a pair in contact (Coal gives
        mesh-mesh contacts no depth).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        wanted = np.asarray(wanted, dtype=bool)
        out = np.full(wanted.shape, np.nan)
        model, data = self.geometry.model, self.workspace.data
        em, ed = self.geometry.exact_model, self.workspace.exact_data
        for i in np.flatnonzero(wanted.any(axis=1)).tolist():
            pin.forwardKinematics(model, data, qs[i])
            pin.updateGeometryPlacements(model, data, em, ed)
            for k in np.flatnonzero(wanted[i]).tolist():
                d = pin.computeDistance(em, ed, k).min_distance
                if d <= 0.0 or pin.computeCollision(em, ed, k):
                    d = min(d, 0.0)
                out[i, k] = d
        return out

    def full_bounds_many(self, qs: np.ndarray, below: float = np.inf) -> np.ndarray:
        """Every pair's optimiser-geometry distance at every configuration, (S, P) [m].

        Certified lower bounds of the exact distances (hulls contain their
        meshes; primitives are exact), for reporting a clearance rather than
        certifying one. Pairs whose cheap bound is at least ``below`` [m]
        keep that bound instead (they cannot be nearer than ``below``).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if self.geometry.batch is not None:
            need = np.full((len(qs), self.geometry.num_pairs), float(below))
            return self.geometry.batch.clearance(self.workspace.joint_placements(qs), need)[0]
        return self.signed_distances.distances(qs, np.inf, False)[0]

    def exact_min_distance(self, q: np.ndarray) -> tuple[float, int]:
        """Smallest pair distance on the exact geometry [m] and that pair's index.

        In collision the distance is <= 0 (0 for mesh-mesh contacts, whose
        penetration depth Coal does not compute).
        """
        exact_data = self.workspace.exact_data
        pin.computeDistances(
            self.geometry.model,
            self.workspace.data,
            self.geometry.exact_model,
            exact_data,
            np.asarray(q, float),
        )
        dists = np.array([r.min_distance for r in exact_data.distanceResults])
        if not dists.size:
            return float("inf"), -1  # nothing to collide with
        k = int(np.argmin(dists))
        # Mesh-mesh contacts have no penetration depth in Coal: report <= 0.
        if self.broad_phase.in_collision(q):
            return min(float(dists[k]), 0.0), k
        return float(dists[k]), k

    def colliding_pairs(self, q: np.ndarray) -> list[PairInfo]:
        """The pairs in collision at ``q`` on the exact geometry."""
        exact_data = self.workspace.exact_data
        pin.computeCollisions(
            self.geometry.model,
            self.workspace.data,
            self.geometry.exact_model,
            exact_data,
            np.asarray(q, float),
            False,
        )
        return [
            self.geometry.pair_info[k]
            for k, res in enumerate(exact_data.collisionResults)
            if res.isCollision()
        ]
