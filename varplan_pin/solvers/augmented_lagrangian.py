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
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.linalg import lapack
from scipy.optimize import minimize

from varplan_pin.core.extensions import pure_python
from varplan_pin.solvers.solution import SolverOutput
from varplan_pin.transcription.evaluator import EvaluationStop

try:
    from varplan_pin.solvers import _newton
except ImportError:  # not built (no compiler, or no Eigen headers, at install time)
    _newton = None

if TYPE_CHECKING:
    from varplan_pin.transcription.evaluator import Evaluator

MULTIPLIER_CAP = 1e8
INNER_WINDOW = 4  # inner iterations over which ``inner_rtol`` measures the decrease
# Converged inner solves at the largest penalty that did not halve the
# infeasibility before a run stops as stuck. One: on the MotionBenchMaker set
# (both goal modes) a second such solve almost never got feasible, and
# stopping at the first saves 3.5 % of all evaluations (the median path
# length the same, every plan still verified; see docs/benchmarks.md).
STUCK_AT_MAX = 1


@dataclass(frozen=True)
class Settings:
    """The options of :func:`solve` (see there), checked once."""

    max_outer: int = 25
    inner: str = "newton"
    inner_max_iterations: int = 50
    inner_gtol: float = 1e-7
    first_inner_gtol: float = 1e-3
    max_step: float = 0.25
    inner_rtol: float = 0.0
    max_evaluations: int = 1500
    penalty_init: float = 1000.0
    penalty_growth: float = 10.0
    penalty_max: float = 1e7
    feasibility_ratio: float = 0.5
    eq_tol: float = 1e-7
    ineq_tol: float = 1e-6
    dual_tol: float = 1e-3
    objective_rtol: float = 1e-5
    equality_multipliers: np.ndarray | None = None
    inequality_multipliers: np.ndarray | None = None
    verbose: bool = False

    def __post_init__(self) -> None:
        if self.inner not in ("newton", "lbfgsb"):
            raise ValueError(f"inner must be 'newton' or 'lbfgsb', got {self.inner!r}")


def solve(
    evaluator: Evaluator,
    x0: np.ndarray,
    deadline: float | None = None,
    *,
    budget: int | None = None,
    **options: Any,
) -> SolverOutput:
    """Minimise the program of ``evaluator`` from ``x0`` by the augmented Lagrangian method.

    The options' defaults solve tightly (the method as a general solver); the
    planner gives its own (:mod:`varplan_pin.planning.policy`).

    Args:
        evaluator: The program (:meth:`Problem.evaluator
            <varplan_pin.transcription.problem.Problem.evaluator>`).
        x0: Initial control points (row-major); clipped to the bounds.
        deadline: ``time.perf_counter()`` value at which to stop.
        budget: Counted evaluations at most (a deterministic budget; the
            deadline is the wall-clock one); ``max_evaluations`` when None.
        **options: The fields of :class:`Settings`:

            * ``max_outer``: outer (multiplier) iterations at most;
            * ``inner``: ``"newton"`` (projected Gauss-Newton) or ``"lbfgsb"``;
            * ``inner_max_iterations``: inner iterations per outer iteration;
            * ``inner_gtol``: inner projected-gradient tolerance (tightest);
            * ``first_inner_gtol``: the first outer iteration's; it tightens
              tenfold per outer iteration down to ``inner_gtol``;
            * ``max_step``: largest step of any variable in one Newton
              iteration (trust radius) [rad];
            * ``inner_rtol``: also end an inner minimisation when its last
              :data:`INNER_WINDOW` iterations lowered the augmented Lagrangian
              by at most this, relatively (0: never). Near contacts the trust
              radius collapses after each step into an obstacle and regrows
              by doubling, and inner solves spend most of their iterations on
              the last fraction of a percent;
            * ``max_evaluations``: the budget when ``budget`` is None;
            * ``penalty_init``, ``penalty_growth``, ``penalty_max``: the
              penalty ``D``, its factor on insufficient progress, its bound;
            * ``feasibility_ratio``: required shrink of infeasibility per outer step;
            * ``eq_tol`` [m or rad], ``ineq_tol`` (penalty units), ``dual_tol``
              (projected Lagrangian gradient): the stopping tolerances;
            * ``objective_rtol``: also stop (converged) when the iterate is
              feasible and the objective changed by less than this,
              relatively, over one outer iteration: with distances the
              Lagrangian is only piecewise smooth (witness features switch),
              and the dual residual can stall far above ``dual_tol`` at a
              point that no longer moves;
            * ``equality_multipliers``, ``inequality_multipliers``: initial
              ``lambda`` and ``mu >= 0`` (warm start), zeros by default; the
              final ones are in ``extra``;
            * ``verbose``: print one line per outer iteration.
    """
    settings = Settings(**options)
    t0 = time.perf_counter()
    run = _Run(evaluator, x0, settings)
    evaluator.set_budget(settings.max_evaluations if budget is None else budget, deadline)
    inner = _inner_method(evaluator, settings)
    status, message = "max_iterations", f"no convergence in {settings.max_outer} outer iterations"
    for iteration in range(1, settings.max_outer + 1):
        run.iteration = iteration
        try:
            nit, inner_message = inner(run)
        except EvaluationStop as stop:
            status, message = stop.status, stop.message
            break
        verdict = run.after_inner(nit, inner_message)
        if verdict is not None:
            status, message = verdict
            break
    return run.output(status, message, time.perf_counter() - t0)


