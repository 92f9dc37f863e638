"""Triangle meshes for display: read once, simplified, shared.

What a page or a viewer draws of a geometry: its triangles in the
geometry's own frame (mesh scale applied), split into parts of one colour,
decimated towards ``max_faces`` triangles in all (quadric decimation, which
stops early on some non-manifold parts: those keep more), with normals that
are smooth within a part's faces and sharp across its creases.

Display only: nothing here touches the geometry the planner checks. A
visual mesh file is read with trimesh (which keeps the file's colours); the
Coal geometry Pinocchio loaded from the same file is the cross-check and the
fallback. Results are cached by file (path, size, modification time, scale)
or by the geometry's own triangles, so that drawing a robot again, or the
second arm of a robot built from the same files, reads and simplifies nothing.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

#: Triangles a geometry's display mesh is simplified to, all its parts together.
DISPLAY_FACES = 4000
#: Likewise for a ghost's (a semi-transparent copy drawn at each control point).
GHOST_FACES = 500
#: Faces meeting at a larger angle [rad] get their own normals (a visible edge).
CREASE_ANGLE = np.radians(35.0)
# The file read by trimesh and the geometry Pinocchio loaded must span the
# same box, to this fraction of its diagonal; else the file reading is not trusted.
BOUNDS_TOLERANCE = 0.02
_PRIMITIVE_SECTIONS = 32  # segments around a cylinder, cone or capsule
_CACHE_SIZE = 512


@dataclass(frozen=True)
class MeshPart:
    """One colour's triangles of a display mesh.

    Attributes:
        vertices: (V, 3) positions [m] in the geometry's frame (float32).
        faces: (F, 3) vertex indices (uint32).
        normals: (V, 3) unit vertex normals (float32).
        color: RGBA in [0, 1] given by the mesh file, or None (the geometry
            object's colour applies).
        key: Identifies the part's triangles: equal keys, equal triangles.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    color: tuple[float, float, float, float] | None
    key: str


_shape_cache: dict[tuple, tuple[MeshPart, ...]] = {}
# A file's parts and the box (lo, hi) of its triangles before simplification.
_file_cache: dict[tuple, tuple[tuple[MeshPart, ...], tuple[np.ndarray, np.ndarray] | None]] = {}


def _remember(cache: dict, key: tuple, value) -> None:
    if len(cache) >= _CACHE_SIZE:
        cache.pop(next(iter(cache)))  # the oldest entry
    cache[key] = value


def geometry_object_parts(
    geometry_object: pin.GeometryObject, max_faces: int = DISPLAY_FACES
) -> tuple[MeshPart, ...]:
    """The display mesh of a Pinocchio geometry object (its mesh file, else its shape).

    Args:
        geometry_object: A visual (or collision) geometry object.
        max_faces: Triangles to simplify to, all parts together.

    Returns:
        Its parts, in the geometry's frame; empty for a shape that cannot be
        drawn (a warning says which).
    """
    geometry = geometry_object.geometry
    path = Path(geometry_object.meshPath) if geometry_object.meshPath else None
    if not isinstance(geometry, coal.ShapeBase) and path is not None and path.is_file():
        scale = tuple(float(s) for s in np.asarray(geometry_object.meshScale).reshape(3))
        stat = path.stat()
        key = ("file", str(path.resolve()), stat.st_size, stat.st_mtime_ns, scale, max_faces)
        read = _file_cache.get(key)
        if read is None:
            read = _file_parts(path, np.array(scale), max_faces)
            _remember(_file_cache, key, read)
        parts, box = read
        if parts and _same_box(box, geometry):
            return parts
        if parts:
            warnings.warn(
                f"{path}: the mesh read for display does not span the box of the geometry "
                f"Pinocchio loaded; drawing that geometry instead (without the file's colours)",
                stacklevel=2,
            )
    return shape_parts(geometry, max_faces)


def shape_parts(geometry, max_faces: int = DISPLAY_FACES) -> tuple[MeshPart, ...]:
    """The display mesh of a Coal geometry: a primitive, a convex or a BVH mesh.

    Args:
        geometry: A ``coal.CollisionGeometry`` (meshes already scaled).
        max_faces: Triangles to simplify to.

    Returns:
        One part without colour, or none for an unsupported type (with a warning).
    """
    triangles = _shape_triangles(geometry)
    if triangles is None:
        warnings.warn(f"cannot draw a {type(geometry).__name__}; left out", stacklevel=2)
        return ()
    vertices, faces = triangles
    digest = hashlib.sha1(vertices.tobytes() + faces.tobytes()).hexdigest()
    key = (digest, max_faces)
    parts = _shape_cache.get(key)
    if parts is None:
        parts = _parts([(vertices, faces, None)], max_faces, digest)
        _remember(_shape_cache, key, parts)
    return parts


def _shape_triangles(geometry) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices (V, 3) [m], faces (F, 3)) of a Coal geometry, in its own frame."""
    import trimesh

    n = _PRIMITIVE_SECTIONS
    mesh = None
    if isinstance(geometry, coal.Box):
        mesh = trimesh.creation.box(extents=2.0 * np.asarray(geometry.halfSide))
    elif isinstance(geometry, coal.Sphere):
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=geometry.radius)
    elif isinstance(geometry, coal.Ellipsoid):
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        mesh.apply_scale(np.asarray(geometry.radii))
    elif isinstance(geometry, coal.Capsule):  # trimesh's height: between the two centres
        mesh = trimesh.creation.capsule(height=2.0 * geometry.halfLength, radius=geometry.radius)
    elif isinstance(geometry, coal.Cylinder):
        mesh = trimesh.creation.cylinder(
            radius=geometry.radius, height=2.0 * geometry.halfLength, sections=n
        )
    elif isinstance(geometry, coal.Cone):  # Coal's is centred; trimesh's base is at z = 0
        mesh = trimesh.creation.cone(
            radius=geometry.radius, height=2.0 * geometry.halfLength, sections=n
        )
        mesh.apply_translation([0.0, 0.0, -geometry.halfLength])
    if mesh is not None:
        return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)
    if isinstance(geometry, coal.BVHModelBase) and geometry.num_tris > 0:
        vertices = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
        faces = [_corners(geometry.tri_indices(i)) for i in range(geometry.num_tris)]
        return vertices, np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if isinstance(geometry, coal.Convex) and geometry.num_polygons > 0:
        vertices = np.asarray(geometry.points(), dtype=float).reshape(-1, 3)
        faces = [_corners(geometry.polygons(i)) for i in range(geometry.num_polygons)]
        return vertices, np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return None


def _file_parts(path: Path, scale: np.ndarray, max_faces: int):
    """A mesh file's parts by colour, through trimesh, and the box of its triangles.

    Returns:
        (parts, (lo, hi) [m]); no parts and no box if trimesh cannot read it.
    """
    import trimesh

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # trimesh's notes on unused file content
            scene = trimesh.load(str(path), force="scene")
    except Exception as exc:  # noqa: BLE001 - any reader failure: fall back to Coal's geometry
        warnings.warn(f"{path}: trimesh cannot read it ({exc}); drawing Coal's mesh", stacklevel=3)
        return (), None
    by_color: dict[tuple | None, list] = {}
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        mesh = scene.geometry[name]
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        vertices = trimesh.transform_points(np.asarray(mesh.vertices, dtype=float), transform)
        by_color.setdefault(_color_of(mesh.visual), []).append((vertices * scale, mesh.faces))
    pieces = []
    for color, meshes in by_color.items():
        offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
        vertices = np.vstack([v for v, _ in meshes])
        faces = np.vstack([np.asarray(f) + o for (_, f), o in zip(meshes, offsets, strict=True)])
        pieces.append((vertices, faces, color))
    if not pieces:
        return (), None
    every = np.vstack([v for v, _, _ in pieces])
    box = (every.min(axis=0), every.max(axis=0))
    return _parts(pieces, max_faces, f"{path}:{scale.tolist()}"), box


def _color_of(visual) -> tuple[float, float, float, float] | None:
    """The main colour (RGBA in [0, 1]) a trimesh visual gives, or None."""
    material = getattr(visual, "material", None)
    color = getattr(material, "main_color", None)
    if color is None and getattr(visual, "kind", None) is not None:
        color = getattr(visual, "main_color", None)
    if color is None:
        return None
    rgba = np.asarray(color, dtype=float).reshape(-1)[:4] / 255.0
    return tuple(float(c) for c in np.round(np.r_[rgba, 1.0][:4], 4))


def _parts(pieces, max_faces: int, key: str) -> tuple[MeshPart, ...]:
    """Each (vertices, faces, colour) simplified to its share of ``max_faces``, with normals.

    The shares are in proportion to the pieces' triangles (4 at least).
    """
    total = sum(len(f) for _, f, _ in pieces)
    parts = []
    for i, (vertices, faces, color) in enumerate(pieces):
        target = len(faces) if total <= max_faces else max(4, len(faces) * max_faces // total)
        mesh = simplified(vertices, faces, target)
        if mesh is not None:
            parts.append(MeshPart(*mesh, color, f"{key}@{max_faces}#{i}"))
    return tuple(parts)


def simplified(
    vertices: np.ndarray, faces: np.ndarray, max_faces: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """A triangle mesh decimated towards ``max_faces`` triangles, with crease normals.

    Coincident vertices are merged first (mesh files split them along their
    normals and texture seams), so that the quadric decimation sees one
    connected surface. A small closed component (a screw) keeps a few
    triangles however far it is decimated: if the components together keep
    too many, the smallest (by area) are left out.

    Args:
        vertices: (V, 3) positions [m].
        faces: (F, 3) vertex indices.
        max_faces: Triangles to keep (the decimation may stop above it).

    Returns:
        (vertices float32 (V', 3), faces uint32 (F', 3), unit normals float32
        (V', 3)), or None if no triangle is left (degenerate input).
    """
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=float), np.asarray(faces), process=True)
    if len(mesh.faces) > max_faces:
        mesh = mesh.simplify_quadric_decimation(face_count=max_faces)
    if len(mesh.faces) > max_faces:
        mesh = _largest_components(mesh, max_faces)
    mesh.update_faces(mesh.nondegenerate_faces())  # no area: no normal, nothing to see
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        return None
    smooth = trimesh.graph.smooth_shade(mesh, angle=CREASE_ANGLE, facet_minarea=None)
    normals = np.asarray(smooth.vertex_normals, dtype=np.float32)
    # Opposite faces meeting at a vertex can cancel: give it any unit normal.
    flat = np.linalg.norm(normals, axis=1) < 0.5
    normals[flat] = (0.0, 0.0, 1.0)
    return (
        np.asarray(smooth.vertices, dtype=np.float32),
        np.asarray(smooth.faces, dtype=np.uint32),
        normals,
    )


def _same_box(box: tuple[np.ndarray, np.ndarray], geometry) -> bool:
    """Whether ``box`` (lo, hi) [m] is that of ``geometry``'s vertices (within the tolerance)."""
    if isinstance(geometry, coal.BVHModelBase):
        reference = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
    elif isinstance(geometry, coal.ConvexBase):
        reference = np.asarray(geometry.points(), dtype=float).reshape(-1, 3)
    else:
        return True  # nothing to compare with
    if len(reference) == 0:
        return True
    lo, hi = reference.min(axis=0), reference.max(axis=0)
    size = float(np.linalg.norm(hi - lo)) or 1.0
    error = max(np.abs(box[0] - lo).max(), np.abs(box[1] - hi).max())
    return bool(error <= BOUNDS_TOLERANCE * size)


def _corners(triangle) -> list[int]:
    """The three vertex indices of a Coal ``Triangle``."""
    return [int(triangle[0]), int(triangle[1]), int(triangle[2])]


def _largest_components(mesh, max_faces: int):
    """The mesh's largest connected components (by area) within ``max_faces`` triangles.

    The largest one is always kept.
    """
    import trimesh

    components = sorted(mesh.split(only_watertight=False), key=lambda c: -c.area)
    kept, count = [], 0
    for component in components:
        if kept and count + len(component.faces) > max_faces:
            continue
        kept.append(component)
        count += len(component.faces)
    return trimesh.util.concatenate(kept)
