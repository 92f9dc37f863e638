"""Triangle meshes read from files, checked, and built into Coal BVHs.

Every mesh the planner collides with (a robot's collision mesh from a URDF or
from a user's ``pin.GeometryModel``, an obstacle or payload mesh) is read here,
never by Coal's own loader: Coal's assimp reader gives meshes with several
material groups (OBJ ``usemtl``, DAE primitives) the right vertices but the
wrong triangles (their vertex indices are not offset per group).

What a file means (see the "Geometry" section of ``docs/method.md``):

- STL, OBJ, PLY, OFF: the triangles as written (polygons fanned into
  triangles), every group and material kept; trimesh reads them.
- DAE (COLLADA): every ``<instance_geometry>`` of the default scene, placed by
  the product of its nodes' ``<matrix>``, ``<translate>``, ``<rotate>`` and
  ``<scale>`` (``<instance_node>`` followed); the coordinates multiplied by
  ``<unit meter="...">``; ``<up_axis>`` ignored. That is what RViz does (and
  so what a ROS robot description was drawn to look right in); Gazebo does the
  same. pycollada reads them, strictly: a broken reference is an error.
- GLB/glTF: the scene's meshes placed by their node transforms (metres, no
  axis conversion); trimesh reads them.

Then the per-axis ``scale`` (a URDF ``<mesh scale>``) multiplies the
coordinates; a scale that mirrors (negative product) also reverses each
triangle's winding so that outward normals stay outward. Vertices at the same
position are merged and vertices no triangle uses are dropped; degenerate
triangles are kept (the file's triangle count is the mesh's). Two vertices
are at the same position when they agree to 8 decimals of a metre (trimesh's
merge tolerance).

A mesh is refused (:class:`~varplan_pin.core.errors.InputError` naming the file)
when the file is missing, larger than :data:`MAX_MESH_BYTES`, not readable as a
mesh, has no triangle, more than :data:`MAX_MESH_TRIANGLES` triangles or
:data:`MAX_MESH_VERTICES` vertices, a non-finite vertex, a triangle index out
of range, or a coordinate beyond :data:`~varplan_pin.core.fields.MAX_COORDINATE`.

Readings are cached by (resolved path, modification time, size, scale): a
robot loaded many times reads each file once per process. The cached BVH is
shared by everyone who asked for that file and scale: treat it as read-only
(Coal's queries do; clone it before changing it).
"""

from __future__ import annotations

import math
import threading
import warnings
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import MAX_COORDINATE

#: Largest mesh file read [bytes] (checked before reading).
MAX_MESH_BYTES = 512 * 2**20
#: Most triangles in one mesh (checked before the BVH is built).
MAX_MESH_TRIANGLES = 5_000_000
#: Most vertices in one mesh, as the file lists them (before merging).
MAX_MESH_VERTICES = 5_000_000
#: File name endings the reader understands (lower case).
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".dae", ".glb", ".gltf")
#: Relative tolerance of :meth:`MeshStats.disagreement` (0.1 %).
AGREEMENT_RTOL = 1e-3

_CACHE_SIZE = 512  # readings kept (a robot has tens of meshes)


@dataclass(frozen=True)
class MeshStats:
    """What a triangle mesh is, in numbers that two readers must agree on.

    Attributes:
        vertices: Distinct vertex positions the triangles use (to 1e-8 m).
        triangles: Number of triangles (degenerate ones included).
        area: Surface area [m^2].
        volume: Signed enclosed volume [m^3] (divergence theorem; meaningful
            for closed meshes, still comparable for open ones).
        lower: Smallest x, y, z of the triangles' vertices [m].
        upper: Largest x, y, z [m].
    """

    vertices: int
    triangles: int
    area: float
    volume: float
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    def disagreement(self, other: MeshStats, rtol: float = AGREEMENT_RTOL) -> str | None:
        """Why ``other`` is not the same mesh as this one, or None if it is.

        Counts, area and volume must agree within ``rtol`` (relative), the
        bounds within ``rtol`` of the larger extent. The volume is compared
        relative to the larger of the two volumes and ``rtol`` of the bounding
        box's volume, so that an open mesh's near-zero volume does not count.
        """
        extent = max(
            max(b - a for a, b in zip(self.lower, self.upper, strict=True)),
            max(b - a for a, b in zip(other.lower, other.upper, strict=True)),
            1e-12,
        )
        reasons = []
        for name in ("triangles", "vertices"):
            mine, theirs = getattr(self, name), getattr(other, name)
            if abs(mine - theirs) > rtol * max(mine, theirs):
                reasons.append(f"{theirs} {name} instead of {mine}")
        if abs(self.area - other.area) > rtol * max(self.area, other.area, 1e-300):
            reasons.append(f"area {other.area:.6g} m^2 instead of {self.area:.6g}")
        box = float(np.prod(np.subtract(self.upper, self.lower)))
        scale = max(abs(self.volume), abs(other.volume), rtol * box, 1e-300)
        if abs(self.volume - other.volume) > rtol * scale:
            reasons.append(f"volume {other.volume:.6g} m^3 instead of {self.volume:.6g}")
        gap = float(
            max(
                np.max(np.abs(np.subtract(self.lower, other.lower))),
                np.max(np.abs(np.subtract(self.upper, other.upper))),
            )
        )
        if gap > rtol * extent:
            reasons.append(f"bounds off by {gap:.3g} m")
        return "; ".join(reasons) or None