class _Run:
    """The state of one augmented Lagrangian run: iterate, multipliers, penalty, tests."""

    def __init__(self, evaluator: Evaluator, x0: np.ndarray, settings: Settings):
        self.evaluator, self.settings = evaluator, settings
        lo, hi = evaluator.lower, evaluator.upper
        self.x = np.clip(np.asarray(x0, dtype=float).copy(), lo, hi)
        self.lam = _initial_multipliers(
            settings.equality_multipliers, evaluator.num_equalities, "equality"
        )
        self.mu = np.maximum(
            _initial_multipliers(
                settings.inequality_multipliers, evaluator.num_inequalities, "inequality"
            ),
            0.0,
        )
        self.penalty = settings.penalty_init
        self.iteration = 0
        self.history: list[dict] = []
        self.inner_ok = False
        self.previous_infeasibility = np.inf
        self.previous_objective = np.inf
        self.stalled = self.at_max = self.no_gain = 0
        self.best_feasible: tuple[np.ndarray | None, float] = (None, np.inf)

    @property
    def gtol(self) -> float:
        """This outer iteration's inner tolerance: loose early, tight later."""
        s = self.settings
        return max(s.inner_gtol, s.first_inner_gtol * 0.1 ** (self.iteration - 1))

    def lagrangian(self) -> _Lagrangian:
        return _Lagrangian(self.evaluator, self.lam, self.mu, self.penalty)

    def after_inner(self, nit: int, inner_message: str) -> tuple[str, str] | None:
        """Multiplier and penalty updates after an inner solve; a stop ``(status, message)``."""
        s, ev, x = self.settings, self.evaluator, self.x
        h, _ = ev.equalities(x)
        g, _ = ev.inequalities(x, gradient=False)
        penalty = self.penalty
        self.lam = np.clip(self.lam + penalty * h, -MULTIPLIER_CAP, MULTIPLIER_CAP)
        self.mu = np.clip(self.mu + penalty * g, 0.0, MULTIPLIER_CAP)
        eq_violation = float(np.max(np.abs(h), initial=0.0))
        ineq_violation = float(np.max(g, initial=0.0))
        infeasibility = max(
            eq_violation,
            float(np.max(np.abs(np.maximum(g, -self.mu / penalty)), initial=0.0)),
        )
        dual = _projected_lagrangian_gradient(ev, x, self.lam, self.mu)
        objective = ev.objective(x)[0]
        self.history.append(
            {
                "iteration": self.iteration,
                "penalty": penalty,
                "eq_violation": eq_violation,
                "ineq_violation": ineq_violation,
                "dual": dual,
                "objective": objective,
                "inner_iterations": nit,
            }
        )
        if s.verbose:
            print(
                f"AL {self.iteration:3d} D={penalty:8.1e} |h|={eq_violation:8.2e} "
                f"g+={ineq_violation:8.2e} dual={dual:8.2e} f={objective:.4f} "
                f"nit={nit} {inner_message}"
            )
        feasible = eq_violation <= s.eq_tol and ineq_violation <= s.ineq_tol
        if feasible and dual <= s.dual_tol:
            return "converged", "primal and dual residuals below tolerance"
        stop = self._feasible_stop(feasible, objective)
        if stop is not None:
            return stop
        self.stalled = self.stalled + 1 if nit == 0 else 0
        if self.stalled >= 3:
            return "stalled", "the inner minimisation makes no progress"
        return self._raise_penalty(eq_violation, ineq_violation, infeasibility)

    def _feasible_stop(self, feasible: bool, objective: float) -> tuple[str, str] | None:
        """The stops of a feasible iterate: a stationary objective, or no gain on the best."""
        rtol = self.settings.objective_rtol
        if feasible and abs(objective - self.previous_objective) <= rtol * max(1.0, abs(objective)):
            return "converged", "feasible, objective stationary"
        if feasible:
            # Near contacts the iterates can cycle between two sets of witness
            # features (in a cage, feasible every other outer iteration): stop
            # at the best feasible iterate once two feasible ones in a row did
            # not improve on it.
            best = self.best_feasible[1]
            if self.best_feasible[0] is None or objective < best - rtol * max(1.0, abs(best)):
                self.best_feasible, self.no_gain = (self.x.copy(), objective), 0
            else:
                self.no_gain += 1
                if self.no_gain >= 2:
                    self.x = self.best_feasible[0]
                    return "converged", "feasible, no gain on the best feasible iterate"
        self.previous_objective = objective
        return None

    def _raise_penalty(
        self, eq_violation: float, ineq_violation: float, infeasibility: float
    ) -> tuple[str, str] | None:
        """Raise the penalty after an inner solve that converged without enough progress.

        An unfinished inner solve says nothing about the penalty being too
        small. At the largest penalty the run stops as infeasible: a local
        minimiser of the infeasibility (e.g. a free end pushed into an
        obstacle by its own end condition), where such runs would idle to
        ``max_outer`` with one inner step per outer iteration.
        """
        s = self.settings
        slow = (
            max(eq_violation / s.eq_tol, ineq_violation / s.ineq_tol) > 1.0
            and infeasibility > s.feasibility_ratio * self.previous_infeasibility
        )
        if self.inner_ok and slow:
            if self.penalty >= s.penalty_max:
                self.at_max += 1
                if self.at_max >= STUCK_AT_MAX:
                    return "infeasible", "stuck at an infeasible point"
            self.penalty = min(self.penalty * s.penalty_growth, s.penalty_max)
        else:
            self.at_max = 0
        self.previous_infeasibility = infeasibility
        return None

    def output(self, status: str, message: str, wall_time: float) -> SolverOutput:
        ev, x = self.evaluator, self.x
        h, _ = ev.equalities(x)
        g, _ = ev.inequalities(x, gradient=False)
        primal = max(float(np.max(np.abs(h), initial=0.0)), float(np.max(g, initial=0.0)))
        return SolverOutput(
            x=x,
            converged=status == "converged",
            status=status,
            message=message,
            iterations=self.iteration,
            function_evaluations=ev.evaluations,
            primal_residual=primal,
            dual_residual=_projected_lagrangian_gradient(ev, x, self.lam, self.mu),
            wall_time=wall_time,
            extra={
                "history": self.history,
                "final_penalty": self.penalty,
                "inner_converged": self.inner_ok,
                "equality_multipliers": self.lam,
                "inequality_multipliers": self.mu,
            },
        )


