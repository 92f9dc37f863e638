"""The collision geometry of a robot among obstacles, fixed once built.

:class:`CollisionModel` holds two Coal geometry sets for the same pairs:

* *optimiser geometry*: robot meshes replaced by their convex hulls (GJK/EPA
  gives a cheap signed distance, negative in penetration); primitives stay
  exact;
* *exact geometry*: meshes as meshes (BVH of triangles), used to verify paths.

It also holds what the queries derive from the geometry alone: the culled
pair list, bounding spheres, obstacle AABBs, per-joint levers, the index
arrays of the hot paths, and the handles of the optional C++ extensions. The
query parts (:mod:`~varplan_pin.geometry.broad_phase`,
:mod:`~varplan_pin.geometry.distances`,
:mod:`~varplan_pin.geometry.certification`) share one instance and never
modify it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import coal
import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError
from varplan_pin.geometry.batch_distance import batch_for
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.kinematics.kernel import kernel_for
from varplan_pin.robots.pairs import OBSTACLE_TOUCH_LINK
from varplan_pin.robots.robot import Robot

# Coal's default GJK tolerance (1e-6) makes distances noisy at the scale of a
# finite-difference step and stalls the line search. EPA must stay at 1e-7:
# at 1e-9 it returns wrong depths (along a cylinder's axis, or -1.8e308 on
# Panda hulls).
GJK_TOLERANCE = 1e-9
EPA_TOLERANCE = 1e-7
NEAR_CONTACT = 1e-4  # [m] hull distances below this are re-checked on the meshes


def norm3(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=-1)`` for 3-vectors, bit for bit, without its overhead.

    Sums the squares in the order NumPy's reduction uses, ``(x^2 + y^2) + z^2``
    (checked bit for bit on NumPy 2.4), so culling decides as with NumPy's norm.
    """
    v = v * v
    out = v[..., 0] + v[..., 1]
    out += v[..., 2]
    return np.sqrt(out, out=out)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of (K, 3) arrays with NumPy's formula, without its broadcasting overhead."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def chain_lengths(model: pin.Model) -> np.ndarray:
    """``L[i, j]``: bound [m] on the distance from joint ``i``'s origin to joint ``j``'s.

    Zero unless ``i`` supports ``j``; the sum of the joint offsets (and
    prismatic travel) along the chain, which holds in every configuration.
    """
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


def joint_levers(
    model: pin.Model, parent_joint: np.ndarray, centres_in_joint: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """``lever[v, g]``: bound on the motion of geometry ``g`` per unit of ``q_v`` [m/rad].

    A revolute joint turning by ``dq`` moves a point by at most ``dq``
    times its distance to the joint's origin, bounded by the chain length
    to the body plus the body's bounding sphere; a prismatic joint moves
    points by ``dq``. Zero when joint ``v`` does not carry ``g``, so far
    links near the base get small bounds (tighter than one global radius).

    Args:
        model: The robot's kinematic model.
        parent_joint: Parent joint of each geometry (G,), 0 for obstacles.
        centres_in_joint: Bounding-sphere centres in the parent joint's frame (G, 3) [m].
        radii: Bounding-sphere radii (G,) [m].
    """
    chain = chain_lengths(model)
    lever = np.zeros((model.nv, len(parent_joint)))
    for g, j in enumerate(parent_joint):
        if j == 0:
            continue
        own = float(np.linalg.norm(centres_in_joint[g])) + radii[g]
        for i in model.supports[int(j)][1:]:
            joint = model.joints[i]
            name = joint.shortname()
            prismatic = "Prismatic" in name or name.startswith("JointModelP")
            value = 1.0 if prismatic else chain[i, j] + own
            lever[joint.idx_v : joint.idx_v + joint.nv, g] = value
    return lever


def _bounding_sphere(shape) -> tuple[np.ndarray, float]:
    """Centre (3,) in the shape's frame and radius [m] of the sphere around its local AABB."""
    shape.computeLocalAABB()
    lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
    return 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))


