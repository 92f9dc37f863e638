"""Obstacles: fixed Coal shapes placed in the world frame, built in Python.

Each obstacle is a shape (box, sphere, cylinder, capsule or triangle mesh) and a
``pin.SE3`` placement (scene files build these objects, see
:mod:`varplan_pin.scene`; mesh files are read by :mod:`varplan_pin.core.meshes`)::

    import numpy as np
    import pinocchio as pin
    from varplan_pin.geometry.obstacles import Obstacle

    table = Obstacle.box("table", size=[1.0, 0.8, 0.05],
                         placement=pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.4])))

Lengths are in metres. Cylinders and capsules lie along their local z axis;
a capsule's ``length`` excludes its caps.

An obstacle a link rests on or touches by design (a robot base standing on a
table) names that link in ``touch_links``: the pairs of that link's geometries
with this obstacle are not checked::

    table = Obstacle.box("table", [1.0, 0.8, 0.05], placement, touch_links=["base_link"])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import MAX_COORDINATE, checked_placement, finite_array
from varplan_pin.core.meshes import read_mesh

SHAPES = {
    "box": ("size",),
    "sphere": ("radius",),
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
    "mesh": ("file",),
}


@dataclass(frozen=True)
class Obstacle:
    """A fixed obstacle in the world frame.

    Attributes:
        name: Unique name.
        type: One of ``box``, ``sphere``, ``cylinder``, ``capsule``, ``mesh``.
        params: Shape parameters: ``size`` [m] (3), ``radius`` [m], ``length``
            [m], ``file`` (absolute path) and ``scale`` (3).
        placement: Pose of the shape's frame in the world.
        touch_links: Robot links allowed to touch this obstacle (their pairs
            with it are not checked); link names, not geometry names (see
            :attr:`Robot.collision_links <varplan_pin.robots.robot.Robot.collision_links>`).
            For a payload (:meth:`Robot.with_attached
            <varplan_pin.robots.robot.Robot.with_attached>`), the links it may
            touch; None there means the default rule.
    """

    name: str
    type: str
    params: dict[str, Any]
    placement: pin.SE3
    touch_links: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.touch_links is not None:
            links = (self.touch_links,) if isinstance(self.touch_links, str) else self.touch_links
            links = tuple(links)
            if not all(isinstance(link, str) and link for link in links):
                raise InputError(
                    f"expected link names, got {self.touch_links!r}", "Obstacle", "touch_links"
                )
            object.__setattr__(self, "touch_links", links)
        # A NaN placement would make every distance NaN: read as a collision.
        if not isinstance(self.name, str) or not self.name:
            raise InputError(f"expected a non-empty name, got {self.name!r}", "Obstacle", "name")
        if self.type not in SHAPES:
            raise InputError(
                f"expected one of {sorted(SHAPES)}, got {self.type!r}", "Obstacle", "type"
            )
        where = f"obstacle {self.name!r}"
        object.__setattr__(self, "placement", checked_placement(self.placement, where, "placement"))

    def geometry(self) -> coal.CollisionGeometry:
        """A Coal geometry of the exact shape (meshes as BVH of triangles).

        Primitives are new objects; a mesh is the BVH of
        :func:`varplan_pin.core.meshes.read_mesh`, shared by every user of
        that file and scale (read-only).

        Raises:
            InputError: If a mesh's file cannot be read as a mesh (naming it).
        """
        p = self.params
        if self.type == "box":
            return coal.Box(*map(float, p["size"]))
        if self.type == "sphere":
            return coal.Sphere(float(p["radius"]))
        if self.type == "cylinder":
            return coal.Cylinder(float(p["radius"]), float(p["length"]))
        if self.type == "capsule":
            return coal.Capsule(float(p["radius"]), float(p["length"]))
        return read_mesh(p["file"], p.get("scale", (1.0, 1.0, 1.0))).bvh

    def to_dict(self) -> dict:
        data = {"name": self.name, "type": self.type}
        for key, value in self.params.items():
            data[key] = value.tolist() if isinstance(value, np.ndarray) else value
        data["xyz"] = self.placement.translation.tolist()
        data["rpy"] = pin.rpy.matrixToRpy(self.placement.rotation).tolist()
        if self.touch_links is not None:
            data["touch_links"] = list(self.touch_links)
        return data

    def contains(self, point: np.ndarray) -> bool:
        """Whether ``point`` [m] (world frame) lies strictly inside this shape.

        Meshes are not closed solids for Coal: a point is inside a mesh only
        if it is on its surface.
        """
        probe = coal.Sphere(1e-9)
        request = coal.DistanceRequest()
        request.enable_signed_distance = True
        result = coal.DistanceResult()
        at = coal.Transform3s(np.eye(3), np.asarray(point, dtype=float).reshape(3))
        placement = coal.Transform3s(self.placement.rotation, self.placement.translation)
        coal.distance(self.geometry(), placement, probe, at, request, result)
        return bool(result.min_distance < 0.0)

    # ------------------------------------------------------------ constructors
    @classmethod
    def box(
        cls,
        name: str,
        size,
        placement: pin.SE3 | None = None,
        touch_links: Sequence[str] | None = None,
    ) -> Obstacle:
        """A box of edge lengths ``size`` [m] (3,), centred on its frame."""
        params = {"size": _positive(size, 3, "size")}
        return cls(name, "box", params, _placement(placement), touch_links)

    @classmethod
    def sphere(
        cls,
        name: str,
        radius: float,
        placement: pin.SE3 | None = None,
        touch_links: Sequence[str] | None = None,
    ) -> Obstacle:
        """A sphere of ``radius`` [m] centred on its frame."""
        params = {"radius": _positive(radius, None, "radius")}
        return cls(name, "sphere", params, _placement(placement), touch_links)

    @classmethod
    def cylinder(
        cls,
        name: str,
        radius: float,
        length: float,
        placement: pin.SE3 | None = None,
        touch_links: Sequence[str] | None = None,
    ) -> Obstacle:
        """A cylinder of ``radius`` and ``length`` [m] along its local z axis."""
        params = {
            "radius": _positive(radius, None, "radius"),
            "length": _positive(length, None, "length"),
        }
        return cls(name, "cylinder", params, _placement(placement), touch_links)

    @classmethod
    def capsule(
        cls,
        name: str,
        radius: float,
        length: float,
        placement: pin.SE3 | None = None,
        touch_links: Sequence[str] | None = None,
    ) -> Obstacle:
        """A capsule: a cylinder of ``length`` [m] (caps excluded) with half-sphere caps."""
        params = {
            "radius": _positive(radius, None, "radius"),
            "length": _positive(length, None, "length"),
        }
        return cls(name, "capsule", params, _placement(placement), touch_links)

    @classmethod
    def mesh(
        cls,
        name: str,
        file: str | Path,
        scale=(1.0, 1.0, 1.0),
        placement: pin.SE3 | None = None,
        touch_links: Sequence[str] | None = None,
    ) -> Obstacle:
        """A triangle mesh read from ``file`` (STL, OBJ, DAE, ...), scaled per axis.

        The file is read now, by :func:`varplan_pin.core.meshes.read_mesh`
        (see there what each format means).

        Raises:
            InputError: If the file cannot be read as a mesh (naming it).
        """
        params = {"file": str(Path(file).resolve()), "scale": _positive(scale, 3, "scale").tolist()}
        obstacle = cls(name, "mesh", params, _placement(placement), touch_links)
        obstacle.geometry()  # read (and checked) now, cached for later
        return obstacle


def _placement(placement: pin.SE3 | None) -> pin.SE3:
    if placement is None:
        return pin.SE3.Identity()
    return checked_placement(placement, "Obstacle", "placement")


def _positive(value: Any, size: int | None, name: str):
    array = finite_array(value, "Obstacle", name, None)
    if size is not None and array.shape != (size,) or size is None and array.ndim != 0:
        expected = "a number" if size is None else f"{size} numbers"
        raise InputError(f"expected {expected}, got {value!r:.80}", "Obstacle", name)
    if np.any(array <= 0) or np.any(np.abs(array) > MAX_COORDINATE):
        raise InputError(
            f"expected finite numbers in (0, {MAX_COORDINATE:g}], got {value!r:.80}",
            "Obstacle",
            name,
        )
    return float(array) if size is None else array
