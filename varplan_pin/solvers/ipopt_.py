"""Ipopt (through CasADi's ``nlpsol``) on the same transcription as the AL backend.

The program handed to Ipopt is exactly :class:`~varplan_pin.transcription.Problem`::

    minimise    f(x)
    subject to  h(x) = 0,  g(x) <= 0,  lower <= x <= upper

Forward kinematics and Coal distances have no symbolic form in CasADi (the
``pin`` wheel has no ``pinocchio.casadi``), so ``f``, ``h`` and ``g`` enter as
:class:`casadi.Callback` objects. Each one declares ``has_jacobian`` and
returns, from ``get_jacobian``, another Callback that evaluates the problem's
own exact Jacobian (CasADi >= 3.6 Jacobian API: inputs are the nominal inputs
and the nominal outputs, the output is the Jacobian block). Finite differences
are disabled.

Hessian. By default (``hessian="model"``) Ipopt gets the Newton model of the
AL backend as its Hessian of the Lagrangian (:class:`_Hessian`): the action
exactly, the slope penalty by its majoriser, the end conditions' curvature
from differences of their exact Jacobians, and the known part of the KS
aggregate's curvature, ``rho`` times the softmax covariance of the pair
gradients (positive semidefinite; the distances' own curvature is unknown).
With ``hessian="lbfgs"`` Ipopt builds its limited-memory estimate instead:
on the planar paper scene its obstacle-free warm-up alone took 200-400
iterations (against 5-10 with the model) and the obstacle solves 200-1000.
Without the covariance term the model lets Ipopt take radian-long steps
through the obstacles and attempts run to their iteration limit.

Obstacle constraints. The transcription has one constraint per collision
sample and collision pair (``S * C``, thousands). By default
(``aggregation="ks"``) they are aggregated per sample by the
Kreisselmeier-Steinhauser function::

    G_s = m_s + (1 / rho) log sum_c exp(rho (g_sc - m_s)),   m_s = max_c g_sc,

whose gradient is the softmax-weighted sum of the pair gradients, taken from
the factored :class:`~varplan_pin.transcription.problem.ConstraintJacobian`. ``G_s >= m_s``,
so ``G_s <= 0`` implies every ``g_sc <= 0``: the aggregate is conservative,
by at most ``log(C_s) / rho`` where ``C_s`` counts the pairs within a few
``1 / rho`` of the worst one (far pairs contribute nothing). ``rho`` is set
from a length, ``ks_distance`` [m] (default a tenth of the clearance): the
scaled constraint is ``g ~ -(d - clearance) / reach`` near contact, so
``rho = reach / ks_distance``. With ``aggregation="none"`` every pair is
passed to Ipopt as its own row with the sparse pattern of the B-spline's local
support. That is much slower, nearly all of it inside Ipopt: each row gets a
slack and a multiplier, and the L-BFGS low-rank update multiplies the
backsolves of the larger KKT system. Hence ``"ks"`` by default.

Caching. Ipopt (through CasADi) asks for ``f``, ``grad f``, ``g`` and
``jac g`` separately at the same ``x``; one evaluation of the problem (value
and gradient of everything) is cached per distinct ``x``, so the collision
checks run once per point. ``function_evaluations`` counts these problem
evaluations; the number of Callback calls is in ``extra["callback_calls"]``.

Options. Keyword arguments of :func:`solve` are:

* ``ipopt_options``: a mapping of Ipopt options, passed untouched;
* ``"ipopt.<name>"`` keys (CasADi's own spelling, e.g. in a scene file's
  ``solver_options``): one Ipopt option each, passed untouched; they win over
  ``ipopt_options`` and both win over this backend's defaults;
* ``nlpsol_options``: a mapping of CasADi ``nlpsol`` options (not Ipopt's);
* this backend's own ``verbose``, ``aggregation``, ``ks_distance``,
  ``hessian`` (``"model"`` or ``"lbfgs"``), ``proximal`` (>= 0),
  ``abandon_above`` (stop, status ``"abandoned"``, once the objective
  exceeds this many times its start), and ``lam_g0``, ``lam_x0``
  (initial multipliers, as :func:`warm_start_options` gives them).

Any other keyword is an error, except ``max_outer`` (an augmented-Lagrangian
option that the planner passes to every backend for its warm start), which is
accepted and ignored, and recorded in ``extra["ignored_options"]``.

Defaults given to Ipopt (each can be overridden as above):

* ``hessian_approximation=exact`` with the model Hessian plus a proximal
  term on its diagonal: ``proximal`` (default :data:`DEFAULT_PROXIMAL`)
  times the action's largest curvature at the start, then doubled after a
  step longer than :data:`PROXIMAL_STEP` and halved after a short one. It
  keeps the steps where the distances' linearisation holds; a model term
  only, so the solutions are those of the problem (or
  ``limited-memory`` with ``limited_memory_initialization=constant`` and
  ``limited_memory_init_val`` the action's largest curvature,
  :func:`lbfgs_seed`, with ``hessian="lbfgs"``);
* ``mu_strategy=adaptive``: with the monotone update the barrier parameter
  falls by one factor per subproblem and most iterations are spent in the
  first subproblems (planar paper scene: 36 iterations in all instead of
  75-1200);
* ``tol=1e-3`` (Ipopt's scaled KKT error; the AL backend's ``dual_tol`` is
  ``1e-3`` too: with a tighter ``tol`` L-BFGS spends most of its iterations
  on the last digits of the objective), ``constr_viol_tol=1e-7`` on the scaled
  constraints (the AL's ``eq_tol``);
* ``max_iter=1000``, a deterministic budget (the planner's attempts are
  bounded by iterations, the deadline being only the safety net); the
  backend declares ``ipopt.max_iter`` as its evaluation budget, so the
  planner's smaller budgets for straight-line guesses and refinements apply
  to it as to the AL backend's ``max_evaluations``;
* ``max_wall_time`` from the deadline;
* silence (``print_level=0``, no banner, no timing) unless ``verbose=True``.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from varplan_pin.core.errors import InputError
from varplan_pin.solvers.solution import SolverOutput

if TYPE_CHECKING:
    from varplan_pin.transcription.evaluator import Evaluator

# Ipopt return_status -> the short statuses shared by the backends.
STATUS = {
    "Solve_Succeeded": "converged",
    "Solved_To_Acceptable_Level": "acceptable",
    "Feasible_Point_Found": "acceptable",
    "Maximum_Iterations_Exceeded": "max_iterations",
    "Maximum_WallTime_Exceeded": "time_limit",
    "Maximum_CpuTime_Exceeded": "time_limit",
    "Infeasible_Problem_Detected": "infeasible",
    "Restoration_Failed": "failed",
    "Search_Direction_Becomes_Too_Small": "stalled",
    "Diverging_Iterates": "failed",
    "User_Requested_Stop": "stopped",
    "Error_In_Step_Computation": "failed",
    "Not_Enough_Degrees_Of_Freedom": "failed",
    "Invalid_Problem_Definition": "failed",
    "Invalid_Option": "failed",
    "Invalid_Number_Detected": "failed",
}

DEFAULT_IPOPT = {
    "mu_strategy": "adaptive",
    "tol": 1e-3,
    "constr_viol_tol": 1e-7,
    "max_iter": 1000,
    "print_level": 0,
    "sb": "yes",
}

# With ``hessian="lbfgs"``: B0 = sigma I in every L-BFGS update, sigma from
# the objective (see lbfgs_seed).
LBFGS_IPOPT = {
    "hessian_approximation": "limited-memory",
    "limited_memory_initialization": "constant",
}

# The model Hessian's proximal term, in units of the action's largest
# curvature (lbfgs_seed), adapted to the steps (_Hessian._adapt_proximal):
# without it Ipopt's steps move joints by radians across obstacles that the
# distances' linearisation does not see (the AL backend bounds its steps by a
# trust region instead). MotionBenchMaker table_under_pick:3 (pose): 12 solves
# without it, one of 68 iterations with it, the AL backend's path length.
# Started at 3 (1 and 10 gave longer tails on the MotionBenchMaker set).
DEFAULT_PROXIMAL = 3.0
PROXIMAL_STEP = 0.25  # [rad] the step the weight aims at (the AL backend's max_step)
# The weight after a long step, at least, and at most, times its start. It
# has no floor: held at a hundredth of its start, the seeded solves on the
# paper's planar scene crawled to the 120-iteration cap (steps shrinking by
# about 1 % an iteration) and its obstacle-free warm-up took 120 iterations
# (35 without). A floor kept the paper's bars scene within reach while its
# refined re-solves diverged; they are now abandoned (WARM_ABANDON) and end
# their attempt, and without the floor bars plans in half the time.
PROXIMAL_RESTART = 0.01
PROXIMAL_MAX = 10.0

# Options of other backends that callers pass generically (see module docstring).
IGNORED = ("max_outer",)

# Ipopt's linear solvers. The CasADi wheel ships MUMPS (the default) and
# SPRAL; the HSL ones are loaded at run time from libhsl, Pardiso from its
# own library: without them Ipopt stops at once with "Invalid_Option" and the
# planner would see a failed solve, not the missing library.
HSL_SOLVERS = ("ma27", "ma57", "ma77", "ma86", "ma97")
LINEAR_SOLVERS = (*HSL_SOLVERS, "pardiso", "pardisomkl", "spral", "mumps", "custom")
_LINEAR_SOLVER_PROBLEMS: dict[tuple[str, Any], str | None] = {}


def check_options(options: Mapping[str, Any]) -> tuple[str, str] | None:
    """``(key, why)`` of the first option Ipopt would refuse at solve time, or None.

    Only the linear solver is checked here (Ipopt checks the others when the
    solver is built, :func:`nlp_solver`): it must be one Ipopt knows and can
    load on this machine.
    """
    entries = []
    if "ipopt.linear_solver" in options:
        entries.append(("ipopt.linear_solver", options["ipopt.linear_solver"]))
    nested = options.get("ipopt_options")
    if isinstance(nested, Mapping) and "linear_solver" in nested:
        entries.append(("ipopt_options.linear_solver", nested["linear_solver"]))
    library = options.get("ipopt.hsllib")
    if isinstance(nested, Mapping):
        library = nested.get("hsllib", library)
    for key, name in entries:
        if not isinstance(name, str):
            return key, f"expected a linear solver's name, got {name!r}"
        why = linear_solver_problem(name, library if isinstance(library, str) else None)
        if why:
            return key, why
    return None


def linear_solver_problem(name: str, hsllib: str | None = None) -> str | None:
    """Why Ipopt cannot use the linear solver ``name`` here, or None.

    A solver Ipopt knows is tried once per process on a one-variable problem
    (its output silenced), with ``hsllib`` (Ipopt's option naming the HSL
    library) if given: a missing library shows as ``Invalid_Option``.
    """
    if name not in LINEAR_SOLVERS:
        return f"{name!r} is not one of Ipopt's linear solvers ({', '.join(LINEAR_SOLVERS)})"
    if name == "custom":
        return None  # the caller brings its own solver object
    key = (name, hsllib)
    if key not in _LINEAR_SOLVER_PROBLEMS:
        loads = _linear_solver_loads(name, hsllib)
        _LINEAR_SOLVER_PROBLEMS[key] = None if loads else _install_hint(name)
    return _LINEAR_SOLVER_PROBLEMS[key]


def _install_hint(name: str) -> str:
    if name in HSL_SOLVERS:
        library = (
            "the HSL library (libhsl.so from https://licences.stfc.ac.uk/product/coin-hsl, "
            "on LD_LIBRARY_PATH or given by ipopt.hsllib)"
        )
    else:
        library = "its library (see Ipopt's documentation)"
    return (
        f"Ipopt cannot load the linear solver {name!r} here: it needs {library}; "
        "mumps (the default) comes with CasADi"
    )


def _linear_solver_loads(name: str, hsllib: str | None) -> bool:
    import contextlib
    import os
    import sys

    x = ca.MX.sym("x")
    options = {"ipopt.linear_solver": name, "ipopt.print_level": 0, "ipopt.sb": "yes"}
    if hsllib is not None:
        options["ipopt.hsllib"] = hsllib
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)  # Ipopt prints from C, past Python's streams
        os.dup2(devnull, 2)
        with contextlib.suppress(RuntimeError):
            probe = ca.nlpsol(
                "linear_solver_probe",
                "ipopt",
                {"x": x, "f": (x - 1) ** 2},
                {**options, "print_time": False},
            )
            probe(x0=0.0)
            return bool(probe.stats()["success"])
        return False
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


CACHE_SIZE = 4
# Push off the bounds of a warm start on a refined problem (see warm_start_options).
WARM_PUSH = 1e-6
# Barrier parameter of a warm start on a refined problem, held monotone: the
# new samples start violated with zero multipliers, the adaptive update reads
# the poor complementarity there as a call for a large barrier (up to 2 on
# the paper's bars scene), and the re-solve leaves the previous answer for
# the middle of the free space (objective 3.6 -> 24 -> 440 over three
# refinements) instead of settling the new samples.
WARM_MU = 1e-5
# A warm-started re-solve whose objective passes this many times its start
# has left the answer it was to polish (bars, with the barrier held: 4.3 ->
# 65 -> 302 -> 345 over three refinements of 120 iterations each): it is
# abandoned, and the planner's next attempt comes sooner.
WARM_ABANDON = 2.0


# ---------------------------------------------------------------- evaluation
@dataclass
class _Point:
    """Everything Ipopt may ask for at one ``x``, from one problem evaluation."""

    f: float
    grad: np.ndarray  # (nx,)
    h: np.ndarray  # (ne,)
    h_jac_values: np.ndarray  # nonzeros of dh/dx in the declared CCS order
    g_raw: np.ndarray  # the problem's own obstacle constraints (S * C,)
    g: np.ndarray  # what Ipopt sees: aggregated (S,) or raw (S * C,)
    g_jac_values: np.ndarray  # nonzeros of dg/dx in the declared CCS order


def _pattern(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]):
    """CasADi sparsity of the given triplets and the permutation into its CCS order.

    Values computed in triplet order ``v`` become CasADi's nonzeros as ``v[perm]``.
    """
    order = np.arange(1, rows.size + 1, dtype=float)
    csc = sp.csc_matrix((order, (rows, cols)), shape=shape)
    csc.sort_indices()
    perm = csc.data.astype(int) - 1
    sparsity = ca.Sparsity(shape[0], shape[1], csc.indptr.tolist(), csc.indices.tolist())
    return sparsity, perm


class _View:
    """The program of an evaluator, evaluated once per distinct ``x`` and shaped for CasADi.

    Args:
        source: The transcription's evaluator (each distinct ``x`` is one
            counted evaluation of it).
        aggregation: ``"ks"`` (one constraint per sample) or ``"none"``.
        rho: Kreisselmeier-Steinhauser sharpness, in units of the scaled ``g``.
    """

    def __init__(self, source: Evaluator, aggregation: str, rho: float):
        self.source = source
        self.aggregation = aggregation
        self.rho = rho
        self.cache: OrderedDict[bytes, _Point] = OrderedDict()
        self.evaluations = 0
        self.calls = {"f": 0, "grad_f": 0, "h": 0, "jac_h": 0, "g": 0, "jac_g": 0, "hess": 0}
        nx, n = source.num_variables, source.num_joints

        # Equalities: the start rows depend on p_0 only, the goal rows on p_n.
        ns, ne = source.num_start_rows, source.num_equalities
        rows = np.repeat(np.arange(ne), n)
        cols = np.concatenate([np.tile(np.arange(n), ns), np.tile(np.arange(nx - n, nx), ne - ns)])
        self.h_rows, self.h_cols = rows, cols
        self.h_sparsity, self.h_perm = _pattern(rows, cols, (ne, nx))

        # Obstacles: sample s depends on the control points in the support of
        # its basis row (k consecutive ones), all joints.
        basis = source.sample_basis
        num_samples, m = basis.shape
        nonzero = [np.flatnonzero(row) for row in basis]
        width = max(int(z[-1] - z[0] + 1) for z in nonzero) if num_samples else 1
        self.first = np.array([min(int(z[0]), m - width) for z in nonzero], dtype=int)
        self.width = width
        # (S, w): indices of the control points in each sample's support.
        self.support = self.first[:, None] + np.arange(width)[None, :]
        self.support_basis = np.take_along_axis(basis, self.support, axis=1)
        cols_s = (self.support[:, :, None] * n + np.arange(n)[None, None, :]).reshape(
            num_samples, -1
        )  # (S, w * N)
        self.num_columns = source.num_columns
        if aggregation == "ks" or self.num_columns <= 1:
            self.num_g = num_samples if source.num_inequalities else 0
            g_rows = np.repeat(np.arange(self.num_g), width * n)
            g_cols = cols_s[: self.num_g].ravel()
        else:
            c = self.num_columns
            self.num_g = num_samples * c
            g_rows = np.repeat(np.arange(self.num_g), width * n)
            g_cols = np.repeat(cols_s, c, axis=0).ravel()
        self.g_sparsity, self.g_perm = _pattern(g_rows, g_cols, (self.num_g, nx))
        self.aggregate = aggregation == "ks" and self.num_columns > 1

    def at(self, x: np.ndarray) -> _Point:
        """The cached evaluation at ``x`` (computed on a miss)."""
        key = np.ascontiguousarray(x, dtype=float).tobytes()
        point = self.cache.get(key)
        if point is not None:
            self.cache.move_to_end(key)
            return point
        point = self._evaluate(np.frombuffer(key, dtype=float).copy())
        self.cache[key] = point
        if len(self.cache) > CACHE_SIZE:
            self.cache.popitem(last=False)
        return point

    def _evaluate(self, x: np.ndarray) -> _Point:
        source = self.source
        source.count()
        self.evaluations += 1
        f, grad = source.objective(x)
        h, jh = source.equalities(x)
        h_values = jh[self.h_rows, self.h_cols][self.h_perm]
        g_raw, jg = source.inequalities(x, gradient=True)
        if self.num_g == 0:
            return _Point(float(f), grad, h, h_values, g_raw, g_raw, np.zeros(0))
        num_samples = self.support.shape[0]
        values = g_raw.reshape(num_samples, -1)
        if self.aggregate:
            g, weights = _softmax(values, self.rho)
            # dG_s/dq(s): the softmax-weighted pair gradients, summed over the
            # entries that have one (a few of the S x C).
            hit_s, hit_c, grads = jg.hits()
            weighted = weights[hit_s, hit_c][:, None] * grads
            point_grads = _sum_by_sample(hit_s, weighted, num_samples)[:, None, :]  # (S, 1, N)
        else:
            g, point_grads = g_raw, jg.point_grads  # (S, C, N)
        # Row (s, c), column (i, n): B[s, i] * dg_sc/dq_n, in triplet order.
        triplets = self.support_basis[:, None, :, None] * point_grads[:, :, None, :]
        return _Point(float(f), grad, h, h_values, g_raw, g, triplets.ravel()[self.g_perm])

    def aggregate_curvature(self, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``sum_s lam_s`` times the known part of ``Hess G_s``: the softmax covariance."""
        source = self.source
        nx, n = source.num_variables, source.num_joints
        out = np.zeros((nx, nx))
        active = np.flatnonzero(lam > 0)
        if not active.size:
            return out
        g_raw, jg = source.inequalities(x, gradient=True)
        num_samples = self.support.shape[0]
        _, w = _softmax(g_raw.reshape(num_samples, -1), self.rho)
        # The weighted first and second moments of the pair gradients, over
        # the entries that have one: Cov = E[a a^T] - E[a] E[a]^T per sample.
        hit_s, hit_c, grads = jg.hits()
        weighted = w[hit_s, hit_c][:, None] * grads  # (H, N)
        mean = _sum_by_sample(hit_s, weighted, num_samples)[active]
        outer = (weighted[:, :, None] * grads[:, None, :]).reshape(len(grads), n * n)
        second = _sum_by_sample(hit_s, outer, num_samples)[active].reshape(len(active), n, n)
        cov = second - mean[:, :, None] * mean[:, None, :]
        cov *= (self.rho * lam[active])[:, None, None]
        # sum_s B[s, i] B[s, j] Cov_s[a, b] at (i N + a, j N + b): one product.
        basis = source.sample_basis[active]  # (A, M)
        m = basis.shape[1]
        pairs = (basis[:, :, None] * basis[:, None, :]).reshape(len(active), m * m)
        full = (pairs.T @ cov.reshape(len(active), n * n)).reshape(m, m, n, n)
        out[...] = full.transpose(0, 2, 1, 3).reshape(nx, nx)
        return out

    def primal_residual(self, x: np.ndarray) -> float:
        """Largest violation of the problem's own (not aggregated) constraints."""
        point = self.at(x)
        return max(
            float(np.max(np.abs(point.h), initial=0.0)),
            float(np.max(point.g_raw, initial=0.0)),
        )


