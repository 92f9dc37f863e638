"""The paper's proximity / infringement measure ``d(q)`` (Sec. 3), with gradients.

Per configuration ``q`` the measure is one scalar:

* **no collision** (every checked pair has a signed distance >= 0)::

      d = sum_j ds_j / L_j

  ``ds_j`` [m] is the smallest distance from robot collision geometry ``j`` to
  the obstacles and to the other links it is checked against, ``L_j`` [m] its
  length (``robot.link_lengths``). ``d > 0`` unless a link touches something.
  Its gradient is ``sum_j grad(ds_j) / L_j``, the gradient of each link's
  minimising pair (Coal witness points, see :mod:`varplan_pin.geometry.world`).

* **collision** (some pair's signed distance < 0)::

      d = - sum_j r(V_coll_j / V_total_j)

  with ``r`` a regularised cube root (below). Each link is treated as a box
  (a ``coal.Box`` exactly, any other shape by its local AABB) and divided into
  ``axial_cells`` cells along its longest side and ``transverse_cells`` along
  the other two. A cell with ``n`` of its 8 vertices inside an obstacle (or
  inside another link's box, for self-collision pairs) counts ``n / 8`` of its
  volume (paper, Sec. 3.3). Since all cells of a link have the same volume,
  ``V_coll / V_total = sum_k c_k w_k`` over the lattice vertices ``k``, with
  ``c_k = (number of cells sharing vertex k) / (8 * number of cells)``
  (``sum_k c_k = 1``) and ``w_k`` the vertex's inside-indicator.

Smoothing (what makes the collision branch differentiable)
-----------------------------------------------------------
The paper's ``w_k`` is 0 or 1, so ``V_coll`` is piecewise constant in ``q``.
Here ``w_k = w(phi_k)``, where ``phi_k`` [m] is the vertex's signed penetration
depth into the union of the bodies its link is checked against (``phi > 0``
inside; ``phi = max_b (-sdf_b(x_k))``, exact signed distance functions for
boxes, spheres, cylinders and capsules; for triangle meshes the unsigned
distance to the surface signed by the winding number), and::

    w(phi) = S(1/2 + phi / h),   S(t) = 3 t^2 - 2 t^3 on [0, 1], 0 below, 1 above

a C^1 smoothstep across a band of width ``h = band * (largest cell edge of the
link)`` [m] centred on the obstacle's surface. (With ``band >= 1`` a face
parallel to a lattice plane always has some vertex layer within its band, so
the smoothed volume has no flat stretches between vertex layers.) ``w - 1/2`` is odd in ``phi``,
so the band is a symmetric mollification of the step: vertices deeper than
``h / 2`` count fully, vertices farther than ``h / 2`` outside not at all,
and as ``h -> 0`` (``band = 0`` gives it exactly) ``w`` becomes the paper's
indicator (1 inside, 0 outside, 1/2 exactly on the surface), i.e. the paper's
``n / 8`` count. With ``band > 0`` a link whose vertices lie just outside an
obstacle (within ``h / 2``) already shows a small infringement; this only
matters in the collision branch, which is only entered when a pair penetrates.

``d V / d q = sum_k c_k w'(phi_k) d phi_k / d q`` with
``d phi_k / d q = grad phi_k^T (J_link(x_k) - J_body(x_k))``: the Jacobians of
the point ``x_k`` fixed on its link and of the same point fixed on the other
body (zero for a fixed obstacle), from Pinocchio's joint Jacobians. The
gradient is exact for the smoothed measure wherever the maximising body and
the closest feature of its surface do not switch (the measure is piecewise
smooth).

Cube root: ``cbrt`` has an infinite slope at 0. The measure uses::

    r(v) = (cbrt(v + eps) - cbrt(eps)) / (cbrt(1 + eps) - cbrt(eps))

which keeps ``r(0) = 0`` and ``r(1) = 1`` (a link fully inside counts -1) and
has the finite slope ``1 / (3 eps^(2/3) (cbrt(1 + eps) - cbrt(eps)))`` at 0;
``|r(v) - cbrt(v)| < 1.1 cbrt(eps)`` (0.011 for the default ``eps = 1e-6``).

Properties of the paper's measure kept here: it is 0 (not negative) in a
collision where no lattice vertex is near the penetration (an obstacle corner
poking a link face between vertices), and it jumps at the onset of collision
(from ``sum_j ds_j / L_j > 0`` to about 0). Beyond the paper,
``depth_weight > 0`` adds ``depth_weight * sum_j min(0, ds_j) / L_j``
(Coal's penetration depth, negative) in the collision branch so that ``d < 0``
whenever a pair penetrates; the default 0 is the paper's measure.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from varplan_pin.geometry.world import CollisionWorld

# Points x triangles handled per numpy block in the mesh queries (memory bound).
_MESH_BLOCK = 200_000


# ------------------------------------------------------------------ helpers
def _safe_normalise(v: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors of the rows of ``v`` and their norms; ``fallback`` for zero rows."""
    norm = np.linalg.norm(v, axis=-1)
    unit = np.where(norm[..., None] > 1e-15, v / np.maximum(norm, 1e-300)[..., None], fallback)
    return unit, norm