@dataclass(frozen=True)
class _RobotPart:
    """What a collision model derives from the robot's own geometry, the same in every scene.

    Attributes:
        self_partners: For each robot geometry ``a``, the robot geometries
            ``b > a`` it is checked against (the pairs not disabled).
        support_mask: ``mask[j, v]``: 1 if velocity ``v`` moves joint ``j``'s body (J, nv).
        local_centres: Bounding-sphere centres of the robot geometries (R, 3) [m].
        radii: Their radii (R,) [m].
        lever: :func:`joint_levers` of the robot geometries (nv, R) [m/rad].
    """

    self_partners: tuple[tuple[int, ...], ...]
    support_mask: np.ndarray
    local_centres: np.ndarray
    radii: np.ndarray
    lever: np.ndarray


def _robot_part(
    robot: Robot, opt_model: pin.GeometryModel, count: int, convex_hulls: bool
) -> _RobotPart:
    """The :class:`_RobotPart` of ``robot``, built once and kept in ``robot.geometry_cache``.

    ``opt_model``'s first ``count`` geometries are the robot's (optimiser
    geometry); the key holds their names, so a robot whose geometry changed
    gets a new part.
    """
    geoms = list(opt_model.geometryObjects)[:count]
    names = tuple(g.name for g in geoms)
    skipped = robot.skipped_pairs
    key = ("collision_model", convex_hulls, names, frozenset(skipped))
    part = robot.geometry_cache.get(key)
    if part is not None:
        return part
    partners = []
    for a in range(count):
        row = []
        for b in range(a + 1, count):
            pair = (names[a], names[b]) if names[a] <= names[b] else (names[b], names[a])
            if pair not in skipped:
                row.append(b)
        partners.append(tuple(row))
    model = robot.model
    # Joint-support masks: column c moves a body on joint j iff c supports j.
    masks = np.zeros((model.njoints, model.nv))
    for j in range(1, model.njoints):
        for c in model.supports[j][1:]:
            joint = model.joints[c]
            masks[j, joint.idx_v : joint.idx_v + joint.nv] = 1.0
    spheres = [_bounding_sphere(g.geometry) for g in geoms]
    centres = np.array([c for c, _ in spheres]).reshape(-1, 3)
    radii = np.array([r for _, r in spheres])
    parents = np.array([g.parentJoint for g in geoms], dtype=int)
    in_joint = np.array([g.placement.act(c) for g, c in zip(geoms, centres, strict=True)])
    lever = joint_levers(model, parents, in_joint.reshape(-1, 3), radii)
    for array in (masks, centres, radii, lever):
        array.flags.writeable = False
    part = _RobotPart(tuple(partners), masks, centres, radii, lever)
    robot.geometry_cache[key] = part
    return part


def _obstacle_columns(
    robot: Robot, robot_names: list[str], obstacles: list[Obstacle]
) -> list[list[int]]:
    """For each robot geometry, the obstacles (by index) it is checked against.

    Every obstacle but those whose ``touch_links`` name the geometry's link.

    Raises:
        InputError: An obstacle's ``touch_links`` names a link that carries no
            collision geometry.
    """
    for obstacle in obstacles:
        unknown = robot.unknown_links(obstacle.touch_links or ())
        if unknown:
            raise InputError(
                f"obstacle {obstacle.name!r}: touch_links {unknown} are not links with "
                f"collision geometry; links: {list(robot.collision_links)}",
                source=robot.name,
                field="touch_links",
            )
    columns = []
    for name in robot_names:
        link = robot.geometry_link(name)
        columns.append([i for i, o in enumerate(obstacles) if link not in (o.touch_links or ())])
    return columns


@dataclass(frozen=True)
class PairInfo:
    """One checked pair: geometry names and whether it is a self-collision pair."""

    name_a: str
    name_b: str
    self_collision: bool