class _Lagrangian:
    """The augmented Lagrangian of one outer iteration, at any point.

    ``F(x) = f + lambda . h + D/2 |h|^2 + 1/(2D) sum_l [max(0, mu_l + D g_l)^2 - mu_l^2]``.
    """

    def __init__(self, evaluator: Evaluator, lam: np.ndarray, mu: np.ndarray, penalty: float):
        self.evaluator, self.lam, self.mu, self.penalty = evaluator, lam, mu, penalty

    def _value(self, f: float, h: np.ndarray, g: np.ndarray) -> tuple[float, np.ndarray]:
        shifted = np.maximum(0.0, self.mu + self.penalty * g)
        lam, mu, penalty = self.lam, self.mu, self.penalty
        value = (
            f + lam @ h + 0.5 * penalty * (h @ h) + (shifted @ shifted - mu @ mu) / (2.0 * penalty)
        )
        return float(value), shifted

    def value_and_model(self, x: np.ndarray, want_hessian: bool = False, counted: bool = True):
        """``F``, its gradient and (if asked) the Newton model's Hessian.

        ``counted=False``: the derivatives at a point whose value :meth:`merit`
        just counted (one evaluation of the point, as a trial with
        derivatives was).
        """
        ev = self.evaluator
        if counted:
            ev.count()
        f, grad = ev.objective(x)
        h, jh = ev.equalities(x)
        g, jg = ev.inequalities(x)
        value, shifted = self._value(f, h, g)
        grad = grad + jh.T @ (self.lam + self.penalty * h)
        if g.size:
            grad = grad + jg.rmatvec(shifted)
        if not want_hessian:
            return value, grad
        hess = ev.objective_hessian(x) + self.penalty * (jh.T @ jh)
        # Curvature of the end conditions (forward kinematics) weighted by the
        # current multiplier estimate: without it Gauss-Newton stalls on the
        # free-end constraints once the multipliers grow.
        hess += ev.curvature(x, self.lam + self.penalty * h)
        if g.size:
            hess += self.penalty * jg.active_gram(shifted)
        return value, grad, hess

    def merit(self, x: np.ndarray) -> float:
        """``F(x)`` alone (a line search's trial point; counted)."""
        f, h, g = self.evaluator.values(x)
        return self._value(f, h, g)[0]

    # The compiled loop's callbacks, for constraints without a compiled form.
    def values(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ev = self.evaluator
        ev.count()
        return ev.equalities(x)[0], ev.inequalities(x, gradient=False)[0]

    def derivatives(self, x: np.ndarray, counted: bool):
        ev = self.evaluator
        if counted:
            ev.count()
        h, _ = ev.equalities(x)
        d = ev.derivatives(x, counted=False, weights=self.lam + self.penalty * h)
        return d.h, d.jh, d.g, d.hit_s, d.hit_c, d.grads, d.curvature


def _inner_method(evaluator: Evaluator, settings: Settings):
    """The inner minimisation of one outer iteration: ``inner(run) -> (iterations, message)``.

    It moves ``run.x`` and sets ``run.inner_ok``. The compiled projected
    Newton loop where the extension is built (with the constraints
    evaluated in it where they have a compiled form), else the Python one,
    or L-BFGS-B.
    """
    s = settings
    if s.inner == "newton" and _newton is not None and not pure_python():
        objective = _newton.Objective(**evaluator.objective_terms())
        constraints = (
            evaluator.compiled_constraints(_newton) if hasattr(_newton, "Constraints") else None
        )

        def compiled(run: _Run) -> tuple[int, str]:
            al = run.lagrangian()
            if constraints is not None:
                evaluator.lend(constraints)
            try:
                run.x, nit, run.inner_ok, message = _newton.projected_newton(
                    objective,
                    run.x,
                    evaluator.lower,
                    evaluator.upper,
                    run.lam,
                    run.mu,
                    run.penalty,
                    evaluator.sample_basis,
                    max(evaluator.num_columns, 1),
                    al.values,
                    al.derivatives,
                    s.inner_max_iterations,
                    run.gtol,
                    s.max_step,
                    s.inner_rtol,
                    INNER_WINDOW,
                    constraints,
                    evaluator.count,
                )
            finally:
                if constraints is not None:
                    evaluator.take_back(constraints)
            return nit, message

        return compiled
    if s.inner == "newton":

        def python(run: _Run) -> tuple[int, str]:
            al = run.lagrangian()
            run.x, nit, run.inner_ok, message = _projected_newton(
                al.value_and_model,
                al.merit,
                run.x,
                evaluator.lower,
                evaluator.upper,
                s.inner_max_iterations,
                run.gtol,
                s.max_step,
                s.inner_rtol,
            )
            return nit, message

        return python
    bounds = list(zip(evaluator.lower, evaluator.upper, strict=True))

    def lbfgsb(run: _Run) -> tuple[int, str]:
        res = minimize(
            run.lagrangian().value_and_model,
            run.x,
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options={"maxiter": s.inner_max_iterations, "gtol": run.gtol, "ftol": 1e-12},
        )
        run.x, run.inner_ok = res.x, bool(res.success)
        return int(res.nit), res.message

    return lbfgsb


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
    evaluator: Evaluator, x: np.ndarray, lam: np.ndarray, mu: np.ndarray
) -> float:
    """Infinity norm of the Lagrangian gradient projected on the bounds."""
    _, grad = evaluator.objective(x)
    _, jh = evaluator.equalities(x)
    g, jg = evaluator.inequalities(x)
    grad = grad + jh.T @ lam
    if g.size:
        grad = grad + jg.rmatvec(mu)
    projected = np.clip(x - grad, evaluator.lower, evaluator.upper) - x
    return float(np.max(np.abs(projected), initial=0.0))


