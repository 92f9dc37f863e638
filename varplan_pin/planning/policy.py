"""How the planner runs each solver backend: its options and its count budgets.

A backend solves a program from a guess within a count budget; which
options and which budget each of the planner's solves gets is decided here:
the defaults a backend is run with (unless the plan's ``solver_options`` set
them), the options of the obstacle-free warm-up, and the budgets of the
solves from straight-line guesses and of the refinements. The budgets are
counts, in the backend's own unit (:attr:`Backend.budget_unit
<varplan_pin.solvers.backend.Backend.budget_unit>`), so that an answer does
not depend on the machine's speed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from varplan_pin.core.options import PlannerOptions
from varplan_pin.solvers import Backend

#: The options the planner runs the augmented Lagrangian method with (unless its
#: ``solver_options`` set them), chosen on MotionBenchMaker subsets for
#: fewer evaluations with the same paths, checked on the full set and on the
#: paper's scenes (docs/benchmarks.md, "One set of defaults"):
#:
#: - Primal tolerances 1e-4 (scaled units: 0.1 mm of end error or 0.1 mm
#:   into a 1 cm margin). The planner polishes the ends by Newton steps
#:   afterwards; tighter tolerances only grind at the noise floor of the
#:   distances, and a looser ``eq_tol`` loses problems whose attempts stop
#:   farther off a goal pose than the polish closes.
#: - ``penalty_init`` 3e3: fewer evaluations than 1e4 with slightly shorter
#:   paths; 1e3 has a longer tail.
#: - ``penalty_max`` 1e5 and ``objective_rtol`` 1e-3: with distances the
#:   Lagrangian is only piecewise smooth, and larger penalties or tighter
#:   stationarity only run the inner solver to its iteration limit.
#: - ``first_inner_gtol`` 1e-2: the first inner solve has zero multipliers,
#:   so precision there is wasted.
#: - ``inner_rtol`` 3e-4: after a step into an obstacle the trust radius
#:   collapses and regrows by doubling, and a first inner solve can spend
#:   most of its iterations on its last percent.
AL_DEFAULTS = {
    "inner_rtol": 3e-4,
    "eq_tol": 1e-4,
    "ineq_tol": 1e-4,
    "penalty_init": 3000.0,
    "penalty_max": 1e5,
    "objective_rtol": 1e-3,
    "first_inner_gtol": 1e-2,
}

# The first attempt's straight line standing in for a seed RRT-Connect did
# not find gets a small budget, a later one twice that; a line tried for its
# own sake (e.g. a collision-free one) the full one (AL evaluations). A line
# that does not converge soon is on the wrong side of an obstacle, and the
# seeded attempt after it is the one that succeeds; some cage problems,
# config goals, need 250-320 evaluations on a line after every RRT failed.
# Chosen on the MotionBenchMaker set; see docs/benchmarks.md.
FALLBACK_EVALUATIONS = 200
LATER_FALLBACK_EVALUATIONS = 400
LINE_EVALUATIONS = 800


@dataclass(frozen=True)
class SolvePolicy:
    """How the planner runs one backend.

    Attributes:
        defaults: Options given to every solve unless the plan's
            ``solver_options`` set them.
        warm_up: Options of the obstacle-free warm-up solve (over the plan's).
        solve_budget: The budget of every solve that gets no other (None:
            the backend's own default), in the backend's unit.
        budget_cap: The largest budget any solve gets; the line budgets,
            counted in augmented Lagrangian evaluations, are scaled to it
            together when it is smaller (None: no cap).
    """

    defaults: Mapping[str, Any] = field(default_factory=dict)
    warm_up: Mapping[str, Any] = field(default_factory=dict)
    solve_budget: int | None = None
    budget_cap: int | None = None


POLICIES: dict[str, SolvePolicy] = {
    # The obstacle-free warm-up only settles the free ends: a few outer
    # iterations are enough.
    "al": SolvePolicy(defaults=AL_DEFAULTS, warm_up={"max_outer": 8}),
    # An iteration costs a few evaluations; 120 iterations a solve, every
    # solve (seeded, lines, refinements), gave the same successes on the
    # paper scenes (5 seeds each) as the augmented Lagrangian's evaluation
    # budgets, in less time, and no bars plan reaches the 60 s clock
    # (docs/benchmarks.md). The module's own default is 1000.
    "ipopt": SolvePolicy(solve_budget=120, budget_cap=120),
}


def policy_for(backend: Backend) -> SolvePolicy:
    """The planner's policy for ``backend`` (none of the above: its own defaults)."""
    return POLICIES.get(backend.name, SolvePolicy())


@dataclass(frozen=True)
class Solves:
    """The options and budgets of one plan's solves with one backend.

    Args:
        backend: The backend.
        options: The plan's options (its ``solver_options`` win over the policy's).
    """

    backend: Backend
    options: PlannerOptions

    @property
    def policy(self) -> SolvePolicy:
        return policy_for(self.backend)

    def solver_options(self) -> dict:
        """A solve's options: the policy's defaults under the plan's own."""
        return {**self.policy.defaults, **self.options.solver_options}

    def _user_budget(self) -> bool:
        option = self.backend.budget_option
        return option is not None and option in self.options.solver_options

    def budget(self, wanted: int | None = None) -> int | None:
        """The count budget of a solve that wants ``wanted`` (None: the policy's
        budget), capped; None where the plan's options set the count by hand or
        the backend takes no budget."""
        if self.backend.budget_unit is None or self._user_budget():
            return None
        if wanted is None:
            return self.policy.solve_budget
        cap = self.policy.budget_cap
        return wanted if cap is None else min(wanted, cap)

    def warm_up_options(self) -> dict:
        """The obstacle-free warm-up's options (the plan's win)."""
        return {**self.policy.warm_up, **self.options.solver_options}

    def line_budget(self, replaces_seed: bool, first: bool) -> float | int:
        """Budget of a first solve from a straight-line guess (see the constants above).

        A backend whose ``budget_cap`` is below :data:`LINE_EVALUATIONS` gets
        the three scaled down together, so that the cap is the line's and the
        stand-ins keep their shares of it (Ipopt, capped at 120 iterations:
        30, 60 and 120). The plan's own value where its options set the
        count (not scaled); infinite for a backend that takes no budget.
        """
        if self.backend.budget_unit is None:
            return float("inf")
        if self._user_budget():
            return self.options.solver_options[self.backend.budget_option]
        if replaces_seed:
            budget = FALLBACK_EVALUATIONS if first else LATER_FALLBACK_EVALUATIONS
        else:
            budget = LINE_EVALUATIONS
        cap = self.policy.budget_cap
        if cap is not None and cap < LINE_EVALUATIONS:
            budget = max(1, round(budget * cap / LINE_EVALUATIONS))
        return budget
