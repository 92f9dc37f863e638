"""Solver backends, registered by name with a declaration of what each takes.

- ``al``: the paper's augmented Lagrangian method (always available);
- ``ipopt``: Ipopt through CasADi (``pip install casadi``);
- ``casadi:<plugin>``: CasADi's other ``nlpsol`` plugins that solve the same
  NLP (:data:`CASADI_PLUGINS`); :func:`unavailable_backends` lists the ones
  that cannot, with the reason.

A backend module defines ``solve(problem, x0, deadline, **options) ->
SolverOutput``; registering it is one :class:`Backend` and a call to
:func:`register_backend` (see ``docs/extending.md``). Options are passed
through to ``solve`` after :meth:`Backend.check_options`.
"""

from __future__ import annotations

from collections.abc import Callable

from varplan_pin.core.errors import SolverNotFound
from varplan_pin.solvers.backend import Backend, OptionSpec
from varplan_pin.solvers.solution import SolverOutput

BACKENDS: dict[str, Backend] = {}


def register_backend(backend: Backend) -> Backend:
    """Make ``backend`` selectable by its name (replacing one of the same name)."""
    BACKENDS[backend.name] = backend
    return backend


_float = OptionSpec("float")
_positive = OptionSpec("float", positive=True)
_count = OptionSpec("int", positive=True)
_multipliers = OptionSpec("vector", nullable=True)
# The options of every backend built on the CasADi NLP of ipopt_.build.
_CASADI_NLP_OPTIONS = {
    "nlpsol_options": OptionSpec("mapping"),
    "verbose": OptionSpec("bool"),
    "aggregation": OptionSpec("str", choices=("ks", "none")),
    "ks_distance": OptionSpec("float", positive=True, nullable=True),
}

register_backend(
    Backend(
        name="al",
        module="varplan_pin.solvers.augmented_lagrangian",
        description="the paper's augmented Lagrangian method (projected Gauss-Newton inner solves)",
        requires=("scipy",),
        options={
            "max_outer": _count,
            "inner": OptionSpec("str", choices=("newton", "lbfgsb")),
            "inner_max_iterations": _count,
            "inner_gtol": _positive,
            "first_inner_gtol": _positive,
            "max_step": _positive,
            "inner_rtol": OptionSpec("float"),
            "max_evaluations": _count,
            "penalty_init": _positive,
            "penalty_growth": _positive,
            "penalty_max": _positive,
            "feasibility_ratio": _positive,
            "eq_tol": _positive,
            "ineq_tol": _positive,
            "dual_tol": _positive,
            "objective_rtol": _positive,
            "equality_multipliers": _multipliers,
            "inequality_multipliers": _multipliers,
            "verbose": OptionSpec("bool"),
        },
        budget_unit="evaluations",
        budget_option="max_evaluations",
        warm_starts=True,
    )
)
register_backend(
    Backend(
        name="ipopt",
        module="varplan_pin.solvers.ipopt_",
        description="Ipopt (interior point) through CasADi, the problem's model Hessian",
        requires=("casadi",),
        install_hint="pip install casadi",
        options={
            "ipopt_options": OptionSpec("mapping"),
            **_CASADI_NLP_OPTIONS,
            "hessian": OptionSpec(
                "str",
                choices=("model", "lbfgs"),
                doc="the problem's model Hessian (default) or Ipopt's L-BFGS",
            ),
            "proximal": OptionSpec(
                "float",
                nonnegative=True,
                doc="proximal term of the model Hessian, in units of the action's "
                "largest curvature (default 1; 0: none)",
            ),
            "abandon_above": OptionSpec(
                "float",
                nonnegative=True,
                doc="stop once the objective exceeds this many times its start "
                "(status 'abandoned'; warm-started re-solves get 2)",
            ),
            "max_outer": OptionSpec("int", doc="accepted for other backends' sake, ignored"),
            "lam_g0": _multipliers,
            "lam_x0": _multipliers,
        },
        option_prefixes=("ipopt.",),
        # Iterations, each one or a few problem evaluations (the Hessian is
        # the problem's model, not a quasi-Newton estimate built from them).
        budget_unit="iterations",
        budget_option="ipopt.max_iter",
        warm_starts=True,
        option_check="check_options",
    )
)


# CasADi's other nlpsol plugins, through the same transcription as Ipopt
# (varplan_pin.solvers.casadi_nlpsol). Their names are fixed here so that
# listing them imports no CasADi; whether the installed CasADi has each one
# is checked when they are listed or selected.
CASADI_PLUGINS = ("bonmin", "sqpmethod", "feasiblesqpmethod")


def _has_plugin(plugin: str) -> Callable[[], bool]:
    def present() -> bool:
        from varplan_pin.solvers.casadi_nlpsol import plugin_present

        return plugin_present(plugin)

    return present


for _plugin in CASADI_PLUGINS:
    register_backend(
        Backend(
            name=f"casadi:{_plugin}",
            module="varplan_pin.solvers.casadi_nlpsol",
            description=f"CasADi's {_plugin} plugin on the Ipopt backend's NLP, "
            "Hessian by quasi-Newton updates",
            requires=("casadi",),
            install_hint="pip install casadi",
            options={"plugin_options": OptionSpec("mapping"), **_CASADI_NLP_OPTIONS},
            fixed_options={"plugin": _plugin},
            present=_has_plugin(_plugin),
        )
    )


def unavailable_backends() -> dict[str, str]:
    """Backends that cannot be selected here, with the reason (install hint or why)."""
    out = {
        name: backend.install_hint or "its requirements are not installed"
        for name, backend in BACKENDS.items()
        if not backend.available
    }
    from importlib.util import find_spec

    if find_spec("casadi") is not None:
        from varplan_pin.solvers.casadi_nlpsol import NOT_USABLE

        out.update({f"casadi:{plugin}": why for plugin, why in NOT_USABLE.items()})
    return out


def available_backends() -> list[str]:
    """Names of the registered backends whose requirements are installed."""
    return sorted(name for name, b in BACKENDS.items() if b.available)


def get_backend(name: str) -> Backend:
    """The backend registered as ``name``; raises :class:`SolverNotFound`."""
    backend = BACKENDS.get(name)
    if backend is not None and backend.available:
        return backend
    present = available_backends()
    if backend is not None:
        raise SolverNotFound(
            f"solver {name!r} is not installed ({backend.install_hint}); available: {present}"
        )
    why = unavailable_backends().get(name)
    if why:
        raise SolverNotFound(f"solver {name!r} is not usable here ({why}); available: {present}")
    raise SolverNotFound(f"unknown solver {name!r}; available: {present}")


def get_solver(name: str) -> Callable[..., SolverOutput]:
    """The ``solve`` function of backend ``name`` (:meth:`Backend.solve`)."""
    return get_backend(name).solve


def __getattr__(name: str):
    # ``available_solvers`` is computed on access: registering a backend or
    # installing a requirement changes it.
    if name == "available_solvers":
        return available_backends()
    raise AttributeError(name)


__all__ = [
    "BACKENDS",
    "Backend",
    "OptionSpec",
    "SolverOutput",
    "available_backends",
    "unavailable_backends",
    "get_backend",
    "get_solver",
    "register_backend",
]