def _projected_newton(augmented, merit, x, lo, hi, max_iterations, gtol, max_step=0.25, rtol=0.0):
    """Minimise within bounds by projected (Gauss-)Newton steps.

    ``augmented(x, want_hessian, counted=True)`` returns the value, gradient
    and (if asked) the Hessian model; ``counted=False`` asks for the
    derivatives at a point that ``merit(x)`` (the value alone) has just
    valued. Returns ``(x, iterations, converged, message)``.
    """
    # Trust radius [rad]: grows after full steps, shrinks to what the line
    # search accepted, so the next iteration does not backtrack from scratch.
    state = _NewtonState(damping=1e-8, radius=max_step, max_step=max_step)
    value, grad, hess = augmented(x, True)
    state.scale = max(1.0, float(np.max(np.abs(np.diag(hess)))))
    values = [value]
    for iteration in range(max_iterations):
        projected = np.clip(x - grad, lo, hi) - x
        if np.max(np.abs(projected), initial=0.0) <= gtol:
            return x, iteration, True, "projected gradient below tolerance"
        step = _newton_step(state, augmented, merit, x, lo, hi, value, grad, hess)
        if step == "converged":
            return x, iteration, True, "predicted decrease below tolerance"
        if step is None:
            step = _steepest_descent(merit, x, lo, hi, value, grad, max_step)
        if step is None:
            return x, iteration, False, "line search failed"
        x, evaluated = step
        state.damping = max(1e-10, state.damping * 0.1)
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