def _sign(x: np.ndarray) -> np.ndarray:
    """Sign with +1 at 0 (a direction is needed on symmetry planes)."""
    return np.where(x >= 0.0, 1.0, -1.0)


def box_sdf(p: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance to an axis-aligned box centred at the origin and its gradient.

    Args:
        p: Points in the box frame, shape (K, 3) [m].
        half: Half extents, shape (3,) [m].

    Returns:
        ``(sdf, grad)``: shapes (K,) [m] (negative inside) and (K, 3) (unit).
    """
    s = _sign(p)
    q = np.abs(p) - half
    out = np.maximum(q, 0.0)
    out_unit, out_norm = _safe_normalise(out, np.zeros(3))
    k = np.argmax(q, axis=1)
    inside_val = np.minimum(q[np.arange(len(q)), k], 0.0)
    inside_grad = np.zeros_like(p)
    inside_grad[np.arange(len(q)), k] = 1.0
    outside = out_norm > 0.0
    grad = np.where(outside[:, None], out_unit, inside_grad) * s
    return out_norm + inside_val, grad


def sphere_sdf(p: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance to a sphere of ``radius`` [m] at the origin and its gradient."""
    unit, norm = _safe_normalise(p, np.array([1.0, 0.0, 0.0]))
    return norm - radius, unit


def cylinder_sdf(p: np.ndarray, radius: float, half_length: float) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance to a z-axis cylinder (``radius``, ``half_length`` [m]), gradient."""
    radial = np.column_stack([p[:, 0], p[:, 1], np.zeros(len(p))])
    u_rho, rho = _safe_normalise(radial, np.array([1.0, 0.0, 0.0]))
    e_z = np.zeros_like(p)
    e_z[:, 2] = _sign(p[:, 2])
    dx, dz = rho - radius, np.abs(p[:, 2]) - half_length
    ox, oz = np.maximum(dx, 0.0), np.maximum(dz, 0.0)
    out_norm = np.hypot(ox, oz)
    outside = out_norm > 0.0
    safe = np.where(outside, out_norm, 1.0)
    grad_out = (ox / safe)[:, None] * u_rho + (oz / safe)[:, None] * e_z
    grad_in = np.where((dx > dz)[:, None], u_rho, e_z)
    sdf = np.where(outside, out_norm, np.maximum(dx, dz))
    return sdf, np.where(outside[:, None], grad_out, grad_in)


def capsule_sdf(p: np.ndarray, radius: float, half_length: float) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance to a z-axis capsule (``half_length`` excludes the caps), gradient."""
    axis_point = np.zeros_like(p)
    axis_point[:, 2] = np.clip(p[:, 2], -half_length, half_length)
    unit, norm = _safe_normalise(p - axis_point, np.array([1.0, 0.0, 0.0]))
    return norm - radius, unit


def mesh_arrays(geometry: coal.BVHModelBase) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) [m] and triangle indices (T, 3) of a Coal BVH mesh."""
    vertices = np.array(geometry.vertices(), dtype=float).reshape(-1, 3)
    triangles = np.empty((geometry.num_tris, 3), dtype=int)
    for i in range(geometry.num_tris):
        tri = geometry.tri_indices(i)
        triangles[i] = (tri[0], tri[1], tri[2])
    return vertices, triangles


def winding_numbers(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Generalised winding number of a triangle mesh at ``points`` (sum of solid angles).

    The paper's point-in-polyhedron test (Sec. 3.3, Nordbeck and Rystedt): the
    signed solid angles subtended by the faces sum to ``+-4 pi`` inside a closed
    mesh and to 0 outside. Each triangle's solid angle uses Van Oosterom and
    Strackee's formula ``tan(Omega / 2) = a . (b x c) / (|a||b||c| + (a . b)|c|
    + (a . c)|b| + (b . c)|a|)``, with ``a, b, c`` its vertices relative to the point.

    Args:
        points: Query points, shape (K, 3) [m], in the mesh frame.
        vertices: Mesh vertices, shape (V, 3) [m].
        triangles: Vertex indices, shape (T, 3).

    Returns:
        Winding numbers, shape (K,): about +-1 inside, about 0 outside.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    tri = vertices[triangles]  # (T, 3, 3)
    out = np.empty(len(points))
    block = max(1, _MESH_BLOCK // max(1, len(tri)))
    for start in range(0, len(points), block):
        p = points[start : start + block, None, None, :]
        rel = tri[None] - p  # (k, T, 3, 3)
        a, b, c = rel[:, :, 0], rel[:, :, 1], rel[:, :, 2]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("ktx,ktx->kt", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ktx,ktx->kt", a, b) * lc
            + np.einsum("ktx,ktx->kt", a, c) * lb
            + np.einsum("ktx,ktx->kt", b, c) * la
        )
        out[start : start + block] = 2.0 * np.arctan2(num, den).sum(axis=1) / (4.0 * np.pi)
    return out


def points_in_mesh(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """True for points inside a closed triangle mesh (``|winding number| > 1/2``)."""
    return np.abs(winding_numbers(points, vertices, triangles)) > 0.5


def _closest_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Closest points on segments ``a b`` (broadcast, last axis 3) to ``p``."""
    ab = b - a
    t = np.einsum("...x,...x->...", p - a, ab) / np.maximum(
        np.einsum("...x,...x->...", ab, ab), 1e-300
    )
    return a + np.clip(t, 0.0, 1.0)[..., None] * ab