def _softmax(values: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise KS aggregate ``max + log(sum exp(rho (v - max))) / rho``.

    Returns:
        ``(aggregate (S,), softmax weights (S, C))``.
    """
    worst = values.max(axis=1)
    weights = np.exp(rho * (values - worst[:, None]))
    total = weights.sum(axis=1)
    weights /= total[:, None]
    return worst + np.log(total) / rho, weights


def _sum_by_sample(samples: np.ndarray, rows: np.ndarray, num_samples: int) -> np.ndarray:
    """``out[s] = sum of rows[h] with samples[h] == s``, shape (num_samples, K)."""
    k = rows.shape[1]
    if not len(rows):  # bincount of nothing would be integer-typed
        return np.zeros((num_samples, k))
    index = (np.asarray(samples, dtype=np.intp)[:, None] * k + np.arange(k)).ravel()
    return np.bincount(index, weights=rows.ravel(), minlength=num_samples * k).reshape(-1, k)


# ----------------------------------------------------------------- callbacks
# Every callback answers through CasADi's copy-free interface (eval_buffer):
# the inputs and outputs are the nonzero buffers, read and written in place.
# Building a DM from a numpy array costs about 0.1-0.3 us an element, several
# milliseconds an Ipopt iteration on the MotionBenchMaker problems. ``eval``
# stays for callers that ask for DMs.
def _vector(arg: ca.DM) -> np.ndarray:
    return np.asarray(arg.full(), dtype=float).ravel()


def _read(buffer) -> np.ndarray:
    """A copy of an input buffer (CasADi reuses its memory after the call)."""
    return np.frombuffer(buffer, dtype=np.float64).copy()


def _write(buffer, values: np.ndarray) -> int:
    """``values`` into an output buffer; 0 (success) for CasADi."""
    np.frombuffer(buffer, dtype=np.float64)[:] = values
    return 0


class _Jacobian(ca.Callback):
    """Exact Jacobian of one :class:`_Function` output, from the evaluator's cache.

    Inputs: the nominal input ``x`` and the nominal output (declared empty,
    as it is not used); output: the Jacobian with its structural pattern.
    """

    def __init__(self, name: str, parent: _Function, opts: dict):
        ca.Callback.__init__(self)
        self.parent = parent
        self.construct(name, opts)

    def get_n_in(self) -> int:
        return 2

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        if i == 0:
            return ca.Sparsity.dense(self.parent.nx, 1)
        return ca.Sparsity(self.parent.size, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self.parent.jacobian_sparsity()

    def eval(self, arg):
        return [self.parent.jacobian_value(_vector(arg[0]))]

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg, res) -> int:
        return _write(res[0], self.parent.jacobian_nonzeros(_read(arg[0])))


class _Function(ca.Callback):
    """One of ``f``, ``h``, ``g`` as a CasADi function of ``x`` with an exact Jacobian.

    Args:
        name: CasADi name.
        kind: ``"f"``, ``"h"`` or ``"g"``.
        evaluator: The shared, caching evaluator.
    """

    def __init__(self, name: str, kind: str, evaluator: _View):
        ca.Callback.__init__(self)
        self.kind = kind
        self.evaluator = evaluator
        self.nx = evaluator.source.num_variables
        self.size = {
            "f": 1,
            "h": evaluator.source.num_equalities,
            "g": evaluator.num_g,
        }[kind]
        self.jacobian_callback: _Jacobian | None = None
        # No finite differences, ever: a missing derivative must be an error.
        self.construct(name, {"enable_fd": False})

    def get_n_in(self) -> int:
        return 1

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.nx, 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.size, 1)

    def eval(self, arg):
        return [ca.DM(self._value(_vector(arg[0])))]

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg, res) -> int:
        return _write(res[0], self._value(_read(arg[0])))

    def _value(self, x: np.ndarray) -> np.ndarray:
        point = self.evaluator.at(x)
        self.evaluator.calls[self.kind] += 1
        return np.atleast_1d({"f": point.f, "h": point.h, "g": point.g}[self.kind])

    def jacobian_sparsity(self) -> ca.Sparsity:
        if self.kind == "f":
            return ca.Sparsity.dense(1, self.nx)
        if self.kind == "h":
            return self.evaluator.h_sparsity
        return self.evaluator.g_sparsity

    def jacobian_value(self, x: np.ndarray) -> ca.DM:
        return ca.DM(self.jacobian_sparsity(), self.jacobian_nonzeros(x))

    def jacobian_nonzeros(self, x: np.ndarray) -> np.ndarray:
        """The Jacobian's nonzeros at ``x``, in the order of :meth:`jacobian_sparsity`."""
        point = self.evaluator.at(x)
        self.evaluator.calls["grad_f" if self.kind == "f" else "jac_" + self.kind] += 1
        if self.kind == "f":
            return point.grad  # dense (1, nx): column-major is the gradient's order
        return point.h_jac_values if self.kind == "h" else point.g_jac_values

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        # Without it CasADi assumes a dense block and Ipopt factorises a dense
        # Jacobian; with it the local support of the B-spline is kept.
        return self.jacobian_sparsity()

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(self, name: str, inames, onames, opts) -> ca.Function:
        # CasADi does not own the Python object: keep it alive with the parent.
        self.jacobian_callback = _Jacobian(name, self, opts)
        return self.jacobian_callback


class _Hessian(ca.Callback):
    """The model Hessian of the Lagrangian, upper triangle (CasADi's ``hess_lag``).

    Inputs ``x``, ``p`` (empty), ``lam_f``, ``lam_g``; output
    ``lam_f * objective_hessian(x) + equality_curvature(x, lam_g[:ne])``: the
    action exactly, the slope penalty by its majoriser, the end conditions by
    differences of their exact Jacobians (the AL backend's Newton model). The
    obstacle rows contribute no curvature of their own; their first-order
    part enters through Ipopt's barrier terms.
    """

    def __init__(self, name: str, evaluator: _View, proximal: float = 0.0):
        ca.Callback.__init__(self)
        self.evaluator = evaluator
        source = evaluator.source
        # The proximal weight: starts at ``proximal`` and follows the steps
        # Ipopt took (the difference of the points of consecutive Hessian
        # calls, one an iteration), as a trust radius would.
        self.proximal_unit = proximal
        self.proximal = proximal
        self.last_x: np.ndarray | None = None
        self.nx, self.ng = source.num_variables, evaluator.num_g + source.num_equalities
        self.ne = source.num_equalities
        n = source.num_joints
        m = self.nx // n
        # Same joint (action and slope penalty) or both in an end block.
        joint = np.tile(np.arange(n), m)
        point = np.repeat(np.arange(m), n)
        same = joint[:, None] == joint[None, :]
        first, last = point == 0, point == m - 1
        ends = (first[:, None] & first[None, :]) | (last[:, None] & last[None, :])
        band = np.abs(point[:, None] - point[None, :]) < evaluator.width
        pattern = np.triu(same | ends | band)
        self.rows, self.cols = np.nonzero(pattern)
        self.sparsity, self.perm = _pattern(self.rows, self.cols, (self.nx, self.nx))
        self.construct(name, {})

    def get_n_in(self) -> int:
        return 4

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense((self.nx, 0, 1, self.ng)[i], 1)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self.sparsity

    def eval(self, arg):
        values = self._nonzeros(_vector(arg[0]), float(_vector(arg[2])[0]), _vector(arg[3]))
        return [ca.DM(self.sparsity, values)]

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg, res) -> int:
        values = self._nonzeros(_read(arg[0]), float(_read(arg[2])[0]), _read(arg[3]))
        return _write(res[0], values)

    def _nonzeros(self, x: np.ndarray, lam_f: float, lam_g: np.ndarray) -> np.ndarray:
        """The upper triangle's nonzeros at ``x``, in the order of ``self.sparsity``."""
        lam_h = lam_g[: self.ne]
        source = self.evaluator.source
        self.evaluator.calls["hess"] += 1
        hess = lam_f * source.objective_hessian(x)
        if np.any(lam_h):
            hess = hess + source.curvature(x, lam_h)
        if self.evaluator.aggregate:
            hess = hess + self.evaluator.aggregate_curvature(x, lam_g[self.ne :])
        if self.proximal_unit:
            self._adapt_proximal(x)
            hess.flat[:: self.nx + 1] += self.proximal
        return hess[self.rows, self.cols][self.perm]

    def _adapt_proximal(self, x: np.ndarray) -> None:
        """Double the proximal weight after a step longer than PROXIMAL_STEP in
        some joint (from PROXIMAL_RESTART times its start at least, were it
        faded below), up to PROXIMAL_MAX times its start; halve it after one
        shorter than a fifth of that, with no floor: long steps cross
        obstacles that the linearised distances do not see, and a weight
        that stays large makes the convergence linear near the solution."""
        if self.last_x is not None:
            step = float(np.max(np.abs(x - self.last_x), initial=0.0))
            if step > PROXIMAL_STEP:
                restart = self.proximal_unit * PROXIMAL_RESTART
                self.proximal = min(
                    self.proximal_unit * PROXIMAL_MAX, max(restart, 2.0 * self.proximal)
                )
            elif step < 0.2 * PROXIMAL_STEP:
                self.proximal *= 0.5
        self.last_x = x


