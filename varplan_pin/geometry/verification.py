"""Measures of a path (the paper's lengths, curvature) and its verification on exact geometry."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from varplan_pin.core.bspline import BSplinePath
from varplan_pin.geometry.world import CollisionWorld

FINE_SAMPLES = 4001  # samples of the dense path used for lengths


def path_length(qs: np.ndarray) -> float:
    """Total joint movement ``sum_j int |q_j'| ds`` of a densely sampled path [rad]."""
    return float(np.abs(np.diff(qs, axis=0)).sum())


def l2_length(qs: np.ndarray) -> float:
    """Euclidean arc length ``int |q'| ds`` in joint space [rad]."""
    return float(np.linalg.norm(np.diff(qs, axis=0), axis=1).sum())


def monotonic_optimum(q_start: np.ndarray, q_goal: np.ndarray) -> float:
    """Least total joint movement between two configurations, ``sum_j |dq_j|`` [rad]."""
    return float(np.abs(np.asarray(q_goal) - np.asarray(q_start)).sum())


def curvature(path: BSplinePath, s: np.ndarray) -> np.ndarray:
    """Joint-space curvature (Eq. 13): ``|q'' - (u . q'') u| / |q'|^2``, ``u = q'/|q'|``.

    Zero where the path does not move (``|q'| = 0``).
    """
    return curvature_of(path(s, 1), path(s, 2))


