"""Build of the optional C++ extensions ``varplan_pin._coal_batch`` and ``._pin_kernels``.

Everything else is declared in ``pyproject.toml``.

- ``_coal_batch`` batches Coal distance queries (see
  ``varplan_pin/_coal_batch.cpp``); it compiles against the headers of the
  ``libcoal`` wheel (with ``cmeel-eigen`` for Eigen).
- ``_pin_kernels`` runs Pinocchio's kinematics over batches and the IK loop
  (see ``varplan_pin/_pin_kernels.cpp``); it compiles against the headers of
  the ``pin`` wheel (with ``cmeel-boost``) and links its ``libpinocchio_default``.

Both are optional and independent: if one cannot be built, the install still
succeeds and the package uses its Python path for that part (same answers,
slower).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from setuptools import Extension, find_packages, setup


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


# Pinocchio's CMake config (pinocchioTargets.cmake) gives its users these
# definitions; the template instantiations of libpinocchio_default are only
# used, and the Boost.MPL limits only match, with them.
PINOCCHIO_DEFINITIONS = [
    ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
    ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
    ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
    ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
    ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None),
]


def _extensions() -> list[Extension]:
    prefix = _cmeel_prefix()
    try:
        import pybind11
    except ImportError:
        return []
    if prefix is None:
        return []
    include_dirs = [
        pybind11.get_include(),
        str(prefix / "include"),
        str(prefix / "include" / "eigen3"),
    ]
    extensions = [
        Extension(
            "varplan_pin.geometry._coal_batch",
            ["varplan_pin/geometry/_coal_batch.cpp"],
            include_dirs=include_dirs,
            library_dirs=[str(prefix / "lib")],
            libraries=["coal"],
            # Installed next to the cmeel prefix, or found already loaded:
            # varplan_pin imports coal (which loads libcoal.so) first.
            runtime_library_dirs=["$ORIGIN/../../cmeel.prefix/lib"],
            extra_compile_args=["-std=c++17", "-O2"],
            language="c++",
            optional=True,
        )
    ]
    if (prefix / "include" / "pinocchio").is_dir():
        extensions.append(
            Extension(
                "varplan_pin.kinematics._pin_kernels",
                ["varplan_pin/kinematics/_pin_kernels.cpp"],
                include_dirs=include_dirs,
                define_macros=PINOCCHIO_DEFINITIONS,
                library_dirs=[str(prefix / "lib")],
                libraries=["pinocchio_default", "boost_serialization"],
                # varplan_pin imports pinocchio (which loads both) first.
                runtime_library_dirs=["$ORIGIN/../../cmeel.prefix/lib"],
                extra_compile_args=["-std=c++17", "-O2"],
                language="c++",
                optional=True,
            )
        )
    return extensions


# The top-level robots/ and scenes/ folders ship inside the package as data
# (read with importlib.resources, see varplan_pin/data/__init__.py).
DATA_PACKAGES = {"varplan_pin.data.robots": "robots", "varplan_pin.data.scenes": "scenes"}

setup(
    packages=find_packages(include=["varplan_pin*"]) + list(DATA_PACKAGES),
    package_dir={"": ".", **DATA_PACKAGES},
    package_data={"varplan_pin": ["py.typed"], **{name: ["**/*"] for name in DATA_PACKAGES}},
    ext_modules=_extensions(),
)