# --------------------------------------------------------------------- solve
def lbfgs_seed(evaluator: Evaluator) -> float:
    """Scale ``sigma`` of the L-BFGS seed matrix ``B0 = sigma I`` [1/rad^2 units of f].

    The largest eigenvalue of the action's Hessian ``H (x) W`` (exact and
    constant: the action is quadratic). Ipopt's default seed ``s^T y / s^T s``
    starts from ``B0 = I``, far too flat for the default number of control
    points: its first steps move joints by radians, deep into obstacles, and
    runs end in worse local minima or at the time limit. The slope penalty's
    Gauss-Newton curvature is left out: it makes ``sigma`` larger and the runs
    slower.
    """
    return evaluator.action_curvature


def _split_options(options: dict[str, Any]) -> tuple[dict, dict, dict, list[str]]:
    """``(backend, ipopt, nlpsol, ignored)`` from :func:`solve`'s keyword arguments."""
    own = {
        "verbose",
        "aggregation",
        "ks_distance",
        "hessian",
        "proximal",
        "lam_g0",
        "lam_x0",
        "abandon_above",
    }
    backend: dict[str, Any] = {}
    ipopt: dict[str, Any] = {}
    nlpsol: dict[str, Any] = {}
    dotted: dict[str, Any] = {}
    ignored: list[str] = []
    for key, value in options.items():
        if key == "ipopt_options":
            if not isinstance(value, Mapping):
                raise TypeError(f"ipopt_options must be a mapping, got {value!r}")
            ipopt.update(value)
        elif key == "nlpsol_options":
            if not isinstance(value, Mapping):
                raise TypeError(f"nlpsol_options must be a mapping, got {value!r}")
            nlpsol.update(value)
        elif key.startswith("ipopt."):
            dotted[key[len("ipopt.") :]] = value
        elif key in own:
            backend[key] = value
        elif key in IGNORED:
            ignored.append(key)
        else:
            raise TypeError(
                f"unknown option {key!r} for the ipopt backend; expected 'ipopt.<name>', "
                f"ipopt_options, nlpsol_options, {sorted(own)}"
            )
    ipopt.update(dotted)
    return backend, ipopt, nlpsol, ignored