def mesh_stats(vertices: np.ndarray, triangles: np.ndarray) -> MeshStats:
    """The :class:`MeshStats` of a triangle mesh (vertices merged as :func:`read_mesh` merges).

    Args:
        vertices: (V, 3) positions [m].
        triangles: (T, 3) vertex indices.
    """
    import trimesh

    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    corners = vertices[triangles]  # (T, 3, 3)
    used = vertices[np.unique(triangles)]
    distinct = trimesh.grouping.unique_rows(used, digits=_merge_digits())[0]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    area = 0.5 * float(np.linalg.norm(cross, axis=1).sum())
    volume = float(np.einsum("ij,ij->", corners[:, 0], cross)) / 6.0
    lower = used.min(axis=0) if len(used) else np.zeros(3)
    upper = used.max(axis=0) if len(used) else np.zeros(3)
    return MeshStats(
        vertices=len(distinct),
        triangles=len(triangles),
        area=area,
        volume=volume,
        lower=tuple(float(v) for v in lower),
        upper=tuple(float(v) for v in upper),
    )


@dataclass(frozen=True)
class MeshReading:
    """One mesh file read by :func:`read_mesh`.

    Attributes:
        path: The file, resolved (absolute, symbolic links followed).
        scale: The per-axis scale applied.
        unit: Metres per file unit (a DAE's ``<unit meter>``; 1 otherwise).
        vertices: (V, 3) merged vertices [m], read-only.
        triangles: (T, 3) vertex indices, read-only.
        stats: Its :class:`MeshStats`.
        bvh: The Coal mesh (``coal.BVHModelOBBRSS``), shared: read-only.
    """

    path: str
    scale: tuple[float, float, float]
    unit: float
    vertices: np.ndarray
    triangles: np.ndarray
    stats: MeshStats
    bvh: coal.BVHModelOBBRSS


class _Cache:
    """Readings by (path, mtime, size, scale), least recently used dropped first."""

    def __init__(self, size: int):
        self.size = size
        self.entries: OrderedDict[tuple, MeshReading] = OrderedDict()
        self.lock = threading.Lock()
        self.reads = 0  # files actually read (for measurements and tests)
        self.hits = 0

    def get(self, key: tuple) -> MeshReading | None:
        with self.lock:
            reading = self.entries.get(key)
            if reading is not None:
                self.entries.move_to_end(key)
                self.hits += 1
            return reading

    def put(self, key: tuple, reading: MeshReading) -> None:
        with self.lock:
            self.reads += 1
            self.entries[key] = reading
            while len(self.entries) > self.size:
                self.entries.popitem(last=False)


_CACHE = _Cache(_CACHE_SIZE)


def mesh_cache_counts() -> dict[str, int]:
    """``{"reads": files read, "hits": readings served from the cache}`` in this process."""
    return {"reads": _CACHE.reads, "hits": _CACHE.hits}


def clear_mesh_cache() -> None:
    """Forget every reading (the next :func:`read_mesh` of each file reads it)."""
    with _CACHE.lock:
        _CACHE.entries.clear()