def closest_points_on_mesh(
    points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unsigned distance [m] of ``points`` (K, 3) to a triangle mesh and the closest points.

    Brute force over points x triangles (numpy blocks): the closest point of a
    triangle is the projection onto its plane if that falls inside it, else
    the closest point on one of its edges.
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    tri = vertices[triangles]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    normal = np.cross(b - a, c - a)
    area2 = np.linalg.norm(normal, axis=1)
    valid = area2 > 1e-14
    unit_n = normal / np.where(valid, area2, 1.0)[:, None]
    dist = np.empty(len(points))
    closest = np.empty_like(points)
    block = max(1, _MESH_BLOCK // max(1, len(tri)))
    for start in range(0, len(points), block):
        p = points[start : start + block, None, :]  # (k, 1, 3)
        height = np.einsum("ktx,tx->kt", p - a, unit_n)
        proj = p - height[..., None] * unit_n
        inside = valid[None]
        for u, v in ((a, b), (b, c), (c, a)):
            inside = inside & (np.einsum("ktx,tx->kt", np.cross(v - u, proj - u), unit_n) >= 0.0)
        best = np.where(inside[..., None], proj, _closest_on_segments(p, a, b))
        best_d2 = np.einsum("ktx,ktx->kt", best - p, best - p)
        for u, v in ((b, c), (c, a)):
            cand = _closest_on_segments(p, u, v)
            d2 = np.einsum("ktx,ktx->kt", cand - p, cand - p)
            take = (d2 < best_d2) & ~inside
            best = np.where(take[..., None], cand, best)
            best_d2 = np.where(take, d2, best_d2)
        k = np.argmin(best_d2, axis=1)
        rows = np.arange(len(k))
        dist[start : start + block] = np.sqrt(best_d2[rows, k])
        closest[start : start + block] = best[rows, k]
    return dist, closest


def mesh_sdf(
    p: np.ndarray, vertices: np.ndarray, triangles: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance to a closed mesh (winding-number sign, negative inside), gradient.

    The mesh must be closed (watertight) for the sign to mean anything.
    """
    dist, closest = closest_points_on_mesh(p, vertices, triangles)
    sign = np.where(points_in_mesh(p, vertices, triangles), -1.0, 1.0)
    # grad |x - c| = (x - c) / |x - c|; on the surface itself the direction is
    # undefined (a measure-zero set), zero is used there.
    unit, _ = _safe_normalise(p - closest, np.zeros(3))
    return sign * dist, sign[:, None] * unit


# -------------------------------------------------------------- the measure
@dataclass
class _Body:
    """Something lattice vertices are tested against: an obstacle or a link's box."""

    geometry_index: int  # index in the world's geometry models
    kind: str  # box, sphere, cylinder, capsule, mesh
    params: tuple  # shape parameters for the SDF
    centre: np.ndarray  # shape centre in the geometry frame [m] (link AABB boxes)
    aabb_lo: np.ndarray  # local AABB around the shape (in the centred frame) [m]
    aabb_hi: np.ndarray
    vertex_index: np.ndarray  # lattice vertices (all links concatenated) tested against it


def _shape_body(geometry_index: int, shape: coal.CollisionGeometry) -> _Body:
    """A body for an obstacle's Coal shape (exact SDF where one is implemented)."""
    zero = np.zeros(3)
    if isinstance(shape, coal.Box):
        kind, params = "box", (np.array(shape.halfSide, dtype=float),)
    elif isinstance(shape, coal.Sphere):
        kind, params = "sphere", (float(shape.radius),)
    elif isinstance(shape, coal.Capsule):
        kind, params = "capsule", (float(shape.radius), float(shape.halfLength))
    elif isinstance(shape, coal.Cylinder):
        kind, params = "cylinder", (float(shape.radius), float(shape.halfLength))
    elif isinstance(shape, coal.BVHModelBase):
        kind, params = "mesh", mesh_arrays(shape)
    else:
        raise NotImplementedError(
            f"the paper measure has no point-in-obstacle test for {type(shape).__name__}"
        )
    shape.computeLocalAABB()
    lo, hi = np.array(shape.aabb_local.min_), np.array(shape.aabb_local.max_)
    return _Body(geometry_index, kind, params, zero, lo, hi, np.zeros(0, dtype=int))


def _link_box(shape: coal.CollisionGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half extents [m] of a link's box, in the geometry frame."""
    if isinstance(shape, coal.Box):
        return np.zeros(3), np.array(shape.halfSide, dtype=float)
    shape.computeLocalAABB()
    lo, hi = np.array(shape.aabb_local.min_), np.array(shape.aabb_local.max_)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def _smoothstep(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``S(t) = 3 t^2 - 2 t^3`` clipped to [0, 1] and ``dS/dt``."""
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t), 6.0 * t * (1.0 - t)


class PaperMeasure:
    """The paper's proximity / infringement measure ``d(q)`` on a collision world.

    See the module docstring for the formulas and the smoothing.

    Args:
        world: Robot against obstacles; its pairs decide which links are
            checked against which bodies.
        axial_cells: Cells along each link box's longest side.
        transverse_cells: Cells along each of the other two sides.
        band: Width of the soft inside-indicator, as a fraction of the
            link's largest cell edge; 0 gives the paper's hard vertex count
            (and no gradient from the volume term).
        cbrt_eps: Regularisation ``eps`` of the cube root (dimensionless volume fraction).
        depth_weight: Weight of the penetration-depth term added in collision
            (beyond the paper; 0 = the paper's measure).
    """

    def __init__(
        self,
        world: CollisionWorld,
        axial_cells: int = 8,
        transverse_cells: int = 3,
        band: float = 1.0,
        cbrt_eps: float = 1e-6,
        depth_weight: float = 0.0,
    ):
        if axial_cells < 1 or transverse_cells < 1:
            raise ValueError("axial_cells and transverse_cells must be >= 1")
        if band < 0 or cbrt_eps <= 0 or depth_weight < 0:
            raise ValueError("band and depth_weight must be >= 0 and cbrt_eps > 0")
        self.world = world
        self.axial_cells, self.transverse_cells = int(axial_cells), int(transverse_cells)
        self.band, self.cbrt_eps, self.depth_weight = float(band), float(cbrt_eps), depth_weight
        # Own Pinocchio data: world.data is used by world.distances in between.
        self._data = world.model.createData()
        self._gdata = pin.GeometryData(world.exact_model)
        nr = world.num_robot_geometries
        self.num_links = nr
        geoms = list(world.exact_model.geometryObjects)
        self.link_names = [g.name for g in geoms[:nr]]
        self.lengths = np.empty(nr)
        lattices, coeffs, self.box_centres, self.box_halves, bands = [], [], [], [], []
        for j, geom in enumerate(geoms[:nr]):
            centre, half = _link_box(geom.geometry)
            half = np.maximum(half, 1e-9)  # flat shapes: keep the lattice finite
            length = world.robot.link_lengths.get(geom.name, float(2.0 * half.max()))
            self.lengths[j] = max(length, 1e-9)
            lattice, coeff, cell = self._lattice(centre, half)
            lattices.append(lattice)
            coeffs.append(coeff)
            self.box_centres.append(centre)
            self.box_halves.append(half)
            bands.append(np.full(len(lattice), self.band * cell.max()))
        self.lattice_local = lattices
        self.vertex_coeff = np.concatenate(coeffs)
        self.vertex_band = np.concatenate(bands)
        sizes = np.array([len(x) for x in lattices])
        self.vertex_offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.vertex_link = np.repeat(np.arange(nr), sizes)
        self.num_vertices = int(sizes.sum())

        # Bodies: each obstacle once, and each link's box once, with the
        # lattice vertices of the links paired with it.
        pairs = world.pairs
        tested: dict[int, list[int]] = {}
        for a, b in pairs:
            tested.setdefault(int(b), []).append(int(a))
            if b < nr:  # self-collision pair: each link's cells against the other's box
                tested.setdefault(int(a), []).append(int(b))
        self.bodies: list[_Body] = []
        for index in sorted(tested):
            if index < nr:
                centre, half = self.box_centres[index], self.box_halves[index]
                body = _Body(index, "box", (half,), centre, -half, half, np.zeros(0, dtype=int))
            else:
                body = _shape_body(index, geoms[index].geometry)
            links = sorted(set(tested[index]))
            body.vertex_index = np.concatenate(
                [self.vertex_offsets[j] + np.arange(sizes[j]) for j in links]
            )
            self.bodies.append(body)
        # Link x pair incidence, for each link's minimising pair (free branch).
        self.link_pairs = np.zeros((nr, len(pairs)), dtype=bool)
        for k, (a, b) in enumerate(pairs):
            self.link_pairs[a, k] = True
            if b < nr:
                self.link_pairs[b, k] = True
        self.checked_links = self.link_pairs.any(axis=1)
        e3 = np.cbrt(self.cbrt_eps)
        self._cbrt_scale = 1.0 / (np.cbrt(1.0 + self.cbrt_eps) - e3)

    # ------------------------------------------------------------- lattice
    def _lattice(
        self, centre: np.ndarray, half: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell vertices (M, 3) of a box, their volume coefficients (M,) and cell edges (3,).

        Coefficient of a vertex = (cells sharing it) / (8 * cells): a cell with
        ``n`` vertices inside then contributes ``n / 8`` of its volume.
        """
        counts = np.full(3, self.transverse_cells)
        counts[int(np.argmax(half))] = self.axial_cells
        axes, shares = [], []
        for k in range(3):
            axes.append(np.linspace(centre[k] - half[k], centre[k] + half[k], counts[k] + 1))
            share = np.full(counts[k] + 1, 2.0)
            share[[0, -1]] = 1.0
            shares.append(share)
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        share = np.einsum("i,j,k->ijk", *shares).ravel()
        return grid, share / (8.0 * counts.prod()), 2.0 * half / counts

    def _cbrt(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Regularised cube root ``r(v)`` and ``dr/dv`` (module docstring)."""
        root = np.cbrt(v + self.cbrt_eps)
        value = (root - np.cbrt(self.cbrt_eps)) * self._cbrt_scale
        return value, self._cbrt_scale / (3.0 * root * root)

    # ------------------------------------------------------- penetrations
    def _penetrations(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Lattice vertices in the world and their penetration into the paired bodies.

        Returns:
            ``(x, phi, grad, body_joint)``: world vertices (M, 3) [m], depth
            ``phi`` (M,) [m] (``-inf`` where nothing is within reach), its
            gradient in ``x`` (M, 3), and the parent joint of the maximising
            body (M,) (0 for fixed obstacles).
        """
        w, data, gdata = self.world, self._data, self._gdata
        pin.computeJointJacobians(w.model, data, q)
        pin.updateGeometryPlacements(w.model, data, w.exact_model, gdata)
        placements = [
            (np.array(gdata.oMg[i].rotation), np.array(gdata.oMg[i].translation))
            for i in range(len(gdata.oMg))
        ]
        x = np.empty((self.num_vertices, 3))
        for j, lattice in enumerate(self.lattice_local):
            rot, trans = placements[j]
            x[self.vertex_offsets[j] : self.vertex_offsets[j] + len(lattice)] = (
                lattice @ rot.T + trans
            )
        phi = np.full(self.num_vertices, -np.inf)
        grad = np.zeros((self.num_vertices, 3))
        body_joint = np.zeros(self.num_vertices, dtype=int)
        for body in self.bodies:
            rot, trans = placements[body.geometry_index]
            idx = body.vertex_index
            local = (x[idx] - trans) @ rot - body.centre
            # Vertices farther than half a band from the shape's AABB have w = 0
            # whatever the shape: skip the (possibly expensive) SDF for them.
            reach = 0.5 * self.vertex_band[idx]
            near = np.all(
                (local >= body.aabb_lo - reach[:, None]) & (local <= body.aabb_hi + reach[:, None]),
                axis=1,
            )
            if not near.any():
                continue
            idx, local = idx[near], local[near]
            sdf, g_local = self._sdf(body, local)
            depth = -sdf
            better = depth > phi[idx]
            idx = idx[better]
            phi[idx] = depth[better]
            grad[idx] = -(g_local[better] @ rot.T)
            body_joint[idx] = w.parent_joint[body.geometry_index]
        return x, phi, grad, body_joint

    @staticmethod
    def _sdf(body: _Body, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if body.kind == "box":
            return box_sdf(p, *body.params)
        if body.kind == "sphere":
            return sphere_sdf(p, *body.params)
        if body.kind == "cylinder":
            return cylinder_sdf(p, *body.params)
        if body.kind == "capsule":
            return capsule_sdf(p, *body.params)
        return mesh_sdf(p, *body.params)

    def _indicator(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Soft inside-indicator ``w(phi)`` and ``dw/dphi`` [1/m] per vertex."""
        h = self.vertex_band
        if self.band == 0.0:
            hard = np.where(phi > 0.0, 1.0, np.where(phi == 0.0, 0.5, 0.0))
            return hard, np.zeros_like(phi)
        value, slope = _smoothstep(0.5 + phi / h)
        return value, slope / h

    def infringement_fractions(
        self, q: np.ndarray, gradient: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Estimated ``V_coll_j / V_total_j`` per link at ``q`` (and ``d/dq``).

        Args:
            q: Configuration, shape (N,) [rad or m].
            gradient: Also return the Jacobian, shape (links, N).

        Returns:
            Fractions, shape (links,), in [0, 1]; with ``gradient`` a tuple
            ``(fractions, jacobian)``.
        """
        q = np.asarray(q, dtype=float)
        x, phi, grad, body_joint = self._penetrations(q)
        weight, slope = self._indicator(phi)
        fractions = np.bincount(
            self.vertex_link, weights=self.vertex_coeff * weight, minlength=self.num_links
        )
        if not gradient:
            return fractions
        nv = self.world.model.nv
        jac = np.zeros((self.num_links, nv))
        k = np.flatnonzero(slope > 0.0)
        if k.size:
            # reshape: eigenpy returns a 6 x 1 matrix as a flat vector.
            big_j = np.asarray(self._data.J).reshape(6, nv)
            g = grad[k]
            # d(phi)/dq = g^T (v_link(x) - v_body(x)); a point's velocity from
            # the world Jacobian is J_lin + omega x x, restricted to its supports.
            row = g @ big_j[:3] + np.cross(x[k], g) @ big_j[3:]
            mask = self.world.support_mask
            row *= mask[self.world.parent_joint[self.vertex_link[k]]] - mask[body_joint[k]]
            row *= (self.vertex_coeff[k] * slope[k])[:, None]
            np.add.at(jac, self.vertex_link[k], row)
        return fractions, jac

    # ------------------------------------------------------------- measure
    def values_and_gradients(
        self, qs: np.ndarray, gradient: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The measure ``d`` at configurations ``qs`` and ``dd/dq``.

        Args:
            qs: Configurations, shape (S, N) [rad or m].
            gradient: Also return the gradients.

        Returns:
            ``(d, G)``: ``d`` of shape (S,) (dimensionless: [m] / [m] when
            free, volume fractions in collision), ``G`` of shape (S, N)
            (per [rad] or [m]) or None. With no checked pair at all ``d`` is
            ``+inf`` with zero gradient.
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        num_samples, nv = qs.shape
        values = np.full(num_samples, np.inf)
        grads = np.zeros((num_samples, nv)) if gradient else None
        if self.world.num_pairs == 0:
            return values, grads
        dist, dist_grad = self.world.distances(qs, activation_distance=np.inf, gradient=gradient)
        links = np.flatnonzero(self.checked_links)
        inv_len = 1.0 / self.lengths[links]
        for s in range(num_samples):
            # Each link's smallest distance and its minimising pair.
            per_link = np.where(self.link_pairs[links], dist[s][None, :], np.inf)
            arg = np.argmin(per_link, axis=1)
            ds = per_link[np.arange(len(links)), arg]
            if np.all(dist[s] >= 0.0):
                values[s] = float(ds @ inv_len)
                if gradient:
                    grads[s] = inv_len @ dist_grad[s][arg]
                continue
            result = self.infringement_fractions(qs[s], gradient=gradient)
            fractions, jac = result if gradient else (result, None)
            root, slope = self._cbrt(fractions)
            values[s] = -float(root.sum())
            if gradient:
                grads[s] = -(slope @ jac)
            if self.depth_weight > 0.0:
                pen = ds < 0.0
                values[s] += self.depth_weight * float(ds[pen] @ inv_len[pen])
                if gradient:
                    grads[s] += self.depth_weight * (inv_len[pen] @ dist_grad[s][arg[pen]])
        return values, grads

    def value(self, q: np.ndarray) -> float:
        """The measure ``d`` at one configuration ``q`` (N,) [rad or m]."""
        values, _ = self.values_and_gradients(np.asarray(q, dtype=float)[None], gradient=False)
        return float(values[0])