def program(view: _View, functions: dict[str, _Function]) -> tuple[dict, np.ndarray, np.ndarray]:
    """The CasADi NLP ``{x, f, g}`` of :func:`build`'s Callbacks and the bounds of ``g``.

    ``g`` stacks the end equalities (bounds 0, 0) and, when the problem has
    obstacles, the (aggregated) obstacle constraints (bounds -inf, 0).
    """
    source = view.source
    x = ca.MX.sym("x", source.num_variables)
    constraints = [functions["h"](x)]
    lbg = [np.zeros(source.num_equalities)]
    ubg = [np.zeros(source.num_equalities)]
    if "g" in functions:
        constraints.append(functions["g"](x))
        lbg.append(np.full(view.num_g, -np.inf))
        ubg.append(np.zeros(view.num_g))
    nlp = {"x": x, "f": functions["f"](x), "g": ca.vertcat(*constraints)}
    return nlp, np.concatenate(lbg), np.concatenate(ubg)


def nlp_solver(plugin: str, nlp: dict, options: dict) -> ca.Function:
    """``casadi.nlpsol`` of ``plugin``; an option it refuses is an InputError in one line."""
    try:
        return ca.nlpsol(f"varplan_{plugin}", plugin, nlp, options)
    except RuntimeError as exc:  # the plugin's or CasADi's own words, last line
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        raise InputError(
            f"{plugin} refused the options: {lines[-1] if lines else exc}",
            field="solver_options",
        ) from None