@dataclass
class _NewtonState:
    """The projected Newton method's damping, trust radius and Hessian scale."""

    damping: float
    radius: float
    max_step: float
    scale: float = 1.0


def _newton_step(state: _NewtonState, augmented, merit, x, lo, hi, value, grad, hess):
    """A damped projected Newton step with a backtracking line search.

    Returns ``(x_new, (value, grad, hess) at x_new)``, ``"converged"`` when
    the model predicts no decrease worth a line search, or None when no
    step was accepted (the damping has grown tenfold per failed try).
    """
    at_bound = ((x <= lo + 1e-12) & (grad > 0)) | ((x >= hi - 1e-12) & (grad < 0))
    free = ~at_bound
    all_free = not at_bound.any()
    for _ in range(4):
        step = np.zeros_like(x)
        reduced = hess.copy() if all_free else hess[np.ix_(free, free)]
        reduced.flat[:: len(reduced) + 1] += state.damping * state.scale
        # Cholesky: the model must be positive definite for a descent step.
        # LAPACK directly: at these sizes numpy.linalg.cholesky and
        # scipy's cho_solve add overhead comparable to the factorisation.
        factor, info = lapack.dpotrf(reduced, lower=1, clean=0)
        if info != 0:
            state.damping *= 10.0
            continue
        # Two triangular solves (O(n^2)), not two general ones (LU, O(n^3)).
        solution, info = lapack.dpotrs(factor, grad[free], lower=1)
        step[free] = -solution
        # Trust region: the distance model is only local (witness features
        # switch, obstacles lie beyond), so no joint moves more than this.
        longest = float(np.max(np.abs(step)))
        if longest > state.radius:
            step *= state.radius / longest
            longest = state.radius
        predicted = -(grad @ step + 0.5 * step @ (hess @ step))
        if predicted <= 1e-8 * max(1.0, abs(value)):
            # Converged to the noise level of the distances: line searches
            # from here only burn evaluations.
            return "converged"
        accepted = _line_search(augmented, merit, x, lo, hi, value, grad, step)
        if accepted is not None:
            alpha, candidate, evaluated = accepted
            taken = alpha * longest
            state.radius = min(state.max_step, 2.0 * taken) if alpha == 1.0 else max(taken, 1e-6)
            return candidate, evaluated
        state.damping *= 10.0
    return None


