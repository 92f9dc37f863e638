"""Signed distances of the optimiser geometry, with gradients in q.

The gradient of a pair's distance ``d = n . (p2 - p1)`` (``n`` the unit normal
from body 1 to body 2, ``p1``, ``p2`` the witness points) is
``dd/dq = n^T (J_p2 - J_p1)``, with ``J_p`` the Jacobian of the witness point
fixed on its body, from Pinocchio's joint Jacobians.

The queries run in the C++ extension ``_coal_batch`` when it is built
(:mod:`~varplan_pin.geometry.batch_distance`), otherwise through Pinocchio
from Python; both cull the same pairs and return the same values.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from varplan_pin.geometry.collision_model import CollisionModel, cross3
from varplan_pin.geometry.workspace import Workspace


class SignedDistances:
    """The optimiser's distance queries: values, gradients and certified bounds.

    Args:
        geometry: The collision model.
        workspace: The data shared with the other query parts.
    """

    def __init__(self, geometry: CollisionModel, workspace: Workspace):
        self.geometry = geometry
        self.workspace = workspace
        self._sample_pool: list = []

    def sample_data(self, count: int) -> list:
        """``count`` Pinocchio data objects (one per sample) with views of their ``oMi``.

        Kept between calls: the Python path computes each sample's
        kinematics into its own data, so the Jacobians stay available for
        the gradients.
        """
        pool = self._sample_pool
        while len(pool) < count:
            extra = self.geometry.model.createData()
            pool.append((extra, extra.oMi.tolist()))
        return pool[:count]

    def distances(
        self,
        qs: np.ndarray,
        activation_distance: float = np.inf,
        gradient: bool = True,
        lower_bounds: np.ndarray | None = None,
        bounds_out: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Signed distances of every pair at configurations ``qs`` (optimiser geometry).

        The dense form of :meth:`distance_hits` (same arguments): returns
        ``(D, G)``, ``D`` of shape (S, P) [m], ``G`` of shape (S, P, N) (or
        None without ``gradient``), zero where a pair is not below
        ``activation_distance``.
        """
        values, hits = self.distance_hits(
            qs, activation_distance, gradient, lower_bounds=lower_bounds, bounds_out=bounds_out
        )
        if hits is None:
            return values, None
        hit_s, hit_k, rows = hits
        grads = np.zeros((*values.shape, self.geometry.model.nv))
        grads[hit_s, hit_k] = rows
        return values, grads

    def distance_hits(
        self,
        qs: np.ndarray,
        activation_distance: float = np.inf,
        gradient: bool = True,
        lower_bounds: np.ndarray | None = None,
        bounds_out: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple | None]:
        """Signed distances of every pair at ``qs``, and gradients where they are nonzero.

        The optimiser's call: a few dozen of the (S x P) pairs are below the
        activation distance, and only they have a gradient.

        Args:
            qs: Configurations, shape (S, N).
            activation_distance: Distances above it are reported as exactly
                this value with zero gradient [m]; pairs whose bounding
                spheres are farther apart are not evaluated at all.
            gradient: Also return ``dd/dq``.
            lower_bounds: Optional (S, P) certified lower bounds on the
                distances at ``qs`` [m] (e.g. :meth:`propagated_bounds` of an
                earlier call): pairs bounded at or above
                ``activation_distance`` are not evaluated either. The result
                is the same as without them.
            bounds_out: Optional (S, P) array filled with certified lower
                bounds at ``qs`` [m]: the distance itself where it was
                computed, the best cheap bound elsewhere.

        Returns:
            ``(D, hits)``: ``D`` of shape (S, P) [m]; ``hits`` (None without
            ``gradient``) is ``(s, k, G)``: the samples (H,) and pairs (H,)
            below ``activation_distance`` with a gradient, and their
            gradients ``dd/dq`` (H, N), in no particular order.
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        num_samples, nv = qs.shape
        geometry = self.geometry
        model, batch, kernel = geometry.model, geometry.batch, geometry.kernel
        jacobians = None
        if batch is not None and kernel is not None:
            # Kinematics of the whole batch in one call (the same values).
            if gradient:
                placements, jacobians = kernel.joint_placements_and_jacobians(
                    qs, geometry.moving_list
                )
            else:
                placements = self.workspace.joint_placements(qs)
        else:
            # One kinematics pass per sample, into that sample's own data, serves
            # both the sphere bounds and (below) the geometry placements and Jacobians.
            sample_data = self.sample_data(num_samples)
            kinematics = pin.computeJointJacobians if gradient else pin.forwardKinematics
            moving, rows = geometry.moving_list, []
            for (sdata, oMi), q in zip(sample_data, qs, strict=False):
                kinematics(model, sdata, q)
                rows += [oMi[j].homogeneous for j in moving]
            if rows:
                placements = np.concatenate(rows).reshape(num_samples, len(moving), 4, 4)
            else:
                placements = np.empty((num_samples, 0, 4, 4))
        if batch is not None:
            # Culling and queries in one C++ call (same bounds, same queries).
            no_bounds = np.empty((0, 0))
            values, cheap, hit_s, hit_k, normals, points = batch.evaluate(
                placements,
                no_bounds if lower_bounds is None else lower_bounds,
                float(activation_distance),
            )
        else:
            values, cheap, hit_s, hit_k, normals, points = self._python_distances(
                sample_data, placements, activation_distance, gradient, lower_bounds
            )
        if gradient and jacobians is None:
            jacobians = np.zeros((num_samples, 6, nv))
            for s in np.unique(hit_s).tolist():
                jacobians[s] = np.asarray(sample_data[s][0].J).reshape(6, nv)
        if bounds_out is not None:
            bounds_out[...] = cheap
        floor = geometry.pair_floor  # deeper EPA answers are garbage
        bogus = ~(values >= floor)
        if np.any(bogus):
            values = np.where(bogus, floor, values)
        if not gradient:
            return values, None
        if np.any(bogus):
            keep = ~bogus[hit_s, hit_k]  # the witness points of a failed EPA mean nothing
            hit_s, hit_k, normals, points = hit_s[keep], hit_k[keep], normals[keep], points[keep]
        jac = jacobians[hit_s]  # (K, 6, N)
        # d(n . p)/dq for p fixed on its body: n^T J_lin + (p x n)^T J_ang,
        # the world-frame joint Jacobian restricted to the body's support.
        # Coal's witness points satisfy p2 = p1 + d n (signed d, checked in
        # the tests), so p2 x n = p1 x n: one row serves both bodies.
        row = np.einsum("ki,kin->kn", normals, jac[:, :3]) + np.einsum(
            "ki,kin->kn", cross3(points, normals), jac[:, 3:]
        )
        rows = row * geometry.pair_chain[hit_k]
        return values, (hit_s, hit_k, rows)

    def _python_distances(
        self,
        sample_data: list,
        placements: np.ndarray,
        activation_distance: float,
        gradient: bool,
        lower_bounds: np.ndarray | None,
    ) -> tuple:
        """:meth:`distance_hits`'s queries through Pinocchio, without the extension.

        Returns what the extension's ``evaluate`` returns: values (S, P),
        certified bounds (S, P) and, for the queried pairs below
        ``activation_distance`` (if ``gradient``), their samples, pairs,
        normals and witness points on the first body.
        """
        geometry = self.geometry
        num_samples = len(placements)
        values = np.full((num_samples, geometry.num_pairs), float(activation_distance))
        if np.isfinite(activation_distance):
            cheap = geometry.sphere_bounds(geometry.sphere_centres(placements))
            if lower_bounds is not None:
                np.fmax(cheap, lower_bounds, out=cheap)  # a NaN bound is no bound
            candidate = cheap < activation_distance
        else:
            cheap = np.full((num_samples, geometry.num_pairs), -np.inf)
            candidate = np.ones((num_samples, geometry.num_pairs), dtype=bool)
        cand_s, cand_k = np.nonzero(candidate)  # grouped by sample, pairs ascending
        model, gm, gd = geometry.model, geometry.opt_model, self.workspace.opt_data
        # Each sample's candidate pairs are evaluated by one computeDistances
        # call on the pairs activated for it: the same per-pair queries, in
        # the same order, as one computeDistance each, without the Python
        # calls. The order matters: Coal warm-starts each pair from its last
        # query. All pairs are active again afterwards (computeCollisions
        # users of opt_data expect it).
        maps = np.zeros((num_samples, gm.ngeoms, gm.ngeoms), dtype=bool)
        maps[cand_s, geometry.pairs[cand_k, 0], geometry.pairs[cand_k, 1]] = True
        starts = np.searchsorted(cand_s, np.arange(num_samples + 1)).tolist()
        pair_list = cand_k.tolist()
        results, found = self.workspace.element_views()[1], []
        rec_s, rec_k, rec_n, rec_p1 = [], [], [], []
        one_by_one = geometry.any_disabled  # computeDistances skips disabled geometries
        try:
            for s in np.unique(cand_s).tolist():
                active = pair_list[starts[s] : starts[s + 1]]
                pin.updateGeometryPlacements(model, sample_data[s][0], gm, gd)
                if one_by_one:
                    for k in active:
                        pin.computeDistance(gm, gd, k)
                else:
                    gd.setActiveCollisionPairs(gm, maps[s], True)
                    pin.computeDistances(gm, gd)
                dists = [results[k].min_distance for k in active]
                found += dists
                if not gradient:
                    continue
                hits = [
                    k for k, d in zip(active, dists, strict=True) if not d >= activation_distance
                ]
                if hits:
                    hit_results = [results[k] for k in hits]
                    rec_s += [s] * len(hits)
                    rec_k += hits
                    # Copy now: the result objects are reused for the next sample.
                    rec_n.append(np.array([r.normal for r in hit_results]))
                    rec_p1 += [r.getNearestPoint1() for r in hit_results]
        finally:
            gd.setActiveCollisionPairs(gm, geometry.all_pairs_map, True)
        if cand_s.size:
            found = np.array(found)
            keep = ~(found >= activation_distance)
            values[cand_s[keep], cand_k[keep]] = found[keep]
            cheap[cand_s, cand_k] = np.where(np.isnan(found), -np.inf, found)
        return (
            values,
            cheap,
            np.array(rec_s, dtype=int),
            np.array(rec_k, dtype=int),
            np.concatenate(rec_n) if rec_n else np.zeros((0, 3)),
            np.array(rec_p1, dtype=float).reshape(-1, 3),
        )

    def propagated_bounds(
        self, bounds: np.ndarray, qs_then: np.ndarray, qs_now: np.ndarray
    ) -> np.ndarray:
        """Lower bounds at ``qs_now`` from lower bounds ``bounds`` at ``qs_then`` (S, P) [m].

        A pair's bodies close in by at most ``sum_j |dq_j| lever_j`` (the
        chain-length levers of the certified check), so
        ``d(q_now) >= d(q_then) - |q_now - q_then| @ pair_lever``.
        """
        return bounds - np.abs(np.asarray(qs_now) - np.asarray(qs_then)) @ self.geometry.pair_lever


def barrier_hits(
    geometry: CollisionModel,
    qs: np.ndarray,
    activation_distance: float,
    clearance: np.ndarray,
    at_activation: np.ndarray,
    c1: float,
    c2: float,
    scale: float,
    lower_bounds: np.ndarray | None = None,
    bounds_out: np.ndarray | None = None,
) -> tuple[np.ndarray, tuple] | None:
    """An exponential barrier of every pair's distance and its sparse gradients, in C++.

    The optimiser's constraints in one compiled call (when the extensions
    are built; None otherwise): :meth:`SignedDistances.distance_hits` of
    ``geometry`` followed by, with
    ``m = d - clearance``, ``B(m) = -c1 (1 - exp(-m / c2))`` for
    ``m >= 0`` and its tangent ``-(c1 / c2) m`` below, times ``scale``.

    Args:
        qs: Configurations, shape (S, N).
        activation_distance: As in :meth:`SignedDistances.distance_hits` [m]; pairs at or
            beyond it take ``at_activation`` (times ``scale``) and no
            gradient.
        clearance: Per sample and pair (S, P) [m].
        at_activation: The barrier at the activation distance (S, P).
        c1: Depth of the barrier.
        c2: Its length [m].
        scale: Factor on values and gradients.
        lower_bounds: As in :meth:`SignedDistances.distance_hits`.
        bounds_out: As in :meth:`SignedDistances.distance_hits`.

    Returns:
        ``(values (S, P), (samples (H,), pairs (H,), gradients (H, N)))``
        for the pairs queried below the activation distance, or None
        without the extensions. The same values and gradients as the
        barrier applied to :meth:`SignedDistances.distance_hits` (up to rounding).
    """
    batch, kernel = geometry.batch, geometry.kernel
    if batch is None or kernel is None:
        return None
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    placements, jacobians = kernel.joint_placements_and_jacobians(qs, geometry.moving_list)
    values, cheap, hit_s, hit_k, grads = batch.evaluate_barrier(
        placements,
        jacobians,
        np.empty((0, 0)) if lower_bounds is None else lower_bounds,
        float(activation_distance),
        clearance,
        at_activation,
        float(c1),
        float(c2),
        float(scale),
        geometry.pair_floor,
        geometry.pair_chain,
    )
    if bounds_out is not None:
        bounds_out[...] = cheap
    return values, (hit_s, hit_k, grads)
