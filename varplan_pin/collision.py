"""Distances between the robot's links and the obstacles, with gradients in q.

:class:`CollisionWorld` holds two Coal geometry sets for the same pairs:

* *optimiser geometry*: robot meshes replaced by their convex hulls (GJK/EPA
  gives a signed distance, negative in penetration, in about a microsecond a
  pair); primitives stay exact;
* *exact geometry*: meshes as meshes (BVH of triangles), used to verify paths.

The gradient of a pair's distance ``d = n . (p2 - p1)`` (``n`` the unit normal
from body 1 to body 2, ``p1``, ``p2`` the witness points) is
``dd/dq = n^T (J_p2 - J_p1)``, with ``J_p`` the Jacobian of the witness point
fixed on its body, from Pinocchio's joint Jacobians.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from .robot import Robot
from .scene import Obstacle

NEAR_CONTACT = 1e-4  # [m] hull distances below this are re-checked on the meshes


@dataclass(frozen=True)
class PairInfo:
    """One checked pair: geometry names and whether it is a self-collision pair."""

    name_a: str
    name_b: str
    self_collision: bool


class CollisionWorld:
    """The robot's links against obstacles and against each other.

    Args:
        robot: The robot (its collision geometry and disabled pairs).
        obstacles: Fixed obstacles (attached to the world).
        convex_hulls: Use convex hulls of robot meshes in the optimiser
            geometry (exact geometry is never convexified).
    """

    def __init__(self, robot: Robot, obstacles: list[Obstacle], convex_hulls: bool = True):
        self.robot = robot
        self.model = robot.model
        self.data = self.model.createData()
        self.exact_model = pin.GeometryModel()
        self.opt_model = pin.GeometryModel()
        self.num_robot_geometries = 0
        for geom in robot.collision_model.geometryObjects:
            exact = pin.GeometryObject(geom)
            self.exact_model.addGeometryObject(exact)
            opt = pin.GeometryObject(geom)
            if convex_hulls and isinstance(geom.geometry, coal.BVHModelBase):
                hull_source = geom.geometry.clone()
                hull_source.buildConvexHull(True, "Qt")
                opt.geometry = hull_source.convex
            self.opt_model.addGeometryObject(opt)
            self.num_robot_geometries += 1
        for obstacle in obstacles:
            for target in (self.exact_model, self.opt_model):
                target.addGeometryObject(
                    pin.GeometryObject(obstacle.name, 0, 0, obstacle.placement, obstacle.geometry())
                )
        names = [g.name for g in self.exact_model.geometryObjects]
        pairs: list[tuple[int, int]] = []
        infos: list[PairInfo] = []
        nr = self.num_robot_geometries
        for a in range(nr):
            for b in range(a + 1, len(names)):
                self_pair = b < nr
                if self_pair:
                    key = (names[a], names[b]) if names[a] <= names[b] else (names[b], names[a])
                    if key in robot.disabled_pairs:
                        continue
                pairs.append((a, b))
                infos.append(PairInfo(names[a], names[b], self_pair))
        for target in (self.exact_model, self.opt_model):
            for a, b in pairs:
                target.addCollisionPair(pin.CollisionPair(a, b))
        self.pairs = np.array(pairs, dtype=int).reshape(-1, 2)
        self.pair_info = infos
        self.exact_data = pin.GeometryData(self.exact_model)
        self.opt_data = pin.GeometryData(self.opt_model)
        for req in self.opt_data.distanceRequests:
            req.enable_signed_distance = True
            # The default 1e-6 makes distances noisy at the scale of a
            # finite-difference step and stalls the line search. EPA must stay
            # at 1e-7: at 1e-9 it returns wrong depths (along a cylinder's
            # axis, or -1.8e308 on Panda hulls), measured in tests.
            req.gjk_tolerance = 1e-9
            req.epa_tolerance = 1e-7
        self.parent_joint = np.array([g.parentJoint for g in self.opt_model.geometryObjects])
        # Joint-support masks: column c moves a body on joint j iff c supports j.
        nv = self.model.nv
        masks = np.zeros((self.model.njoints, nv))
        for j in range(1, self.model.njoints):
            for c in self.model.supports[j][1:]:
                joint = self.model.joints[c]
                masks[j, joint.idx_v : joint.idx_v + joint.nv] = 1.0
        self.support_mask = masks
        # Bounding spheres in each geometry's frame, for culling far pairs.
        centres, radii = [], []
        for geom in self.opt_model.geometryObjects:
            shape = geom.geometry
            shape.computeLocalAABB()
            lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
            centres.append(0.5 * (lo + hi))
            radii.append(0.5 * float(np.linalg.norm(hi - lo)))
        self.local_centres = np.array(centres)
        self.radii = np.array(radii)
        self.pair_radius = self.radii[self.pairs[:, 0]] + self.radii[self.pairs[:, 1]]
        # Sphere centres in the parent joint's frame (robot) or the world (obstacles).
        geoms = list(self.opt_model.geometryObjects)
        self.centres_in_joint = np.array(
            [g.placement.act(c) for g, c in zip(geoms, self.local_centres, strict=True)]
        )
        self.moving_joints = np.unique(self.parent_joint[self.parent_joint > 0])
        # Obstacles do not move: bound them by world AABBs, much tighter than
        # spheres for boards and bars.
        self.world_aabb_lo = np.full((len(geoms), 3), -np.inf)
        self.world_aabb_hi = np.full((len(geoms), 3), np.inf)
        for i, geom in enumerate(geoms):
            if geom.parentJoint != 0:
                continue
            shape = geom.geometry
            lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
            corners = np.array(
                [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
            )
            world = corners @ geom.placement.rotation.T + geom.placement.translation
            self.world_aabb_lo[i], self.world_aabb_hi[i] = world.min(axis=0), world.max(axis=0)
        self.obstacle_pair = self.parent_joint[self.pairs[:, 1]] == 0
        self.motion_radius = self._motion_radius()
        self.lever = self._levers()
        self.pair_lever = self.lever[:, self.pairs[:, 0]] + self.lever[:, self.pairs[:, 1]]
        # Pairs whose exact geometry differs from the optimiser's (a mesh
        # replaced by its hull): only these need a BVH query near contact.
        self.pair_has_mesh = np.array(
            [
                isinstance(self.exact_model.geometryObjects[int(a)].geometry, coal.BVHModelBase)
                or isinstance(self.exact_model.geometryObjects[int(b)].geometry, coal.BVHModelBase)
                for a, b in self.pairs
            ],
            dtype=bool,
        )
        self.mesh_fraction = 0.0

    def _motion_radius(self) -> float:
        """``R`` [m] such that no robot point moves more than ``R sum_j |dq_j|``.

        A revolute joint turning by ``dq`` moves a point by at most ``dq``
        times its distance to the joint origin, which is at most the chain
        length from the base to the point's body (joint offsets, prismatic
        travel at its largest, plus the body's bounding sphere). A prismatic
        joint moves points by ``dq`` itself, hence ``R >= 1``.
        """
        model = self.model
        chain = np.zeros(model.njoints)
        for j in range(1, model.njoints):
            joint = model.joints[j]
            offset = float(np.linalg.norm(model.jointPlacements[j].translation))
            travel = 0.0
            if "Prismatic" in joint.shortname() or joint.shortname().startswith("JointModelP"):
                lo = model.lowerPositionLimit[joint.idx_q]
                hi = model.upperPositionLimit[joint.idx_q]
                travel = float(max(abs(lo), abs(hi)))
            chain[j] = chain[model.parents[j]] + offset + travel
        radius = 1.0
        for g in range(self.num_robot_geometries):
            j = self.parent_joint[g]
            reach = chain[j] + np.linalg.norm(self.centres_in_joint[g]) + self.radii[g]
            radius = max(radius, float(reach))
        return radius

    def _chain_lengths(self) -> np.ndarray:
        """``L[i, j]``: bound [m] on the distance from joint ``i``'s origin to joint ``j``'s.

        Zero unless ``i`` supports ``j``; the sum of the joint offsets (and
        prismatic travel) along the chain, which holds in every configuration.
        """
        model = self.model
        lengths = np.zeros((model.njoints, model.njoints))
        for j in range(1, model.njoints):
            joint = model.joints[j]
            step = float(np.linalg.norm(model.jointPlacements[j].translation))
            if "Prismatic" in joint.shortname() or joint.shortname().startswith("JointModelP"):
                lo = model.lowerPositionLimit[joint.idx_q]
                hi = model.upperPositionLimit[joint.idx_q]
                step += float(max(abs(lo), abs(hi)))
            parent = model.parents[j]
            for i in model.supports[parent][1:]:
                lengths[i, j] = lengths[i, parent] + step
        return lengths

    def _levers(self) -> np.ndarray:
        """``lever[v, g]``: bound on the motion of geometry ``g`` per unit of ``q_v`` [m/rad].

        A revolute joint turning by ``dq`` moves a point by at most ``dq``
        times its distance to the joint's origin, bounded by the chain length
        to the body plus the body's bounding sphere; a prismatic joint moves
        points by ``dq``. Zero when joint ``v`` does not carry ``g``, so far
        links near the base get small bounds (tighter than one global radius).
        """
        model = self.model
        chain = self._chain_lengths()
        lever = np.zeros((model.nv, len(self.parent_joint)))
        for g, j in enumerate(self.parent_joint):
            if j == 0:
                continue
            own = float(np.linalg.norm(self.centres_in_joint[g])) + self.radii[g]
            for i in model.supports[int(j)][1:]:
                joint = model.joints[i]
                name = joint.shortname()
                prismatic = "Prismatic" in name or name.startswith("JointModelP")
                value = 1.0 if prismatic else chain[i, j] + own
                lever[joint.idx_v : joint.idx_v + joint.nv, g] = value
        return lever

    @property
    def num_pairs(self) -> int:
        return len(self.pairs)

    # ------------------------------------------------------------- distances
    def _sphere_lower_bounds(self, qs: np.ndarray) -> np.ndarray:
        """Lower bounds on every pair's distance at every configuration, (S, P) [m].

        Distance between bounding spheres, computed for all samples at once
        from the joint placements (obstacles do not move).
        """
        model, data = self.model, self.data
        num_joints = model.njoints
        rotations = np.tile(np.eye(3), (len(qs), num_joints, 1, 1))
        translations = np.zeros((len(qs), num_joints, 3))
        for s, q in enumerate(qs):
            pin.forwardKinematics(model, data, q)
            for j in self.moving_joints:
                placement = data.oMi[int(j)]
                rotations[s, j] = placement.rotation
                translations[s, j] = placement.translation
        parents = self.parent_joint
        centres = (
            np.einsum("sgij,gj->sgi", rotations[:, parents], self.centres_in_joint)
            + translations[:, parents]
        )
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        bounds = np.linalg.norm(centres[:, a] - centres[:, b], axis=2) - self.pair_radius
        obs = self.obstacle_pair
        if np.any(obs):
            # Sphere of the robot geometry against the obstacle's world AABB.
            c = centres[:, a[obs]]
            gap = np.maximum(self.world_aabb_lo[b[obs]] - c, 0.0) + np.maximum(
                c - self.world_aabb_hi[b[obs]], 0.0
            )
            bounds[:, obs] = np.linalg.norm(gap, axis=2) - self.radii[a[obs]]
        return bounds

    def distances(
        self,
        qs: np.ndarray,
        activation_distance: float = np.inf,
        gradient: bool = True,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Signed distances of every pair at configurations ``qs`` (optimiser geometry).

        Args:
            qs: Configurations, shape (S, N).
            activation_distance: Distances above it are reported as exactly
                this value with zero gradient [m]; pairs whose bounding
                spheres are farther apart are not evaluated at all.
            gradient: Also return ``dd/dq``.

        Returns:
            ``(D, G)``: ``D`` of shape (S, P) [m], ``G`` of shape (S, P, N)
            (or None).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        num_samples, nv = qs.shape
        values = np.full((num_samples, self.num_pairs), float(activation_distance))
        model, data, gm, gd = self.model, self.data, self.opt_model, self.opt_data
        if np.isfinite(activation_distance):
            candidate = self._sphere_lower_bounds(qs) < activation_distance
        else:
            candidate = np.ones((num_samples, self.num_pairs), dtype=bool)
        # Witness data of the evaluated pairs, turned into gradients in one go.
        rec_s, rec_k, rec_n, rec_p1, rec_p2 = [], [], [], [], []
        jacobians = np.zeros((num_samples, 6, nv)) if gradient else None
        for s, q in enumerate(qs):
            active = np.flatnonzero(candidate[s])
            if not active.size:
                continue
            if gradient:
                pin.computeJointJacobians(model, data, q)
                jacobians[s] = np.asarray(data.J).reshape(6, nv)
            else:
                pin.forwardKinematics(model, data, q)
            pin.updateGeometryPlacements(model, data, gm, gd)
            for k in active:
                res = pin.computeDistance(gm, gd, int(k))
                d = res.min_distance
                if d >= activation_distance:
                    continue
                values[s, k] = d
                if gradient:
                    rec_s.append(s)
                    rec_k.append(k)
                    # Copies: the result objects are reused for the next sample.
                    rec_n.append(np.array(res.normal))
                    rec_p1.append(np.array(res.getNearestPoint1()))
                    rec_p2.append(np.array(res.getNearestPoint2()))
        if not gradient:
            return values, None
        grads = np.zeros((num_samples, self.num_pairs, nv))
        if rec_s:
            s_idx, k_idx = np.array(rec_s), np.array(rec_k)
            normals = np.array(rec_n)
            jac = jacobians[s_idx]  # (K, 6, N)
            rows = np.zeros((len(s_idx), nv))
            for points, geoms, sign in (
                (np.array(rec_p2), self.pairs[k_idx, 1], 1.0),
                (np.array(rec_p1), self.pairs[k_idx, 0], -1.0),
            ):
                # d(n . p)/dq for p fixed on its body: n^T J_lin + (p x n)^T J_ang.
                lever = np.cross(points, normals)
                row = np.einsum("ki,kin->kn", normals, jac[:, :3]) + np.einsum(
                    "ki,kin->kn", lever, jac[:, 3:]
                )
                rows += sign * row * self.support_mask[self.parent_joint[geoms]]
            grads[s_idx, k_idx] = rows
        return values, grads

    # ---------------------------------------------------------- verification
    def clearance_bounds(self, q: np.ndarray, needed: np.ndarray) -> tuple[np.ndarray, bool]:
        """Certified lower bounds on every pair's exact distance at ``q`` [m].

        Cheap bounds first, exact queries only where a cheap bound is below
        ``needed`` (per pair, [m]):

        1. bounding sphere / obstacle AABB distance (no Coal call);
        2. distance between the optimiser geometry (convex hulls contain
           their meshes, so a hull distance never exceeds the mesh distance;
           primitives are exact);
        3. the exact mesh distance (BVH), only for pairs with a mesh whose
           hull distance is below ``mesh_fraction * needed`` (0 by default)
           or below :data:`NEAR_CONTACT`.

        Returns:
            ``(bounds, exact_collision)``: bounds of shape (P,); the second
            item is True if a queried pair collides on the exact geometry.
        """
        q = np.asarray(q, dtype=float)
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q)
        bounds = self._sphere_bounds_current()
        low = np.flatnonzero(bounds < needed)
        if not low.size:
            return bounds, False
        gm, gd = self.opt_model, self.opt_data
        pin.updateGeometryPlacements(model, data, gm, gd)
        hull = np.array([pin.computeDistance(gm, gd, int(k)).min_distance for k in low])
        bounds[low] = np.maximum(bounds[low], hull)
        # Meshes only near contact: a smaller step on hull bounds costs less
        # than mesh queries (about 40x a hull query; measured on the Panda).
        near = (hull < self.mesh_fraction * needed[low]) | (hull <= NEAR_CONTACT)
        refine = low[near & self.pair_has_mesh[low]]
        colliding = bool(np.any(hull[~self.pair_has_mesh[low]] <= 0.0))
        if refine.size:
            em, ed = self.exact_model, self.exact_data
            pin.updateGeometryPlacements(model, data, em, ed)
            for k in refine:
                k = int(k)
                d = pin.computeDistance(em, ed, k).min_distance
                if d <= 0.0 or pin.computeCollision(em, ed, k):
                    # Mesh-mesh contacts have no depth in Coal: report 0.
                    colliding = True
                    d = min(d, 0.0)
                bounds[k] = d
        return bounds, colliding

    def _sphere_bounds_current(self) -> np.ndarray:
        """Sphere / AABB lower bounds of every pair at the placements in ``self.data``."""
        oMi = self.data.oMi
        rotations = np.empty((len(self.parent_joint), 3, 3))
        translations = np.empty((len(self.parent_joint), 3))
        for g, j in enumerate(self.parent_joint):
            placement = oMi[int(j)]
            rotations[g] = placement.rotation
            translations[g] = placement.translation
        centres = np.einsum("gij,gj->gi", rotations, self.centres_in_joint) + translations
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        bounds = np.linalg.norm(centres[a] - centres[b], axis=1) - self.pair_radius
        obs = self.obstacle_pair
        if np.any(obs):
            c = centres[a[obs]]
            gap = np.maximum(self.world_aabb_lo[b[obs]] - c, 0.0) + np.maximum(
                c - self.world_aabb_hi[b[obs]], 0.0
            )
            bounds[obs] = np.linalg.norm(gap, axis=1) - self.radii[a[obs]]
        return bounds

    def in_collision(self, q: np.ndarray) -> bool:
        """True if any pair collides on the exact geometry (meshes as meshes).

        Same answer as a full exact check, faster: pairs whose bounding
        spheres (obstacle AABBs) are apart cannot collide, and hulls that do
        not touch contain meshes that do not; only pairs whose hulls touch
        are checked on the meshes.
        """
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        near = np.flatnonzero(self._sphere_bounds_current() <= 0.0)
        if not near.size:
            return False
        gm, gd = self.opt_model, self.opt_data
        pin.updateGeometryPlacements(model, data, gm, gd)
        touching = [int(k) for k in near if pin.computeCollision(gm, gd, int(k))]
        if not touching:
            return False
        if not all(self.pair_has_mesh[k] for k in touching):
            return True  # primitives only: the optimiser geometry is exact
        em, ed = self.exact_model, self.exact_data
        pin.updateGeometryPlacements(model, data, em, ed)
        return any(pin.computeCollision(em, ed, k) for k in touching)

    def exact_min_distance(self, q: np.ndarray) -> tuple[float, int]:
        """Smallest pair distance on the exact geometry [m] and that pair's index.

        In collision the distance is <= 0 (0 for mesh-mesh contacts, whose
        penetration depth Coal does not compute).
        """
        pin.computeDistances(
            self.model, self.data, self.exact_model, self.exact_data, np.asarray(q, float)
        )
        dists = np.array([r.min_distance for r in self.exact_data.distanceResults])
        if not dists.size:
            return float("inf"), -1  # nothing to collide with
        k = int(np.argmin(dists))
        # Mesh-mesh contacts have no penetration depth in Coal: report <= 0.
        if self.in_collision(q):
            return min(float(dists[k]), 0.0), k
        return float(dists[k]), k

    def colliding_pairs(self, q: np.ndarray) -> list[PairInfo]:
        """The pairs in collision at ``q`` on the exact geometry."""
        pin.computeCollisions(
            self.model, self.data, self.exact_model, self.exact_data, np.asarray(q, float), False
        )
        return [
            self.pair_info[k]
            for k, res in enumerate(self.exact_data.collisionResults)
            if res.isCollision()
        ]