def build(
    source: Evaluator,
    aggregation: str = "ks",
    ks_distance: float | None = None,
) -> tuple[_View, dict[str, _Function]]:
    """The caching view and the Callbacks ``f``, ``h`` (and ``g``) of ``source``'s program.

    Exposed for tests and for users who want to build their own CasADi program.

    Args:
        source: The transcription's evaluator.
        aggregation: ``"ks"`` or ``"none"`` (see the module docstring).
        ks_distance: Smoothing length of the aggregate [m]; a tenth of the
            clearance by default.
    """
    if aggregation not in ("ks", "none"):
        raise ValueError(f"aggregation must be 'ks' or 'none', got {aggregation!r}")
    if ks_distance is None:
        ks_distance = 0.1 * source.clearance
    if not ks_distance > 0:
        raise ValueError(f"ks_distance must be > 0, got {ks_distance!r}")
    rho = source.rows_per_metre / ks_distance
    view = _View(source, aggregation, rho)
    functions = {"f": _Function("f", "f", view), "h": _Function("h", "h", view)}
    if view.num_g:
        functions["g"] = _Function("g", "g", view)
    return view, functions


def solve(
    evaluator: Evaluator,
    x0: np.ndarray,
    deadline: float | None = None,
    *,
    budget: int | None = None,
    **options: Any,
) -> SolverOutput:
    """Minimise the program of ``evaluator`` from ``x0`` with Ipopt.

    Args:
        evaluator: The program (:meth:`Problem.evaluator
            <varplan_pin.transcription.problem.Problem.evaluator>`); each
            distinct point Ipopt asks for is one counted evaluation.
        x0: Initial control points (row-major); clipped to the bounds.
        deadline: ``time.perf_counter()`` value at which to stop (Ipopt's
            ``max_wall_time``).
        budget: Ipopt iterations at most (its ``max_iter``; an
            ``ipopt.max_iter`` option wins over it).
        **options: See the module docstring: ``ipopt_options`` (mapping),
            ``"ipopt.<name>"`` keys, ``nlpsol_options`` (mapping),
            ``verbose`` (bool, Ipopt's own output), ``aggregation``
            (``"ks"`` or ``"none"``), ``ks_distance`` [m].

    Returns:
        A :class:`SolverOutput`; ``converged`` is Ipopt's success flag
        (solved, or solved to the acceptable level, status ``"acceptable"``),
        ``dual_residual`` Ipopt's scaled dual infeasibility at the last
        iterate, ``primal_residual`` the largest violation of the problem's
        own (not aggregated) constraints at ``x``, ``extra`` CasADi's
        statistics with the per-iteration ``history``.
    """
    t0 = time.perf_counter()
    backend, user_ipopt, user_nlpsol, ignored = _split_options(options)
    lo, hi = evaluator.lower, evaluator.upper
    x_start = np.asarray(x0, dtype=float).ravel().copy()
    if x_start.size != evaluator.num_variables:
        raise ValueError(f"x0 has {x_start.size} entries, expected {evaluator.num_variables}")
    x_start = np.clip(x_start, lo, hi)
    # Ipopt keeps its own iteration budget and clock (max_iter, max_wall_time).
    evaluator.set_budget(None, None)
    view, functions = build(evaluator, backend.get("aggregation", "ks"), backend.get("ks_distance"))
    remaining = np.inf if deadline is None else deadline - time.perf_counter()
    if remaining <= 0:
        return SolverOutput(
            x=x_start,
            converged=False,
            status="time_limit",
            message="time limit reached before Ipopt started",
            primal_residual=view.primal_residual(x_start),
            function_evaluations=evaluator.evaluations,
            wall_time=time.perf_counter() - t0,
            extra={"ignored_options": ignored},
        )
    if budget is not None:
        user_ipopt.setdefault("max_iter", int(budget))
    # CasADi does not own the Callbacks: ``callbacks`` keeps them alive through the solve.
    solver, lbg, ubg, callbacks = _solver(
        view, functions, backend, user_ipopt, user_nlpsol, remaining
    )
    start = {"x0": x_start, "lbx": lo, "ubx": hi, "lbg": lbg, "ubg": ubg}
    for key in ("lam_g0", "lam_x0"):
        if backend.get(key) is not None:
            start[key] = np.asarray(backend[key], dtype=float)
    sol = solver(**start)
    watch = callbacks.get("watch")
    return _output(view, solver.stats(), sol, watch, ignored, time.perf_counter() - t0)


