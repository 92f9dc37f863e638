"""Measures of a path (the paper's lengths, curvature) and its verification on exact geometry."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from varplan_pin.core.bspline import BSplinePath
from varplan_pin.geometry.world import NEAR_CONTACT, CollisionWorld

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
    pair_bounds: np.ndarray | None = None  # (S, P) certified bound of every pair [m]
    min_clearance: float = 1e-5  # [m] the gap every pair had to keep
    first_in_contact: bool = True  # whether the first failure is a contact (not only too near)

    def collision_reason(self) -> str:
        """The first collision in words (empty if none): where, which pair, contact or margin."""
        if self.first_collision is None:
            return ""
        s, a, b = self.first_collision
        if self.first_in_contact:
            return f"collision at s={s:.3f} between {a} and {b}"
        return (
            f"{a} and {b} closer than the required {self.min_clearance:.3g} m at s={s:.3f} "
            "(no contact)"
        )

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


# The certified clearance is driven up to this fraction of the exact minimum
# found at the samples. Near the minimum the samples must be about
# 2 (1 - fraction) d / c apart (d the clearance, c the closing-speed bound):
# 0.9 needed five times the exact (mesh) queries of 0.5 on MotionBenchMaker
# plans, and made the clearance a third of a plan's time.
CLEARANCE_FRACTION = 0.5
CLEARANCE_PIECES = 8  # more pieces than this for an interval: its ends' bounds are tightened first
CLEARANCE_GRID_STEP = 0.05  # [rad] the first configurations' spacing in every joint
CLEARANCE_SAMPLES = 4096  # configurations added, at most, to certify the clearance
CLEARANCE_QUERIES = 20000  # exact (mesh) pair queries, at most


@dataclass(frozen=True)
class Clearance:
    """How far a verified path stays from collision, on the exact geometry.

    Attributes:
        certified: A lower bound [m] of every checked pair's exact distance
            over the whole continuous path (not only at samples).
        sampled: The smallest exact distance [m] found at the checked
            configurations (an upper bound of the path's true minimum).
        s: Parameter of the configuration where ``sampled`` was found.
        pair: Names of the pair at ``sampled``.
        configurations: Configurations checked for these figures.
        exact_queries: Exact (mesh) pair distances computed for them.
        profile_s: The checked parameters, in order.
        profile_d: At each, a certified lower bound of the smallest pair
            distance [m]: exact where it could be the minimum, cheaper
            bounds elsewhere.
    """

    certified: float
    sampled: float
    s: float
    pair: tuple[str, str]
    configurations: int
    exact_queries: int
    profile_s: np.ndarray
    profile_d: np.ndarray


def clearance_words(certified: float, sampled: float | None) -> str:
    """The clearance figures [m] in the words a plan and a verification print.

    Args:
        certified: :attr:`Clearance.certified`.
        sampled: :attr:`Clearance.sampled`, or None (a result without it).
    """
    text = f"{certified:.4g} m certified over the whole path"
    if sampled is not None:
        text += f", {sampled:.4g} m exact minimum at the checked configurations"
    return text


class _ClearanceState:
    """Per-pair bounds at the checked parameters, with how exact each one is."""

    def __init__(self, world: CollisionWorld, path: BSplinePath):
        self.world, self.path = world, path
        self.s = check_parameters(path, CLEARANCE_GRID_STEP)
        self.qs = path(self.s)
        # Cheap bounds first (spheres, boxes): the search asks for better ones.
        need = np.zeros((len(self.s), world.num_pairs))
        self.bounds, _ = world.clearance_bounds_many(self.qs, need)
        # 0: a cheap bound, 1: the optimiser geometry's distance, 2: exact.
        self.level = np.zeros(self.bounds.shape, dtype=np.int8)
        self.mesh = np.asarray(world.pair_has_mesh, dtype=bool)
        self.exact_queries = 0
        self.added = 0

    def tighten(self, wanted: np.ndarray) -> None:
        """Raise the ``wanted`` (S, P) bounds one level: to hull distances, then exact ones."""
        rows = np.flatnonzero(wanted.any(axis=1))
        want, level = wanted[rows], self.level[rows]
        hull = want & (level == 0)
        exact = want & (level == 1)
        bounds = self.bounds[rows]
        if hull.any():
            d = self.world.hull_distances_many(self.qs[rows], hull)
            bounds[hull] = np.maximum(bounds[hull], d[hull])
            # Without a mesh, the optimiser's geometry is the exact one.
            level[hull] = np.where(self.mesh[np.nonzero(hull)[1]], 1, 2)
        if exact.any():
            d = self.world.exact_distances_many(self.qs[rows], exact)
            bounds[exact] = np.maximum(bounds[exact], d[exact])
            level[exact] = 2
            self.exact_queries += int(exact.sum())
        self.bounds[rows], self.level[rows] = bounds, level

    def smallest_exact(self) -> float:
        """The smallest exact bound so far [m] (inf if none)."""
        return float(np.min(self.bounds[self.level == 2], initial=np.inf))

    def sampled_minimum(self) -> float:
        """The smallest exact distance at the checked configurations [m].

        Rows in the order of their smallest bound, in chunks of growing
        size: each chunk's pairs below the smallest exact value so far get
        their hull distances, then the meshes among them their exact ones,
        nearest first. A row whose smallest bound is not below that value
        ends the search (the rows after it have larger bounds, and bounds
        never exceed distances).
        """
        best = np.inf
        row_minimum = np.min(self.bounds, axis=1, initial=np.inf)
        order = np.argsort(row_minimum, kind="stable")
        begin, chunk = 0, 1
        while begin < len(order) and self.exact_queries < CLEARANCE_QUERIES:
            rows = order[begin : begin + chunk]
            rows = rows[row_minimum[rows] < best]
            if not rows.size:
                break
            begin, chunk = begin + chunk, 2 * chunk
            wanted = np.zeros(self.bounds.shape, dtype=bool)
            wanted[rows] = (self.bounds[rows] < best) & (self.level[rows] == 0)
            self.tighten(wanted)
            best = min(best, self.smallest_exact())
            # Meshes nearest first, a few at a time: each exact value found
            # may spare the farther ones.
            while True:
                entries = (self.level[rows] == 1) & (self.bounds[rows] < best)
                at, k = np.nonzero(entries)
                if not at.size:
                    break
                nearest = np.argsort(self.bounds[rows][at, k], kind="stable")[:4]
                wanted[:] = False
                wanted[rows[at[nearest]], k[nearest]] = True
                self.tighten(wanted)
                best = min(best, self.smallest_exact())
        return best

    def interval_bounds(self, closing_on) -> np.ndarray:
        """Lower bound of every pair over every interval between checked parameters, (I, P) [m].

        A pair closes in at most at rate ``c`` [m per unit s]: on ``[a, b]``
        it is at least ``max(d(a) - c (s - a), d(b) - c (b - s))``, whose
        smallest value is ``(d(a) + d(b) - c (b - a)) / 2``, or an end's
        bound when that is lower.
        """
        a, b = self.s[:-1], self.s[1:]
        da, db = self.bounds[:-1], self.bounds[1:]
        dip = 0.5 * (da + db - closing_on(a, b) * (b - a)[:, None])
        return np.minimum(np.minimum(da, db), dip)

    def insert(self, new_s: np.ndarray, needed: float) -> None:
        """Check ``new_s`` (bounds at least as tight as ``needed`` [m] where cheap ones are not)."""
        new_q = self.path(new_s)
        need = np.full((len(new_s), self.bounds.shape[1]), needed)
        new_bounds, _ = self.world.clearance_bounds_many(new_q, need)
        order = np.argsort(np.concatenate([self.s, new_s]), kind="stable")
        self.s = np.concatenate([self.s, new_s])[order]
        self.qs = np.concatenate([self.qs, new_q])[order]
        self.bounds = np.concatenate([self.bounds, new_bounds])[order]
        self.level = np.concatenate([self.level, np.zeros(new_bounds.shape, np.int8)])[order]
        self.added += len(new_s)


def certify_clearance(world: CollisionWorld, path: BSplinePath) -> Clearance:
    """The clearance of a collision-free path: certified and sampled.

    From a grid of configurations at most :data:`CLEARANCE_GRID_STEP` apart
    in every joint, first the exact minimum at the checked configurations
    (each pair's bound made exact only where it could be below the smallest
    exact value found so far). Then a certified lower bound over the whole
    continuous path, with the closing-speed bounds of :func:`verify_path`,
    driven up to :data:`CLEARANCE_FRACTION` of that minimum: intervals whose
    bound is lower get their pairs' bounds made exact at their ends, then
    are cut into pieces; a new configuration closer than the minimum lowers
    it. The work is bounded by counts (:data:`CLEARANCE_SAMPLES`,
    :data:`CLEARANCE_QUERIES`), not the clock; when a count runs out, the
    certified figure is the bound reached (still a lower bound, looser).
    The figures depend on the path and the geometry alone, not on how the
    path was checked before: a plan and a later ``varplan verify`` of its
    result report the same ones.

    Args:
        world: The robot among the obstacles.
        path: The path (collision-free: a colliding one has no clearance).
    """
    state = _ClearanceState(world, path)
    breaks, span_speeds = span_speed_bounds(path)
    closing_on = _span_maximum(breaks, span_speeds @ world.pair_lever)
    sampled = state.sampled_minimum()
    while True:
        lows = state.interval_bounds(closing_on)
        target = CLEARANCE_FRACTION * sampled
        low = lows < target
        if not low.any() or state.added >= CLEARANCE_SAMPLES:
            break
        if state.exact_queries >= CLEARANCE_QUERIES:
            break
        i = np.flatnonzero(low.any(axis=1))
        a, b = state.s[i], state.s[i + 1]
        need = closing_on(a, b) * (b - a)[:, None]
        slack = state.bounds[i] + state.bounds[i + 1] - 2.0 * target
        ratio = np.where(low[i], need / np.maximum(slack, 1e-12), 0.0)
        # A pair whose bounds would need many pieces gets better bounds at the
        # interval's ends first (a hull query costs little, a mesh one about
        # as much as a few new configurations); the others are cut.
        thin = low[i] & ((slack <= 0.0) | (ratio > CLEARANCE_PIECES))
        ends = np.zeros(state.bounds.shape, dtype=bool)
        # Cheap bounds are raised at once, and an end below the target is
        # made exact (no cut certifies an interval next to it otherwise).
        for end in (i, i + 1):
            level, bound = state.level[end], state.bounds[end]
            ends[end] |= thin | (low[i] & ((level == 0) | (bound < target)))
        ends &= state.level < 2
        if ends.any():
            state.tighten(ends)
        else:
            pieces = np.clip(np.ceil(1.1 * np.max(ratio, axis=1)), 2, 64).astype(int)
            state.insert(_interior_points(a, b, pieces), target)
        sampled = min(sampled, state.smallest_exact())
    certified = float(np.min(state.interval_bounds(closing_on), initial=sampled))
    s_min, pair = float("nan"), ("", "")
    exact = np.where(state.level == 2, state.bounds, np.inf)
    if np.isfinite(sampled):  # some pair is checked
        row, k = np.unravel_index(int(np.argmin(exact)), exact.shape)
        info = world.pair_info[int(k)]
        s_min, pair = float(state.s[row]), (info.name_a, info.name_b)
    return Clearance(
        certified=min(certified, sampled),
        sampled=sampled,
        s=s_min,
        pair=pair,
        configurations=len(state.s),
        exact_queries=state.exact_queries,
        profile_s=state.s,
        profile_d=np.min(state.bounds, axis=1, initial=np.inf),
    )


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
    # A margin above the hulls' near-contact range is judged on the meshes.
    exact_below = max(NEAR_CONTACT, 2.0 * min_clearance)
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
        bounds, colliding = world.clearance_bounds_many(qs, needed, exact_below)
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
    in_contact = True
    if colliding_s.size:
        i = int(np.flatnonzero(bad)[0])
        pairs = world.colliding_pairs(qs[i])
        if pairs:
            first = (float(s_all[i]), pairs[0].name_a, pairs[0].name_b)
        else:  # no contact: closer than the required clearance
            in_contact = False
            info = world.pair_info[int(np.argmin(bounds[i]))]
            first = (float(s_all[i]), info.name_a, info.name_b)
    # The path lies in the convex hull of its control points: limits that
    # hold on them hold on the whole continuous path, not only at samples.
    p = path.control_points
    within = bool(np.all(p >= lower - 1e-9) and np.all(p <= upper + 1e-9))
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
        bounds,
        min_clearance,
        in_contact,
    )