def _line_search(augmented, merit, x, lo, hi, value, grad, step):
    """Backtracking along ``step`` (projected): ``(alpha, x_new, derivatives)`` or None.

    The trial's value first, its derivatives only once accepted (a quarter
    of the trials are not): the problem keeps the trial's distance queries,
    so the derivatives add only the Jacobian and Hessian assembly.
    """
    alpha = 1.0
    for _ in range(6):
        candidate = np.clip(x + alpha * step, lo, hi)
        decrease = grad @ (candidate - x)
        if decrease >= 0:
            alpha *= 0.5
            continue
        trial_value = merit(candidate)
        if trial_value <= value + 1e-4 * decrease:
            return alpha, candidate, augmented(candidate, True, counted=False)
        # Backtrack to the minimiser of the quadratic through the value, the
        # slope and the rejected value (safeguarded): a step into an obstacle
        # costs orders of magnitude more than predicted, and halving would
        # spend several evaluations to get back out.
        slope = decrease / alpha
        excess = trial_value - value - decrease
        quadratic = -slope * alpha * alpha / (2.0 * excess) if excess > 0 else 0.5 * alpha
        alpha = float(np.clip(quadratic, 0.1 * alpha, 0.5 * alpha))
    return None


def _steepest_descent(merit, x, lo, hi, value, grad, max_step):
    """The fallback on a nonsmooth spot: a projected steepest-descent step, or None."""
    alpha = min(1.0, max_step / max(float(np.max(np.abs(grad))), 1e-300))
    for _ in range(12):
        candidate = np.clip(x - alpha * grad, lo, hi)
        decrease = grad @ (candidate - x)
        if decrease < 0 and merit(candidate) <= value + 1e-4 * decrease:
            return candidate, None
        alpha *= 0.25
    return None


def warm_start_options(previous: Evaluator, refined: Evaluator, output: SolverOutput) -> dict:
    """Augmented Lagrangian options resuming ``output`` on ``refined`` (more samples).

    The old samples keep their multipliers (they are the same constraints),
    the new ones start at zero: a refined re-solve then only has to settle
    the new samples instead of rebuilding every multiplier over the first
    outer iterations. The penalty starts again at ``penalty_init``, as in
    the runs the defaults were measured with (docs/benchmarks.md).
    """
    extra = output.extra
    columns = previous.num_columns
    old = np.asarray(extra["inequality_multipliers"]).reshape(-1, columns)
    mu = np.zeros((len(refined.sample_params), columns))
    rows = np.searchsorted(refined.sample_params, previous.sample_params)
    mu[rows] = old
    return {
        "equality_multipliers": extra["equality_multipliers"],
        "inequality_multipliers": mu.ravel(),
    }