def _solver(view: _View, functions, backend: dict, user_ipopt: dict, user_nlpsol: dict, remaining):
    """Ipopt's ``nlpsol`` of the view's program with this backend's options, the
    bounds of ``g`` and the Callbacks it uses beside ``functions`` (``"hessian"``,
    ``"watch"``), which the caller keeps alive while it solves."""
    verbose = bool(backend.get("verbose", False))
    nlp, lbg, ubg = program(view, functions)
    source = view.source
    ipopt_opts = dict(DEFAULT_IPOPT)
    if backend.get("hessian", "model") == "lbfgs":
        ipopt_opts.update(LBFGS_IPOPT, limited_memory_init_val=lbfgs_seed(source))
    if verbose:
        ipopt_opts.update(print_level=5, sb="no")
    if np.isfinite(remaining):
        ipopt_opts["max_wall_time"] = float(remaining)
    ipopt_opts.update(user_ipopt)  # the user's word is final
    nlpsol_opts = {"ipopt": ipopt_opts, "print_time": verbose, "error_on_fail": False}
    nlpsol_opts.update(user_nlpsol)
    if backend.get("hessian", "model") == "model":
        # On the obstacle-free warm-ups too: there it keeps the settled ends
        # near the guess (MotionBenchMaker pose, 10 a family: p95 2.9x the AL
        # backend's with it, 4.1-4.4x without it on the warm-ups).
        proximal = float(backend.get("proximal", DEFAULT_PROXIMAL)) * lbfgs_seed(source)
        model = _Hessian("hess_lag", view, proximal)
        ipopt_opts.setdefault("hessian_approximation", "exact")
        nlpsol_opts.setdefault("hess_lag", model)
    callbacks = {}
    if backend.get("hessian", "model") == "model":
        callbacks["hessian"] = model
    if backend.get("abandon_above") is not None:
        watch = _Watch("watch", source.num_variables, len(lbg), float(backend["abandon_above"]))
        nlpsol_opts.setdefault("iteration_callback", watch)
        callbacks["watch"] = watch
    return nlp_solver("ipopt", nlp, nlpsol_opts), lbg, ubg, callbacks


