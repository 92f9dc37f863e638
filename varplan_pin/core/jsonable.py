"""Plain JSON values from numpy ones."""

from __future__ import annotations

from typing import Any

import numpy as np


def to_jsonable(value: Any, nonfinite_as_none: bool = False) -> Any:
    """``value`` with numpy types turned into Python ones (and NaN / inf into None if asked)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v, nonfinite_as_none) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v, nonfinite_as_none) for v in value]
    if isinstance(value, np.ndarray | np.generic):
        plain = value.tolist()
        return to_jsonable(plain, True) if nonfinite_as_none else plain
    if nonfinite_as_none and isinstance(value, float) and not np.isfinite(value):
        return None
    return value
