"""The planning problem as a solver-independent nonlinear program.

The transcription of Shukla et al. 2013 described in docs/method.md. Decision
vector ``x = [p_0; ...; p_n]`` (control configurations, row-major
``(n+1, N)``). The program is::

    minimise    f(x) = A(x) + lambda * Phi_s(x)
    subject to  h(x) = [h_start(p_0); h_goal(p_n)] = 0
                g(x) <= 0                    (obstacle constraints)
                lower <= x <= upper          (joint limits on control points)

* ``A = 1/2 int q'^T W q' ds`` is quadratic, ``A = 1/2 tr(P^T H P W)``, with
  ``H = int B'^T B' ds`` integrated exactly by Gauss-Legendre per knot span.
* ``Phi_s = sum_j int |q_j'(s) - (q_j(1) - q_j(0))| ds`` is the paper's slope
  deviation in the limit of a small step ``h``; ``|r|`` is smoothed as
  ``sqrt(r^2 + eps^2) - eps`` so that it has a gradient everywhere.
* Obstacles, signed-distance measure: one constraint per collision sample
  ``s`` and pair ``p``, ``g = P(d_sp - clearance)`` with the paper's penalty
  ``P(m) = -c1 (1 - exp(-m / c2))`` (linear in penetration, see
  :func:`penalty`), which is <= 0 exactly when ``d_sp >= clearance``.
  Paper measure: one constraint per sample, ``g = P(d_s)``.

Scaling: the end conditions' position residuals are divided by the robot's
reach ``L`` [m] and the obstacle constraints by ``L c1 / c2`` (the slope of
``P`` at contact), so that both are dimensionless and comparable with the
objective [rad^2] whatever the units of the scene.

The matrices of the B-spline (sample and quadrature bases) are built once.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import scipy.sparse

from varplan_pin.core.bspline import basis_matrix, gauss_legendre_nodes, uniform_basis
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import EndCondition
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.kinematics.kernel import kernel_for
from varplan_pin.robots.robot import Robot
from varplan_pin.transcription.evaluator import Evaluator

MEMO_SIZE = 2  # points remembered per kind of evaluation
# [rad] End motion over which the residual second derivatives of an end are
# reused (a Newton model term only): reuse saves time per evaluation without
# costing evaluations, while a larger radius costs more of them. Chosen on the
# MotionBenchMaker set; see docs/benchmarks.md.
CURVATURE_REUSE = 1e-2
CURVATURE_STEP = 1e-6  # [rad] central-difference step of the end Jacobians
SLOPE_EPS = 2e-2  # [rad] smoothing of |r| in the slope deviation (quasi-Newton friendly)


@dataclass
class ConstraintJacobian:
    """Jacobian of the obstacle constraints, ``dg_{s,c}/dP_i = B[s, i] G[s, c]``.

    Stored in factored form: ``basis`` (S, M) and ``point_grads`` (S, C, N).
    """

    basis: np.ndarray
    point_grads: np.ndarray

    def rmatvec(self, v: np.ndarray) -> np.ndarray:
        """``J^T v`` for ``v`` of shape (S * C,); returns shape (M * N,)."""
        num_samples, num_cols, _ = self.point_grads.shape
        weighted = np.einsum("sc,scn->sn", v.reshape(num_samples, num_cols), self.point_grads)
        return (self.basis.T @ weighted).ravel()

    def rows(self, indices: np.ndarray) -> np.ndarray:
        """Dense rows ``indices`` of the Jacobian (rows are ``s * C + c``)."""
        num_cols = self.point_grads.shape[1]
        s, c = np.divmod(np.asarray(indices, dtype=int), num_cols)
        full = self.basis[s][:, :, None] * self.point_grads[s, c][:, None, :]
        return full.reshape(len(s), -1)

    def active_gram(self, weights: np.ndarray) -> np.ndarray:
        """``J_A^T J_A`` over the rows ``A`` where ``weights`` (S * C,) is positive, (M N, M N).

        The Gauss-Newton term of the active constraints in an augmented
        Lagrangian's Hessian.
        """
        active = np.flatnonzero(weights > 0)
        if not active.size:
            size = self.basis.shape[1] * self.point_grads.shape[2]
            return np.zeros((size, size))
        rows = self.rows(active)
        return rows.T @ rows

    def hits(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every entry as ``(samples (H,), columns (H,), point gradients (H, N))``."""
        s, c, n = self.point_grads.shape
        samples, columns = np.divmod(np.arange(s * c), c)
        return samples, columns, self.point_grads.reshape(s * c, n)

    def to_dense(self) -> np.ndarray:
        s, c, n = self.point_grads.shape
        m = self.basis.shape[1]
        full = self.basis[:, None, :, None] * self.point_grads[:, :, None, :]
        return full.reshape(s * c, m * n)

    def to_sparse(self) -> scipy.sparse.csr_matrix:
        import scipy.sparse as sp  # slow to import: on first use

        return sp.csr_matrix(self.to_dense())


