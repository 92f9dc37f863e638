"""Solver backends, registered by name behind guarded imports.

Each backend is a function ``solve(problem, x0, deadline, **options) ->
SolverOutput``; options are passed through untouched. Adding a backend is one
module and one line here.
"""

from __future__ import annotations

from collections.abc import Callable

from varplan_pin.core.errors import SolverNotFound
from varplan_pin.solvers.solution import SolverOutput

SolveFunction = Callable[..., SolverOutput]

solvers: dict[str, SolveFunction] = {}
install_hints: dict[str, str] = {}

from varplan_pin.solvers.augmented_lagrangian import solve as _al_solve  # noqa: E402

solvers["al"] = _al_solve

try:
    from varplan_pin.solvers.ipopt_ import solve as _ipopt_solve
except ImportError:
    install_hints["ipopt"] = "pip install casadi"
else:
    solvers["ipopt"] = _ipopt_solve

available_solvers = sorted(solvers)


def get_solver(name: str) -> SolveFunction:
    """The backend registered as ``name``; raises :class:`SolverNotFound`."""
    if name in solvers:
        return solvers[name]
    if name in install_hints:
        raise SolverNotFound(
            f"solver {name!r} is not installed ({install_hints[name]}); "
            f"available: {available_solvers}"
        )
    raise SolverNotFound(f"unknown solver {name!r}; available: {available_solvers}")


__all__ = ["SolverOutput", "available_solvers", "get_solver", "solvers"]