def curvature_of(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """:func:`curvature` from the path's first and second derivatives (S, N)."""
    speed = np.linalg.norm(d1, axis=1)
    safe = np.where(speed > 1e-12, speed, 1.0)
    u = d1 / safe[:, None]
    normal = d2 - np.sum(u * d2, axis=1)[:, None] * u
    return np.where(speed > 1e-12, np.linalg.norm(normal, axis=1) / safe**2, 0.0)


def speed_bounds(path: BSplinePath) -> np.ndarray:
    """Upper bound of ``|q_j'(s)|`` over [0, 1] for every joint [rad per unit s].

    ``q'`` is a B-spline of order ``k - 1`` with control points
    ``(k - 1) (p_{i+1} - p_i) / (t_{i+k} - t_{i+1})``; by the convex hull
    property its values are bounded by the largest of them.
    """
    p, k, t = path.control_points, path.order, path.knots
    if len(p) < 2:
        return np.zeros(p.shape[1])
    spans = t[k : k + len(p) - 1] - t[1 : len(p)]
    derivative = (k - 1) * np.diff(p, axis=0) / np.where(spans > 0, spans, np.inf)[:, None]
    return np.max(np.abs(derivative), axis=0)


def span_speed_bounds(path: BSplinePath) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``|q_j'(s)|`` on each knot span: ``(breaks, V)``.

    ``breaks`` (M + 1,) are the span ends on [0, 1]; ``V[i, j]`` bounds joint
    ``j``'s speed on span ``i`` (the largest of the derivative's control
    points that act on that span, by the convex hull property).
    """
    p, k, t = path.control_points, path.order, path.knots
    n = len(p)
    if n < 2:
        return np.array([0.0, 1.0]), np.zeros((1, p.shape[1]))
    spans = t[k : k + n - 1] - t[1:n]
    derivative = np.abs((k - 1) * np.diff(p, axis=0) / np.where(spans > 0, spans, np.inf)[:, None])
    breaks = t[k - 1 : n + 1]
    bounds = np.array([derivative[i : i + k - 1].max(axis=0) for i in range(n - k + 1)])
    return breaks, bounds


def _span_maximum(breaks: np.ndarray, per_span: np.ndarray):
    """``f(a, b)``: the largest row of ``per_span`` over the knot spans that
    each interval ``[a[i], b[i]]`` meets (spans delimited by ``breaks``)."""
    per_span = np.asarray(per_span)
    last = len(per_span) - 1
    # table[i, j]: the largest row over spans i..j (j >= i), a running maximum
    # from each first span: one lookup per interval (maxima are exact).
    table = np.empty((len(per_span), *per_span.shape))
    for first in range(len(per_span)):
        table[first, first:] = np.maximum.accumulate(per_span[first:], axis=0)
        table[first, :first] = per_span[first]  # never read (hi >= lo)

    def over(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        lo = np.clip(np.searchsorted(breaks, a, side="right") - 1, 0, last)
        hi = np.clip(np.searchsorted(breaks, b, side="right") - 1, 0, last)
        return table[lo, np.maximum(hi, lo)]

    return over


def constraint_reasons(verification: Verification, constraints, robot, path) -> list[str]:
    """One reason per violated path constraint of ``verification``, naming
    where it first fails and its state there."""
    reasons = []
    for index, violated in verification.constraint_violations:
        if violated.size:
            constraint = constraints[index]
            q = path(np.array([violated[0]]))[0]
            reasons.append(
                f"path constraint {constraint.key} violated at s={violated[0]:.3f}: "
                f"{constraint.describe(robot, q)}"
            )
    return reasons


def check_parameters(path: BSplinePath, max_step: float) -> np.ndarray:
    """Uniform parameters at which no joint moves more than ``max_step`` between neighbours.

    Rigorous: consecutive parameters are ``max_step / max_j V_j`` apart, with
    ``V_j`` from :func:`speed_bounds`.
    """
    vmax = float(np.max(speed_bounds(path), initial=0.0))
    count = max(1, int(np.ceil(vmax / max_step)))
    return np.linspace(0.0, 1.0, count + 1)


@dataclass
class Verification:
    """Outcome of the dense exact-geometry check.

    Attributes:
        collision_free: No checked configuration collides.
        within_limits: Every checked configuration respects the joint limits.
        s: Checked parameters.
        configurations: Checked configurations (S, N).
        min_distance: Smallest exact distance at each checked configuration [m].
        first_collision: Parameter and pair names of the first collision, if any.
        colliding_s: Parameters of every colliding checked configuration.
        complete: False if the check stopped at its deadline before s = 1
            (then the path is not verified).
    """

    collision_free: bool
    within_limits: bool
    s: np.ndarray
    configurations: np.ndarray
    min_distance: np.ndarray
    first_collision: tuple[float, str, str] | None
    colliding_s: np.ndarray
    complete: bool = True
    constraint_violations: tuple[tuple[int, np.ndarray], ...] = ()
    constraint_checks: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

    @property
    def violated_s(self) -> np.ndarray:
        """Parameters where a path condition fails; the planner refines there.

        Collisions, and the violations of path constraints (their own
        certification, :func:`certify_path_constraint`); the planner's
        refinement follows them the same way.
        """
        if not self.constraint_violations:
            return self.colliding_s
        return np.unique(
            np.concatenate([self.colliding_s, *[s for _, s in self.constraint_violations]])
        )

    @property
    def constraints_hold(self) -> bool:
        """Whether every path constraint was certified over the whole path."""
        return not any(s.size for _, s in self.constraint_violations)


TIGHTEN_LIMIT = 256  # configurations re-checked, at most, for the reported minimum


def tighten_minimum(world: CollisionWorld, verification: Verification) -> None:
    """Tightens, in place, the smallest of ``verification.min_distance``.

    The certification asks each pair for a bound only as tight as it needs,
    so the smallest bound can be a cheap one (a sphere or box gap) far below
    the clearance. The configuration with the smallest bound gets the
    optimiser-geometry distance of every pair (convex hulls of meshes,
    primitives exact; :meth:`CollisionWorld.full_bounds_many`), giving a
    value ``v``; then every configuration whose bound is still below ``v``
    gets the distances of its pairs whose bounds are below ``v`` (no other
    pair can be nearer), in batches of 4, 8, 16, ..., lowering ``v`` as it
    goes, until no bound is below ``v`` without having been checked (or
    :data:`TIGHTEN_LIMIT` configurations were). Every value stays a
    certified lower bound of the exact clearance at its configuration.
    Colliding configurations keep their values. Done once per plan, for
    the reported ``min_distance``.
    """
    d_all, qs = verification.min_distance, verification.configurations
    if verification.colliding_s.size:
        return  # a colliding path's minimum is its collision
    done = np.zeros(len(d_all), dtype=bool)
    batch, checked = 1, 0
    while checked < TIGHTEN_LIMIT:
        best = float(np.min(d_all[done], initial=np.inf))  # every pair, first
        open_ = np.flatnonzero(~done & (d_all < best))
        if not open_.size:
            return
        chosen = open_[np.argsort(d_all[open_], kind="stable")[:batch]]
        bounds = world.full_bounds_many(qs[chosen], below=best)
        d_all[chosen] = np.maximum(d_all[chosen], np.min(bounds, axis=1, initial=np.inf))
        done[chosen] = True
        checked += len(chosen)
        batch = max(4, 2 * batch)


def certify_path_constraint(
    robot,
    constraint,
    path: BSplinePath,
    s_initial: np.ndarray,
    deadline: float | None = None,
    min_spacing: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Certify one path constraint over the whole path, the way collisions are.

    At checked parameters the constraint's margin ``m`` (>= 0 where it holds
    within its tolerance, :meth:`PathConstraint.margins`) is computed; on an
    interval ``[a, b]`` the margin is at least ``(m(a) + m(b) - c (b - a)) / 2``
    with ``c`` the constraint's rate bound from the joint-speed bounds of the
    knot spans the interval meets (:func:`span_speed_bounds`,
    :meth:`PathConstraint.rate_bound`). Intervals where that is not positive
    are cut into as many pieces as they need, down to ``min_spacing``; a
    checked configuration with ``m < 0`` is a violation, and its intervals are
    not refined further.

    Returns:
        ``(s, margins, violated_s, complete)``: the checked parameters, their
        margins, the parameters where the constraint fails, and False if the
        deadline stopped the check.
    """
    breaks, span_speeds = span_speed_bounds(path)
    rate_on = _span_maximum(
        breaks, np.asarray(constraint.rate_bound(robot, span_speeds), dtype=float)
    )

    s_all = np.unique(np.asarray(s_initial, dtype=float))
    margins = constraint.margins(robot, path(s_all))
    complete = True
    while True:
        a, b = s_all[:-1], s_all[1:]
        bad = margins < 0.0
        need = rate_on(a, b) * (b - a)
        open_ = ~(bad[:-1] | bad[1:]) & ~(need < margins[:-1] + margins[1:]) & (b - a > min_spacing)
        if not open_.any():
            break
        if deadline is not None and time.perf_counter() > deadline:
            complete = False
            break
        slack = np.maximum(margins[:-1] + margins[1:], 1e-12)[open_]
        pieces = np.clip(np.ceil(1.1 * need[open_] / slack), 2, 64).astype(int)
        new = np.concatenate(
            [
                np.linspace(x, y, k + 1)[1:-1]
                for x, y, k in zip(a[open_], b[open_], pieces, strict=True)
            ]
        )
        order = np.argsort(np.concatenate([s_all, new]), kind="stable")
        s_all = np.concatenate([s_all, new])[order]
        margins = np.concatenate([margins, constraint.margins(robot, path(new))])[order]
    # An interval still open at the finest spacing cannot be certified: its
    # ends count as violations (refinement goes there).
    a, b = s_all[:-1], s_all[1:]
    stuck = ~(rate_on(a, b) * (b - a) < margins[:-1] + margins[1:]) & ~(
        (margins[:-1] < 0) | (margins[1:] < 0)
    )
    violated = np.union1d(s_all[margins < 0.0], a[stuck]) if complete else s_all[margins < 0.0]
    return s_all, margins, violated, complete