def _output(view: _View, stats: dict, sol: dict, watch, ignored: list, wall_time: float):
    """The :class:`SolverOutput` of one Ipopt run."""
    source = view.source
    # Ipopt honours the bounds up to its bound_relax_factor; the planner checks
    # joint limits exactly, so the answer is put back inside them.
    x_final = np.clip(_vector(sol["x"]), source.lower, source.upper)
    return_status = str(stats.get("return_status", "unknown"))
    status = STATUS.get(return_status, "failed")
    if watch is not None and watch.tripped:
        status = "abandoned"
        return_status = f"objective above {watch.factor:g} times its start"
    iterations = stats.get("iterations") or {}
    inf_du = iterations.get("inf_du") or []
    extra = {key: value for key, value in stats.items() if key != "iterations"}
    # CasADi's per-iteration record, the counterpart of the AL backend's history.
    extra["history"] = {
        key: [float(v) for v in iterations[key]]
        for key in ("obj", "inf_pr", "inf_du", "mu", "alpha_pr")
        if key in iterations
    }
    extra["lam_g"] = _vector(sol["lam_g"])
    extra["lam_x"] = _vector(sol["lam_x"])
    extra["callback_calls"] = dict(view.calls)
    extra["ignored_options"] = ignored
    extra["aggregation"] = "ks" if view.aggregate else "none"
    extra["ks_rho"] = view.rho if view.aggregate else None
    extra["num_ipopt_inequalities"] = view.num_g
    return SolverOutput(
        x=x_final,
        converged=bool(stats.get("success", False)),
        status=status,
        message=return_status,
        iterations=int(stats.get("iter_count", 0)),
        function_evaluations=source.evaluations,
        primal_residual=view.primal_residual(x_final),
        dual_residual=float(inf_du[-1]) if len(inf_du) else float("nan"),
        wall_time=wall_time,
        extra=extra,
    )