class CollisionModel:
    """Exact and optimiser geometry of a robot among fixed obstacles, and the checked pairs.

    Geometries are numbered robot first (``num_robot_geometries`` of them),
    then obstacles; pair ``k`` is ``pairs[k]``, the same index in both
    geometry models, in :attr:`pair_info` and in every (..., P) array the
    queries return.

    Every robot geometry is checked against every obstacle, except the
    geometries of the links an obstacle's ``touch_links`` names; the robot's
    own pairs are :attr:`Robot.checked_pairs
    <varplan_pin.robots.robot.Robot.checked_pairs>`. :attr:`skipped_pairs`
    lists every pair not checked, with the reason.

    Args:
        robot: The robot (its collision geometry and skipped self pairs).
        obstacles: Fixed obstacles (attached to the world).
        convex_hulls: Use convex hulls of robot meshes in the optimiser
            geometry (exact geometry is never convexified).

    Raises:
        InputError: An obstacle's ``touch_links`` names a link without
            collision geometry.

    Attributes:
        batch: The batched Coal queries of the optimiser geometry
            (:func:`~varplan_pin.geometry.batch_distance.batch_for`), or
            None when the extension is not available.
        kernel: The batched kinematics (:func:`~varplan_pin.kinematics.kernel.kernel_for`),
            or None.
        moving_list: The joints that carry geometry, in the order of every
            (..., M, 4, 4) placement array; the other index arrays of the
            hot paths (``moving_geoms``, ``bound_points``, ...) are built
            and explained in ``_init_fast_paths``.
    """

    def __init__(self, robot: Robot, obstacles: list[Obstacle], convex_hulls: bool = True):
        self.robot = robot
        self.model = robot.model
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
        robot_part = _robot_part(robot, self.opt_model, self.num_robot_geometries, convex_hulls)
        names = [g.name for g in self.exact_model.geometryObjects]
        self._names = names
        nr = self.num_robot_geometries
        obstacle_columns = _obstacle_columns(robot, names[:nr], obstacles)
        self.skipped_obstacle_pairs = {
            (names[a], obstacle.name): OBSTACLE_TOUCH_LINK
            for a in range(nr)
            for obstacle in obstacles
            if robot.geometry_link(names[a]) in (obstacle.touch_links or ())
        }
        pairs = [
            (a, b)
            for a in range(nr)
            for b in [*robot_part.self_partners[a], *(nr + i for i in obstacle_columns[a])]
        ]
        self.pairs = np.array(pairs, dtype=int).reshape(-1, 2)
        # One call per model: the map's upper triangle, row by row, is the
        # pairs' order (a, then b ascending).
        active = np.zeros((len(names), len(names)), dtype=bool)
        active[self.pairs[:, 0], self.pairs[:, 1]] = True
        for target in (self.exact_model, self.opt_model):
            target.setCollisionPairs(active, True)
        self.parent_joint = np.array(
            [g.parentJoint for g in self.opt_model.geometryObjects], dtype=int
        )
        self.support_mask = robot_part.support_mask
        # Bounding spheres in each geometry's frame, for culling far pairs.
        centres, radii = list(robot_part.local_centres), list(robot_part.radii)
        for geom in list(self.opt_model.geometryObjects)[nr:]:
            centre, radius = _bounding_sphere(geom.geometry)
            centres.append(centre)
            radii.append(radius)
        self.local_centres = np.array(centres).reshape(-1, 3)
        self.radii = np.array(radii)
        self.pair_radius = self.radii[self.pairs[:, 0]] + self.radii[self.pairs[:, 1]]
        # Sphere centres in the parent joint's frame (robot) or the world (obstacles).
        geoms = list(self.opt_model.geometryObjects)
        self.centres_in_joint = np.array(
            [g.placement.act(c) for g, c in zip(geoms, self.local_centres, strict=True)]
        ).reshape(-1, 3)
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
        # Obstacles do not move: their columns of the levers are zero.
        self.lever = np.zeros((self.model.nv, len(geoms)))
        self.lever[:, :nr] = robot_part.lever
        # A joint that moves both bodies of a pair moves them as one rigid
        # body, which leaves their distance unchanged: only the joints on one
        # body's chain and not the other's count (for obstacle pairs, every
        # joint of the link's chain: obstacles do not move).
        mask_a = self.support_mask[self.parent_joint[self.pairs[:, 0]]].T  # (nv, P)
        mask_b = self.support_mask[self.parent_joint[self.pairs[:, 1]]].T
        self.pair_lever = self.lever[:, self.pairs[:, 0]] * (mask_a * (1.0 - mask_b)) + self.lever[
            :, self.pairs[:, 1]
        ] * (mask_b * (1.0 - mask_a))
        # Pairs whose exact geometry differs from the optimiser's (a mesh
        # replaced by its hull): only these need a BVH query near contact.
        is_mesh = np.array(
            [isinstance(g.geometry, coal.BVHModelBase) for g in self.exact_model.geometryObjects],
            dtype=bool,
        )
        self.pair_has_mesh = is_mesh[self.pairs[:, 0]] | is_mesh[self.pairs[:, 1]]
        self._init_fast_paths()
        self.build_batch()
        # Kinematics of whole batches in one C++ call when that extension is
        # built (varplan_pin.kinematics.kernel); the same placements and Jacobians.
        self.kernel = kernel_for(robot)

    def build_batch(self) -> None:
        """(Re)build the batched Coal queries, with every pair's warm start cleared.

        The optimiser's distance queries run in one C++ call per batch when the
        extension is built (varplan_pin.geometry.batch_distance); same queries,
        same answers. Each pair starts its GJK from its last separating
        direction, so a new batch is what makes a query independent of the
        ones before it.
        """
        robot = self.robot
        self.batch = batch_for(
            self.opt_model,
            self.pairs,
            GJK_TOLERANCE,
            EPA_TOLERANCE,
            shape_cache=robot.batch_shape_cache,
            cached_count=self.num_robot_geometries,
            exact_model=self.exact_model,
        )
        if self.batch is not None:
            slot = np.full(len(self.parent_joint), -1)
            slot[self.moving_geoms] = self.moving_slot
            obstacle = self.obstacle_pair
            self.batch.set_culling(
                slot,
                self.geometry_placements,
                np.where((slot >= 0)[:, None], self.centres_in_joint, self.static_centres),
                obstacle.astype(int),
                np.where(obstacle, self.radii[self.pairs[:, 0]], self.pair_radius),
                self.world_aabb_lo[self.pairs[:, 1]],
                self.world_aabb_hi[self.pairs[:, 1]],
            )

    def _init_fast_paths(self) -> None:
        """Index arrays for the per-call hot paths (:meth:`sphere_bounds` and the queries)."""
        parents = self.parent_joint
        self.moving_list = [int(j) for j in self.moving_joints]
        # Position of each moving geometry's parent among the moving joints.
        slot = np.zeros(self.model.njoints, dtype=int)
        slot[self.moving_joints] = np.arange(len(self.moving_joints))
        self.moving_geoms = np.flatnonzero(parents > 0)
        self.moving_slot = slot[parents[self.moving_geoms]]
        self.moving_centres = self.centres_in_joint[self.moving_geoms]
        # Fixed geometries' world centres, with the same arithmetic as the
        # moving ones (identity rotation, zero translation) so bounds match bit for bit.
        fixed = parents == 0
        count = int(fixed.sum())
        self.static_centres = self.centres_in_joint.copy()
        self.static_centres[fixed] = np.einsum(
            "gij,gj->gi", np.tile(np.eye(3), (count, 1, 1)), self.centres_in_joint[fixed]
        ) + np.zeros((count, 3))
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        # Pair bounds are computed on one array: the self pairs' centre
        # differences, then the obstacle pairs' gaps to the AABBs.
        obs = self.obstacle_pair
        self.num_self = int(np.count_nonzero(~obs))
        self.bound_points = np.concatenate([a[~obs], b[~obs], a[obs]])
        self.bound_radius = np.concatenate([self.pair_radius[~obs], self.radii[a[obs]]])
        self.bound_order = np.argsort(np.concatenate([np.flatnonzero(~obs), np.flatnonzero(obs)]))
        self.obs_lo = self.world_aabb_lo[b[obs]]
        self.obs_hi = self.world_aabb_hi[b[obs]]
        # Pair activation maps for GeometryData.setActiveCollisionPairs (upper triangle).
        ngeoms = self.opt_model.ngeoms
        self.all_pairs_map = np.zeros((ngeoms, ngeoms), dtype=bool)
        self.all_pairs_map[a, b] = True
        # Support masks of each pair's two bodies, (2, P, nv), and the joints
        # between them (+1 on the second body's chain, -1 on the first's).
        self.pair_mask = self.support_mask[self.parent_joint[self.pairs.T]]
        self.pair_chain = np.ascontiguousarray(self.pair_mask[1] - self.pair_mask[0], dtype=float)
        # EPA occasionally returns garbage depths (seen: -1.8e308 on Panda
        # hulls): no overlap is deeper than the bounding spheres' diameters.
        self.pair_floor = np.ascontiguousarray(-2.0 * self.pair_radius, dtype=float)
        self.any_disabled = any(g.disableCollision for g in self.opt_model.geometryObjects)
        # Geometry placements in their parent joint's frame (the world for
        # obstacles), homogeneous (G, 4, 4), for the batched queries.
        self.geometry_placements = np.array(
            [g.placement.homogeneous for g in self.opt_model.geometryObjects]
        ).reshape(-1, 4, 4)

    @property
    def skipped_pairs(self) -> dict[tuple[str, str], str]:
        """Every pair not checked, with its reason: the robot's own
        (:attr:`Robot.skipped_pairs <varplan_pin.robots.robot.Robot.skipped_pairs>`,
        sorted name pairs) and the robot-obstacle pairs of the obstacles'
        ``touch_links`` (``(robot geometry, obstacle)``)."""
        return {**self.robot.skipped_pairs, **self.skipped_obstacle_pairs}

    @cached_property
    def pair_info(self) -> list[PairInfo]:
        """Names of each pair's geometries, (P,) (built on first use: error messages)."""
        names, nr = self._names, self.num_robot_geometries
        return [PairInfo(names[a], names[b], b < nr) for a, b in self.pairs.tolist()]

    @property
    def num_pairs(self) -> int:
        """Number of checked pairs ``P``."""
        return len(self.pairs)

    @property
    def distance_queries(self) -> str:
        """Who answers the optimiser's queries: ``"c++ batch"`` or ``"python loop"``."""
        return "c++ batch" if self.batch is not None else "python loop"

    def sphere_centres(self, placements: np.ndarray) -> np.ndarray:
        """World centres [m] of the bounding spheres from the moving joints' placements.

        Args:
            placements: Homogeneous placements of :attr:`moving_list`'s joints,
                (S, M, 4, 4) for S samples or (M, 4, 4) for one.

        Returns:
            Centres of shape (S, G, 3), or (G, 3) for one sample.
        """
        if placements.ndim == 3:
            centres = self.static_centres.copy()
            subscripts = "gij,gj->gi"
        else:
            centres = np.empty((len(placements), *self.static_centres.shape))
            centres[...] = self.static_centres
            subscripts = "sgij,gj->sgi"
        moving = placements.take(self.moving_slot, axis=-3)
        # Fixed subscripts and memory layout, so that the sums always round the same way.
        rotations = np.ascontiguousarray(moving[..., :3, :3])
        centres[..., self.moving_geoms, :] = (
            np.einsum(subscripts, rotations, self.moving_centres) + moving[..., :3, 3]
        )
        return centres

    def sphere_bounds(self, centres: np.ndarray) -> np.ndarray:
        """Sphere (or sphere / obstacle AABB) lower bounds of every pair, (..., P) [m].

        Args:
            centres: Sphere centres from :meth:`sphere_centres`, (..., G, 3) [m].
        """
        ns = self.num_self
        ends = centres.take(self.bound_points, axis=-2)
        vectors = np.empty((*centres.shape[:-2], len(self.bound_radius), 3))
        np.subtract(ends[..., :ns, :], ends[..., ns : 2 * ns, :], out=vectors[..., :ns, :])
        # Sphere of the robot geometry against the obstacle's world AABB. The
        # gap max(lo - c, 0) + max(c - hi, 0) equals max(lo - c, c - hi, 0)
        # exactly (lo <= hi: at most one term is positive), in fewer passes.
        c, gap = ends[..., 2 * ns :, :], vectors[..., ns:, :]
        np.subtract(self.obs_lo, c, out=gap)
        np.maximum(gap, c - self.obs_hi, out=gap)
        np.maximum(gap, 0.0, out=gap)
        bounds = norm3(vectors)
        bounds -= self.bound_radius
        return bounds.take(self.bound_order, axis=-1)