def read_mesh(
    path: str | Path,
    scale: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    source: str | None = None,
    field: str | None = None,
) -> MeshReading:
    """Read a mesh file into a checked Coal BVH (cached; see the module docstring).

    Args:
        path: The mesh file.
        scale: Per-axis scale (3 finite, non-zero numbers).
        source: The file that named this mesh (a URDF, a scene), for errors.
        field: Where in ``source`` (e.g. ``link[hand].collision[0].mesh``), for errors.

    Raises:
        InputError: One line naming ``source``, ``field`` and the mesh file.
    """
    scale_v = _scale(scale, source, field)
    name = str(path)
    try:
        resolved = Path(path).resolve(strict=True)
        info = resolved.stat()
    except (OSError, RuntimeError) as exc:
        reason = getattr(exc, "strerror", None) or type(exc).__name__
        raise InputError(f"cannot read mesh {name!r} ({reason})", source, field) from None
    if not resolved.is_file():
        raise InputError(f"mesh {name!r} is not a file", source, field)
    key = (str(resolved), info.st_mtime_ns, info.st_size, scale_v)
    reading = _CACHE.get(key)
    if reading is not None:
        return reading
    if info.st_size > MAX_MESH_BYTES:
        raise InputError(
            f"mesh {name!r} is {info.st_size} bytes, more than the {MAX_MESH_BYTES} accepted",
            source,
            field,
        )
    suffix = resolved.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(
            f"mesh {name!r}: unknown format {suffix or '(no suffix)'!r}; "
            f"the mesh reader reads {', '.join(MESH_SUFFIXES)}",
            source,
            field,
        )
    try:
        vertices, triangles, unit = _read_file(resolved, suffix)
        reading = _checked_reading(str(resolved), vertices, triangles, unit, scale_v)
    except _Refused as exc:
        raise InputError(f"mesh {name!r}: {exc}", source, field) from None
    except Exception as exc:  # the readers raise anything on malformed files
        raise InputError(f"cannot read mesh {name!r} ({_first_line(exc)})", source, field) from None
    _CACHE.put(key, reading)
    return reading


class _Refused(Exception):
    """Why a file's content is not a usable mesh (:func:`read_mesh` names the file)."""


def _checked_reading(
    path: str,
    vertices: np.ndarray,
    triangles: np.ndarray,
    unit: float,
    scale: tuple[float, float, float],
) -> MeshReading:
    if len(triangles) == 0:
        raise _Refused("no triangles (empty, or not a mesh)")
    if len(triangles) > MAX_MESH_TRIANGLES:
        raise _Refused(f"{len(triangles)} triangles, more than the {MAX_MESH_TRIANGLES} accepted")
    if len(vertices) > MAX_MESH_VERTICES:
        raise _Refused(f"{len(vertices)} vertices, more than the {MAX_MESH_VERTICES} accepted")
    if triangles.min() < 0 or triangles.max() >= len(vertices):
        raise _Refused(f"a triangle index is outside 0..{len(vertices) - 1}")
    if not np.all(np.isfinite(vertices)):
        row = int(np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))[0])
        raise _Refused(f"vertex {row} is not finite ({vertices[row].tolist()})")
    vertices = vertices * (unit * np.asarray(scale))
    if float(np.max(np.abs(vertices))) > MAX_COORDINATE:
        raise _Refused(f"a coordinate exceeds {MAX_COORDINATE:g} m (after unit and scale)")
    if np.prod(scale) < 0:  # a mirror: keep the faces' outward orientation
        triangles = triangles[:, ::-1]
    vertices, triangles = _merged(vertices, triangles)
    bvh = _bvh(vertices, triangles)
    for array in (vertices, triangles):
        array.flags.writeable = False
    return MeshReading(
        path=path,
        scale=scale,
        unit=unit,
        vertices=vertices,
        triangles=triangles,
        stats=mesh_stats(vertices, triangles),
        bvh=bvh,
    )


def _merged(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices at the same position (to :func:`_merge_digits`) merged, unused ones dropped."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, triangles, process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True, digits_vertex=_merge_digits())
    mesh.remove_unreferenced_vertices()
    vertices = np.array(mesh.vertices, dtype=float, order="C")
    return vertices, np.array(mesh.faces, dtype=np.int64, order="C")


def _merge_digits() -> int:
    """Decimals [m] to which two vertices are the same position: trimesh's merge tolerance."""
    import trimesh

    return int(trimesh.util.decimal_to_digits(trimesh.tol.merge))


def _bvh(vertices: np.ndarray, triangles: np.ndarray) -> coal.BVHModelOBBRSS:
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(triangles), len(vertices))
    bvh.addVertices(vertices)
    bvh.addTriangles(triangles)
    bvh.endModel()
    bvh.computeLocalAABB()
    return bvh


