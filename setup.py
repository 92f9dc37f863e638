"""Build of the optional C++ extensions ``_coal_batch``, ``_pin_kernels``, ``_rrt``, ``_newton``.

Everything else is declared in ``pyproject.toml``.

- ``_coal_batch`` batches Coal distance queries (see
  ``varplan_pin/geometry/_coal_batch.cpp``); it compiles against the headers
  of the ``libcoal`` wheel (with ``cmeel-eigen`` for Eigen).
- ``_pin_kernels`` runs Pinocchio's kinematics over batches and the IK loop
  (see ``varplan_pin/kinematics/_pin_kernels*.cpp``); it compiles against the
  headers of the ``pin`` wheel (with ``cmeel-boost``) and links its
  ``libpinocchio_default``.
- ``_rrt`` runs the seeding RRT-Connect's trees and loop (see
  ``varplan_pin/planning/_rrt.cpp``); it needs pybind11 only.
- ``_newton`` runs the augmented Lagrangian's inner projected Newton loop
  (see ``varplan_pin/solvers/_newton.cpp``); it needs pybind11 and Eigen.

All are optional and independent: if one cannot be built, the install still
succeeds and the package uses its Python path for that part (same answers,
slower).

The compile is most of an install's time, so (see ``BuildExt``): every
source file of both extensions is compiled at once, one per core, and
without debug information (``-g0``; Python's own flags carry ``-g``).
``_pin_kernels`` is three units for that (bindings, algorithms, model
loading; see ``_pin_kernels_core.hpp``).
"""

from __future__ import annotations

import importlib.util
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from setuptools import Extension, find_packages, setup
from setuptools.command.build_ext import build_ext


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

# -O2 for the kernels; -g0 drops the debug information that Python's CFLAGS
# ask for (-g): a large share of the compile, and nothing reads it.
COMPILE_ARGS = ["-std=c++17", "-O2", "-g0"]


def _extensions() -> list[Extension]:
    prefix = _cmeel_prefix()
    try:
        import pybind11
    except ImportError:
        return []
    # Needs pybind11 only. -ffp-contract=off: no fused multiply-adds, so that
    # the arithmetic rounds as numpy's (the Python fallback's) does.
    rrt = Extension(
        "varplan_pin.planning._rrt",
        ["varplan_pin/planning/_rrt.cpp"],
        include_dirs=[pybind11.get_include()],
        extra_compile_args=[*COMPILE_ARGS, "-ffp-contract=off"],
        language="c++",
        optional=True,
    )
    if prefix is None:
        return [rrt]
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
            extra_compile_args=COMPILE_ARGS,
            language="c++",
            optional=True,
        ),
        rrt,
    ]
    # Needs pybind11 and Eigen only.
    extensions.append(
        Extension(
            "varplan_pin.solvers._newton",
            ["varplan_pin/solvers/_newton.cpp"],
            include_dirs=include_dirs,
            extra_compile_args=COMPILE_ARGS,
            language="c++",
            optional=True,
        )
    )
    if (prefix / "include" / "pinocchio").is_dir():
        extensions.append(
            Extension(
                "varplan_pin.kinematics._pin_kernels",
                # Longest to compile first (BuildExt starts them in this order).
                [
                    "varplan_pin/kinematics/_pin_kernels_core.cpp",
                    "varplan_pin/kinematics/_pin_kernels_model.cpp",
                    "varplan_pin/kinematics/_pin_kernels.cpp",
                ],
                depends=["varplan_pin/kinematics/_pin_kernels_core.hpp"],
                include_dirs=include_dirs,
                define_macros=PINOCCHIO_DEFINITIONS,
                library_dirs=[str(prefix / "lib")],
                libraries=["pinocchio_default", "boost_serialization"],
                # varplan_pin imports pinocchio (which loads both) first.
                runtime_library_dirs=["$ORIGIN/../../cmeel.prefix/lib"],
                extra_compile_args=COMPILE_ARGS,
                language="c++",
                optional=True,
            )
        )
    return extensions


def _jobs() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class BuildExt(build_ext):
    """``build_ext`` that compiles the sources of all extensions at once.

    setuptools compiles one source at a time, extension after extension;
    here every source that needs building is compiled first, ``parallel``
    (``-j``; default: every usable core) at a time, in the order the
    extensions and their sources are listed. Then each extension is built
    as usual (``build_extension``), its compile returning those objects (or
    raising that source's error, which an ``optional`` extension turns into
    a warning as before).
    """

    def build_extensions(self) -> None:
        jobs = _jobs() if self.parallel in (None, False, True) else int(self.parallel)
        compile_one = self.compiler.compile
        todo = []
        for ext in self.extensions:
            target = self.get_ext_fullpath(ext.name)
            if not (self.force or _newer(ext.sources + ext.depends, target)):
                continue  # up to date: build_extension skips it too
            arguments = {
                "output_dir": self.build_temp,
                "macros": ext.define_macros[:] + [(name,) for name in ext.undef_macros],
                "include_dirs": ext.include_dirs,
                "debug": self.debug,
                "extra_postargs": ext.extra_compile_args or [],
                "depends": ext.depends,
            }
            todo += [(source, arguments) for source in ext.sources]
        # The object folders first, from this thread (the mkpath of older
        # setuptools is not safe to race).
        for source, _ in todo:
            (obj,) = self.compiler.object_filenames([source], output_dir=self.build_temp)
            self.mkpath(os.path.dirname(obj))
        done: dict[str, list[str] | Exception] = {}

        def run(job: tuple[str, dict]) -> None:
            source, arguments = job
            try:
                done[source] = compile_one([source], **arguments)
            except Exception as error:  # raised again by that extension's compile
                done[source] = error

        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            list(pool.map(run, todo))

        def compile(sources, *args, **kwargs):
            if not all(source in done for source in sources):
                return compile_one(sources, *args, **kwargs)
            objects = []
            for source in sources:
                if isinstance(done[source], Exception):
                    raise done[source]
                objects += done[source]
            return objects

        # Then the links, one extension after the other (they are short).
        parallel, self.parallel = self.parallel, None
        self.compiler.compile = compile
        try:
            super().build_extensions()
        finally:
            self.compiler.compile = compile_one
            self.parallel = parallel


def _newer(sources: list[str], target: str) -> bool:
    try:
        from setuptools.modified import newer_group
    except ImportError:  # setuptools < 69
        from distutils.dep_util import newer_group
    return newer_group(sources, target, "newer")


# The top-level robots/ and scenes/ folders ship inside the package as data
# (read with importlib.resources, see varplan_pin/data/__init__.py).
DATA_PACKAGES = {"varplan_pin.data.robots": "robots", "varplan_pin.data.scenes": "scenes"}

setup(
    packages=find_packages(include=["varplan_pin*"]) + list(DATA_PACKAGES),
    package_dir={"": ".", **DATA_PACKAGES},
    package_data={"varplan_pin": ["py.typed"], **{name: ["**/*"] for name in DATA_PACKAGES}},
    ext_modules=_extensions(),
    cmdclass={"build_ext": BuildExt},
)
