"""The paper's augmented Lagrangian method (Sec. 5.4), with safeguards.

Each outer iteration minimises, over ``x`` within the joint-limit bounds,
the Powell-Hestenes-Rockafellar augmented Lagrangian::

    F(x) = f + lambda . h + D/2 |h|^2
           + 1/(2D) sum_l [max(0, mu_l + D g_l)^2 - mu_l^2]

with exact gradients, by one of two inner methods:

* ``inner="newton"`` (default): a projected Gauss-Newton method. Its model
  Hessian is exact for the action, the reweighted least-squares majoriser of
  the slope penalty, and ``D J^T J`` for the active penalty terms; bounds are
  handled by freezing variables at an active bound and projecting, with an
  Armijo backtracking line search and Levenberg damping on failure.
* ``inner="lbfgsb"``: L-BFGS-B, the bound-constrained quasi-Newton method.
  It needs hundreds of iterations per outer step once ``D`` is large (the
  subproblems are ill-conditioned), so it is kept as an option, not the
  default.

Then it updates the multipliers ``lambda <- lambda + D h``, ``mu <- max(0, mu +
D g)`` (both safeguarded, as in ALGENCAN) and multiplies the penalty ``D`` by
``penalty_growth`` when the infeasibility did not shrink by
``feasibility_ratio``. For inequalities this is the paper's ``max(0, g)^2``
term in its shifted form, which stays smooth as multipliers grow. Iterates
may be infeasible; the initial guess need not be feasible.

Stops when ``|h|_inf <= eq_tol``, ``max(g) <= ineq_tol`` and the projected
gradient of the Lagrangian is below ``dual_tol``; or at ``max_outer``
iterations, or at the deadline, or (status ``"infeasible"``) when even the
largest penalty makes no progress on the infeasibility.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import lapack
from scipy.optimize import minimize

from varplan_pin.core.extensions import pure_python
from varplan_pin.solvers.solution import SolverOutput

try:
    from varplan_pin.solvers import _newton
except ImportError:  # not built (no compiler, or no Eigen headers, at install time)
    _newton = None

if TYPE_CHECKING:
    from varplan_pin.transcription.problem import Problem

MULTIPLIER_CAP = 1e8
INNER_WINDOW = 4  # inner iterations over which ``inner_rtol`` measures the decrease
# Converged inner solves at the largest penalty that did not halve the
# infeasibility before a run stops as stuck. One: on the MotionBenchMaker set
# (both goal modes) a second such solve almost never got feasible, and
# stopping at the first saves 3.5 % of all evaluations (the median path
# length the same, every plan still verified; see docs/benchmarks.md).
STUCK_AT_MAX = 1


_NO_HITS = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 0)))


class _Deadline(Exception):
    pass


def solve(
    problem: Problem,
    x0: np.ndarray,
    deadline: float | None = None,
    *,
    max_outer: int = 25,
    inner: str = "newton",
    inner_max_iterations: int = 50,
    inner_gtol: float = 1e-7,
    first_inner_gtol: float = 1e-3,
    max_step: float = 0.25,
    inner_rtol: float = 0.0,
    max_evaluations: int = 1500,
    penalty_init: float = 1000.0,
    penalty_growth: float = 10.0,
    penalty_max: float = 1e7,
    feasibility_ratio: float = 0.5,
    eq_tol: float = 1e-7,
    ineq_tol: float = 1e-6,
    dual_tol: float = 1e-3,
    objective_rtol: float = 1e-5,
    equality_multipliers: np.ndarray | None = None,
    inequality_multipliers: np.ndarray | None = None,
    verbose: bool = False,
) -> SolverOutput:
    """Minimise ``problem`` from ``x0`` by the augmented Lagrangian method.

    These defaults solve tightly (the method as a general solver); the
    planner gives its own (``planner_defaults`` of the ``al`` backend's
    declaration in :mod:`varplan_pin.solvers`).

    Args:
        problem: The transcription.
        x0: Initial control points (row-major); clipped to the bounds.
        deadline: ``time.perf_counter()`` value at which to stop.
        max_outer: Outer (multiplier) iterations at most.
        inner: ``"newton"`` (projected Gauss-Newton) or ``"lbfgsb"``.
        inner_max_iterations: Inner iterations per outer iteration.
        inner_gtol: Inner projected-gradient tolerance (tightest).
        first_inner_gtol: Inner tolerance of the first outer iteration; it
            tightens tenfold per outer iteration down to ``inner_gtol``.
        max_step: Largest step of any variable in one Newton iteration
            (trust radius) [rad].
        inner_rtol: Also end an inner minimisation when its last
            :data:`INNER_WINDOW` iterations lowered the augmented Lagrangian by
            at most this, relatively (0, the default: never). Near contacts
            the trust radius collapses after each step into an obstacle and
            regrows by doubling, and inner solves spend most of their
            iterations on the last fraction of a percent.
        max_evaluations: Function evaluations at most (a deterministic budget;
            the deadline is the wall-clock one).
        penalty_init: Initial penalty ``D``.
        penalty_growth: Factor applied to ``D`` on insufficient progress.
        penalty_max: Upper bound of ``D``.
        feasibility_ratio: Required shrink of infeasibility per outer step.
        eq_tol: Equality tolerance [m or rad].
        ineq_tol: Inequality tolerance (in penalty units).
        dual_tol: Tolerance on the projected Lagrangian gradient.
        objective_rtol: Also stop (converged) when the iterate is feasible
            (``eq_tol``, ``ineq_tol``) and the objective changed by less than
            this, relatively, over one outer iteration: with distances the
            Lagrangian is only piecewise smooth (witness features switch),
            and the dual residual can stall far above ``dual_tol`` at a
            point that no longer moves.
        equality_multipliers: Initial ``lambda`` (warm start), default zeros.
        inequality_multipliers: Initial ``mu >= 0`` (warm start), default zeros.
            The final ones are in ``extra["equality_multipliers"]`` and
            ``extra["inequality_multipliers"]``.
        verbose: Print one line per outer iteration.
    """
    if inner not in ("newton", "lbfgsb"):
        raise ValueError(f"inner must be 'newton' or 'lbfgsb', got {inner!r}")
    t0 = time.perf_counter()
    lo, hi = problem.lower, problem.upper
    x = np.clip(np.asarray(x0, dtype=float).copy(), lo, hi)
    lam = _initial_multipliers(equality_multipliers, problem.num_equalities, "equality")
    mu = np.maximum(
        _initial_multipliers(inequality_multipliers, problem.num_inequalities, "inequality"), 0.0
    )
    penalty = penalty_init
    bounds = list(zip(lo, hi, strict=True))
    evaluations = 0
    previous_infeasibility = np.inf
    previous_objective = np.inf
    status, message = "max_iterations", f"no convergence in {max_outer} outer iterations"
    history = []
    iteration = 0

    def tick() -> None:
        """Counts one evaluation, after checking the budgets."""
        nonlocal evaluations
        if deadline is not None and time.perf_counter() > deadline:
            raise _Deadline("time_limit", "time limit reached")
        if evaluations >= max_evaluations:
            raise _Deadline("max_evaluations", f"{max_evaluations} evaluations reached")
        evaluations += 1

    def augmented(xv: np.ndarray, want_hessian: bool = False, counted: bool = True):
        # counted=False: the derivatives at a point whose value ``merit`` just
        # counted (one evaluation of the point, as a trial with derivatives was).
        if counted:
            tick()
        f, grad = problem.objective(xv)
        h, jh = problem.equalities(xv, dense=True)
        g, jg = problem.inequalities(xv)
        shifted = np.maximum(0.0, mu + penalty * g)
        value = (
            f + lam @ h + 0.5 * penalty * (h @ h) + (shifted @ shifted - mu @ mu) / (2.0 * penalty)
        )
        grad = grad + jh.T @ (lam + penalty * h)
        if g.size:
            grad = grad + jg.rmatvec(shifted)
        if not want_hessian:
            return float(value), grad
        hess = problem.objective_hessian(xv) + penalty * (jh.T @ jh)
        # Curvature of the end conditions (forward kinematics) weighted by the
        # current multiplier estimate: without it Gauss-Newton stalls on the
        # free-end constraints once the multipliers grow.
        hess += problem.equality_curvature(xv, lam + penalty * h)
        if g.size:
            hess += penalty * jg.active_gram(shifted)
        return float(value), grad, hess

    def merit(xv: np.ndarray) -> float:
        tick()
        f, _ = problem.objective(xv)
        h, _ = problem.equalities(xv, dense=True)  # dense: no sparse copy to discard
        g, _ = problem.inequalities(xv, gradient=False)
        shifted = np.maximum(0.0, mu + penalty * g)
        return float(
            f + lam @ h + 0.5 * penalty * (h @ h) + (shifted @ shifted - mu @ mu) / (2.0 * penalty)
        )

    # The inner loop compiled, with the constraints asked of the problem
    # (values at trial points; Jacobians and end curvature at accepted ones).
    compiled = constraints = None
    if inner == "newton" and _newton is not None and not pure_python():
        compiled = _newton.Objective(**problem.objective_terms())
        # The constraints too where they have a compiled form: the inner loop
        # then runs without a Python call per point but `tick`.
        if hasattr(_newton, "Constraints"):
            constraints = problem.compiled_constraints(_newton)

    def values(xv: np.ndarray):
        tick()
        h, _ = problem.equalities(xv, dense=True)
        g, _ = problem.inequalities(xv, gradient=False)
        return h, g

    def derivatives(xv: np.ndarray, counted: bool):
        if counted:
            tick()
        h, jh = problem.equalities(xv, dense=True)
        g, jg = problem.inequalities(xv)
        hit_s, hit_c, grads = jg.hits() if g.size else _NO_HITS
        curvature = problem.equality_curvature(xv, lam + penalty * h)
        return h, jh, g, hit_s, hit_c, grads, curvature

    inner_ok = False
    stalled = at_max = no_gain = 0
    best_feasible: tuple[np.ndarray | None, float] = (None, np.inf)
    for iteration in range(1, max_outer + 1):
        # Loose early, tight once the multipliers settle.
        gtol = max(inner_gtol, first_inner_gtol * 0.1 ** (iteration - 1))
        if constraints is not None:
            problem.lend_to(constraints)
        try:
            if compiled is not None:
                x, nit, inner_ok, inner_message = _newton.projected_newton(
                    compiled,
                    x,
                    lo,
                    hi,
                    lam,
                    mu,
                    penalty,
                    problem.sample_basis,
                    max(problem.num_inequality_columns, 1),
                    values,
                    derivatives,
                    inner_max_iterations,
                    gtol,
                    max_step,
                    inner_rtol,
                    INNER_WINDOW,
                    constraints,
                    tick,
                )
            elif inner == "newton":
                x, nit, inner_ok, inner_message = _projected_newton(
                    augmented, merit, x, lo, hi, inner_max_iterations, gtol, max_step, inner_rtol
                )
            else:
                res = minimize(
                    augmented,
                    x,
                    jac=True,
                    method="L-BFGS-B",
                    bounds=bounds,
                    options={"maxiter": inner_max_iterations, "gtol": gtol, "ftol": 1e-12},
                )
                x, nit, inner_ok, inner_message = (
                    res.x,
                    int(res.nit),
                    bool(res.success),
                    res.message,
                )
        except _Deadline as stop:
            status, message = stop.args
            break
        finally:
            if constraints is not None:
                problem.take_back(constraints)
        h, _ = problem.equalities(x, dense=True)
        g, _ = problem.inequalities(x, gradient=False)
        lam = np.clip(lam + penalty * h, -MULTIPLIER_CAP, MULTIPLIER_CAP)
        mu = np.clip(mu + penalty * g, 0.0, MULTIPLIER_CAP)
        eq_violation = float(np.max(np.abs(h), initial=0.0))
        ineq_violation = float(np.max(g, initial=0.0))
        infeasibility = max(
            eq_violation, float(np.max(np.abs(np.maximum(g, -mu / penalty)), initial=0.0))
        )
        dual = _projected_lagrangian_gradient(problem, x, lam, mu)
        history.append(
            {
                "iteration": iteration,
                "penalty": penalty,
                "eq_violation": eq_violation,
                "ineq_violation": ineq_violation,
                "dual": dual,
                "objective": problem.objective(x)[0],
                "inner_iterations": nit,
            }
        )
        if verbose:
            print(
                f"AL {iteration:3d} D={penalty:8.1e} |h|={eq_violation:8.2e} "
                f"g+={ineq_violation:8.2e} dual={dual:8.2e} f={history[-1]['objective']:.4f} "
                f"nit={nit} {inner_message}"
            )
        if eq_violation <= eq_tol and ineq_violation <= ineq_tol and dual <= dual_tol:
            status, message = "converged", "primal and dual residuals below tolerance"
            break
        objective = history[-1]["objective"]
        feasible = eq_violation <= eq_tol and ineq_violation <= ineq_tol
        if feasible and abs(objective - previous_objective) <= objective_rtol * max(
            1.0, abs(objective)
        ):
            status, message = "converged", "feasible, objective stationary"
            break
        if feasible:
            # Near contacts the iterates can cycle between two sets of witness
            # features (in a cage, feasible every other outer iteration): stop
            # at the best feasible iterate once two feasible ones in a row did
            # not improve on it.
            best = best_feasible[1]
            if best_feasible[0] is None or objective < best - objective_rtol * max(1.0, abs(best)):
                best_feasible, no_gain = (x.copy(), objective), 0
            else:
                no_gain += 1
                if no_gain >= 2:
                    x = best_feasible[0]
                    status, message = "converged", "feasible, no gain on the best feasible iterate"
                    break
        previous_objective = objective
        stalled = stalled + 1 if nit == 0 else 0
        if stalled >= 3:
            status, message = "stalled", "the inner minimisation makes no progress"
            break
        # Raise the penalty only after an inner solve that converged: an
        # unfinished one says nothing about the penalty being too small.
        slow = (
            max(eq_violation / eq_tol, ineq_violation / ineq_tol) > 1.0
            and infeasibility > feasibility_ratio * previous_infeasibility
        )
        if inner_ok and slow:
            if penalty >= penalty_max:
                # The largest penalty no longer buys feasibility: a local
                # minimiser of the infeasibility (e.g. a free end pushed
                # into an obstacle by its own end condition). Without this
                # stop such runs idle to max_outer with one inner step per
                # outer iteration.
                at_max += 1
                if at_max >= STUCK_AT_MAX:
                    status, message = "infeasible", "stuck at an infeasible point"
                    break
            penalty = min(penalty * penalty_growth, penalty_max)
        else:
            at_max = 0
        previous_infeasibility = infeasibility
    h, _ = problem.equalities(x, dense=True)
    g, _ = problem.inequalities(x, gradient=False)
    primal = max(float(np.max(np.abs(h), initial=0.0)), float(np.max(g, initial=0.0)))
    return SolverOutput(
        x=x,
        converged=status == "converged",
        status=status,
        message=message,
        iterations=iteration,
        function_evaluations=evaluations,
        primal_residual=primal,
        dual_residual=_projected_lagrangian_gradient(problem, x, lam, mu),
        wall_time=time.perf_counter() - t0,
        extra={
            "history": history,
            "final_penalty": penalty,
            "inner_converged": inner_ok,
            "equality_multipliers": lam,
            "inequality_multipliers": mu,
        },
    )


def _initial_multipliers(values: np.ndarray | None, size: int, kind: str) -> np.ndarray:
    if values is None:
        return np.zeros(size)
    out = np.asarray(values, dtype=float).ravel()
    if out.shape != (size,) or not np.all(np.isfinite(out)):
        raise ValueError(
            f"{kind}_multipliers: expected {size} finite values, got shape {out.shape}"
        )
    return out.copy()


def _projected_lagrangian_gradient(
    problem: Problem, x: np.ndarray, lam: np.ndarray, mu: np.ndarray
) -> float:
    """Infinity norm of the Lagrangian gradient projected on the bounds."""
    _, grad = problem.objective(x)
    _, jh = problem.equalities(x, dense=True)
    g, jg = problem.inequalities(x)
    grad = grad + jh.T @ lam
    if g.size:
        grad = grad + jg.rmatvec(mu)
    projected = np.clip(x - grad, problem.lower, problem.upper) - x
    return float(np.max(np.abs(projected), initial=0.0))


def _projected_newton(augmented, merit, x, lo, hi, max_iterations, gtol, max_step=0.25, rtol=0.0):
    """Minimise within bounds by projected (Gauss-)Newton steps.

    ``augmented(x, want_hessian, counted=True)`` returns the value, gradient
    and (if asked) the Hessian model; ``counted=False`` asks for the
    derivatives at a point that ``merit(x)`` (the value alone) has just
    valued. Returns ``(x, iterations, converged, message)``.
    """
    damping = 1e-8
    # Trust radius [rad]: grows after full steps, shrinks to what the line
    # search accepted, so the next iteration does not backtrack from scratch.
    radius = max_step
    value, grad, hess = augmented(x, True)
    scale = max(1.0, float(np.max(np.abs(np.diag(hess)))))
    values = [value]
    for iteration in range(max_iterations):
        projected = np.clip(x - grad, lo, hi) - x
        if np.max(np.abs(projected), initial=0.0) <= gtol:
            return x, iteration, True, "projected gradient below tolerance"
        at_bound = ((x <= lo + 1e-12) & (grad > 0)) | ((x >= hi - 1e-12) & (grad < 0))
        free = ~at_bound
        all_free = not at_bound.any()
        accepted = False
        evaluated = None
        for _ in range(4):
            step = np.zeros_like(x)
            reduced = hess.copy() if all_free else hess[np.ix_(free, free)]
            reduced.flat[:: len(reduced) + 1] += damping * scale
            # Cholesky: the model must be positive definite for a descent step.
            # LAPACK directly: at these sizes numpy.linalg.cholesky and
            # scipy's cho_solve add overhead comparable to the factorisation.
            factor, info = lapack.dpotrf(reduced, lower=1, clean=0)
            if info != 0:
                damping *= 10.0
                continue
            # Two triangular solves (O(n^2)), not two general ones (LU, O(n^3)).
            solution, info = lapack.dpotrs(factor, grad[free], lower=1)
            step[free] = -solution
            # Trust region: the distance model is only local (witness features
            # switch, obstacles lie beyond), so no joint moves more than this.
            longest = float(np.max(np.abs(step)))
            if longest > radius:
                step *= radius / longest
                longest = radius
            predicted = -(grad @ step + 0.5 * step @ (hess @ step))
            if predicted <= 1e-8 * max(1.0, abs(value)):
                # Converged to the noise level of the distances: line searches
                # from here only burn evaluations.
                return x, iteration, True, "predicted decrease below tolerance"
            alpha = 1.0
            for _ in range(6):
                candidate = np.clip(x + alpha * step, lo, hi)
                decrease = grad @ (candidate - x)
                if decrease >= 0:
                    alpha *= 0.5
                    continue
                # The trial's value first, its derivatives only once accepted
                # (a quarter of the trials are not): the problem keeps the
                # trial's distance queries, so the derivatives add only the
                # Jacobian and Hessian assembly.
                trial_value = merit(candidate)
                if trial_value <= value + 1e-4 * decrease:
                    accepted = True
                    evaluated = augmented(candidate, True, counted=False)
                    break
                # Backtrack to the minimiser of the quadratic through the value,
                # the slope and the rejected value (safeguarded): a step into an
                # obstacle costs orders of magnitude more than predicted, and
                # halving would spend several evaluations to get back out.
                slope = decrease / alpha
                excess = trial_value - value - decrease
                quadratic = -slope * alpha * alpha / (2.0 * excess) if excess > 0 else 0.5 * alpha
                alpha = float(np.clip(quadratic, 0.1 * alpha, 0.5 * alpha))
            if accepted:
                taken = alpha * longest
                radius = min(max_step, 2.0 * taken) if alpha == 1.0 else max(taken, 1e-6)
                break
            damping *= 10.0
        evaluated = evaluated if accepted else None
        if not accepted:
            # Fallback on a nonsmooth spot: projected steepest descent.
            alpha = min(1.0, max_step / max(float(np.max(np.abs(grad))), 1e-300))
            for _ in range(12):
                candidate = np.clip(x - alpha * grad, lo, hi)
                decrease = grad @ (candidate - x)
                if decrease < 0 and merit(candidate) <= value + 1e-4 * decrease:
                    accepted = True
                    break
                alpha *= 0.25
        if not accepted:
            return x, iteration, False, "line search failed"
        x = candidate
        damping = max(1e-10, damping * 0.1)
        new_value, grad, hess = evaluated if evaluated is not None else augmented(x, True)
        if value - new_value <= 1e-8 * max(1.0, abs(value)):
            return x, iteration + 1, True, "no further decrease"
        value = new_value
        values.append(value)
        if (
            rtol > 0
            and len(values) > INNER_WINDOW
            and values[-1 - INNER_WINDOW] - value <= rtol * max(1.0, abs(value))
        ):
            return x, iteration + 1, True, "relative decrease below inner_rtol"
    return x, max_iterations, False, "iteration limit"


def warm_start_options(previous: Problem, refined: Problem, output: SolverOutput) -> dict:
    """Augmented Lagrangian options resuming ``output`` on ``refined`` (more samples).

    The old samples keep their multipliers (they are the same constraints),
    the new ones start at zero: a refined re-solve then only has to settle
    the new samples instead of rebuilding every multiplier over the first
    outer iterations. The penalty starts again at ``penalty_init``, as in
    the runs the defaults were measured with (docs/benchmarks.md).
    """
    extra = output.extra
    columns = previous.num_inequality_columns
    old = np.asarray(extra["inequality_multipliers"]).reshape(-1, columns)
    mu = np.zeros((len(refined.sample_params), columns))
    rows = np.searchsorted(refined.sample_params, previous.sample_params)
    mu[rows] = old
    return {
        "equality_multipliers": extra["equality_multipliers"],
        "inequality_multipliers": mu.ravel(),
    }
