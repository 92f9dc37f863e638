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

from varplan_pin.geometry.batch_distance import batch_for
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.kinematics.kernel import kernel_for
from varplan_pin.robots.robot import Robot

GJK_TOLERANCE = 1e-9  # see CollisionWorld.__init__
EPA_TOLERANCE = 1e-7
NEAR_CONTACT = 1e-4  # [m] hull distances below this are re-checked on the meshes


def _norm3(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=-1)`` for 3-vectors, bit for bit, several times faster.

    Sums the squares in the order NumPy's reduction uses, ``(x^2 + y^2) + z^2``
    (checked bit for bit on NumPy 2.4), so culling decisions do not change.
    """
    v = v * v
    out = v[..., 0] + v[..., 1]
    out += v[..., 2]
    return np.sqrt(out, out=out)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of (K, 3) arrays with NumPy's formula, without its broadcasting overhead."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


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
        self._sample_pool: list = []
        self._pool = None  # broad phase of the optimiser geometry, see _hull_pool
        self._exact_broad_phase = None  # and of the exact geometry, see _exact_flag
        self.exact_model = pin.GeometryModel()
        self.opt_model = pin.GeometryModel()
        self.num_robot_geometries = 0
        for geom in robot.collision_model.geometryObjects:
            exact = pin.GeometryObject(geom)
            self.exact_model.addGeometryObject(exact)
            opt = pin.GeometryObject(geom)
            if convex_hulls and isinstance(geom.geometry, coal.BVHModelBase):
                hull = robot.hull_cache.get(geom.name)
                if hull is None:
                    hull_source = geom.geometry.clone()
                    hull_source.buildConvexHull(True, "Qt")
                    hull = robot.hull_cache[geom.name] = hull_source.convex
                opt.geometry = hull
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
            req.gjk_tolerance = GJK_TOLERANCE
            req.epa_tolerance = EPA_TOLERANCE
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
        self._init_fast_paths()
        # The optimiser's distance queries in one C++ call per batch when the
        # extension is built (varplan_pin.geometry.batch_distance); same queries, same answers.
        self._batch = batch_for(
            self.opt_model,
            self.pairs,
            GJK_TOLERANCE,
            EPA_TOLERANCE,
            shape_cache=robot.batch_shape_cache,
            cached_count=self.num_robot_geometries,
        )
        # Kinematics of whole batches in one C++ call when that extension is
        # built (varplan_pin.kinematics.kernel); the same placements and Jacobians.
        self._kernel = kernel_for(robot)
        if self._batch is not None:
            slot = np.full(len(self.parent_joint), -1)
            slot[self._moving_geoms] = self._moving_slot
            obstacle = self.obstacle_pair
            self._batch.set_culling(
                slot,
                self._geometry_placements,
                np.where((slot >= 0)[:, None], self.centres_in_joint, self._static_centres),
                obstacle.astype(int),
                np.where(obstacle, self.radii[self.pairs[:, 0]], self.pair_radius),
                self.world_aabb_lo[self.pairs[:, 1]],
                self.world_aabb_hi[self.pairs[:, 1]],
            )

    def _init_fast_paths(self) -> None:
        """Index arrays for the per-call hot paths (see also :meth:`_element_views`)."""
        self._views_of: tuple = (None, None)
        parents = self.parent_joint
        self._moving_list = [int(j) for j in self.moving_joints]
        # Position of each moving geometry's parent among the moving joints.
        slot = np.zeros(self.model.njoints, dtype=int)
        slot[self.moving_joints] = np.arange(len(self.moving_joints))
        self._moving_geoms = np.flatnonzero(parents > 0)
        self._moving_slot = slot[parents[self._moving_geoms]]
        self._moving_centres = self.centres_in_joint[self._moving_geoms]
        # Fixed geometries' world centres, with the same arithmetic as the
        # moving ones (identity rotation, zero translation) so bounds match bit for bit.
        fixed = parents == 0
        count = int(fixed.sum())
        self._static_centres = self.centres_in_joint.copy()
        self._static_centres[fixed] = np.einsum(
            "gij,gj->gi", np.tile(np.eye(3), (count, 1, 1)), self.centres_in_joint[fixed]
        ) + np.zeros((count, 3))
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        # Pair bounds are computed on one array: the self pairs' centre
        # differences, then the obstacle pairs' gaps to the AABBs.
        obs = self.obstacle_pair
        self._num_self = int(np.count_nonzero(~obs))
        self._bound_points = np.concatenate([a[~obs], b[~obs], a[obs]])
        self._bound_radius = np.concatenate([self.pair_radius[~obs], self.radii[a[obs]]])
        self._bound_order = np.argsort(np.concatenate([np.flatnonzero(~obs), np.flatnonzero(obs)]))
        self._obs_lo = self.world_aabb_lo[b[obs]]
        self._obs_hi = self.world_aabb_hi[b[obs]]
        # Pair activation maps for GeometryData.setActiveCollisionPairs (upper triangle).
        ngeoms = self.opt_model.ngeoms
        self._all_pairs_map = np.zeros((ngeoms, ngeoms), dtype=bool)
        self._all_pairs_map[a, b] = True
        # Support masks of each pair's two bodies, (2, P, nv).
        self._pair_mask = self.support_mask[self.parent_joint[self.pairs.T]]
        self._any_disabled = any(g.disableCollision for g in self.opt_model.geometryObjects)
        # Geometry placements in their parent joint's frame (the world for
        # obstacles), homogeneous (G, 4, 4), for the batched queries.
        self._geometry_placements = np.array(
            [g.placement.homogeneous for g in self.opt_model.geometryObjects]
        ).reshape(-1, 4, 4)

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

    def _element_views(self) -> tuple[list, list]:
        """References to the elements of ``data.oMi`` and ``opt_data.distanceResults``.

        Indexing a Pinocchio/Coal vector from Python costs about as much as
        reading the element, so the element references are kept; they stay
        valid as the vectors are never resized, and are rebuilt if ``data`` or
        ``opt_data`` is replaced.
        """
        if self._views_of[0] is not self.data or self._views_of[1] is not self.opt_data:
            self._views_of = (self.data, self.opt_data)
            self._views = (self.data.oMi.tolist(), list(self.opt_data.distanceResults))
        return self._views

    def _sample_data(self, count: int) -> list:
        """``count`` Pinocchio data objects (one per sample) with views of their ``oMi``."""
        pool = self._sample_pool
        while len(pool) < count:
            extra = self.model.createData()
            pool.append((extra, extra.oMi.tolist()))
        return pool[:count]

    @property
    def num_pairs(self) -> int:
        return len(self.pairs)

    @property
    def distance_queries(self) -> str:
        """Who answers the optimiser's queries: ``"c++ batch"`` or ``"python loop"``."""
        return "c++ batch" if self._batch is not None else "python loop"

    # ------------------------------------------------------------- distances
    def _gather_placements(self, qs: np.ndarray) -> np.ndarray:
        """Homogeneous placements of the moving joints at every sample, (S, M, 4, 4)."""
        if self._kernel is not None:
            return self._kernel.joint_placements(qs, self._moving_list)
        model, data, oMi = self.model, self.data, self._element_views()[0]
        moving, fk = self._moving_list, pin.forwardKinematics
        rows = []
        for q in qs:
            fk(model, data, q)
            rows += [oMi[j].homogeneous for j in moving]
        if not rows:
            return np.empty((len(qs), len(moving), 4, 4))
        return np.concatenate(rows).reshape(len(qs), len(moving), 4, 4)

    def _centres(self, placements: np.ndarray) -> np.ndarray:
        """World centres of the bounding spheres from gathered placements.

        ``placements`` of shape (S, M, 4, 4) gives (S, G, 3); (M, 4, 4) gives (G, 3).
        """
        if placements.ndim == 3:
            centres = self._static_centres.copy()
            subscripts = "gij,gj->gi"
        else:
            centres = np.empty((len(placements), *self._static_centres.shape))
            centres[...] = self._static_centres
            subscripts = "sgij,gj->sgi"
        moving = placements.take(self._moving_slot, axis=-3)
        # The original subscripts and memory layout, so the sums round the same way.
        rotations = np.ascontiguousarray(moving[..., :3, :3])
        centres[..., self._moving_geoms, :] = (
            np.einsum(subscripts, rotations, self._moving_centres) + moving[..., :3, 3]
        )
        return centres

    def _pair_bounds(self, centres: np.ndarray) -> np.ndarray:
        """Sphere (or sphere / obstacle AABB) lower bounds of every pair, (..., P) [m]."""
        ns = self._num_self
        ends = centres.take(self._bound_points, axis=-2)
        vectors = np.empty((*centres.shape[:-2], len(self._bound_radius), 3))
        np.subtract(ends[..., :ns, :], ends[..., ns : 2 * ns, :], out=vectors[..., :ns, :])
        # Sphere of the robot geometry against the obstacle's world AABB. The
        # gap max(lo - c, 0) + max(c - hi, 0) equals max(lo - c, c - hi, 0)
        # exactly (lo <= hi: at most one term is positive), in fewer passes.
        c, gap = ends[..., 2 * ns :, :], vectors[..., ns:, :]
        np.subtract(self._obs_lo, c, out=gap)
        np.maximum(gap, c - self._obs_hi, out=gap)
        np.maximum(gap, 0.0, out=gap)
        bounds = _norm3(vectors)
        bounds -= self._bound_radius
        return bounds.take(self._bound_order, axis=-1)

    def _sphere_lower_bounds(self, qs: np.ndarray) -> np.ndarray:
        """Lower bounds on every pair's distance at every configuration, (S, P) [m].

        Distance between bounding spheres, computed for all samples at once
        from the joint placements (obstacles do not move).
        """
        return self._pair_bounds(self._centres(self._gather_placements(qs)))

    def distances(
        self,
        qs: np.ndarray,
        activation_distance: float = np.inf,
        gradient: bool = True,
        lower_bounds: np.ndarray | None = None,
        bounds_out: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Signed distances of every pair at configurations ``qs`` (optimiser geometry).

        The dense form of :meth:`distance_hits` (same arguments): returns
        ``(D, G)``, ``D`` of shape (S, P) [m], ``G`` of shape (S, P, N) (or
        None without ``gradient``), zero where a pair is not below
        ``activation_distance``.
        """
        values, hits = self.distance_hits(
            qs, activation_distance, gradient, lower_bounds=lower_bounds, bounds_out=bounds_out
        )
        if hits is None:
            return values, None
        hit_s, hit_k, rows = hits
        grads = np.zeros((*values.shape, self.model.nv))
        grads[hit_s, hit_k] = rows
        return values, grads

    def distance_hits(
        self,
        qs: np.ndarray,
        activation_distance: float = np.inf,
        gradient: bool = True,
        lower_bounds: np.ndarray | None = None,
        bounds_out: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple | None]:
        """Signed distances of every pair at ``qs``, and gradients where they are nonzero.

        The optimiser's call: a few dozen of the (S x P) pairs are below the
        activation distance, and only they have a gradient.

        Args:
            qs: Configurations, shape (S, N).
            activation_distance: Distances above it are reported as exactly
                this value with zero gradient [m]; pairs whose bounding
                spheres are farther apart are not evaluated at all.
            gradient: Also return ``dd/dq``.
            lower_bounds: Optional (S, P) certified lower bounds on the
                distances at ``qs`` [m] (e.g. :meth:`propagated_bounds` of an
                earlier call): pairs bounded at or above
                ``activation_distance`` are not evaluated either. The result
                is the same as without them.
            bounds_out: Optional (S, P) array filled with certified lower
                bounds at ``qs`` [m]: the distance itself where it was
                computed, the best cheap bound elsewhere.

        Returns:
            ``(D, hits)``: ``D`` of shape (S, P) [m]; ``hits`` (None without
            ``gradient``) is ``(s, k, G)``: the samples (H,) and pairs (H,)
            below ``activation_distance`` with a gradient, and their
            gradients ``dd/dq`` (H, N), in no particular order.
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        num_samples, nv = qs.shape
        model = self.model
        jacobians = None
        if self._batch is not None and self._kernel is not None:
            # Kinematics of the whole batch in one call (the same values).
            if gradient:
                placements, jacobians = self._kernel.joint_placements_and_jacobians(
                    qs, self._moving_list
                )
            else:
                placements = self._gather_placements(qs)
        else:
            # One kinematics pass per sample, into that sample's own data, serves
            # both the sphere bounds and (below) the geometry placements and Jacobians.
            sample_data = self._sample_data(num_samples)
            kinematics = pin.computeJointJacobians if gradient else pin.forwardKinematics
            moving, rows = self._moving_list, []
            for (sdata, oMi), q in zip(sample_data, qs, strict=False):
                kinematics(model, sdata, q)
                rows += [oMi[j].homogeneous for j in moving]
            if rows:
                placements = np.concatenate(rows).reshape(num_samples, len(moving), 4, 4)
            else:
                placements = np.empty((num_samples, 0, 4, 4))
        if self._batch is not None:
            # Culling and queries in one C++ call (same bounds, same queries).
            no_bounds = np.empty((0, 0))
            values, cheap, hit_s, hit_k, normals, points = self._batch.evaluate(
                placements,
                no_bounds if lower_bounds is None else lower_bounds,
                float(activation_distance),
            )
        else:
            values, cheap, hit_s, hit_k, normals, points = self._python_distances(
                sample_data, placements, activation_distance, gradient, lower_bounds
            )
        if gradient and jacobians is None:
            jacobians = np.zeros((num_samples, 6, nv))
            for s in np.unique(hit_s).tolist():
                jacobians[s] = np.asarray(sample_data[s][0].J).reshape(6, nv)
        if bounds_out is not None:
            bounds_out[...] = cheap
        # EPA occasionally returns garbage depths (seen: -1.8e308 on Panda
        # hulls): no overlap is deeper than the bounding spheres' diameters.
        floor = -2.0 * self.pair_radius
        bogus = ~(values >= floor)
        if np.any(bogus):
            values = np.where(bogus, floor, values)
        if not gradient:
            return values, None
        if np.any(bogus):
            keep = ~bogus[hit_s, hit_k]  # the witness points of a failed EPA mean nothing
            hit_s, hit_k, normals, points = hit_s[keep], hit_k[keep], normals[keep], points[keep]
        jac = jacobians[hit_s]  # (K, 6, N)
        # d(n . p)/dq for p fixed on its body: n^T J_lin + (p x n)^T J_ang,
        # the world-frame joint Jacobian restricted to the body's support.
        # Coal's witness points satisfy p2 = p1 + d n (signed d, checked in
        # the tests), so p2 x n = p1 x n: one row serves both bodies.
        row = np.einsum("ki,kin->kn", normals, jac[:, :3]) + np.einsum(
            "ki,kin->kn", _cross(points, normals), jac[:, 3:]
        )
        rows = row * (self._pair_mask[1][hit_k] - self._pair_mask[0][hit_k])
        return values, (hit_s, hit_k, rows)

    def _world_placements(self, placements: np.ndarray) -> np.ndarray:
        """World placements (S, G, 4, 4) of every geometry from the moving joints' (S, M, 4, 4)."""
        out = np.empty((len(placements), *self._geometry_placements.shape))
        out[...] = self._geometry_placements  # obstacles: their placement is in the world
        moving = self._moving_geoms
        out[:, moving] = placements[:, self._moving_slot] @ self._geometry_placements[moving]
        return out

    def _python_distances(
        self,
        sample_data: list,
        placements: np.ndarray,
        activation_distance: float,
        gradient: bool,
        lower_bounds: np.ndarray | None,
    ) -> tuple:
        """:meth:`distances` through Pinocchio, without the extension.

        Returns what the extension's ``evaluate`` returns: values (S, P),
        certified bounds (S, P) and, for the queried pairs below
        ``activation_distance`` (if ``gradient``), their samples, pairs,
        normals and witness points on the first body.
        """
        num_samples = len(placements)
        values = np.full((num_samples, self.num_pairs), float(activation_distance))
        if np.isfinite(activation_distance):
            cheap = self._pair_bounds(self._centres(placements))
            if lower_bounds is not None:
                np.fmax(cheap, lower_bounds, out=cheap)  # a NaN bound is no bound
            candidate = cheap < activation_distance
        else:
            cheap = np.full((num_samples, self.num_pairs), -np.inf)
            candidate = np.ones((num_samples, self.num_pairs), dtype=bool)
        cand_s, cand_k = np.nonzero(candidate)  # grouped by sample, pairs ascending
        model, gm, gd = self.model, self.opt_model, self.opt_data
        # Each sample's candidate pairs are evaluated by one computeDistances
        # call on the pairs activated for it: the same per-pair queries, in
        # the same order, as one computeDistance each, without the Python
        # calls. The order matters: Coal warm-starts each pair from its last
        # query. All pairs are active again afterwards (computeCollisions
        # users of opt_data expect it).
        maps = np.zeros((num_samples, gm.ngeoms, gm.ngeoms), dtype=bool)
        maps[cand_s, self.pairs[cand_k, 0], self.pairs[cand_k, 1]] = True
        starts = np.searchsorted(cand_s, np.arange(num_samples + 1)).tolist()
        pair_list = cand_k.tolist()
        results, found = self._element_views()[1], []
        rec_s, rec_k, rec_n, rec_p1 = [], [], [], []
        one_by_one = self._any_disabled  # computeDistances skips disabled geometries
        try:
            for s in np.unique(cand_s).tolist():
                active = pair_list[starts[s] : starts[s + 1]]
                pin.updateGeometryPlacements(model, sample_data[s][0], gm, gd)
                if one_by_one:
                    for k in active:
                        pin.computeDistance(gm, gd, k)
                else:
                    gd.setActiveCollisionPairs(gm, maps[s], True)
                    pin.computeDistances(gm, gd)
                dists = [results[k].min_distance for k in active]
                found += dists
                if not gradient:
                    continue
                hits = [
                    k for k, d in zip(active, dists, strict=True) if not d >= activation_distance
                ]
                if hits:
                    hit_results = [results[k] for k in hits]
                    rec_s += [s] * len(hits)
                    rec_k += hits
                    # Copy now: the result objects are reused for the next sample.
                    rec_n.append(np.array([r.normal for r in hit_results]))
                    rec_p1 += [r.getNearestPoint1() for r in hit_results]
        finally:
            gd.setActiveCollisionPairs(gm, self._all_pairs_map, True)
        if cand_s.size:
            found = np.array(found)
            keep = ~(found >= activation_distance)
            values[cand_s[keep], cand_k[keep]] = found[keep]
            cheap[cand_s, cand_k] = np.where(np.isnan(found), -np.inf, found)
        return (
            values,
            cheap,
            np.array(rec_s, dtype=int),
            np.array(rec_k, dtype=int),
            np.concatenate(rec_n) if rec_n else np.zeros((0, 3)),
            np.array(rec_p1, dtype=float).reshape(-1, 3),
        )

    def propagated_bounds(
        self, bounds: np.ndarray, qs_then: np.ndarray, qs_now: np.ndarray
    ) -> np.ndarray:
        """Lower bounds at ``qs_now`` from lower bounds ``bounds`` at ``qs_then`` (S, P) [m].

        A pair's bodies close in by at most ``sum_j |dq_j| lever_j`` (the
        chain-length levers of the certified check), so
        ``d(q_now) >= d(q_then) - |q_now - q_then| @ pair_lever``.
        """
        return bounds - np.abs(np.asarray(qs_now) - np.asarray(qs_then)) @ self.pair_lever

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
           hull distance is below :data:`NEAR_CONTACT`.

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
        compute = pin.computeDistance
        hull = np.array([compute(gm, gd, k).min_distance for k in low.tolist()])
        bounds[low] = np.maximum(bounds[low], hull)
        # Meshes only near contact: a smaller step on hull bounds costs less
        # than mesh queries (about 40x a hull query; measured on the Panda).
        near = hull <= NEAR_CONTACT
        has_mesh = self.pair_has_mesh[low]
        refine = low[near & has_mesh].tolist()
        colliding = bool((hull[~has_mesh] <= 0.0).any())
        if refine:
            em, ed = self.exact_model, self.exact_data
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
        self, qs: np.ndarray, needed: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`clearance_bounds` at every configuration of ``qs`` (S, N).

        ``needed`` is (S, P) or broadcasts to it. The sphere bounds of all
        configurations are computed at once; Coal is called only for the
        pairs below their ``needed``. With the extension, the oriented-box
        gaps of those pairs come first (a pair they clear is not queried: its
        bound is the gap, certified but below its hull distance).

        Returns:
            ``(bounds, exact_collision)`` of shapes (S, P) and (S,).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        joints = self._gather_placements(qs)  # serves the spheres and the hull queries
        colliding = np.zeros(len(qs), dtype=bool)
        if self._batch is not None:
            # Spheres, then oriented boxes, then hulls, each pair only as far
            # as it needs, in one C++ call.
            need = np.ascontiguousarray(np.broadcast_to(needed, (len(qs), self.num_pairs)))
            bounds, queried = self._batch.clearance(joints, need)
            at, low_pairs = np.nonzero(~np.isnan(queried))
            hull = queried[at, low_pairs]
            if not at.size:
                return bounds, colliding
        else:
            bounds = self._pair_bounds(self._centres(joints))
            low_mask = bounds < needed
            rows = np.flatnonzero(low_mask.any(axis=1))
            if not rows.size:
                return bounds, colliding
            low_rows, low_pairs = np.nonzero(low_mask[rows])  # grouped by row
            model, data = self.model, self.data
            gm, gd = self.opt_model, self.opt_data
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
        has_mesh = self.pair_has_mesh[low_pairs]
        colliding[at[(hull <= 0.0) & ~has_mesh]] = True
        # Meshes only near contact (see clearance_bounds).
        refine = (hull <= NEAR_CONTACT) & has_mesh
        if refine.any():
            model, data, em, ed = self.model, self.data, self.exact_model, self.exact_data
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

    def full_bounds_many(self, qs: np.ndarray, below: float = np.inf) -> np.ndarray:
        """Every pair's optimiser-geometry distance at every configuration, (S, P) [m].

        Certified lower bounds of the exact distances (hulls contain their
        meshes; primitives are exact), for reporting a clearance rather than
        certifying one. Pairs whose cheap bound is at least ``below`` [m]
        keep that bound instead (they cannot be nearer than ``below``).
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if self._batch is not None:
            need = np.full((len(qs), self.num_pairs), float(below))
            return self._batch.clearance(self._gather_placements(qs), need)[0]
        return self.distances(qs, np.inf, False)[0]

    def _sphere_bounds_current(self) -> np.ndarray:
        """Sphere / AABB lower bounds of every pair at the placements in ``self.data``."""
        oMi = self._element_views()[0]
        placements = np.array([oMi[j].homogeneous for j in self._moving_list]).reshape(-1, 4, 4)
        return self._pair_bounds(self._centres(placements))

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
        contain the meshes), through the broad phase of :meth:`_hull_pool`."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if not self._broad_phase_usable():
            model, data, gm, gd = self.model, self.data, self.opt_model, self.opt_data
            return np.array([pin.computeCollisions(model, data, gm, gd, q, True) for q in qs])
        return self._hull_flags(qs, stop_at_first=False)

    def _broad_phase_usable(self) -> bool:
        # The pool does not know disabled geometries; with no pair it has nothing to do.
        return not self._any_disabled and bool(len(self.pairs))

    def _hull_flags(self, qs: np.ndarray, stop_at_first: bool) -> np.ndarray:
        """Hull collision of each configuration of ``qs`` (S, N) by the broad phase, (S,).

        With ``stop_at_first`` the call returns at the first colliding
        configuration: the later ones are reported False.
        """
        block = np.asfortranarray(qs.T)
        pool = self._hull_pool()
        return np.asarray(pin.computeCollisionsInParallel(1, pool, block, True, stop_at_first))

    def _first_hull_hit(self, qs: np.ndarray, begin: int) -> int:
        """Index in ``qs`` of the first configuration of ``qs[begin:]`` whose hulls collide, or -1.

        Through the extensions when both are built: kinematics of the batch
        in one call, then sphere and oriented-box culling and Coal's boolean
        test of the remaining pairs, stopping at the first collision. The
        same answers as the broad phase (checked on 6000 random Panda
        configurations in three benchmark scenes), 1.0-1.5 times as fast on
        the RRT's short edges (``benchmarks/micro_bench.py``).
        """
        if self._batch is not None and self._kernel is not None:
            hit = self._batch.first_collision(
                self._kernel.joint_placements(qs[begin:], self._moving_list)
            )
            return -1 if hit < 0 else begin + hit
        hits = np.flatnonzero(self._hull_flags(qs[begin:], stop_at_first=True))
        return begin + int(hits[0]) if hits.size else -1

    def _hull_pool(self):
        """Pinocchio's broad phase (a dynamic AABB tree) over the optimiser geometry.

        Built on first use (under a millisecond). It checks a batch of
        configurations in one C++ call, about 6 us a configuration on the
        Panda in a shelf, against about 80 us for the Python-level sphere
        culling; the hulls contain their meshes, so a configuration it
        clears is collision-free on the exact geometry too.
        """
        if self._pool is None:
            self._pool = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(
                self.model, self.opt_model, 1
            )
        return self._pool

    def _exact_flag(self, q: np.ndarray) -> bool:
        """Exact-geometry collision of ``q`` through the broad phase of the exact model.

        The check of a configuration the hull broad phase flagged: about
        40 us against 75-100 us for the former Python path (sphere culling,
        hulls, then meshes; the fallback of :meth:`first_in_collision` still
        takes it), measured on 400 flagged random Panda configurations in each
        of three MotionBenchMaker scenes, with the same answers.
        """
        if self._exact_broad_phase is None:
            self._exact_broad_phase = pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(
                self.model, self.exact_model, 1
            )
        block = np.asfortranarray(np.asarray(q, dtype=float)[:, None])
        flags = pin.computeCollisionsInParallel(1, self._exact_broad_phase, block, True, True)
        return bool(flags[0])

    def _near_pairs_collide(self, near: np.ndarray) -> bool:
        """Whether any of the pairs ``near`` collides at the kinematics in ``self.data``.

        Hulls first: hulls that do not touch contain meshes that do not; only
        pairs whose hulls touch are checked on the meshes.
        """
        model, data = self.model, self.data
        gm, gd = self.opt_model, self.opt_data
        pin.updateGeometryPlacements(model, data, gm, gd)
        collide = pin.computeCollision
        touching = [k for k in near.tolist() if collide(gm, gd, k)]
        if not touching:
            return False
        if not self.pair_has_mesh[touching].all():
            return True  # primitives only: the optimiser geometry is exact
        em, ed = self.exact_model, self.exact_data
        pin.updateGeometryPlacements(model, data, em, ed)
        return any(collide(em, ed, k) for k in touching)

    def any_in_collision(self, qs: np.ndarray, chunk: int = 1) -> bool:
        """True if any configuration of ``qs`` (S, N) collides, in the order given.

        The exact-geometry answer; see :meth:`first_in_collision`.
        """
        return self.first_in_collision(qs, chunk) >= 0

    def first_in_collision(self, qs: np.ndarray, chunk: int = 1) -> int:
        """Index of the first configuration of ``qs`` (S, N) that collides, or -1.

        The exact-geometry answer. The hulls of the whole batch go through
        Pinocchio's broad phase in one call that stops at the first hull
        collision (see :meth:`_hull_pool`); only that configuration is then
        checked on the meshes. Robots with disabled geometries take the
        Python path instead: sphere bounds of a chunk of configurations at
        once, chunks growing geometrically from ``chunk``.
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        if self._broad_phase_usable():
            # Hull collisions in C++ first; a flagged configuration is only a
            # candidate (hulls are larger than meshes): confirm it on the
            # exact geometry, and resume after it if it was a false alarm.
            begin = 0
            while begin < len(qs):
                first = self._first_hull_hit(qs, begin)
                if first < 0:
                    return -1
                if self._exact_flag(qs[first]):
                    return first
                begin = first + 1
            return -1
        begin, size = 0, max(1, int(chunk))
        while begin < len(qs):
            block = qs[begin : begin + size]
            bounds_of_block = self._sphere_lower_bounds(block)
            for i, (q, bounds) in enumerate(zip(block, bounds_of_block, strict=True)):
                near = np.flatnonzero(bounds <= 0.0)
                if not near.size:
                    continue
                pin.forwardKinematics(self.model, self.data, q)
                if self._near_pairs_collide(near):
                    return begin + i
            begin += len(block)
            size *= 2
        return -1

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
