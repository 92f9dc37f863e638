"""Checked access to fields of parsed input (YAML, JSON, option mappings).

Every error is an :class:`~varplan_pin.core.errors.InputError` that names the
file, the dotted field and the value, so that the CLI prints it on one line.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError

#: Largest coordinate or length accepted in a scene [m]: Coal's bounding
#: volumes overflow far below float's range (1e18 already fails), and no
#: manipulator scene spans more than a few kilometres.
MAX_COORDINATE = 1e6


def unknown_message(unknown: list, allowed: set[str]) -> str:
    """``unknown field(s) [...]`` with a "did you mean" for the first, and what is allowed."""
    text = f"unknown field(s) {unknown}"
    close = difflib.get_close_matches(str(unknown[0]), sorted(allowed), n=1)
    if close:
        text += f"; did you mean {close[0]!r}?"
    return f"{text} (allowed: {', '.join(sorted(allowed))})"


def read_text_file(path: str | Path, what: str) -> str:
    """The UTF-8 text of ``path``; an :class:`InputError` naming it if unreadable.

    Args:
        path: The file.
        what: What it should be (``"scene"``, ``"DH table"``, ...), for the message.
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {what} ({exc.strerror})", source=str(path)) from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{what} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})",
            source=str(path),
        ) from None


class FieldReader:
    """Field access that names the file and the dotted field in every error."""

    def __init__(self, source: str | None, context: str = ""):
        self.source = source
        self.context = context  # put before every message, e.g. "obstacle 'shelf': "

    def error(self, field_name: str, message: str) -> InputError:
        return InputError(self.context + message, self.source, field_name)

    def mapping(self, value: Any, where: str, allowed: set[str], required: set[str] = frozenset()):
        if not isinstance(value, dict):
            raise self.error(where, f"expected a mapping, got {value!r}")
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
            raise self.error(where, f"expected a number, got {value!r}")
        if not np.isfinite(value):
            raise self.error(where, f"expected a finite number, got {value!r}")
        if bound is not None and abs(value) > bound:
            raise self.error(
                where, f"{value!r} is out of range; expected at most {bound:g} in size"
            )
        if positive and value <= 0:
            raise self.error(where, f"expected a number > 0, got {value!r}")
        return float(value)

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
            raise self.error(where, f"expected a list of numbers, got {value!r}")
        if size is not None and len(value) != size:
            raise self.error(where, f"expected {size} numbers, got {len(value)}: {value!r}")
        return np.array(
            [self.number(v, f"{where}[{i}]", positive, bound) for i, v in enumerate(value)]
        )

    def path(self, value: Any, where: str, base: Path) -> Path:
        if not isinstance(value, str) or not value:
            raise self.error(where, f"expected a file path, got {value!r}")
        path = (base / value).resolve()
        if not path.is_file():
            raise self.error(where, f"file {str(path)!r} does not exist")
        return path


def placement_from_data(r: FieldReader, data: dict, where: str) -> pin.SE3:
    """The pose given by ``xyz`` [m] and ``rpy`` [rad] or ``quat_xyzw`` in ``data``."""
    xyz = r.vector(data.get("xyz", [0, 0, 0]), f"{where}.xyz", 3, bound=MAX_COORDINATE)
    if "quat_xyzw" in data and "rpy" in data:
        raise r.error(where, "give either rpy or quat_xyzw, not both")
    if "quat_xyzw" in data:
        q = r.vector(data["quat_xyzw"], f"{where}.quat_xyzw", 4)
        if np.linalg.norm(q) < 1e-9:
            raise r.error(f"{where}.quat_xyzw", f"zero quaternion {q.tolist()}")
        rotation = pin.Quaternion(q[3], q[0], q[1], q[2]).normalized().matrix()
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
    norm = float(np.linalg.norm(axis))
    if norm < 1e-9:
        raise r.error(where, f"the axis {axis.tolist()} is zero")
    return tuple((axis / norm).tolist())
