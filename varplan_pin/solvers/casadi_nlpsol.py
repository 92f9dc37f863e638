"""Other CasADi ``nlpsol`` plugins on the same transcription as Ipopt.

The program is the one :mod:`varplan_pin.solvers.ipopt_` hands to Ipopt
(the same Callbacks, the same Kreisselmeier-Steinhauser aggregation of the
obstacle constraints, see :func:`varplan_pin.solvers.ipopt_.build`); only the
plugin differs. The Callbacks give exact first derivatives and no second
ones, so a plugin must approximate the Hessian of the Lagrangian (L-BFGS or
BFGS). The plugins that do, on this transcription, are registered as
``casadi:<plugin>`` backends (see :data:`PLUGINS`); the others CasADi knows
are listed with the reason they are not (:data:`NOT_USABLE`).

Options of :func:`solve`: ``plugin_options`` (a mapping of the plugin's own
options, over this module's defaults), ``nlpsol_options`` (CasADi's common
``nlpsol`` options), ``verbose``, and the transcription's ``aggregation`` and
``ks_distance`` as for Ipopt.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.solvers.ipopt_ import build, lbfgs_seed, nlp_solver, program
from varplan_pin.solvers.solution import SolverOutput

if TYPE_CHECKING:
    from varplan_pin.transcription.evaluator import Evaluator

_QUIET_SQP = {
    "hessian_approximation": "limited-memory",
    "max_iter": 200,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
    "qpsol": "qpoases",
    "qpsol_options": {"printLevel": "none", "error_on_fail": False},
}

#: Plugins that solve this transcription, with the defaults given to them.
PLUGINS: dict[str, dict[str, Any]] = {
    # Ipopt's interior point inside Bonmin (a MINLP solver: with no integer
    # variables it is Ipopt with Bonmin's defaults), L-BFGS Hessian.
    "bonmin": {
        "bonmin": {
            "hessian_approximation": "limited-memory",
            "print_level": 0,
            "bb_log_level": 0,
            "nlp_log_level": 0,
            "sb": "yes",
            "tol": 1e-3,
        }
    },
    # CasADi's SQP with qpOASES subproblems and an L-BFGS Hessian.
    "sqpmethod": dict(_QUIET_SQP),
    # CasADi's feasible SQP (iterates kept feasible once feasible).
    "feasiblesqpmethod": dict(_QUIET_SQP),
}

#: Plugins CasADi may name that cannot solve this transcription, and why.
NOT_USABLE: dict[str, str] = {
    "blocksqp": "asks for second derivatives of the constraint Jacobian, which the "
    "Callback-based NLP does not provide",
    "alpaqa": "asks for second derivatives of the constraint Jacobian",
    "fatrop": "asks for second derivatives of the constraint Jacobian (and an OCP structure)",
    "uno": "asks for second derivatives of the constraint Jacobian",
    "qrsqp": "its QP solver (qrqp) fails on the subproblems of this transcription",
    "scpgen": "needs a symbolic (SX) problem",
    "ampl": "needs a symbolic (SX) problem and an AMPL solver binary",
    "knitro": "needs the commercial KNITRO library and a licence",
    "snopt": "needs the commercial SNOPT library and a licence",
    "worhp": "needs the WORHP library and a licence",
    "conopt": "needs the commercial CONOPT library and a licence",
    "madnlp": "needs MadNLP (Julia), not part of the casadi wheel",
}


@contextlib.contextmanager
def _c_stdout_silenced():
    """Standard output of C++ code sent to the null device (some plugins, such as
    Bonmin, print logs that no option turns off)."""
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(null)
        os.close(saved)


def plugin_present(plugin: str) -> bool:
    """Whether the installed CasADi has ``plugin`` (it can be loaded)."""
    try:
        return bool(ca.has_nlpsol(plugin))
    except Exception:  # noqa: BLE001  (CasADi raises bare errors for unknown plugins)
        return False


def solve(
    evaluator: Evaluator,
    x0: np.ndarray,
    deadline: float | None = None,
    *,
    budget: int | None = None,
    plugin: str,
    plugin_options: Mapping[str, Any] | None = None,
    nlpsol_options: Mapping[str, Any] | None = None,
    verbose: bool = False,
    aggregation: str = "ks",
    ks_distance: float | None = None,
) -> SolverOutput:
    """Minimise the program of ``evaluator`` from ``x0`` with the CasADi plugin ``plugin``.

    Args:
        evaluator: The program; each distinct point is one counted evaluation.
        x0: Initial control points (row-major); clipped to the bounds.
        deadline: ``time.perf_counter()`` value at which to stop (CasADi's
            ``max_wall_time`` where the plugin has one; else only checked before).
        budget: Counted evaluations at most (None: the plugin's own limits); a
            plugin stopped by it ends with status ``"max_evaluations"`` at ``x0``
            (CasADi gives no point back from an interrupted plugin).
        plugin: One of :data:`PLUGINS`.
        plugin_options: The plugin's own options, over this module's defaults.
        nlpsol_options: CasADi's common ``nlpsol`` options.
        verbose: The plugin's own output.
        aggregation: ``"ks"`` or ``"none"``, as for Ipopt.
        ks_distance: Smoothing length of the aggregate [m], as for Ipopt.
    """
    t0 = time.perf_counter()
    if plugin not in PLUGINS:
        raise InputError(f"unknown CasADi plugin {plugin!r}; usable: {sorted(PLUGINS)}")
    lo, hi = evaluator.lower, evaluator.upper
    x_start = np.clip(np.asarray(x0, dtype=float).ravel(), lo, hi)
    evaluator.set_budget(budget, None)
    view, functions = build(evaluator, aggregation, ks_distance)
    remaining = np.inf if deadline is None else deadline - time.perf_counter()
    if remaining <= 0:
        return SolverOutput(
            x=x_start,
            converged=False,
            status="time_limit",
            message=f"time limit reached before {plugin} started",
            primal_residual=view.primal_residual(x_start),
            wall_time=time.perf_counter() - t0,
        )
    nlp, lbg, ubg = program(view, functions)
    options = {
        key: (dict(value) if isinstance(value, dict) else value)
        for key, value in PLUGINS[plugin].items()
    }
    if plugin == "bonmin":
        options["bonmin"]["limited_memory_init_val"] = lbfgs_seed(evaluator)
        if np.isfinite(remaining):
            options["bonmin"]["max_wall_time"] = float(remaining)
    for key, value in (plugin_options or {}).items():
        if isinstance(value, Mapping) and isinstance(options.get(key), dict):
            options[key].update(value)
        else:
            options[key] = value
    options.update({"print_time": bool(verbose), "error_on_fail": False})
    options.update(nlpsol_options or {})
    solver = nlp_solver(plugin, nlp, options)
    try:
        with contextlib.nullcontext() if verbose else _c_stdout_silenced():
            sol = solver(x0=x_start, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
    except RuntimeError as exc:  # the plugin failed inside: a failed solve, not a crash
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        spent = budget is not None and evaluator.evaluations >= budget
        return SolverOutput(
            x=x_start,
            converged=False,
            status="max_evaluations" if spent else "failed",
            message=f"{plugin} failed: {lines[-1] if lines else exc}",
            function_evaluations=evaluator.evaluations,
            primal_residual=view.primal_residual(x_start),
            wall_time=time.perf_counter() - t0,
            extra={"plugin": plugin, "callback_calls": dict(view.calls)},
        )
    stats = solver.stats()
    x_final = np.clip(np.asarray(sol["x"], dtype=float).ravel(), lo, hi)
    converged = bool(stats.get("success", False))
    status_text = str(stats.get("return_status", "unknown"))
    return SolverOutput(
        x=x_final,
        converged=converged,
        status="converged" if converged else "failed",
        message=status_text,
        iterations=int(stats.get("iter_count", 0) or 0),
        function_evaluations=evaluator.evaluations,
        primal_residual=view.primal_residual(x_final),
        wall_time=time.perf_counter() - t0,
        extra={"plugin": plugin, "callback_calls": dict(view.calls)},
    )
