"""What a solver backend is: a ``solve`` function and a declaration of what it takes.

A backend solves an :class:`~varplan_pin.transcription.evaluator.Evaluator`'s
program from a guess, with its options and a count budget. It declares:

- ``options``: the keyword options it accepts and their types, checked before
  planning (a wrong key or type is an :class:`~varplan_pin.core.errors.InputError`,
  with a "did you mean" suggestion); ``option_prefixes`` are passed through
  unchecked to the underlying solver (e.g. ``ipopt.<name>``);
- ``budget_unit``: what its count budget counts (evaluations or iterations),
  and ``budget_option``, the option that sets the same count by hand;
- ``warm_start``: options resuming a solve on a refined problem (multipliers).

How much budget a solve gets, and with which options, is the planner's
policy (:mod:`varplan_pin.planning.policy`), not the backend's. The module
holding ``solve`` is imported on first use, so that listing the backends
imports no solver library.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import as_finite_float, short_repr

if TYPE_CHECKING:
    from varplan_pin.solvers.solution import SolverOutput
    from varplan_pin.transcription.evaluator import Evaluator

#: Option kinds and the Python values they accept.
KINDS: dict[str, Callable[[Any], bool]] = {
    "int": lambda v: isinstance(v, int | np.integer) and not isinstance(v, bool),
    "float": lambda v: (
        isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)
    ),
    "bool": lambda v: isinstance(v, bool),
    "str": lambda v: isinstance(v, str),
    "mapping": lambda v: isinstance(v, Mapping),
    "vector": lambda v: isinstance(v, list | tuple | np.ndarray),
}
EXPECTED = {
    "int": "an integer",
    "float": "a number",
    "bool": "true or false",
    "str": "a string",
    "mapping": "a mapping",
    "vector": "a list of numbers",
}


@dataclass(frozen=True)
class OptionSpec:
    """One option a backend accepts.

    Attributes:
        kind: One of :data:`KINDS`.
        choices: Allowed values, if restricted.
        positive: Numbers must be > 0.
        nonnegative: Numbers must be >= 0.
        nullable: None is accepted too.
        doc: One line on what it does.
    """

    kind: str
    choices: tuple[Any, ...] | None = None
    positive: bool = False
    nonnegative: bool = False
    nullable: bool = False
    doc: str = ""

    def problem_with(self, value: Any) -> str | None:
        """Why ``value`` is not acceptable, or None."""
        if value is None and self.nullable:
            return None
        if not KINDS[self.kind](value):
            return f"expected {EXPECTED[self.kind]}"
        if self.choices is not None and value not in self.choices:
            return f"expected one of {list(self.choices)}"
        if self.kind in ("int", "float"):
            if as_finite_float(value) is None:
                return "expected a finite number"
            if self.positive and value <= 0:
                return f"expected {EXPECTED[self.kind]} > 0"
            if self.nonnegative and value < 0:
                return f"expected {EXPECTED[self.kind]} >= 0"
        return None


@dataclass(frozen=True)
class Backend:
    """A registered solver backend.

    Attributes:
        name: Name used in ``PlannerOptions.solver`` and ``--solver``.
        module: Module defining ``solve(evaluator, x0, deadline, *, budget, **options)``.
        description: One line for listings.
        requires: Top-level modules it imports (checked without importing them).
        install_hint: How to install what it requires.
        options: The options it accepts (see :class:`OptionSpec`).
        option_prefixes: Option keys starting with one of these are passed
            through unchecked.
        budget_unit: What ``solve``'s ``budget`` counts: ``"evaluations"``
            (counted evaluations of the evaluator) or ``"iterations"``; None
            for a backend that takes no budget.
        budget_option: The option that sets the same count (a caller's value
            for it replaces the budget), or None.
        warm_starts: Whether ``module`` defines ``warm_start_options``.
        fixed_options: Options this backend is always given (e.g. a CasADi plugin name).
        present: Optional check, run when listing, that what it needs beyond
            ``requires`` is there (e.g. that CasADi has the plugin).
        option_check: Name of a function of ``module``, ``check(options) ->
            (key, why) | None``, checking what the declared types cannot
            (e.g. that a library an option names can be loaded); run by
            :meth:`check_options` after the type checks.
    """

    name: str
    module: str
    description: str = ""
    requires: tuple[str, ...] = ()
    install_hint: str = ""
    options: Mapping[str, OptionSpec] = field(default_factory=dict)
    option_prefixes: tuple[str, ...] = ()
    budget_unit: str | None = None
    budget_option: str | None = None
    warm_starts: bool = False
    fixed_options: Mapping[str, Any] = field(default_factory=dict)
    present: Callable[[], bool] | None = None
    option_check: str | None = None

    @property
    def available(self) -> bool:
        """Whether everything it requires is installed (and ``present()`` holds)."""
        if not all(importlib.util.find_spec(name) is not None for name in self.requires):
            return False
        return self.present is None or bool(self.present())

    def load(self) -> ModuleType:
        return importlib.import_module(self.module)

    def solve(
        self,
        evaluator: Evaluator,
        x0: np.ndarray,
        deadline: float | None = None,
        budget: int | None = None,
        **options: Any,
    ) -> SolverOutput:
        """Run the backend on ``evaluator``'s program from ``x0``.

        Args:
            evaluator: The program and its counting.
            x0: The guess.
            deadline: ``time.perf_counter()`` value of the safety-net clock.
            budget: The count budget, in :attr:`budget_unit` (None: the
                backend's own default).
            **options: Passed through (checked by :meth:`check_options`).
        """
        return self.load().solve(
            evaluator, x0, deadline, budget=budget, **self.fixed_options, **options
        )

    def check_options(
        self, options: Mapping[str, Any], source: str | None = None, field: str = "solver_options"
    ) -> None:
        """Raise :class:`InputError` naming the first unknown key or badly typed value."""
        if not isinstance(options, Mapping):
            raise InputError(f"expected a mapping, got {options!r}", source, field)
        for key, value in options.items():
            if not isinstance(key, str):
                raise InputError(f"option names are strings, got {key!r}", source, field)
            if any(key.startswith(prefix) for prefix in self.option_prefixes):
                continue
            spec = self.options.get(key)
            if spec is None:
                close = difflib.get_close_matches(key, list(self.options), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                allowed = sorted(self.options) + [f"{p}<name>" for p in self.option_prefixes]
                raise InputError(
                    f"unknown option {key!r} for the {self.name} backend{hint} "
                    f"(allowed: {', '.join(allowed)})",
                    source,
                    f"{field}.{key}",
                )
            why = spec.problem_with(value)
            if why:
                raise InputError(f"{short_repr(value)} is invalid; {why}", source, f"{field}.{key}")
        if self.option_check and self.available:
            problem = getattr(self.load(), self.option_check)(options)
            if problem:
                key, why = problem
                raise InputError(why, source, f"{field}.{key}")

    def warm_start(self, previous: Evaluator, refined: Evaluator, output: SolverOutput) -> dict:
        """Options resuming ``output`` (a solve of ``previous``) on ``refined``."""
        if not self.warm_starts:
            return {}
        return self.load().warm_start_options(previous, refined, output)
