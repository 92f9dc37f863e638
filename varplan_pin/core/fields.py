"""Checked access to fields of parsed input (YAML, JSON, option mappings).

Every error is an :class:`~varplan_pin.core.errors.InputError` that names the
file, the dotted field and the value, so that the CLI prints it on one line.
"""

from __future__ import annotations

import difflib
import math
import reprlib
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError

#: Largest coordinate or length accepted in a scene [m]: Coal's bounding
#: volumes overflow far below float's range (1e18 already fails), and no
#: manipulator scene spans more than a few kilometres.
MAX_COORDINATE = 1e6


def as_finite_float(value: Any) -> float | None:
    """``value`` as a finite float, or None if it is not a finite real number.

    Python integers of any size are accepted up to float's range (``10**400``
    is not a finite float; numpy's own checks raise on integers beyond 64
    bits instead of answering). Booleans are not numbers here.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        return None
    try:
        number = float(value)
    except (OverflowError, TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def unit_vector(vector: np.ndarray) -> tuple[np.ndarray, float]:
    """``(vector / |vector|, |vector|)`` without overflow for huge components.

    The norm is taken of the vector scaled by its largest component, so
    ``[1e308, 1e308, 0]`` has the direction ``[0.707, 0.707, 0]`` (its norm,
    inf, is returned as it is). A zero vector returns itself and 0.
    """
    vector = np.asarray(vector, dtype=float)
    largest = float(np.max(np.abs(vector))) if vector.size else 0.0
    if largest == 0.0:
        return vector.copy(), 0.0
    scaled = vector / largest
    length = float(np.linalg.norm(scaled))
    with np.errstate(over="ignore"):
        return scaled / length, largest * length


def unknown_message(unknown: list, allowed: set[str]) -> str:
    """``unknown field(s) [...]`` with a "did you mean" for the first, and what is allowed."""
    text = f"unknown field(s) {unknown}"
    close = difflib.get_close_matches(str(unknown[0]), sorted(allowed), n=1)
    if close:
        text += f"; did you mean {close[0]!r}?"
    return f"{text} (allowed: {', '.join(sorted(allowed))})"


#: Largest text input read (scene, result, DH table, URDF) [bytes]: a result
#: of a long path is a few MB; the cap keeps a wrong file from filling memory.
MAX_TEXT_BYTES = 64 * 2**20


def read_text_file(path: str | Path, what: str) -> str:
    """The UTF-8 text of ``path``; an :class:`InputError` naming it if unreadable.

    Args:
        path: The file.
        what: What it should be (``"scene"``, ``"DH table"``, ...), for the message.
    """
    try:
        with Path(path).open("rb") as stream:
            raw = stream.read(MAX_TEXT_BYTES + 1)
        if len(raw) > MAX_TEXT_BYTES:
            raise InputError(
                f"{what} file is larger than {MAX_TEXT_BYTES // 2**20} MiB", source=str(path)
            )
    except OSError as exc:
        raise InputError(f"cannot read {what} ({exc.strerror})", source=str(path)) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{what} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})",
            source=str(path),
        ) from None


def short_repr(value: Any, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters (a value in a message, whatever its size)."""
    text = reprlib_repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def reprlib_repr(value: Any) -> str:
    """A repr that stops early for large collections and long strings (no huge strings built)."""
    shortener = reprlib.Repr()
    shortener.maxstring = shortener.maxother = 80
    shortener.maxlist = shortener.maxtuple = shortener.maxdict = shortener.maxset = 8
    shortener.maxlevel = 3
    shortener.maxlong = 40
    try:
        return shortener.repr(value)
    except ValueError:  # an integer beyond the digits Python converts to text
        return f"an integer of about {int(value.bit_length() * 0.30103)} digits"


