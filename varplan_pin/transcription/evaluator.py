"""The one owner of evaluation: what a solver may ask of a transcription.

A solver backend gets an :class:`Evaluator` (from :meth:`Problem.evaluator
<varplan_pin.transcription.problem.Problem.evaluator>`), its options and a
count budget, and nothing else: the objective, the end conditions'
equalities, the obstacle and path-constraint rows, their Jacobians, the
model Hessian and the ends' curvature all come from here, and so do the
counting of evaluations and the two limits of a solve, the count budget and
the safety-net clock.

Counting: a solver counts an evaluation when it asks for a new point's
values (:meth:`Evaluator.values`) or derivatives (:meth:`Evaluator.derivatives`
with ``counted=True``); the derivatives at a point it has just valued, and
the accessors without a count (:meth:`Evaluator.objective`,
:meth:`Evaluator.equalities`, :meth:`Evaluator.inequalities`), are answered
from the transcription's memo. Before each counted evaluation the budget and
the clock are checked, and :class:`EvaluationStop` is raised when either is
spent.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from varplan_pin.transcription.problem import ConstraintJacobian, Problem

_NO_HITS = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 0)))


class EvaluationStop(Exception):  # noqa: N818  (a stop, not an error)
    """A solve's count budget or its clock is spent.

    Attributes:
        status: ``"max_evaluations"`` or ``"time_limit"``.
        message: What was reached, in words.
    """

    def __init__(self, status: str, message: str):
        super().__init__(status, message)
        self.status = status
        self.message = message


@dataclass
class Derivatives:
    """Everything at one point, with derivatives.

    Attributes:
        h: Scaled end residuals (m,), start rows then goal rows.
        jh: Their Jacobian (m, M N), dense (a dozen rows).
        g: Obstacle and path-constraint rows (S C,), ``<= 0`` when clear.
        hit_s: Samples of the nonzero rows of ``dg/dx`` (H,).
        hit_c: Their columns (H,).
        grads: ``dg_{s,c}/dq`` of each (H, N); ``dg/dP_i = B[s, i] grads``.
        curvature: ``sum_m w_m Hess h_m`` for the weights asked (M N, M N).
    """

    h: np.ndarray
    jh: np.ndarray
    g: np.ndarray
    hit_s: np.ndarray
    hit_c: np.ndarray
    grads: np.ndarray
    curvature: np.ndarray | None = None


class Evaluator:
    """Evaluation of a :class:`~varplan_pin.transcription.problem.Problem`, counted and limited.

    One per problem: its memo and its carried distance bounds span every
    solve of that problem (a refined problem is another problem).

    Args:
        problem: The transcription.

    Attributes:
        evaluations: Counted evaluations since the last :meth:`set_budget`.
    """

    def __init__(self, problem: Problem):
        self._problem = problem
        self.evaluations = 0
        self._max_evaluations: float = np.inf
        self._deadline: float | None = None

    # ------------------------------------------------------------- the program
    @property
    def problem(self) -> Problem:
        """The transcription evaluated (its sizes, bounds and bases)."""
        return self._problem

    @property
    def num_variables(self) -> int:
        """``M N``: the control points, row-major."""
        return self._problem.num_variables

    @property
    def num_joints(self) -> int:
        return self._problem.num_joints

    @property
    def num_control_points(self) -> int:
        return self._problem.num_control_points

    @property
    def num_start_rows(self) -> int:
        """Rows of ``h`` on the start (the first ones; the goal's follow)."""
        return self._problem.start.size

    @property
    def num_equalities(self) -> int:
        return self._problem.num_equalities

    @property
    def num_inequalities(self) -> int:
        return self._problem.num_inequalities

    @property
    def num_columns(self) -> int:
        """Rows of ``g`` per collision sample (pairs, then path constraints)."""
        return self._problem.num_inequality_columns

    @property
    def lower(self) -> np.ndarray:
        return self._problem.lower

    @property
    def upper(self) -> np.ndarray:
        return self._problem.upper

    @property
    def sample_basis(self) -> np.ndarray:
        """B-spline basis of the collision samples (S, M)."""
        return self._problem.sample_basis

    @property
    def sample_params(self) -> np.ndarray:
        """The collision samples' parameters on [0, 1] (S,)."""
        return self._problem.sample_params

    @property
    def action_curvature(self) -> float:
        """The largest eigenvalue of the action's Hessian ``H (x) W`` (constant: the
        action is quadratic), in units of ``f`` per rad^2."""
        problem = self._problem
        top = float(np.linalg.eigvalsh(problem.hessian_action)[-1])
        return max(top * float(np.max(problem.joint_weights)), 1e-8)

    @property
    def rows_per_metre(self) -> float:
        """Near contact an obstacle row changes by about this per metre of
        distance (its scaling: the reach, in the penalty's units)."""
        return self._problem.length_scale

    @property
    def clearance(self) -> float:
        """The distance [m] the optimiser keeps above the safety margin."""
        return float(self._problem.options.clearance)

    @property
    def compiled_parts(self) -> dict:
        """Which parts of the program run compiled (none here: this is the Python twin)."""
        return {"objective": False, "ends": False, "obstacles": False, "path_constraints": False}

    # ------------------------------------------------------------ the budget
    def set_budget(self, max_evaluations: float | None, deadline: float | None) -> None:
        """Start counting from 0 with a count budget and a clock deadline.

        Args:
            max_evaluations: Counted evaluations allowed (None: no count limit).
            deadline: ``time.perf_counter()`` value at which to stop (None: none).
        """
        self.evaluations = 0
        self._max_evaluations = np.inf if max_evaluations is None else max_evaluations
        self._deadline = deadline

    def count(self) -> None:
        """Count one evaluation, after checking the clock and the budget.

        Raises:
            EvaluationStop: When the deadline has passed or the budget is spent.
        """
        if self._deadline is not None and time.perf_counter() > self._deadline:
            raise EvaluationStop("time_limit", "time limit reached")
        if self.evaluations >= self._max_evaluations:
            raise EvaluationStop(
                "max_evaluations", f"{self._max_evaluations:g} evaluations reached"
            )
        self.evaluations += 1

    # ------------------------------------------------------- counted evaluation
    def values(self, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """``(f, h, g)`` at a new point (counted)."""
        self.count()
        return self.objective(x)[0], self.equalities(x)[0], self.inequalities(x, False)[0]

    def derivatives(
        self, x: np.ndarray, counted: bool = True, weights: np.ndarray | None = None
    ) -> Derivatives:
        """The rows and their derivatives at ``x``; with ``weights`` the ends' curvature too.

        Args:
            x: The point.
            counted: False for a point :meth:`values` has just valued (one
                evaluation of the point in all).
            weights: Weights of the ends' rows for :meth:`curvature`.
        """
        if counted:
            self.count()
        h, jh = self.equalities(x)
        g, jg = self.inequalities(x)
        hit_s, hit_c, grads = jg.hits() if g.size else _NO_HITS
        curvature = None if weights is None else self.curvature(x, weights)
        return Derivatives(h, jh, g, hit_s, hit_c, grads, curvature)

    # ------------------------------------------------------ uncounted accessors
    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """``f(x)`` and its gradient."""
        return self._problem.objective(x)

    def objective_hessian(self, x: np.ndarray) -> np.ndarray:
        """The objective's Gauss-Newton Hessian model (M N, M N)."""
        return self._problem.objective_hessian(x)

    def objective_terms(self) -> dict:
        """The objective's matrices, for a compiled objective (see ``Problem.objective_terms``)."""
        return self._problem.objective_terms()

    def equalities(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scaled end residuals and their dense Jacobian."""
        return self._problem.equalities(x, dense=True)

    def inequalities(
        self, x: np.ndarray, gradient: bool = True
    ) -> tuple[np.ndarray, ConstraintJacobian | None]:
        """Obstacle and path-constraint rows and their (factored) Jacobian."""
        return self._problem.inequalities(x, gradient)

    def curvature(self, x: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """``sum_m w_m Hess h_m(x)`` of the ends (M N, M N), a Newton model term."""
        return self._problem.equality_curvature(x, weights)

    # -------------------------------------------- the compiled inner loop's view
    def compiled_constraints(self, module):
        """The constraints in the form of ``module.Constraints`` (the compiled
        inner loop, :mod:`varplan_pin.solvers._newton`), or None."""
        return self._problem.compiled_constraints(module)

    def lend(self, constraints) -> None:
        """Before a compiled inner solve: the carried distance bounds go to it."""
        self._problem.lend_to(constraints)

    def take_back(self, constraints) -> None:
        """After it: the accepted point's state and the carried bounds come back."""
        self._problem.take_back(constraints)