@dataclass
class SparseConstraintJacobian:
    """:class:`ConstraintJacobian` with the nonzero point gradients only.

    ``dg_{s,c}/dP_i = B[s, i] G[s, c]`` where ``G[hit_s[h], hit_c[h]] =
    grads[h]`` and zero elsewhere: the obstacle constraints of the
    signed-distance measure, of which a few dozen of the (S x C) have a
    gradient. The products with the Jacobian then cost a (M x H) by (H x N)
    product instead of passes over a dense (S, C, N) array.
    """

    basis: np.ndarray  # (S, M)
    num_cols: int  # C
    hit_s: np.ndarray  # (H,)
    hit_c: np.ndarray  # (H,)
    grads: np.ndarray  # (H, N)

    def rmatvec(self, v: np.ndarray) -> np.ndarray:
        """``J^T v`` for ``v`` of shape (S * C,); returns shape (M * N,)."""
        weights = v.reshape(len(self.basis), self.num_cols)[self.hit_s, self.hit_c]
        return (self.basis[self.hit_s].T @ (weights[:, None] * self.grads)).ravel()

    def rows(self, indices: np.ndarray) -> np.ndarray:
        """Dense rows ``indices`` of the Jacobian (rows are ``s * C + c``)."""
        indices = np.asarray(indices, dtype=int)
        slot = np.full(len(self.basis) * self.num_cols, -1)
        slot[self.hit_s * self.num_cols + self.hit_c] = np.arange(len(self.hit_s))
        at = slot[indices]
        point = np.zeros((len(indices), self.grads.shape[1]))
        found = at >= 0
        point[found] = self.grads[at[found]]
        full = self.basis[indices // self.num_cols][:, :, None] * point[:, None, :]
        return full.reshape(len(indices), -1)

    def active_gram(self, weights: np.ndarray) -> np.ndarray:
        """``J_A^T J_A`` over the rows ``A`` where ``weights`` (S * C,) is positive, (M N, M N).

        From the active rows that have a gradient only: the others are zero
        and add nothing (no (S * C,) index map, no zero rows in the product).
        """
        at = self.hit_s * self.num_cols + self.hit_c
        keep = np.flatnonzero(weights[at] > 0)
        # Hits are in row order (sample, then column), as rows(A) would give them.
        order = keep[np.argsort(at[keep], kind="stable")]
        full = self.basis[self.hit_s[order]][:, :, None] * self.grads[order][:, None, :]
        rows = full.reshape(len(order), self.basis.shape[1] * self.grads.shape[1])
        return rows.T @ rows

    def hits(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nonzero entries as ``(samples (H,), columns (H,), point gradients (H, N))``."""
        return self.hit_s, self.hit_c, self.grads

    @property
    def point_grads(self) -> np.ndarray:
        """The dense (S, C, N) point gradients of :class:`ConstraintJacobian`."""
        out = np.zeros((len(self.basis), self.num_cols, self.grads.shape[1]))
        out[self.hit_s, self.hit_c] = self.grads
        return out

    def to_dense(self) -> np.ndarray:
        return ConstraintJacobian(self.basis, self.point_grads).to_dense()

    def to_sparse(self) -> scipy.sparse.csr_matrix:
        import scipy.sparse as sp  # slow to import: on first use

        return sp.csr_matrix(self.to_dense())


@functools.lru_cache(maxsize=32)
def _quadrature(num_control_points: int, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Legendre derivative basis, weights and action matrix of a spline size (read-only).

    The same for every problem of a size, and a plan builds several problems.
    """
    nodes, weights = gauss_legendre_nodes(num_control_points, order)
    basis_d1 = basis_matrix(nodes, num_control_points, order, 1)
    action = basis_d1.T @ (weights[:, None] * basis_d1)
    for array in (basis_d1, weights, action):
        array.flags.writeable = False
    return basis_d1, weights, action


def penalty(m: np.ndarray, c1: float, c2: float) -> tuple[np.ndarray, np.ndarray]:
    """The paper's ``P(m) = -c1 (1 - exp(-m / c2))`` for ``m >= 0`` and ``dP/dm``.

    In penetration (``m < 0``) the exponential would overflow for the deep
    overlaps of an infeasible initial guess; there ``P`` continues as its
    tangent at 0, ``-(c1 / c2) m``, which keeps it C^1 and the sign of ``P``
    (positive exactly in collision) unchanged.
    """
    e = np.exp(-np.maximum(m, 0.0) / c2)
    value = np.where(m >= 0, -c1 * (1.0 - e), -(c1 / c2) * m)
    return value, -(c1 / c2) * np.where(m >= 0, e, 1.0)


class Problem:
    """Transcription of one plan: robot, obstacles, end conditions, options.

    Args:
        robot: The robot.
        world: Collision world (robot against the scene's obstacles).
        start: Condition on ``p_0``.
        goal: Condition on ``p_n``.
        options: Planner options (sizes, weights, measure, clearance).
        with_obstacles: If False, the program has no obstacle constraint.
        measure: Paper measure object (``varplan_pin.geometry.infringement``), needed
            when ``options.measure == "paper"``.
        sample_params: Collision sample parameters in [0, 1]; by default
            ``options.collision_samples`` uniform ones. The planner adds
            samples where the dense check found a collision between them.
    """

    def __init__(
        self,
        robot: Robot,
        world: CollisionWorld,
        start: EndCondition,
        goal: EndCondition,
        options: PlannerOptions,
        with_obstacles: bool = True,
        measure=None,
        sample_params: np.ndarray | None = None,
        path_constraints: tuple = (),
    ):
        self.robot, self.world, self.start, self.goal = robot, world, start, goal
        # Path constraints (varplan_pin.constraints) join the obstacle
        # constraints at the samples: one column each, after the pairs.
        self.path_constraints = tuple(path_constraints) if with_obstacles else ()
        if self.path_constraints and options.measure == "paper":
            raise ValueError("path constraints need the signed-distance measure")
        self.options = options
        self.with_obstacles = with_obstacles
        self.measure = measure
        self.num_joints = n = robot.num_joints
        self.num_control_points = m = options.num_control_points
        self.order = options.order
        self.num_variables = n * m
        self.quad_basis_d1, self.quad_weights, self.hessian_action = _quadrature(m, self.order)
        w = options.joint_weights
        self.joint_weights = np.ones(n) if w is None else np.asarray(w, dtype=float)
        if self.joint_weights.size != n:
            raise ValueError(f"joint_weights has {self.joint_weights.size} entries for {n} joints")
        self._set_samples(sample_params)
        self._set_clearances()
        self.lower = np.tile(robot.lower, m)
        self.upper = np.tile(robot.upper, m)
        self.num_equalities = start.size + goal.size
        if not with_obstacles:
            self.num_inequality_columns = 0
        elif options.measure == "paper":
            self.num_inequality_columns = 1
        else:
            self.num_inequality_columns = world.num_pairs + len(self.path_constraints)
        self.num_inequalities = self.num_inequality_columns * (
            len(self.sample_params) if with_obstacles else 0
        )
        self.length_scale = robot.reach
        # Evaluations actually computed (repeated queries at a remembered point
        # are answered from the memo and not counted).
        self.counters = {"objective": 0, "equalities": 0, "inequalities": 0}
        self._memo: dict[str, list] = {}
        # End residual second derivatives by end, see _residual_hessians.
        self._curvature: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        # (samples, certified lower bounds of every pair there) of the last
        # distance evaluation, see :meth:`CollisionWorld.propagated_bounds`.
        self._last_bounds: tuple[np.ndarray, np.ndarray] | None = None
        self._inactive: tuple | None = None  # see _inactive_penalty
        self._compiled = None  # see compiled_constraints (False: none)
        self._evaluator: Evaluator | None = None  # see evaluator
        self._compiled_batch = None
        self._set_objective_matrices()
        # Obstacle constraints in units of the penalty's depth per length scale.
        self._distance_scale = options.penalty_c2 / (options.penalty_c1 * self.length_scale)
        # Row factors of each end's residual; None for an end left unscaled.
        self._end_scales = tuple(
            None if np.all(scale == 1.0) else scale
            for scale in (
                self.start.residual_scale(self.length_scale),
                self.goal.residual_scale(self.length_scale),
            )
        )

    def _set_samples(self, sample_params: np.ndarray | None) -> None:
        """The collision samples and their basis (the uniform ones computed once per size)."""
        options, m = self.options, self.num_control_points
        if sample_params is None:
            self.sample_params = np.linspace(0.0, 1.0, options.collision_samples)
            self.sample_basis = uniform_basis(options.collision_samples, m, self.order)
        else:
            self.sample_params = np.unique(np.clip(np.asarray(sample_params, dtype=float), 0, 1))
            self.sample_basis = basis_matrix(self.sample_params, m, self.order)

    def _set_clearances(self) -> None:
        """The clearance each sample (``sample_clearance``, (S,)) and pair
        (``pair_clearance``, (S, P)) keeps [m]; -inf where a constraint is a constant."""
        options, start, goal, world = self.options, self.start, self.goal, self.world
        # Clearance per sample [m]: tapered to a fifth at the ends when asked,
        # since a goal pose may lie closer to an obstacle than the margin (a
        # grasp); not to 0, which the tolerance of the solver would let touch.
        taper = options.clearance_taper
        ramp = np.minimum(self.sample_params, 1.0 - self.sample_params)
        ramp = np.clip(ramp / taper, 0.0, 1.0) if taper > 0 else np.ones_like(ramp)
        self.sample_clearance = options.safety_margin + options.clearance * (0.2 + 0.8 * ramp)
        # At a fixed end configuration the constraints are constants the
        # optimiser cannot change (a given start state or goal may lie closer
        # to an obstacle than the clearance): they are dropped (never active).
        if start.fixed_configuration is not None:
            self.sample_clearance[self.sample_params == 0.0] = -np.inf
        if goal.fixed_configuration is not None:
            self.sample_clearance[self.sample_params == 1.0] = -np.inf
        # Per pair as well (signed-distance measure): at a pose end the links
        # rigid with the tool have a fixed placement, so their constraints
        # there are constants too (a grasp pose puts the fingers closer to the
        # object than any clearance, and attempts would end "infeasible" just
        # off the goal pose because of it).
        self.pair_clearance = self.sample_clearance[:, None]
        if self.with_obstacles and options.measure != "paper":
            rigid = self._pairs_rigid_with_tool(world)
            self.pair_clearance = np.repeat(self.pair_clearance, world.num_pairs, axis=1)
            for end, s_end in ((start, 0.0), (goal, 1.0)):
                if end.fixes_tool_placement and rigid.any():
                    rows = np.flatnonzero(self.sample_params == s_end)
                    self.pair_clearance[np.ix_(rows, np.flatnonzero(rigid))] = -np.inf

    def _set_objective_matrices(self) -> None:
        """The action's Hessian and the slope penalty's rows, outer products and block indices."""
        self._action_hessian = np.kron(self.hessian_action, np.diag(self.joint_weights))
        slope_rows = self.quad_basis_d1.copy()
        slope_rows[:, -1] -= 1.0
        slope_rows[:, 0] += 1.0
        self._slope_rows = slope_rows
        self._slope_outer = (slope_rows[:, :, None] * slope_rows[:, None, :]).reshape(
            len(slope_rows), -1
        )
        # Flat indices of hess[(a, j), (b, j)] in the order of the (N, M, M)
        # slope blocks: the blocks add to the Hessian in one indexed update.
        m, n = self.num_control_points, self.num_joints
        j, a, b = np.meshgrid(np.arange(n), np.arange(m), np.arange(m), indexing="ij")
        self._slope_block_index = ((a * n + j) * m * n + b * n + j).ravel()

    def evaluator(self) -> Evaluator:
        """The evaluator of this program, the one a solver uses (made once per problem:
        its memo and carried bounds span the problem's solves)."""
        if self._evaluator is None:
            self._evaluator = Evaluator(self)
        return self._evaluator

    # ----------------------------------------------------------------- helpers
    def _pairs_rigid_with_tool(self, world: CollisionWorld) -> np.ndarray:
        """Pairs whose relative placement is fixed by the tool pose, (P,) bool.

        Their robot geometries are on the tool frame's joint (the other body
        being an obstacle or on that joint too).
        """
        tool_joint = self.robot.model.frames[self.robot.tool_frame_id].parentJoint
        parents = world.parent_joint[world.pairs]
        return np.all((parents == tool_joint) | (parents == 0), axis=1) & np.any(
            parents == tool_joint, axis=1
        )

    def replaced(
        self,
        start: EndCondition | None = None,
        goal: EndCondition | None = None,
        sample_params: np.ndarray | None = None,
    ) -> Problem:
        """The same program with other end conditions or collision samples."""
        return Problem(
            self.robot,
            self.world,
            self.start if start is None else start,
            self.goal if goal is None else goal,
            self.options,
            with_obstacles=self.with_obstacles,
            measure=self.measure,
            sample_params=self.sample_params if sample_params is None else sample_params,
            path_constraints=self.path_constraints,
        )

    def control_points(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float).reshape(self.num_control_points, self.num_joints)

    def samples(self, x: np.ndarray) -> np.ndarray:
        """Configurations at the collision samples, shape (S, N)."""
        return self.sample_basis @ self.control_points(x)

    def _recall(self, kind: str, x: np.ndarray, need: int):
        """The memo of ``kind`` at ``x`` if it holds at least ``need`` outputs.

        Solvers query the same point several times (the end of one inner
        solve is the start of the next, the multiplier update and the
        stopping test read it too, often after a rejected trial point), and
        the obstacle distances dominate the cost. Two points are kept. The
        returned arrays are shared: callers must not modify them.
        """
        # Points are compared by their bytes: cheaper than np.array_equal, and
        # the memo is asked at every evaluation.
        key = np.asarray(x, dtype=float).tobytes()
        for point, have, value in self._memo.get(kind, ()):
            if have >= need and point == key:
                return value
        return None

    def _remember(self, kind: str, x: np.ndarray, have: int, value: tuple) -> tuple:
        key = np.asarray(x, dtype=float).tobytes()
        # One entry per point: a point's derivatives replace its value alone,
        # so that the point before it stays remembered.
        entries = [e for e in self._memo.get(kind, ()) if e[0] != key]
        entries.insert(0, (key, have, value))
        self._memo[kind] = entries[:MEMO_SIZE]
        return value

    # --------------------------------------------------------------- objective
    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """``f(x)`` and its gradient."""
        cached = self._recall("objective", x, 1)
        if cached is not None:
            return cached
        self.counters["objective"] += 1
        p = self.control_points(x)
        w = self.joint_weights
        hp = self.hessian_action @ p
        action = 0.5 * float(np.sum(p * hp * w))
        grad = hp * w
        lam = self.options.slope_weight
        if lam > 0:
            delta = p[-1] - p[0]
            r = self.quad_basis_d1 @ p - delta
            root = np.sqrt(r * r + SLOPE_EPS**2)
            phi = float(self.quad_weights @ (root - SLOPE_EPS).sum(axis=1))
            dr = self.quad_weights[:, None] * r / root
            g_phi = self.quad_basis_d1.T @ dr
            total = dr.sum(axis=0)
            g_phi[-1] -= total
            g_phi[0] += total
            action += lam * phi
            grad = grad + lam * g_phi
        return self._remember("objective", x, 1, (action, grad.ravel()))

    def objective_terms(self) -> dict:
        """What :meth:`objective` and :meth:`objective_hessian` compute from, for compiled solvers.

        ``f = 1/2 sum_j w_j p_j^T A p_j + slope_weight Phi_s`` with ``A``
        (``action``, (M, M)), the joint weights ``w`` (N,), and ``Phi_s`` from the
        derivative basis at the quadrature nodes (``basis_d1``, (Q, M)), their
        weights (Q,) and the smoothing ``eps`` [rad].
        """
        return {
            "action": self.hessian_action,
            "joint_weights": self.joint_weights,
            "basis_d1": self.quad_basis_d1,
            "quad_weights": self.quad_weights,
            "slope_weight": float(self.options.slope_weight),
            "eps": SLOPE_EPS,
        }

    def objective_hessian(self, x: np.ndarray) -> np.ndarray:
        """Gauss-Newton approximation of the Hessian of ``f`` (exact for ``A``).

        The smoothed absolute values of ``Phi_s`` enter by their iteratively
        reweighted least-squares majoriser ``r^2 / (2 sqrt(r^2 + eps^2))``.
        """
        p = self.control_points(x)
        m, n = p.shape
        hess = self._action_hessian.copy()
        lam = self.options.slope_weight
        if lam > 0:
            r = self._slope_rows @ p
            weights = self.quad_weights[:, None] / np.sqrt(r * r + SLOPE_EPS**2)
            # One (M, M) block c^T diag(w_j) c per joint j, all at once, from
            # the precomputed outer products of the rows of c.
            blocks = (weights.T @ self._slope_outer).reshape(n, m, m)
            hess.ravel()[self._slope_block_index] += (lam * blocks).ravel()
        return hess

    def action(self, x: np.ndarray) -> float:
        p = self.control_points(x)
        return 0.5 * float(np.sum(p * (self.hessian_action @ p) * self.joint_weights))

    # ------------------------------------------------------ compiled evaluation
    def compiled_constraints(self, compiled_module):
        """The constraints in the form of ``compiled_module.Constraints``
        (:mod:`varplan_pin.solvers._newton`), or None when some part has no
        compiled form.

        Compiled are: ends with a fixed configuration or a compiled
        kinematics target (:attr:`EndCondition.kernel_target`), and obstacles
        by the signed-distance barrier of the batched Coal queries, without
        path constraints. Built once per problem (its curvature reuse and
        carried bounds then span the problem's solves, as here).
        """
        geometry = self.world.geometry
        batch = geometry.batch
        if self._compiled is not None and self._compiled_batch is batch:
            return self._compiled or None
        # (Re)built when the world's batch was (its warm starts were reset).
        self._compiled, self._compiled_batch = False, batch
        ends = []
        for end in (self.start, self.goal):
            scale = self._end_scales[len(ends)]
            fixed = end.fixed_configuration
            if fixed is not None and end.is_linear:
                ends.append({"fixed": True, "rows": end.size, "q": fixed, "scale": scale})
                continue
            spec = end.kernel_target
            kinematics = kernel_for(self.robot) if spec is not None else None
            if kinematics is None:
                return None
            ends.append(
                {
                    "fixed": False,
                    "rows": end.size,
                    "kinematics": kinematics,
                    "code": spec[0],
                    "frame": self.robot.tool_frame_id,
                    "target": spec[1],
                    "scale": scale,
                    "curvature_scale": end.residual_scale(self.length_scale),
                }
            )
        obstacles = None
        if self.with_obstacles:
            o = self.options
            if (
                o.measure == "paper"
                or self.path_constraints
                or batch is None
                or geometry.kernel is None
            ):
                return None
            inactive, clearance = self._inactive_penalty(
                (len(self.sample_params), self.world.num_pairs)
            )
            obstacles = {
                "basis": self.sample_basis,
                "lever": geometry.pair_lever,
                "kinematics": geometry.kernel,
                "moving": geometry.moving_list,
                "batch": batch,
                "activation": float(o.activation),
                "clearance": clearance,
                "inactive": inactive,
                "c1": float(o.penalty_c1),
                "c2": float(o.penalty_c2),
                "scale": float(self._distance_scale),
                "floor": geometry.pair_floor,
                "chain": geometry.pair_chain,
            }
        self._compiled = compiled_module.Constraints(
            {
                "num_points": self.num_control_points,
                "num_joints": self.num_joints,
                "ends": ends,
                "obstacles": obstacles,
                "curvature_reuse": CURVATURE_REUSE,
                "curvature_step": CURVATURE_STEP,
            }
        )
        return self._compiled

    def lend_to(self, constraints) -> None:
        """Before a compiled solve: the bounds carried to the next evaluation
        (see :meth:`inequalities`) go to ``constraints``."""
        constraints.set_last_bounds(self._last_bounds)

    def take_back(self, constraints) -> None:
        """After a compiled solve: the memo and the carried bounds as the
        Python evaluations would have left them (the accepted point's
        constraints, the last evaluated point's bounds)."""
        state = constraints.kept_state()
        if state is not None:
            x, h, jac, qs, values, hits, _ = state
            self._remember("equalities", x, 1, (h, jac))
            if qs is not None:
                raw = self._remember("distances", x, 1, (values, hits))
                self._distance_constraints(*raw, True, x, qs)
        last = constraints.last_bounds()
        if last is not None:
            self._last_bounds = last

    # --------------------------------------------------------------- equalities
    def equalities(
        self, x: np.ndarray, dense: bool = False
    ) -> tuple[np.ndarray, scipy.sparse.csr_matrix | np.ndarray]:
        """Scaled ``h(x)`` and its Jacobian (rows: start then goal).

        Position rows are divided by ``length_scale``; configuration rows [rad]
        and the rotation rows of a pose are not. The Jacobian is sparse (CSR)
        unless ``dense`` (an ndarray, for dense solvers: a dozen rows).
        """
        cached = self._recall("equalities", x, 1)
        if cached is None:
            self.counters["equalities"] += 1
            x = np.asarray(x, dtype=float)
            n, nx, split = self.num_joints, self.num_variables, self.start.size
            h = np.empty(self.num_equalities)
            jac = np.zeros((self.num_equalities, nx))
            # The end control points are the first and last n entries of x.
            h[:split], jac[:split, :n] = self.start.residual_and_jacobian(self.robot, x[:n])
            h[split:], jac[split:, nx - n :] = self.goal.residual_and_jacobian(
                self.robot, x[nx - n :]
            )
            s0, s1 = self._end_scales  # None: rows left as they are
            if s0 is not None:
                h[:split] *= s0
                jac[:split, :n] *= s0[:, None]
            if s1 is not None:
                h[split:] *= s1
                jac[split:, nx - n :] *= s1[:, None]
            cached = self._remember("equalities", x, 1, (h, jac))
        h, jac = cached
        if dense:
            return h, jac
        import scipy.sparse as sp  # slow to import: on first use

        return h, sp.csr_matrix(jac)

    def equality_curvature(self, x: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """``sum_m w_m Hess h_m(x)`` (nx x nx), by central differences of the
        exact end Jacobians; used only as a Newton model term, never as a
        gradient.

        The second derivatives of an end's residuals are reused while that
        end stays within :data:`CURVATURE_REUSE` [rad] of where they were
        computed (2 n Jacobian evaluations each time otherwise); only the
        weights change between the Newton iterations of a converging solve.
        """
        p = self.control_points(x)
        n, nx = self.num_joints, self.num_variables
        out = np.zeros((nx, nx))
        split = self.start.size
        blocks = (
            ("start", self.start, p[0], weights[:split], 0),
            ("goal", self.goal, p[-1], weights[split:], nx - n),
        )
        for label, end, q, w, offset in blocks:
            if end.is_linear:
                continue  # a linear residual has no curvature
            # sum_m w_m D[i, m, j], one product with the (m, n n) form.
            hess = (w @ self._residual_hessians(label, end, q)).reshape(n, n)
            out[offset : offset + n, offset : offset + n] = 0.5 * (hess + hess.T)
        return out

    def _residual_hessians(self, label: str, end: EndCondition, q: np.ndarray) -> np.ndarray:
        """``D[i] = d J / d q_i`` of ``end``'s scaled residual Jacobian near ``q``,
        as the (m, n n) matrix of entries ``D[i, m, j]`` at ``(m, i n + j)``."""
        cached = self._curvature.get(label)
        if cached is not None and np.max(np.abs(cached[0] - q)) <= CURVATURE_REUSE:
            return cached[1]
        step = CURVATURE_STEP
        scale = end.residual_scale(self.length_scale)[:, None]
        derivatives = end.jacobian_differences(self.robot, q, step) * scale / (2 * step)
        n, m, _ = derivatives.shape
        matrix = np.ascontiguousarray(derivatives.transpose(1, 0, 2).reshape(m, n * n))
        self._curvature[label] = (np.array(q, dtype=float, copy=True), matrix)
        return matrix

    # ------------------------------------------------------------- inequalities
    def inequalities(
        self, x: np.ndarray, gradient: bool = True
    ) -> tuple[np.ndarray, ConstraintJacobian | None]:
        """Obstacle constraints ``g(x)`` (<= 0 when clear) and their Jacobian."""
        cached = self._recall("inequalities", x, 2 if gradient else 1)
        if cached is not None:
            return cached if gradient else (cached[0], None)
        self.counters["inequalities"] += 1
        if not self.with_obstacles:
            return np.zeros(0), ConstraintJacobian(
                self.sample_basis, np.zeros((len(self.sample_params), 0, self.num_joints))
            )
        qs = self.samples(x)
        o = self.options
        if o.measure == "paper":
            values, grads = self.measure.values_and_gradients(qs, gradient=gradient)
            margin = values[:, None]
            point_grads = grads[:, None, :] if gradient else None
        else:
            # The distances and their witness features are kept for the point,
            # with or without ``gradient``: a line search asks for the value of
            # a trial point first and for its derivatives only if it accepts it,
            # and the Coal queries are the expensive part of both.
            raw = self._recall("distances", x, 1)
            if raw is None:
                # Bounds carried over from the last evaluation skip the pairs
                # that cannot have come within the activation distance since.
                lower = None
                if self._last_bounds is not None:
                    lower = self.world.propagated_bounds(
                        self._last_bounds[1], self._last_bounds[0], qs
                    )
                bounds = np.empty((len(qs), self.world.num_pairs))
                # The barrier and its gradients in one compiled call where the
                # extensions are built; else from the distances, in numpy.
                inactive, clearance = self._inactive_penalty((len(qs), self.world.num_pairs))
                barrier = self.world.barrier_hits(
                    qs,
                    o.activation,
                    clearance,
                    inactive,
                    o.penalty_c1,
                    o.penalty_c2,
                    self._distance_scale,
                    lower_bounds=lower,
                    bounds_out=bounds,
                )
                if barrier is None:
                    dist, hits = self.world.distance_hits(
                        qs, o.activation, True, lower_bounds=lower, bounds_out=bounds
                    )
                    barrier = self._barrier(dist, hits)
                self._last_bounds = (qs, bounds)
                raw = self._remember("distances", x, 1, barrier)
            return self._distance_constraints(*raw, gradient, x, qs)
        g, dg = penalty(margin, o.penalty_c1, o.penalty_c2)
        # The paper's measure is already dimensionless (distances / lengths).
        length = 1.0 if o.measure == "paper" else self.length_scale
        scale = o.penalty_c2 / (o.penalty_c1 * length)
        g, dg = g * scale, dg * scale
        if not gradient:
            return self._remember("inequalities", x, 1, (g.ravel(), None))
        jacobian = ConstraintJacobian(self.sample_basis, dg[:, :, None] * point_grads)
        return self._remember("inequalities", x, 2, (g.ravel(), jacobian))

    def _barrier(self, dist: np.ndarray, hits: tuple) -> tuple[np.ndarray, tuple]:
        """The obstacle constraints of the pairs (S, P) and their sparse gradients.

        From :meth:`CollisionWorld.distance_hits`: the same values as
        :meth:`CollisionWorld.barrier_hits` computes in one compiled call.
        Pairs at the activation distance have one penalty value per pair
        (computed once, :meth:`_inactive_penalty`); the penalty is evaluated
        at the others only.
        """
        o = self.options
        scale = self._distance_scale
        inactive, clearance = self._inactive_penalty(dist.shape)
        g = inactive.copy()
        act_s, act_k = np.nonzero(dist < o.activation)
        value, slope = penalty(
            dist[act_s, act_k] - clearance[act_s, act_k], o.penalty_c1, o.penalty_c2
        )
        g[act_s, act_k] = value
        g *= scale
        hit_s, hit_k, rows = hits
        slopes = np.zeros(dist.shape)
        slopes[act_s, act_k] = slope
        weights = slopes[hit_s, hit_k] * scale
        return g, (hit_s, hit_k, weights[:, None] * rows)

    def _distance_constraints(
        self, g: np.ndarray, hits: tuple, gradient: bool, x: np.ndarray, qs: np.ndarray
    ):
        """The signed-distance measure's ``g`` and sparse Jacobian: the pairs'
        barrier (:meth:`_barrier`), then one column per path constraint."""
        num_pairs = g.shape[1]
        # The path constraints' values are kept for the point: a line search
        # asks for a trial's value, then for its derivatives.
        path: list = []
        if self.path_constraints:
            kept = self._recall("path_constraints", x, 1)
            if kept is None:
                path = [c.values_and_gradients(self.robot, qs) for c in self.path_constraints]
                g = np.hstack([g, np.column_stack([values for values, _ in path])])
                kept = self._remember("path_constraints", x, 1, (g, path))
            g, path = kept
        if not gradient:
            return self._remember("inequalities", x, 1, (g.ravel(), None))
        hit_s, hit_k, grads = hits
        if path:
            every = np.arange(len(qs))
            hit_s = np.concatenate([hit_s, *[every] * len(path)])
            columns = [np.full(len(qs), num_pairs + c) for c in range(len(path))]
            hit_k = np.concatenate([hit_k, *columns])
            grads = np.vstack([grads, *[gradients for _, gradients in path]])
        jacobian = SparseConstraintJacobian(
            self.sample_basis, num_pairs + len(self.path_constraints), hit_s, hit_k, grads
        )
        return self._remember("inequalities", x, 2, (g.ravel(), jacobian))

    def _inactive_penalty(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """The penalty (S, P) of every pair at exactly the activation distance
        (unscaled), and the pairs' clearances (S, P) [m]; kept per shape."""
        if self._inactive is None or self._inactive[0].shape != shape:
            o = self.options
            clearance = np.ascontiguousarray(np.broadcast_to(self.pair_clearance, shape))
            margin = o.activation - clearance
            self._inactive = (penalty(margin, o.penalty_c1, o.penalty_c2)[0], clearance)
        return self._inactive
