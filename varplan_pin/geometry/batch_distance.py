"""Batched Coal distance queries, through the optional C++ extension.

:meth:`CollisionWorld.distances <varplan_pin.geometry.world.CollisionWorld.distances>`
asks Coal for the distances of a few hundred (sample, pair) combinations per
optimiser evaluation. From Python that is one ``computeDistances`` call per
sample and one attribute read per pair result, and the loop costs more than
the queries themselves. The extension ``varplan_pin.geometry._coal_batch`` (built from
``_coal_batch.cpp`` at install time) runs the same queries, one
``coal::ComputeDistance`` per pair as Pinocchio keeps them, over the whole
batch in one call.

The extension is optional: :func:`batch_for` returns None, and the caller
keeps its Python loop, when it was not built, when it was built against
another Coal version than the one installed, when a shape has no equivalent
here (meshes, height fields, octrees), or when the environment variable
``VARPLAN_PURE_PYTHON`` is set to a non-empty value other than ``0``.
"""

from __future__ import annotations

import warnings

import coal  # loads libcoal.so, which the extension links against
import numpy as np
import pinocchio as pin

from varplan_pin.core.extensions import DISABLE_VARIABLE, pure_python  # noqa: F401 (re-exported)

try:
    from varplan_pin.geometry import _coal_batch
except ImportError:  # not built (no compiler at install time)
    _coal_batch = None


def available() -> bool:
    """True if the extension is built for the installed Coal and not disabled."""
    if _coal_batch is None or pure_python():
        return False
    if _coal_batch.COAL_VERSION != coal.__version__:
        warnings.warn(
            f"varplan_pin.geometry._coal_batch was built against Coal {_coal_batch.COAL_VERSION} "
            f"but Coal {coal.__version__} is installed; using the Python loop "
            "(reinstall varplan_pin to rebuild the extension)",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    return True


def _add_shape(batch, shape: coal.CollisionGeometry) -> bool:
    """Adds ``shape`` to ``batch``; False if the extension has no equivalent."""
    if isinstance(shape, coal.Box):
        batch.add_box(*np.asarray(shape.halfSide, dtype=float))
    elif isinstance(shape, coal.Sphere):
        batch.add_sphere(float(shape.radius))
    elif isinstance(shape, coal.Capsule):
        batch.add_capsule(float(shape.radius), float(shape.halfLength))
    elif isinstance(shape, coal.Cylinder):
        batch.add_cylinder(float(shape.radius), float(shape.halfLength))
    elif isinstance(shape, coal.ConvexBase):
        # Rebuilt by qhull from the hull's own vertices: the same hull.
        batch.add_convex_hull(np.asarray(shape.points(), dtype=float).reshape(-1, 3))
    else:
        return False
    return True


def _mesh_arrays(mesh: coal.BVHModelBase) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) [m] and triangles (T, 3) of a Coal mesh."""
    vertices = np.asarray(mesh.vertices(), dtype=float).reshape(-1, 3)
    triangles = np.empty((mesh.num_tris, 3), dtype=np.int64)
    for i in range(mesh.num_tris):
        t = mesh.tri_indices(i)
        triangles[i] = (t[0], t[1], t[2])
    return vertices, triangles


def batch_for(
    geometry_model: pin.GeometryModel,
    pairs: np.ndarray,
    gjk_tolerance: float,
    epa_tolerance: float,
    shape_cache: dict | None = None,
    cached_count: int = 0,
    exact_model: pin.GeometryModel | None = None,
):
    """A batch distance object for ``geometry_model``'s shapes and ``pairs``, or None.

    Args:
        geometry_model: Geometries, numbered as in the model.
        pairs: Pair ``k`` is ``(pairs[k, 0], pairs[k, 1])``, geometry indices (P, 2).
        gjk_tolerance: Coal's GJK tolerance for every query.
        epa_tolerance: Coal's EPA tolerance for every query.
        shape_cache: Optional mapping kept by the caller across calls (per
            robot): the shapes of the first ``cached_count`` geometries (the
            robot's) are kept in it and taken from it when the name and
            Coal object are the same, instead of being built again (a qhull
            run per hull). Obstacles are never cached: each
            scene brings its own.
        cached_count: How many leading geometries ``shape_cache`` serves.
        exact_model: The exact geometries of ``geometry_model``'s (same
            numbering), whose triangle meshes stand behind the convex hulls
            of ``geometry_model``: ``first_collision(joints, exact=True)``
            confirms hull collisions on them.

    Returns:
        An object whose ``distances(placements, sample, pair)`` takes the
        geometries' world placements (S, G, 4, 4) and the (sample, pair)
        combinations to evaluate (K,), (K,), and returns the signed distances
        (K,) [m], unit normals from the first body to the second (K, 3) and
        witness points on the first body (K, 3) [m] in the world frame; None
        when :func:`available` is False or a shape is unsupported.
    """
    if not available():
        return None
    batch = _coal_batch.BatchDistance(gjk_tolerance, epa_tolerance)
    for index, geom in enumerate(geometry_model.geometryObjects):
        cacheable = shape_cache is not None and index < cached_count
        key = (geom.name, id(geom.geometry))
        cached = shape_cache.get(key) if cacheable else None
        # The cached entry keeps the Coal object alive, so its id stays its own.
        if cached is not None and cached[0] is geom.geometry:
            batch.add_shape_of(cached[1], cached[2])
            continue
        if not _add_shape(batch, geom.geometry):
            return None
        exact = None if exact_model is None else exact_model.geometryObjects[index].geometry
        if isinstance(exact, coal.BVHModelBase) and exact is not geom.geometry:
            vertices, triangles = _mesh_arrays(exact)
            batch.set_exact_mesh(batch.num_shapes - 1, vertices, triangles)
        if cacheable:
            shape_cache[key] = (geom.geometry, batch, batch.num_shapes - 1)
    for a, b in np.asarray(pairs, dtype=int).reshape(-1, 2):
        batch.add_pair(int(a), int(b))
    return batch
