"""A robot's collision meshes, read by the planner's own reader.

Pinocchio would read a URDF's collision meshes with Coal's assimp loader,
which misreads some files (see :mod:`varplan_pin.core.meshes`). So
:func:`urdf_collision_model` reads each collision ``<mesh>`` with
:func:`~varplan_pin.core.meshes.read_mesh` first (errors name the URDF, the
link and the mesh file), gives Pinocchio the URDF with a placeholder box in its
place, and puts the mesh's BVH into the geometry object Pinocchio made for it
(with ``meshPath`` and ``meshScale`` set as Pinocchio sets them). URIs resolve
as Pinocchio resolves them (:func:`resolve_mesh_uri`).

:func:`check_user_meshes` does the same for a ``pin.GeometryModel`` a user
built: every BVH whose ``meshPath`` is a file is compared with the file's
reading, and replaced by it if the two disagree.

Each mesh leaves a :class:`MeshRecord` (kept on the robot as
:attr:`~varplan_pin.robots.robot.Robot.mesh_report`).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError
from varplan_pin.core.meshes import bvh_arrays, coal_error_text, mesh_stats, read_mesh

_PLACEHOLDER = {"size": "1 1 1"}  # a box Pinocchio builds where a mesh was


@dataclass(frozen=True)
class MeshRecord:
    """How one collision geometry's mesh was obtained.

    Attributes:
        geometry: The geometry object's name (``<link>_<index>`` for a URDF).
        file: The mesh file (resolved), or "" if it has none.
        scale: The per-axis scale applied.
        action: ``"read"`` (read from the file by the planner's reader),
            ``"verified"`` (the user's BVH agrees with its file: kept),
            ``"replaced"`` (the user's BVH disagreed with its file: the file's
            reading is used) or ``"kept"`` (no file: the user's BVH is used as given).
        triangles: Triangles of the mesh now used.
        note: Why it was replaced (what differed), or "".
    """

    geometry: str
    file: str
    scale: tuple[float, float, float]
    action: str
    triangles: int
    note: str = ""


def resolve_mesh_uri(uri: str, package_dirs: list[str]) -> str | None:
    """The file a URDF mesh ``filename`` names, found as Pinocchio finds it, or None.

    ``package://`` and ``model://`` URIs, and relative paths, are searched in
    ``package_dirs`` then in the ``ROS_PACKAGE_PATH`` / ``AMENT_PREFIX_PATH``
    folders; ``file://`` URIs and absolute paths are taken as they are.

    Raises:
        InputError: For another scheme (``http://``, ...).
    """
    dirs = list(package_dirs) + _ros_paths()
    if "://" in uri:
        scheme, rest = uri.split("://", 1)
        if scheme == "file":
            return rest
        if scheme not in ("package", "model"):
            raise InputError(f"mesh URI scheme {scheme!r} is not handled ({uri!r})")
    elif os.path.isabs(uri):
        return uri
    else:
        rest = uri
    for folder in dirs:
        candidate = f"{folder}/{rest}"
        if os.path.exists(candidate):
            return candidate
    return None


def _ros_paths() -> list[str]:
    """Pinocchio's ``rosPaths()``: the ROS package folders of the environment."""
    raw = []
    for entry in _env_paths("ROS_PACKAGE_PATH"):
        raw += [entry, f"{entry}/.."]
    for entry in _env_paths("AMENT_PREFIX_PATH"):
        raw += [f"{entry}/share", f"{entry}/../share"]
    paths = []
    for entry in raw:
        paths.append(entry)
        if os.path.exists(os.path.join(entry, "package.xml")):
            paths.append(os.path.join(entry, ".."))
    return paths


def _env_paths(name: str) -> list[str]:
    value = os.environ.get(name)
    return [] if value is None else value.split(os.pathsep)


def _mesh_scale(mesh: ET.Element, source: str, where: str) -> tuple[float, float, float]:
    text = mesh.get("scale")
    if text is None:
        return (1.0, 1.0, 1.0)
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        values = ()
    if len(values) != 3 or not all(np.isfinite(values)) or 0.0 in values:
        raise InputError(
            f"expected 3 finite non-zero numbers, got {text!r}", source, f"{where}.scale"
        )
    return values  # type: ignore[return-value]


def urdf_collision_model(
    model: pin.Model, urdf_xml: str, package_dirs: list[str], source: str
) -> tuple[pin.GeometryModel, tuple[MeshRecord, ...]]:
    """The collision geometry of a URDF, every mesh read by the planner's reader.

    Args:
        model: The kinematic model built from ``urdf_xml``.
        urdf_xml: The URDF document (already accepted by Pinocchio).
        package_dirs: Folders against which mesh URIs resolve.
        source: The URDF's file name, for errors.

    Raises:
        InputError: A mesh that cannot be found or read, naming the URDF, the
            link's collision element and the mesh file.
    """
    root = ET.fromstring(urdf_xml)
    meshes = []  # (geometry name, link, reading)
    for link in root.findall("link"):
        link_name = link.get("name", "")
        for index, collision in enumerate(link.findall("collision")):
            geometry = collision.find("geometry")
            mesh = None if geometry is None else geometry.find("mesh")
            if mesh is None:
                continue
            where = f"link[{link_name}].collision[{index}].mesh"
            uri = mesh.get("filename", "")
            try:
                path = resolve_mesh_uri(uri, package_dirs)
            except InputError as exc:
                raise InputError(str(exc), source, where) from None
            if path is None:
                raise InputError(
                    f"mesh {uri!r} not found in the package folders {list(package_dirs)}",
                    source,
                    where,
                )
            reading = read_mesh(path, _mesh_scale(mesh, source, where), source=source, field=where)
            geometry.remove(mesh)
            ET.SubElement(geometry, "box", _PLACEHOLDER)
            meshes.append((f"{link_name}_{index}", link_name, reading))
    xml = ET.tostring(root, encoding="unicode") if meshes else urdf_xml
    try:
        collision = pin.buildGeomFromUrdfString(model, xml, pin.COLLISION, None, package_dirs)
    except (RuntimeError, ValueError, OSError) as exc:
        raise InputError(
            f"cannot load the URDF collision geometry ({coal_error_text(exc)})", source
        ) from None
    records = []
    for name, link_name, reading in meshes:
        geom = _placeholder(model, collision, name, link_name)
        geom.geometry = reading.bvh
        geom.meshPath = reading.path
        geom.meshScale = np.array(reading.scale)
        records.append(
            MeshRecord(name, reading.path, reading.scale, "read", reading.stats.triangles)
        )
    return collision, tuple(records)


def _placeholder(
    model: pin.Model, collision: pin.GeometryModel, name: str, link_name: str
) -> pin.GeometryObject:
    """The geometry object Pinocchio built for the placeholder box ``name``."""
    if collision.existGeometryName(name):
        geom = collision.geometryObjects[collision.getGeometryId(name)]
        if model.frames[geom.parentFrame].name == link_name and isinstance(geom.geometry, coal.Box):
            return geom
    # Pinocchio names a link's geometries <link>_<index>; if that changes, say so.
    raise RuntimeError(f"Pinocchio made no geometry {name!r} for link {link_name!r}")


def check_user_meshes(collision: pin.GeometryModel, source: str) -> tuple[MeshRecord, ...]:
    """Check (and fix, in place) the mesh geometries of a user's collision model.

    A BVH whose ``meshPath`` is a file is compared with the file's reading
    (scaled by ``meshScale``): kept if they agree (``"verified"``), replaced
    by the reading if not (``"replaced"``, with what differed). A BVH with no
    file (built in memory) is kept as given (``"kept"``). Other shapes
    (primitives, convex hulls) are not meshes from files and are left alone.

    Raises:
        InputError: If a ``meshPath`` file cannot be read as a mesh.
    """
    records = []
    for geom in collision.geometryObjects:
        shape = geom.geometry
        if not isinstance(shape, coal.BVHModelBase):
            continue
        path = geom.meshPath
        if not path or not Path(path).is_file():
            note = f"no file at meshPath {path!r}" if path else "no meshPath"
            records.append(MeshRecord(geom.name, "", (1.0, 1.0, 1.0), "kept", shape.num_tris, note))
            continue
        scale = tuple(float(v) for v in np.asarray(geom.meshScale).reshape(3))
        reading = read_mesh(
            path, scale, source=source, field=f"collision_model[{geom.name}].meshPath"
        )
        given = mesh_stats(*bvh_arrays(shape))
        difference = reading.stats.disagreement(given)
        if difference is None:
            records.append(MeshRecord(geom.name, reading.path, scale, "verified", shape.num_tris))
            continue
        geom.geometry = reading.bvh
        records.append(
            MeshRecord(
                geom.name,
                reading.path,
                scale,
                "replaced",
                reading.stats.triangles,
                f"the given mesh had {difference}",
            )
        )
    return tuple(records)
