"""A small RRT-Connect in joint space, shortcutting, and B-spline fitting.

Used for feasible initial guesses (restarts of Method I) and by the paper's
Method II baseline. Validity is the exact-geometry collision check; an edge
is valid when its configurations, spaced at most ``edge_step`` [rad] apart in
every joint, are all collision-free.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

import numpy as np

from varplan_pin.core.bspline import basis_matrix
from varplan_pin.core.extensions import pure_python
from varplan_pin.geometry.world import CollisionWorld

try:
    from varplan_pin.planning import _rrt
except ImportError:  # not built (no compiler at install time)
    _rrt = None

EDGE_STEP = 0.02  # [rad] default resolution of edge checks


def edge_free(
    world: CollisionWorld,
    a: np.ndarray,
    b: np.ndarray,
    edge_step: float,
    first_in_collision: Callable[[np.ndarray], int] | None = None,
) -> bool:
    """True if configurations ``edge_step`` [rad] apart along ``a -> b`` are collision-free.

    The far end first, then by bisection (coarse to fine): a colliding edge
    is usually rejected after a few checks instead of a walk from ``a``.
    ``first_in_collision`` is ``world``'s check
    (:meth:`~varplan_pin.geometry.world.CollisionWorld.first_collision_function`)
    taken once by callers that check many edges.
    """
    steps = int(np.ceil(np.max(np.abs(b - a)) / edge_step))
    t = _bisection_order(steps)
    check = world.first_in_collision if first_in_collision is None else first_in_collision
    return check(a + t[:, None] * (b - a)) < 0


@functools.lru_cache(maxsize=256)
def _bisection_order(steps: int) -> np.ndarray:
    """``k / steps`` for k = steps, then the midpoints of ever finer halvings.

    Cached (read-only result): edge checks ask for the same few lengths.
    """
    if steps <= 0:
        out = np.ones(1)
        out.flags.writeable = False
        return out
    order = [steps]
    seen = {0, steps}
    width = steps
    while width > 1:
        width = (width + 1) // 2
        for k in range(width, steps, width):
            if k not in seen:
                seen.add(k)
                order.append(k)
    order += [k for k in range(1, steps) if k not in seen]
    out = np.array(order, dtype=float) / steps
    out.flags.writeable = False
    return out


def rrt_connect(
    world: CollisionWorld,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    rng: np.random.Generator,
    *,
    max_extension: float = 0.3,
    edge_step: float = 0.02,
    max_samples: int = 2000,
    time_limit: float = 5.0,
) -> list[np.ndarray] | None:
    """A collision-free joint-space polyline from ``q_start`` to ``q_goal``, or None.

    One :class:`ConnectSearch` grown once; see there.

    Args:
        max_extension: Largest step of one extension (infinity norm) [rad].
        edge_step: Resolution of edge checks [rad].
        max_samples: Give up after this many random samples (deterministic).
        time_limit: Give up after this many seconds (safety net).
    """
    search = ConnectSearch(
        world, q_start, q_goal, lower, upper, max_extension=max_extension, edge_step=edge_step
    )
    return search.grow(rng, max_samples, time_limit)


class ConnectSearch:
    """RRT-Connect in joint space whose trees persist: a search that found
    nothing can be grown further with more samples.

    ``q_start`` and ``q_goal`` are one configuration (N,) or several (K, N):
    the roots of the start and goal trees (a path then joins one of each;
    colliding roots are dropped). Each sample extends the smaller tree (the
    start tree on a tie), which the other then tries to connect to: a tree
    in a narrow pocket (a grasp inside a cage, a shelf) gets the samples it
    needs instead of every other one, and the larger tree in the open is
    not grown further than it has to be. Several roots are what the planner
    gives a search after one between a single pair failed: the pair's
    configuration may sit in a pocket that another IK solution of the same
    end avoids.

    Growing a search that failed after ``m`` samples by ``k`` more takes the
    steps one search with ``m + k`` samples takes: the planner's later
    seeding attempts go on from the trees of the earlier ones instead of
    regrowing them.

    The search runs in the compiled extension ``varplan_pin.planning._rrt``
    when it is built (and ``VARPLAN_PURE_PYTHON`` is not set), else in Python;
    both take the same steps on the same samples and return the same path.

    Args:
        max_extension: Largest step of one extension (infinity norm) [rad].
        edge_step: Resolution of edge checks [rad].
    """

    def __init__(
        self,
        world: CollisionWorld,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        *,
        max_extension: float = 0.3,
        edge_step: float = 0.02,
    ):
        self._world = world
        self._lower, self._upper = lower, upper
        self._max_extension, self._edge_step = max_extension, edge_step
        starts, goals = _free_roots(world, q_start), _free_roots(world, q_goal)
        self._trees = [(starts, np.full(len(starts), -1)), (goals, np.full(len(goals), -1))]
        self._samples_used = 0
        self.path: list[np.ndarray] | None = None
        self._open = bool(len(starts) and len(goals))  # roots on both sides
        if self._open and edge_free(world, starts[0], goals[0], edge_step):
            self.path = [starts[0], goals[0]]

    @property
    def samples_used(self) -> int:
        """Random samples drawn by all growths so far."""
        return self._samples_used

    def grow(
        self, rng: np.random.Generator, max_samples: int, time_limit: float = 5.0
    ) -> list[np.ndarray] | None:
        """The path (once found, the same one), or None after ``max_samples`` more samples.

        ``rng`` advances by the samples used, as if each had been drawn in turn.

        Args:
            rng: Source of the uniform samples in the joint box.
            max_samples: Give up after this many further samples (deterministic).
            time_limit: Give up after this many seconds (safety net).
        """
        if self.path is not None or not self._open:
            return self.path
        samples = _draw_samples(rng, self._lower, self._upper, max_samples)
        search = _rrt_connect_python if _rrt is None or pure_python() else _rrt.rrt_connect
        (starts, start_parents), (goals, goal_parents) = self._trees
        path, used, _, start_tree, goal_tree = search(
            starts,
            start_parents,
            goals,
            goal_parents,
            samples,
            self._max_extension,
            self._edge_step,
            self._world.first_collision_function(),
            time_limit,
        )
        _advance(rng, samples, used)
        self._samples_used += used
        self._trees = [start_tree, goal_tree]
        if path is not None:
            self.path = list(np.asarray(path))
        return self.path


def _free_roots(world: CollisionWorld, q: np.ndarray) -> np.ndarray:
    """The collision-free rows of ``q`` (N,) or (K, N), as (K', N)."""
    roots = np.atleast_2d(np.asarray(q, dtype=float))
    return roots[[not world.in_collision(root) for root in roots]]


def _draw_samples(
    rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray, count: int
) -> np.ndarray:
    """``count`` uniform samples in the box, (count, N); ``rng`` is restored after.

    ``lower + span * U(0, 1)`` is what ``Generator.uniform`` computes, draw
    for draw; the rows are the draws of ``count`` successive
    ``rng.random(N)`` calls.
    """
    lower = np.asarray(lower, dtype=float)
    span = np.asarray(upper, dtype=float) - lower
    state = rng.bit_generator.state
    draws = rng.random((max(0, int(count)), lower.size))
    rng.bit_generator.state = state
    return lower + span * draws


def _advance(rng: np.random.Generator, samples: np.ndarray, used: int) -> None:
    """Moves ``rng`` past the first ``used`` rows of ``samples``."""
    generator = rng.bit_generator
    if hasattr(generator, "advance"):  # PCG64 and friends: one 64-bit draw a double
        generator.advance(int(used) * samples.shape[1])
    else:
        rng.random((int(used), samples.shape[1]))


def _rrt_connect_python(
    start_nodes: np.ndarray,
    start_parents: np.ndarray,
    goal_nodes: np.ndarray,
    goal_parents: np.ndarray,
    samples: np.ndarray,
    max_extension: float,
    edge_step: float,
    first_in_collision,
    time_limit: float,
) -> tuple:
    """RRT-Connect over the rows of ``samples``: (path or None, samples used,
    edge checks, start tree, goal tree), a tree as (nodes, parents).

    The fallback of the extension ``_rrt.rrt_connect``, step for step. The
    trees given (nodes (K, N) or (N,), parents (K,), -1 at the roots) grow:
    each sample extends the smaller one (the start tree on a tie).
    """
    deadline = time.perf_counter() + time_limit
    start_tree = _Tree(start_nodes, start_parents)
    goal_tree = _Tree(goal_nodes, goal_parents)
    checks = 0

    def free(a, b):
        nonlocal checks
        checks += 1
        steps = int(np.ceil(np.max(np.abs(b - a)) / edge_step))
        t = _bisection_order(steps)
        return first_in_collision(a + t[:, None] * (b - a)) < 0

    def extend(tree, q):
        i = tree.nearest(q)
        near = tree.node(i)
        d = q - near
        n = np.max(np.abs(d))
        new = q if n <= max_extension else near + d * (max_extension / n)
        if free(near, new):
            tree.add(new, i)
            # np.allclose(new, q), without its overhead.
            close = new is q or bool(np.all(np.abs(new - q) <= 1e-8 + 1e-5 * np.abs(q)))
            return "reached" if close else "advanced"
        return "trapped"

    def connect(tree, q):
        status = "advanced"
        while status == "advanced":
            status = extend(tree, q)
        return status

    def branch(tree, i):
        out = []
        while i != -1:
            out.append(tree.node(i))
            i = tree.parents[i]
        return out

    used = 0
    path = None
    for k in range(len(samples)):
        if time.perf_counter() > deadline:
            break
        used = k + 1
        a, b = (
            (start_tree, goal_tree)
            if len(start_tree) <= len(goal_tree)
            else (goal_tree, start_tree)
        )
        if extend(a, samples[k]) != "trapped":
            if connect(b, a.node(len(a) - 1)) == "reached":
                path = branch(a, len(a) - 1)[::-1] + branch(b, len(b) - 1)[1:]
                if a is not start_tree:
                    path = path[::-1]
                path = np.array(path)
                break
    return path, used, checks, start_tree.export(), goal_tree.export()


class _Tree:
    """An RRT tree: its nodes in a growing array (for the nearest-node query,
    which would otherwise rebuild an array at every extension) and their
    parents (-1 at the root).

    The nodes are stored joint by joint (one row per joint): the nearest-node
    query then takes the maximum over a few long rows, element by element,
    instead of over many short ones; the same numbers, a few times faster.
    """

    def __init__(self, nodes: np.ndarray, parents: np.ndarray):
        nodes = np.atleast_2d(nodes)  # one node a row
        self._columns = np.empty((nodes.shape[1], max(16, len(nodes))))
        self._columns[:, : len(nodes)] = nodes.T
        self._scratch = np.empty_like(self._columns)
        self.parents = [int(p) for p in parents]

    def export(self) -> tuple[np.ndarray, np.ndarray]:
        """(nodes (K, N), parents (K,)), what the constructor takes."""
        return self._columns[:, : len(self)].T.copy(), np.array(self.parents, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.parents)

    def node(self, index: int) -> np.ndarray:
        return self._columns[:, index].copy()

    def add(self, q: np.ndarray, parent: int) -> None:
        if len(self) == self._columns.shape[1]:
            self._columns = np.concatenate([self._columns, np.empty_like(self._columns)], axis=1)
            self._scratch = np.empty_like(self._columns)
        self._columns[:, len(self)] = q
        self.parents.append(parent)

    def nearest(self, q: np.ndarray) -> int:
        """Index of the node nearest to ``q`` (infinity norm; the first of ties)."""
        n = len(self)
        gaps = self._scratch[:, :n]
        np.subtract(self._columns[:, :n], q[:, None], out=gaps)
        np.abs(gaps, out=gaps)
        return int(np.argmin(np.maximum.reduce(gaps, axis=0)))


def shortcut(
    world: CollisionWorld,
    path: list[np.ndarray],
    rng: np.random.Generator,
    iterations: int = 100,
    edge_step: float = 0.02,
) -> list[np.ndarray]:
    """Random shortcutting: replace sub-paths by straight collision-free edges.

    An edge found blocked is not checked again (most draws on a short path
    repeat one): the same draws, the same path, without the repeated
    collision checks.
    """
    path = list(path)
    # Vertices are kept (never copied) as the path shrinks, so their ids name
    # an edge for as long as the path holds them.
    blocked: set[tuple[int, int]] = set()
    first_in_collision = world.first_collision_function()
    for _ in range(iterations):
        if len(path) < 3:
            break
        i, j = _two_distinct(rng, len(path))
        if j - i < 2:
            continue
        edge = (id(path[i]), id(path[j]))
        if edge in blocked:
            continue
        if edge_free(world, path[i], path[j], edge_step, first_in_collision):
            path = path[: i + 1] + path[j:]
        else:
            blocked.add(edge)
    return path


def _two_distinct(rng: np.random.Generator, n: int) -> tuple[int, int]:
    """``sorted(rng.choice(n, size=2, replace=False))``, drawn the same way.

    The same two indices and the same generator state afterwards (numpy's
    Floyd sampling, then its shuffle's one draw), without ``choice``'s
    argument handling: shortcutting draws a pair a hundred times a path.
    """
    if n > 10000:  # choice shuffles a tail instead
        i, j = rng.choice(n, size=2, replace=False)
        return (int(i), int(j)) if i < j else (int(j), int(i))
    a = int(rng.integers(0, n - 1))
    b = int(rng.integers(0, n))
    if b == a:
        b = n - 1
    rng.integers(0, 2**32, dtype=np.uint32)  # the shuffle's draw
    return (a, b) if a < b else (b, a)


def fit_control_points(path: list[np.ndarray], num_control_points: int, order: int) -> np.ndarray:
    """Least-squares B-spline control points through a polyline, ends interpolated.

    The polyline is parametrised by normalised joint-space arc length.
    """
    pts = np.asarray(path, dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    total = seg.sum()
    if total < 1e-12:
        return np.repeat(pts[:1], num_control_points, axis=0)
    u = np.concatenate([[0.0], np.cumsum(seg)]) / total
    s = np.linspace(0.0, 1.0, max(200, 10 * num_control_points))
    targets = np.column_stack([np.interp(s, u, pts[:, j]) for j in range(pts.shape[1])])
    basis = basis_matrix(s, num_control_points, order)
    # Fix the end control points, fit the inner ones.
    rhs = targets - np.outer(basis[:, 0], pts[0]) - np.outer(basis[:, -1], pts[-1])
    inner, *_ = np.linalg.lstsq(basis[:, 1:-1], rhs, rcond=None)
    return np.vstack([pts[0], inner, pts[-1]])