def _interior_points(lo: np.ndarray, hi: np.ndarray, pieces: np.ndarray) -> np.ndarray:
    """The points that cut each ``[lo_i, hi_i]`` into ``pieces_i`` equal parts, in order.

    The values of ``np.linspace(lo_i, hi_i, pieces_i + 1)[1:-1]`` (the same
    arithmetic, ``j * step + lo_i``), for all intervals at once.
    """
    inner = pieces - 1
    first = np.repeat(np.cumsum(inner) - inner, inner)
    index = np.arange(int(inner.sum())) - first + 1
    return index * np.repeat((hi - lo) / pieces, inner) + np.repeat(lo, inner)


def verify_path(
    world: CollisionWorld,
    path: BSplinePath,
    max_step: float,
    lower: np.ndarray,
    upper: np.ndarray,
    min_clearance: float = 1e-5,
    deadline: float | None = None,
    path_constraints: tuple = (),
) -> Verification:
    """Certify ``path`` collision-free on the exact geometry (meshes as meshes).

    Checks configurations on a grid of ``s`` that is refined where needed,
    until every interval between neighbours is certified. At each checked
    configuration every pair ``k`` gets a certified lower bound ``d_k`` of its
    exact distance (:meth:`CollisionWorld.clearance_bounds`: bounding spheres,
    then convex hulls, then meshes, each only where the cheaper bound is too
    small to matter). A body moves at most ``sum_j |dq_j| lever_j``
    (chain-length levers, :attr:`CollisionWorld.lever`) and
    ``|dq_j| <= V_j ds`` with the rigorous joint speed bounds ``V_j`` of the
    knot spans an interval meets (:func:`span_speed_bounds`), so the two
    bodies of pair ``k`` close in at a rate of at most ``c_k`` per unit ``s``
    there; on an interval ``[a, b]`` the exact distance is then at least
    ``(d_k(a) + d_k(b) - c_k (b - a)) / 2``. An interval is certified when
    that is above ``min_clearance`` [m] for every pair; otherwise it is cut
    into as many pieces as the worst pair needs. Checked configurations are
    also at most ``max_step`` [rad] apart in every joint. Hence the whole
    continuous path is collision-free when every interval is certified; thin
    obstacles cannot slip between checks. A configuration with a bound
    ``<= min_clearance`` counts as a collision (touching is not accepted;
    near contacts are re-checked on the meshes), and the intervals next to it
    are not refined further. Stops, incomplete, at ``deadline`` (a
    ``time.perf_counter()`` value).

    ``min_distance`` holds, per checked configuration, the smallest certified
    lower bound: the exact clearance is at least this (exact where the
    nearest pair needed an exact query, a hull distance otherwise).

    Each of ``path_constraints`` is then certified over the whole path
    (:func:`certify_path_constraint`), starting from the collision check's
    parameters.
    """
    speeds = speed_bounds(path)
    vmax = float(np.max(speeds, initial=0.0))
    breaks, span_speeds = span_speed_bounds(path)
    # Bounds on how fast each pair's bodies can close in, per knot span [m per unit s].
    # Closing-speed bounds (len(a), P) over intervals [a, b].
    closing_on = _span_maximum(breaks, span_speeds @ world.pair_lever)

    def check(points: np.ndarray, spacing: float) -> tuple:
        qs = path(points)
        # Cheap bounds suffice where they certify both neighbouring intervals alone.
        closing = closing_on(np.maximum(points - spacing, 0.0), np.minimum(points + spacing, 1.0))
        needed = np.maximum(0.6 * spacing * closing, 2.0 * min_clearance)
        bounds, colliding = world.clearance_bounds_many(qs, needed)
        bad = colliding | (np.min(bounds, axis=1, initial=np.inf) <= min_clearance)
        return qs, bounds, bad

    count = max(1, int(np.ceil(vmax / max_step))) if vmax > 0 else 1
    s_all = np.linspace(0.0, 1.0, count + 1)
    qs, bounds, bad = check(s_all, 1.0 / count)
    complete = True
    while True:
        a, b = s_all[:-1], s_all[1:]
        slack = bounds[:-1] + bounds[1:] - 2.0 * min_clearance
        need = closing_on(a, b) * (b - a)[:, None]
        open_ = ~(bad[:-1] | bad[1:]) & ~np.all(need < slack, axis=1)
        if not open_.any():
            break
        if deadline is not None and time.perf_counter() > deadline:
            complete = False
            break
        # As many equal pieces as the worst pair needs, with a little room.
        ratio = np.max(need[open_] / np.maximum(slack[open_], 1e-12), axis=1)
        pieces = np.clip(np.ceil(1.1 * ratio), 2, 64).astype(int)
        lo, hi = a[open_], b[open_]
        new = _interior_points(lo, hi, pieces)
        new_q, new_bounds, new_bad = check(new, float(np.min((hi - lo) / pieces)))
        order = np.argsort(np.concatenate([s_all, new]), kind="stable")
        s_all = np.concatenate([s_all, new])[order]
        qs = np.concatenate([qs, new_q])[order]
        bounds = np.concatenate([bounds, new_bounds])[order]
        bad = np.concatenate([bad, new_bad])[order]
    d_all = np.min(bounds, axis=1, initial=np.inf)
    colliding_s = s_all[bad]
    first = None
    if colliding_s.size:
        i = int(np.flatnonzero(bad)[0])
        pairs = world.colliding_pairs(qs[i])
        if pairs:
            first = (float(s_all[i]), pairs[0].name_a, pairs[0].name_b)
        else:
            info = world.pair_info[int(np.argmin(bounds[i]))]
            first = (float(s_all[i]), info.name_a, info.name_b)
    within = bool(np.all(qs >= lower - 1e-9) and np.all(qs <= upper + 1e-9))
    violations, checks = [], []
    for index, constraint in enumerate(path_constraints):
        s_c, m_c, bad_c, done = certify_path_constraint(
            world.robot, constraint, path, s_all, deadline
        )
        complete = complete and done
        checks.append((s_c, m_c))
        violations.append((index, bad_c))
    return Verification(
        first is None and complete,
        within,
        s_all,
        qs,
        d_all,
        first,
        colliding_s,
        complete,
        tuple(violations),
        tuple(checks),
    )
