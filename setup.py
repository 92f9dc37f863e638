"""Build of the optional C++ extension ``varplan_pin._coal_batch``.

Everything else is declared in ``pyproject.toml``. The extension batches Coal
distance queries (see ``varplan_pin/_coal_batch.cpp``); it compiles against
the headers of the ``libcoal`` wheel (with ``cmeel-eigen`` for Eigen) and is
optional: if it cannot be built, the install still succeeds and
``CollisionWorld`` uses its pure-Python loop (same answers, slower).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from setuptools import Extension, setup


def _cmeel_prefix() -> Path | None:
    """``.../site-packages/cmeel.prefix`` of the environment that holds coal."""
    spec = importlib.util.find_spec("cmeel_pth") or importlib.util.find_spec("cmeel")
    if spec is None or spec.origin is None:
        return None
    prefix = Path(spec.origin).resolve().parent
    while prefix.name != "site-packages" and prefix != prefix.parent:
        prefix = prefix.parent
    candidate = prefix / "cmeel.prefix"
    return candidate if (candidate / "include" / "coal").is_dir() else None


def _extensions() -> list[Extension]:
    prefix = _cmeel_prefix()
    try:
        import pybind11
    except ImportError:
        return []
    if prefix is None:
        return []
    return [
        Extension(
            "varplan_pin._coal_batch",
            ["varplan_pin/_coal_batch.cpp"],
            include_dirs=[
                pybind11.get_include(),
                str(prefix / "include"),
                str(prefix / "include" / "eigen3"),
            ],
            library_dirs=[str(prefix / "lib")],
            libraries=["coal"],
            # Installed next to the cmeel prefix, or found already loaded:
            # varplan_pin imports coal (which loads libcoal.so) first.
            runtime_library_dirs=["$ORIGIN/../cmeel.prefix/lib"],
            extra_compile_args=["-std=c++17", "-O2"],
            language="c++",
            optional=True,
        )
    ]


setup(ext_modules=_extensions())