def finite_array(value: Any, owner: str, name: str, shape: tuple[int, ...] | None) -> np.ndarray:
    """``value`` as a float array of ``shape`` (any if None) with finite entries.

    Raises:
        InputError: Naming ``owner`` (the class) and the argument ``name``.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(
            f"expected numbers, got {type(value).__name__} {value!r:.80}", owner, name
        ) from None
    if shape is not None and array.shape != shape:
        raise InputError(
            f"expected shape {shape}, got {array.shape}: {array.tolist()!r:.80}", owner, name
        )
    if not np.all(np.isfinite(array)):
        if array.ndim == 0:
            raise InputError(f"non-finite value {float(array)}", owner, name)
        index = [int(i) for i in np.argwhere(~np.isfinite(array))[0]]
        raise InputError(f"non-finite value {array[tuple(index)]} at {index}", owner, name)
    return array


def checked_placement(value: Any, owner: str, name: str) -> pin.SE3:
    """A copy of ``value``, a ``pin.SE3`` with a finite translation and a rotation matrix.

    Raises:
        InputError: Not an SE3, a non-finite entry, a translation beyond
            :data:`MAX_COORDINATE`, or a rotation that is not orthonormal
            with determinant 1 (to 1e-6).
    """
    if not isinstance(value, pin.SE3):
        raise InputError(
            f"expected a pinocchio.SE3 placement, got {type(value).__name__} "
            "(build one with pin.SE3(rotation, translation))",
            owner,
            name,
        )
    matrix = finite_array(value.homogeneous, owner, name, (4, 4))
    if np.any(np.abs(matrix[:3, 3]) > MAX_COORDINATE):
        raise InputError(
            f"translation {matrix[:3, 3].tolist()} is out of range; expected at most "
            f"{MAX_COORDINATE:g} m in size",
            owner,
            name,
        )
    rotation = matrix[:3, :3]
    if not (
        np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6)
        and abs(np.linalg.det(rotation) - 1.0) < 1e-6
    ):
        raise InputError(f"the rotation {rotation.tolist()} is not a rotation matrix", owner, name)
    return pin.SE3(value)


class FieldReader:
    """Field access that names the file and the dotted field in every error."""

    def __init__(self, source: str | None, context: str = ""):
        self.source = source
        self.context = context  # put before every message, e.g. "obstacle 'shelf': "

    def error(self, field_name: str, message: str) -> InputError:
        return InputError(self.context + message, self.source, field_name)

    def mapping(self, value: Any, where: str, allowed: set[str], required: set[str] = frozenset()):
        if not isinstance(value, dict):
            raise self.error(where, f"expected a mapping, got {short_repr(value)}")
        unknown = sorted(set(value) - allowed, key=str)
        if unknown:
            raise self.error(where, unknown_message(unknown, allowed))
        for key in sorted(required - set(value)):
            raise self.error(f"{where}.{key}" if where else key, "missing required field")
        return value

    def number(
        self, value: Any, where: str, positive: bool = False, bound: float | None = None
    ) -> float:
        """A finite number (> 0 if ``positive``, at most ``bound`` in magnitude)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(where, f"expected a number, got {short_repr(value)}")
        number = as_finite_float(value)
        if number is None:
            raise self.error(where, f"expected a finite number, got {short_repr(value)}")
        if bound is not None and abs(number) > bound:
            raise self.error(
                where, f"{short_repr(value)} is out of range; expected at most {bound:g} in size"
            )
        if positive and number <= 0:
            raise self.error(where, f"expected a number > 0, got {short_repr(value)}")
        return number

    def vector(
        self,
        value: Any,
        where: str,
        size: int | None,
        positive: bool = False,
        bound: float | None = None,
    ):
        """A list of ``size`` numbers as an array (each checked as by :meth:`number`)."""
        if not isinstance(value, list | tuple):
            raise self.error(where, f"expected a list of numbers, got {short_repr(value)}")
        if size is not None and len(value) != size:
            raise self.error(
                where, f"expected {size} numbers, got {len(value)}: {short_repr(value)}"
            )
        return np.array(
            [self.number(v, f"{where}[{i}]", positive, bound) for i, v in enumerate(value)]
        )

    def path(self, value: Any, where: str, base: Path) -> Path:
        if not isinstance(value, str) or not value or "\0" in value:
            raise self.error(where, f"expected a file path, got {short_repr(value)}")
        try:
            path = (base / value).resolve()
            kind = "folder" if path.is_dir() else "file" if path.is_file() else None
            exists = kind is not None or path.exists()
        except (OSError, RuntimeError) as exc:  # a path too long, a symlink loop
            raise self.error(where, f"cannot use the path {value!r} ({exc})") from None
        if kind == "folder":
            raise self.error(where, f"{str(path)!r} is a folder; expected a file")
        if not exists:
            raise self.error(where, f"file {str(path)!r} does not exist")
        if kind is None:
            raise self.error(where, f"{str(path)!r} is not a regular file")
        return path


def placement_from_data(r: FieldReader, data: dict, where: str) -> pin.SE3:
    """The pose given by ``xyz`` [m] and ``rpy`` [rad] or ``quat_xyzw`` in ``data``."""
    xyz = r.vector(data.get("xyz", [0, 0, 0]), f"{where}.xyz", 3, bound=MAX_COORDINATE)
    if "quat_xyzw" in data and "rpy" in data:
        raise r.error(where, "give either rpy or quat_xyzw, not both")
    if "quat_xyzw" in data:
        q = r.vector(data["quat_xyzw"], f"{where}.quat_xyzw", 4)
        unit, norm = unit_vector(q)
        if norm < 1e-9:
            raise r.error(f"{where}.quat_xyzw", f"zero quaternion {q.tolist()}")
        rotation = pin.Quaternion(unit[3], unit[0], unit[1], unit[2]).normalized().matrix()
    else:
        rotation = pin.rpy.rpyToMatrix(r.vector(data.get("rpy", [0, 0, 0]), f"{where}.rpy", 3))
    return pin.SE3(rotation, xyz)


AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def axis_from_data(r: FieldReader, value: Any, where: str) -> tuple[float, float, float]:
    """``"x"``, ``"y"``, ``"z"`` or a nonzero 3-vector, as a unit vector."""
    if isinstance(value, str):
        if value not in AXES:
            raise r.error(where, f"expected x, y, z or a 3-vector, got {value!r}")
        return AXES[value]
    axis = r.vector(value, where, 3)
    unit, norm = unit_vector(axis)
    if norm < 1e-9:
        raise r.error(where, f"the axis {axis.tolist()} is zero")
    return tuple(unit.tolist())
