"""Denavit-Hartenberg chains with box links, written as URDF through yourdfpy.

Convention (standard DH): link ``j`` is ``T_j = Rz(theta_j + q_j) Tz(d_j)
Tx(a_j) Rx(alpha_j)`` for a revolute joint and ``Rz(theta_j) Tz(d_j + q_j)
Tx(a_j) Rx(alpha_j)`` for a prismatic one. As in the paper (Sec. 3.1), each
link is a rectangular box of a user-given width joining the origin of frame
``j - 1`` to that of frame ``j`` (length ``sqrt(a_j^2 + d_j^2)``; for a
prismatic joint only the ``a_j`` part, the joint's travel being the slider).
A link of zero length becomes a cube of side ``width``. The tool frame
``tool`` sits at the origin of the last DH frame.

A DH table file (YAML) looks like::

    name: planar8
    width: 1.0            # link box width and height [m]
    base_xyz: [0, 0, 0]   # optional base position [m]
    base_rpy: [0, 0, 0]   # optional base orientation [rad]
    joints:
      - {type: revolute, a: 8.0, alpha: 0.0, d: 0.0, theta: 0.0,
         lower: -3.1416, upper: 3.1416}
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import as_finite_float, read_text_file, short_repr
from varplan_pin.core.yaml_input import load_yaml
from varplan_pin.robots.robot import MAX_LINKS, Robot

TOOL_FRAME = "tool"


@dataclass(frozen=True)
class DHJoint:
    """One row of a DH table: lengths [m], angles [rad], limits [rad or m]."""

    type: str
    a: float
    alpha: float
    d: float
    theta: float
    lower: float
    upper: float


@dataclass(frozen=True)
class DHChain:
    """A serial chain of DH rows with box links of a common width [m]."""

    name: str
    joints: tuple[DHJoint, ...]
    width: float
    base_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _rz(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def _rx(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    m = np.eye(4)
    m[1:3, 1:3] = [[c, -s], [s, c]]
    return m


def _trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = [x, y, z]
    return m


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    m = np.eye(4)
    m[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return m


def _link_box(vector: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Box origin (4x4), size and length for a link along ``vector`` (x-z plane)."""
    length = float(np.linalg.norm(vector))
    origin = np.eye(4)
    if length < 1e-9:
        return origin, np.array([width, width, width]), 0.0
    # Rotate the box's x axis onto the link direction, which lies in the x-z plane.
    pitch = -np.arctan2(vector[2], vector[0])
    c, s = np.cos(pitch), np.sin(pitch)
    origin[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    origin[:3, 3] = 0.5 * vector
    return origin, np.array([length, width, width]), length


def chain_to_urdf(chain: DHChain) -> tuple[str, dict[str, float]]:
    """URDF text of ``chain`` and the length of each link's collision box [m].

    Collision geometry names follow Pinocchio's ``<link>_0`` convention.
    """
    # yourdfpy (and trimesh under it) are slow to import: on use.
    import yourdfpy
    from yourdfpy import urdf as U

    links = [U.Link(name="base_link")]
    joints = []
    lengths: dict[str, float] = {}
    tail = _trans(*chain.base_xyz) @ _rpy(*chain.base_rpy)
    parent = "base_link"
    for j, row in enumerate(chain.joints, start=1):
        link_name = f"link{j}"
        if row.type == "revolute":
            origin = tail @ _rz(row.theta)
            tail = _trans(z=row.d) @ _trans(x=row.a) @ _rx(row.alpha)
            vector = np.array([row.a, 0.0, row.d])
        else:
            origin = tail @ _rz(row.theta) @ _trans(z=row.d)
            tail = _trans(x=row.a) @ _rx(row.alpha)
            vector = np.array([row.a, 0.0, 0.0])
        box_origin, size, length = _link_box(vector, chain.width)
        geometry = U.Geometry(box=U.Box(size=size))
        links.append(
            U.Link(
                name=link_name,
                visuals=[
                    U.Visual(name=f"{link_name}_visual", origin=box_origin, geometry=geometry)
                ],
                collisions=[U.Collision(name=link_name, origin=box_origin, geometry=geometry)],
                inertial=U.Inertial(mass=1.0, inertia=np.eye(3) * 1e-2, origin=np.eye(4)),
            )
        )
        lengths[f"{link_name}_0"] = max(length, chain.width)
        joints.append(
            U.Joint(
                name=f"joint{j}",
                type=row.type,
                parent=parent,
                child=link_name,
                origin=origin,
                axis=np.array([0.0, 0.0, 1.0]),
                limit=U.Limit(effort=100.0, velocity=2.0, lower=row.lower, upper=row.upper),
            )
        )
        parent = link_name
    links.append(U.Link(name=TOOL_FRAME))
    joints.append(
        U.Joint(name="tool_joint", type="fixed", parent=parent, child=TOOL_FRAME, origin=tail)
    )
    robot = U.Robot(name=chain.name, links=links, joints=joints)
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    return urdf.write_xml_string(), lengths


def chain_to_robot(chain: DHChain) -> Robot:
    """A :class:`Robot` whose tool point is the origin of the last DH frame."""
    text, lengths = chain_to_urdf(chain)
    return Robot.from_urdf_string(
        text, name=chain.name, tool_frame=TOOL_FRAME, link_lengths=lengths, source=chain.name
    )


_ROW_FIELDS = {"type", "a", "alpha", "d", "theta", "lower", "upper"}
_TABLE_FIELDS = {"name", "width", "base_xyz", "base_rpy", "joints", "description"}


def _number(value, source: str, field: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"expected a number, got {short_repr(value)}", source=source, field=field)
    number = as_finite_float(value)
    if number is None:
        raise InputError(
            f"expected a finite number, got {short_repr(value)}", source=source, field=field
        )
    value = number
    if positive and value <= 0:
        raise InputError(f"expected a positive number, got {value!r}", source=source, field=field)
    return value


def _vector3(value, source: str, field: str) -> tuple[float, float, float]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise InputError(
            f"expected a list of 3 numbers, got {short_repr(value)}", source=source, field=field
        )
    return tuple(_number(v, source, f"{field}[{i}]") for i, v in enumerate(value))


def chain_from_dict(data: dict, source: str = "<dh table>") -> DHChain:
    """Validate a DH table mapping (see the module docstring) into a chain."""
    if not isinstance(data, dict):
        raise InputError(f"expected a mapping, got {type(data).__name__}", source=source)
    unknown = set(data) - _TABLE_FIELDS
    if unknown:
        raise InputError(
            f"unknown field(s) {sorted(unknown, key=str)}; allowed: {sorted(_TABLE_FIELDS)}",
            source=source,
        )
    for key in ("width", "joints"):
        if key not in data:
            raise InputError("missing required field", source=source, field=key)
    rows = data["joints"]
    if not isinstance(rows, list) or not rows:
        raise InputError("expected a non-empty list of joints", source=source, field="joints")
    if len(rows) > MAX_LINKS:
        raise InputError(
            f"{len(rows)} joints; at most {MAX_LINKS} are accepted", source=source, field="joints"
        )
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise InputError(
            f"expected a non-empty string, got {short_repr(name)}", source=source, field="name"
        )
    joints = []
    for i, row in enumerate(rows):
        where = f"joints[{i}]"
        if not isinstance(row, dict):
            raise InputError(f"expected a mapping, got {row!r}", source=source, field=where)
        unknown = set(row) - _ROW_FIELDS
        if unknown:
            raise InputError(
                f"unknown field(s) {sorted(unknown, key=str)}; allowed: {sorted(_ROW_FIELDS)}",
                source=source,
                field=where,
            )
        kind = row.get("type", "revolute")
        if kind not in ("revolute", "prismatic"):
            raise InputError(
                f"type must be 'revolute' or 'prismatic', got {kind!r}",
                source=source,
                field=f"{where}.type",
            )
        default_lim = np.pi if kind == "revolute" else 1.0
        values = {
            k: _number(row.get(k, 0.0), source, f"{where}.{k}")
            for k in ("a", "alpha", "d", "theta")
        }
        lower = _number(row.get("lower", -default_lim), source, f"{where}.lower")
        upper = _number(row.get("upper", default_lim), source, f"{where}.upper")
        if lower > upper:
            raise InputError(
                f"lower limit {lower} is above upper limit {upper}", source=source, field=where
            )
        joints.append(DHJoint(type=kind, lower=lower, upper=upper, **values))
    return DHChain(
        name=name,
        joints=tuple(joints),
        width=_number(data["width"], source, "width", positive=True),
        base_xyz=_vector3(data.get("base_xyz", [0, 0, 0]), source, "base_xyz"),
        base_rpy=_vector3(data.get("base_rpy", [0, 0, 0]), source, "base_rpy"),
    )


def load_dh_file(path: str | Path) -> DHChain:
    """Read a DH table from a YAML file."""
    path = Path(path)
    data = load_yaml(read_text_file(path, "DH table"), str(path))
    return chain_from_dict(data, source=str(path))
