"""Planner options, validated once, shared by every backend."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from varplan_pin.core.errors import InputError
from varplan_pin.core.fields import MAX_COORDINATE, as_finite_float, short_repr, unknown_message

MEASURES = ("signed_distance", "paper")
# Caps on the sizes that set memory and time before the time limit can act
# (the transcription's matrices grow with control points x samples x pairs).
# At the caps a plan of the benchmark Panda stays well under 2 GB; the paper
# uses 12 control points and tens of samples.
INTEGER_RANGES = {
    "num_control_points": (2, 100),
    "order": (2, 10),
    "collision_samples": (2, 1000),
    "max_restarts": (0, 1000),
    "seed": (0, 2**63 - 1),
    "ik_candidates": (1, 64),
    "refinement_evaluations": (1, 10**6),
}
LENGTHS = ("clearance", "activation_distance", "end_tolerance")  # [m], at most MAX_COORDINATE
MAX_JOINT_WEIGHTS = 1000  # more than any robot's joints (robots.robot.MAX_LINKS)
MIN_CHECK_STEP = 1e-4  # [rad] finest verification step (each step is one exact check)
MAX_TIME_LIMIT = 86400.0  # [s]
INITIAL_GUESSES = ("straight", "auto")
# Pairs farther than three clearances are not queried by default: the
# constraints are almost linear in the distance and inactive beyond a few
# millimetres unless their multiplier grew, and a pair that comes that close
# at a trial point is queried there (measured on MotionBenchMaker against
# 0.1 m: the same evaluations and paths, less time; docs/benchmarks.md).
ACTIVATION_CLEARANCES = 3.0
MIN_GAP = 1e-5  # [m] the smallest gap `found` accepts without a safety margin
MAX_SAFETY_MARGIN = 1.0  # [m]


@dataclass(frozen=True)
class PlannerOptions:
    """Everything that tunes a plan; defaults follow the paper where it gives them.

    Attributes:
        num_control_points: ``n + 1`` control configurations of the B-spline.
        order: B-spline order ``k`` (degree ``k - 1``); 4 is cubic.
        collision_samples: Parameters ``s`` at which the obstacle constraint
            is imposed (uniform on [0, 1], ends included).
        slope_weight: ``lambda``, weight of the slope-deviation penalty
            ``Phi_s`` [1/rad] ("mild" in the paper).
        joint_weights: Diagonal of ``W`` in the action; ones by default.
        measure: ``"signed_distance"`` (per-pair signed distance from Coal, the
            default) or ``"paper"`` (the paper's normalised proximity /
            infringement-volume measure, Sec. 3).
        clearance: Distance kept from obstacles inside the optimiser [m]
            (signed-distance measure), above :attr:`safety_margin`: a soft
            target, not certified.
        safety_margin: Distance [m] that ``found`` certifies: every checked
            pair at least this far apart over the whole continuous path, on
            the exact geometry (meshes as meshes). 0 (the default) certifies
            a gap above 1e-5 m. The optimiser keeps ``safety_margin +
            clearance`` at its samples.
        activation_distance: Pairs farther than this [m] are not evaluated
            exactly (their constraint is inactive); must exceed ``clearance``.
            None (the default): :data:`ACTIVATION_CLEARANCES` clearances
            (see :attr:`activation`).
        penalty_c1: ``c1`` of the penalty ``P(d) = -c1 (1 - exp(-d / c2))``.
        penalty_c2: ``c2`` of the penalty [m for signed distance].
        solver: Backend name (see :func:`varplan_pin.solvers.available_solvers`).
        solver_options: Passed to the backend untouched.
        time_limit: Wall-clock budget of the whole plan, restarts included [s].
        max_restarts: Further attempts from other initial guesses on failure.
        seed: Seed of every random choice (initial guesses, IK restarts).
        end_tolerance: End-effector error accepted at both ends [m].
        check_step: Largest joint step between verified configurations [rad].
        initial_guess: First guess: ``"auto"`` (the default: the joint-space
            line between the best IK pair if it is collision-free, otherwise
            a feasible RRT-Connect path first) or ``"straight"`` (the paper:
            that line, optimised through obstacles).
        clearance_taper: If > 0, the clearance falls linearly to a fifth over
            this much of ``s`` at each end (end configurations may be closer to
            obstacles than ``clearance``: grasp poses, given start states).
        ik_candidates: Collision-free IK solutions searched per free end
            (restarts draw their end pairs from them).
        refinement_evaluations: Evaluation budget of each warm-started
            re-solve after a collision between samples (``al`` backend).
    """

    num_control_points: int = 12
    order: int = 4
    collision_samples: int = 32
    slope_weight: float = 0.05
    joint_weights: tuple[float, ...] | None = None
    measure: str = "signed_distance"
    clearance: float = 0.01
    safety_margin: float = 0.0
    activation_distance: float | None = None
    penalty_c1: float = 100.0
    penalty_c2: float = 5.0
    solver: str = "al"
    solver_options: dict[str, Any] = field(default_factory=dict)
    time_limit: float = 60.0
    max_restarts: int = 8
    seed: int = 0
    end_tolerance: float = 1e-3
    check_step: float = 0.05
    initial_guess: str = "auto"
    clearance_taper: float = 0.15
    ik_candidates: int = 4
    refinement_evaluations: int = 400

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, source: str | None = None, prefix: str = "") -> None:
        """Raise :class:`InputError` naming ``prefix + field`` for a bad value."""

        def bad(name: str, value: Any, expected: str) -> InputError:
            return InputError(
                f"{short_repr(value)} is invalid; expected {expected}", source, prefix + name
            )

        for name, (low, high) in INTEGER_RANGES.items():
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | np.integer)
                or not low <= value <= high
            ):
                raise bad(name, value, f"an integer in [{low}, {high}]")
        if self.num_control_points < self.order:
            raise bad("num_control_points", self.num_control_points, f">= order ({self.order})")
        positive = (
            "clearance",
            *(("activation_distance",) if self.activation_distance is not None else ()),
            "penalty_c1",
            "penalty_c2",
            "time_limit",
            "end_tolerance",
            "check_step",
        )
        for name in positive:
            value = getattr(self, name)
            number = as_finite_float(value) if isinstance(value, int | float) else None
            if number is None or not number > 0:
                raise bad(name, value, "a finite number > 0")
            if name in LENGTHS and number > MAX_COORDINATE:
                raise bad(name, value, f"a length of at most {MAX_COORDINATE:g} m")
        if self.check_step < MIN_CHECK_STEP:
            raise bad("check_step", self.check_step, f"a step of at least {MIN_CHECK_STEP} rad")
        if self.time_limit > MAX_TIME_LIMIT:
            raise bad("time_limit", self.time_limit, f"at most {MAX_TIME_LIMIT:g} s")
        for name, value in (
            ("slope_weight", self.slope_weight),
            ("safety_margin", self.safety_margin),
        ):
            number = as_finite_float(value) if isinstance(value, int | float) else None
            if number is None or not number >= 0:
                raise bad(name, value, "a finite number >= 0")
        if self.safety_margin > MAX_SAFETY_MARGIN:
            raise bad("safety_margin", self.safety_margin, f"at most {MAX_SAFETY_MARGIN:g} m")
        kept = self.clearance + self.safety_margin
        if self.activation_distance is not None and self.activation_distance <= kept:
            raise bad(
                "activation_distance",
                self.activation_distance,
                f"> clearance + safety_margin ({kept:g})",
            )
        taper = self.clearance_taper
        if isinstance(taper, bool) or not isinstance(taper, int | float) or not 0 <= taper <= 0.5:
            raise bad("clearance_taper", taper, "a number in [0, 0.5]")
        if self.initial_guess not in INITIAL_GUESSES:
            raise bad("initial_guess", self.initial_guess, f"one of {list(INITIAL_GUESSES)}")
        if self.measure not in MEASURES:
            raise bad("measure", self.measure, f"one of {list(MEASURES)}")
        if not isinstance(self.solver, str):
            raise bad("solver", self.solver, "a backend name")
        if not isinstance(self.solver_options, dict):
            raise bad("solver_options", self.solver_options, "a mapping")
        if self.joint_weights is not None:
            items = list(self.joint_weights) if isinstance(self.joint_weights, list | tuple) else []
            if not items or not all(
                isinstance(v, int | float) and as_finite_float(v) is not None for v in items
            ):
                raise bad("joint_weights", self.joint_weights, "a list of finite numbers > 0")
            if len(items) > MAX_JOINT_WEIGHTS:
                raise bad("joint_weights", f"{len(items)} weights", f"at most {MAX_JOINT_WEIGHTS}")
            w = np.asarray([float(v) for v in items])
            if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w <= 0):
                raise bad("joint_weights", self.joint_weights, "a list of finite numbers > 0")

    @property
    def activation(self) -> float:
        """The activation distance in effect [m]: :attr:`activation_distance`,
        or :attr:`safety_margin` plus :data:`ACTIVATION_CLEARANCES` times
        :attr:`clearance` when unset."""
        if self.activation_distance is not None:
            return float(self.activation_distance)
        return float(self.safety_margin) + ACTIVATION_CLEARANCES * float(self.clearance)

    @property
    def certified_gap(self) -> float:
        """The gap [m] every checked pair must keep for ``found``: the safety
        margin, or :data:`MIN_GAP` without one (touching is not accepted)."""
        return max(MIN_GAP, float(self.safety_margin))

    def replace(self, **changes: Any) -> PlannerOptions:
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: dict, source: str | None = None) -> PlannerOptions:
        """Options from a mapping; unknown keys are errors (typos are caught)."""
        if not isinstance(data, dict):
            raise InputError(f"expected a mapping, got {data!r}", source, "planner")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names, key=str)
        if unknown:
            raise InputError(unknown_message(unknown, names), source, "planner")
        values = dict(data)
        if values.get("joint_weights") is not None:
            if not isinstance(values["joint_weights"], list):
                raise InputError(
                    f"expected a list, got {values['joint_weights']!r}",
                    source,
                    "planner.joint_weights",
                )
            values["joint_weights"] = tuple(values["joint_weights"])
        # Bypass __post_init__ so that the error names the scene file.
        options = cls.__new__(cls)
        for f in dataclasses.fields(cls):
            default = (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            )
            object.__setattr__(options, f.name, values.get(f.name, default))
        options.validate(source, prefix="planner.")
        return options

    def to_dict(self) -> dict:
        data = dataclasses.asdict(self)
        if data["joint_weights"] is not None:
            data["joint_weights"] = list(data["joint_weights"])
        return data