def _scale(scale: Sequence[float], source: str | None, field: str | None):
    try:
        values = np.asarray(scale, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        values = np.array([])
    if values.shape != (3,) or not np.all(np.isfinite(values)) or np.any(values == 0):
        raise InputError(
            f"mesh scale must be 3 finite non-zero numbers, got {scale!r}", source, field
        )
    return tuple(float(v) for v in values)


def _first_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's text (or its type's name)."""
    kind = type(exc).__name__
    for line in str(exc).splitlines():
        if line.strip():
            line = line.strip()
            return line if line.startswith(kind) else f"{kind}: {line}"
    return kind


def _read_file(path: Path, suffix: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(vertices in file units, triangles, metres per unit) as the file says."""
    if suffix == ".dae":
        return _read_collada(path)
    # trimesh is slow to import (and not needed by robots without meshes).
    import trimesh

    loaded = trimesh.load(str(path), force="mesh", process=False, skip_materials=True)
    vertices = np.asarray(loaded.vertices, dtype=float).reshape(-1, 3)
    triangles = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
    return vertices, triangles, 1.0


def _read_collada(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """A DAE's triangles placed by its scene's node transforms, and its unit."""
    import collada

    with warnings.catch_warnings():
        # pycollada builds np.matrix objects (a PendingDeprecationWarning).
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        document = collada.Collada(str(path))
        if document.scene is None:
            raise _Refused("the COLLADA file has no scene")
        blocks = []  # (T, 3, 3) corners of each primitive, placed by its nodes
        for bound in document.scene.objects("geometry"):
            for primitive in bound.primitives():
                if isinstance(primitive, collada.lineset.BoundLineSet):
                    continue  # lines are not surfaces (every mesh reader drops them)
                if isinstance(primitive, collada.polylist.BoundPolylist):
                    primitive = primitive.triangleset()  # polygons fanned into triangles
                if not isinstance(primitive, collada.triangleset.BoundTriangleSet):
                    raise _Refused(f"unsupported COLLADA primitive {type(primitive).__name__}")
                if primitive.vertex is None or len(primitive.vertex_index) == 0:
                    continue
                blocks.append(np.asarray(primitive.vertex, dtype=float)[primitive.vertex_index])
    unit = document.assetInfo.unitmeter
    unit = 1.0 if unit is None else float(unit)
    if not math.isfinite(unit) or unit <= 0:
        raise _Refused(f"<unit meter> must be > 0, got {unit}")
    if not blocks:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), unit
    corners = np.concatenate(blocks).reshape(-1, 3)
    triangles = np.arange(len(corners), dtype=np.int64).reshape(-1, 3)
    return corners, triangles, unit


def bvh_arrays(bvh: coal.BVHModelBase) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) [m] and triangle indices (T, 3) of a Coal BVH mesh."""
    vertices = np.array(bvh.vertices(), dtype=float).reshape(-1, 3)
    triangles = np.empty((bvh.num_tris, 3), dtype=np.int64)
    for i in range(bvh.num_tris):
        tri = bvh.tri_indices(i)
        triangles[i] = (tri[0], tri[1], tri[2])
    return vertices, triangles


def coal_error_text(exc: BaseException) -> str:
    """Coal's or Pinocchio's error message without its C++ source location and hint.

    Coal prefixes its messages with ``From file: ... at line: N message:`` and
    ends mesh errors with ``Hint: the mesh directory may be wrong.``.
    """
    text = " ".join(str(exc).split())
    if "message:" in text:
        text = text.split("message:", 1)[1].strip()
    for tail in ("Hint: the mesh directory may be wrong.",):
        text = text.replace(tail, "").strip()
    return text or type(exc).__name__


def coal_loader_disagreement(
    path: str | Path, scale: Sequence[float] = (1.0, 1.0, 1.0)
) -> str | None:
    """How Coal's own loader (``coal.MeshLoader``) misreads a file, or None if it agrees.

    A diagnostic (the planner never uses Coal's loader): it compares Coal's
    reading with :func:`read_mesh`'s by their :class:`MeshStats`. Coal ignores
    a DAE's ``<unit>``, so a DAE whose unit is not the metre disagrees.

    Raises:
        InputError: If :func:`read_mesh` refuses the file.
    """
    reading = read_mesh(path, scale)
    try:
        loaded = coal.MeshLoader().load(str(path), np.asarray(scale, dtype=float))
    except Exception as exc:  # Coal raises bare RuntimeError/ValueError
        return f"Coal cannot read it ({coal_error_text(exc)})"
    vertices, triangles = bvh_arrays(loaded)
    return reading.stats.disagreement(mesh_stats(vertices, triangles))
