"""The switch that turns the optional C++ extensions off.

Every extension (``_coal_batch``, ``_pin_kernels``, ``_rrt``, ``_newton``) has
a Python path with the same answers (to rounding for ``_newton``); setting the
environment variable ``VARPLAN_PURE_PYTHON`` to a non-empty value other than
``0`` takes those paths (for tests that compare the two, and to rule an
extension out).
"""

from __future__ import annotations

import os

DISABLE_VARIABLE = "VARPLAN_PURE_PYTHON"


def pure_python() -> bool:
    """True if the environment asks for the Python paths instead of the extensions."""
    return os.environ.get(DISABLE_VARIABLE, "0") not in ("", "0")