_OBJECTIVE_OUT = ca.nlpsol_out().index("f")  # where nlpsol's outputs give f


class _Watch(ca.Callback):
    """Ipopt's iteration callback: asks it to stop once the objective exceeds
    ``factor`` times its value at the first iterate."""

    def __init__(self, name: str, nx: int, ng: int, factor: float):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.factor = nx, ng, factor
        self.first: float | None = None
        self.tripped = False
        self.construct(name, {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        f = float(arg[_OBJECTIVE_OUT])
        if self.first is None:
            self.first = f
        self.tripped = f > self.factor * max(self.first, 1e-12)
        return [1 if self.tripped else 0]


def warm_start_options(previous: Evaluator, refined: Evaluator, output: SolverOutput) -> dict:
    """Options resuming ``output`` (a solve of ``previous``) on ``refined`` (more samples).

    Ipopt starts from the previous multipliers (``warm_start_init_point``):
    the old samples' (aggregated) obstacle rows keep theirs, the new samples
    start at zero, the end rows and the bounds keep theirs. The warm start's
    push off the bounds is small (:data:`WARM_PUSH`), so that the re-solve
    starts at the previous answer, and the barrier parameter is held
    monotone from :data:`WARM_MU` (the adaptive update would raise it on
    the new samples' poor complementarity and leave that answer). A
    re-solve whose objective passes :data:`WARM_ABANDON` times its start is
    abandoned.
    """
    extra = output.extra
    lam_g = np.asarray(extra.get("lam_g", ()), dtype=float)
    if lam_g.size == 0:
        return {}
    ne = previous.num_equalities
    num_old = len(previous.sample_params)
    columns = (lam_g.size - ne) // num_old if num_old and lam_g.size > ne else 0
    rows = np.searchsorted(refined.sample_params, previous.sample_params)
    mu = np.zeros((len(refined.sample_params), columns))
    if columns:
        mu[rows] = lam_g[ne:].reshape(num_old, columns)
    return {
        "lam_g0": np.concatenate([lam_g[:ne], mu.ravel()]),
        "lam_x0": np.asarray(extra["lam_x"], dtype=float),
        "ipopt.warm_start_init_point": "yes",
        "ipopt.warm_start_bound_push": WARM_PUSH,
        "ipopt.warm_start_mult_bound_push": WARM_PUSH,
        "ipopt.mu_strategy": "monotone",
        "ipopt.mu_init": WARM_MU,
        "abandon_above": WARM_ABANDON,
    }
