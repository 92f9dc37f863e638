"""Checked access to fields of parsed input (YAML, JSON, option mappings).

Every error is an :class:`~varplan_pin.core.errors.InputError` that names the
file, the dotted field and the value, so that the CLI prints it on one line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from varplan_pin.core.errors import InputError


class FieldReader:
    """Field access that names the file and the dotted field in every error."""

    def __init__(self, source: str):
        self.source = source

    def error(self, field_name: str, message: str) -> InputError:
        return InputError(message, self.source, field_name)

    def mapping(self, value: Any, where: str, allowed: set[str], required: set[str] = frozenset()):
        if not isinstance(value, dict):
            raise self.error(where, f"expected a mapping, got {value!r}")
        unknown = set(value) - allowed
        if unknown:
            raise self.error(
                where, f"unknown field(s) {sorted(unknown)}; allowed: {sorted(allowed)}"
            )
        for key in sorted(required - set(value)):
            raise self.error(f"{where}.{key}" if where else key, "missing required field")
        return value

    def number(self, value: Any, where: str, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(where, f"expected a number, got {value!r}")
        if not np.isfinite(value):
            raise self.error(where, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.error(where, f"expected a number > 0, got {value!r}")
        return float(value)

    def vector(self, value: Any, where: str, size: int | None, positive: bool = False):
        if not isinstance(value, list | tuple):
            raise self.error(where, f"expected a list of numbers, got {value!r}")
        if size is not None and len(value) != size:
            raise self.error(where, f"expected {size} numbers, got {len(value)}: {value!r}")
        return np.array([self.number(v, f"{where}[{i}]", positive) for i, v in enumerate(value)])

    def path(self, value: Any, where: str, base: Path) -> Path:
        if not isinstance(value, str) or not value:
            raise self.error(where, f"expected a file path, got {value!r}")
        path = (base / value).resolve()
        if not path.is_file():
            raise self.error(where, f"file {str(path)!r} does not exist")
        return path


def placement_from_data(r: FieldReader, data: dict, where: str) -> pin.SE3:
    """The pose given by ``xyz`` [m] and ``rpy`` [rad] or ``quat_xyzw`` in ``data``."""
    xyz = r.vector(data.get("xyz", [0, 0, 0]), f"{where}.xyz", 3)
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
