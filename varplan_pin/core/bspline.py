"""Open-uniform B-splines in joint space (docs/method.md, "The path").

A path is ``q(s) = sum_i p_i B_{i,k}(s)`` on ``s in [0, 1]`` with ``n + 1``
control configurations ``p_i`` and order ``k`` (degree ``k - 1``). Because the
basis is fixed, sampling the path and its derivatives are matrix products with
matrices built once (:func:`basis_matrix`).

The basis values come from :class:`scipy.interpolate.BSpline` (de Boor / Cox
recursion) rather than a hand-written recursion.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np


def open_uniform_knots(num_control_points: int, order: int) -> np.ndarray:
    """Open-uniform knot vector on [0, 1]: ``order`` equal knots at each end.

    Args:
        num_control_points: ``n + 1``, at least ``order``.
        order: ``k`` (degree + 1), at least 2.
    """
    if order < 2:
        raise ValueError(f"B-spline order must be >= 2, got {order}")
    if num_control_points < order:
        raise ValueError(f"need at least order={order} control points, got {num_control_points}")
    num_inner = num_control_points - order
    inner = np.linspace(0.0, 1.0, num_inner + 2)[1:-1]
    return np.concatenate([np.zeros(order), inner, np.ones(order)])


def basis_matrix(
    s: np.ndarray, num_control_points: int, order: int, derivative: int = 0
) -> np.ndarray:
    """Matrix ``B`` with ``B[a, i] = d^m/ds^m B_{i,k}(s_a)``.

    Sampling the path is then ``Q = B @ P`` with ``P`` of shape (n+1, N).

    Args:
        s: Parameters in [0, 1], shape (S,).
        num_control_points: ``n + 1``.
        order: ``k``.
        derivative: Order ``m`` of the derivative with respect to ``s``.

    Returns:
        Array of shape (S, n+1).
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    knots = open_uniform_knots(num_control_points, order)
    eye = np.eye(num_control_points)
    from scipy.interpolate import BSpline  # slow to import: on first use

    spline = BSpline(knots, eye, order - 1, extrapolate=False)
    if derivative:
        spline = spline.derivative(derivative)
    # s = 1 is the right end of the last span; BSpline treats it as inside.
    values = spline(np.clip(s, 0.0, 1.0))
    return np.nan_to_num(values)


@lru_cache(maxsize=16)
def uniform_basis(
    count: int, num_control_points: int, order: int, derivative: int = 0
) -> np.ndarray:
    """:func:`basis_matrix` at ``np.linspace(0, 1, count)``, computed once (read-only).

    Every plan samples its path on the same dense grid (the lengths, the
    benchmark's checks); the basis depends on the sizes only.
    """
    basis = basis_matrix(np.linspace(0.0, 1.0, count), num_control_points, order, derivative)
    basis.flags.writeable = False
    return basis


def gauss_legendre_nodes(num_control_points: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature nodes and weights on [0, 1], exact for the action integral.

    ``q'(s)^T W q'(s)`` is a polynomial of degree ``2 (k - 2)`` on each knot
    span, so ``k`` Gauss points a span integrate it exactly.
    """
    knots = np.unique(open_uniform_knots(num_control_points, order))
    x, w = np.polynomial.legendre.leggauss(order)
    nodes, weights = [], []
    for a, b in zip(knots[:-1], knots[1:], strict=True):
        nodes.append(0.5 * (b - a) * x + 0.5 * (a + b))
        weights.append(0.5 * (b - a) * w)
    return np.concatenate(nodes), np.concatenate(weights)


@dataclass(frozen=True)
class BSplinePath:
    """A joint-space B-spline path ``q(s)``, ``s in [0, 1]``.

    Attributes:
        control_points: Array (n+1, N) of control configurations [rad or m].
        order: B-spline order ``k`` (degree ``k - 1``).
    """

    control_points: np.ndarray
    order: int = 4

    def __post_init__(self) -> None:
        p = np.asarray(self.control_points, dtype=float)
        if p.ndim != 2:
            raise ValueError(f"control_points must be 2-D (n+1, N), got shape {p.shape}")
        object.__setattr__(self, "control_points", p)
        open_uniform_knots(p.shape[0], self.order)  # validates

    @property
    def num_control_points(self) -> int:
        return self.control_points.shape[0]

    @property
    def num_joints(self) -> int:
        return self.control_points.shape[1]

    @cached_property
    def knots(self) -> np.ndarray:
        return open_uniform_knots(self.num_control_points, self.order)

    def uniform(self, count: int, derivative: int = 0) -> np.ndarray:
        """``d^m q / ds^m`` at ``np.linspace(0, 1, count)``, shape (count, N)."""
        basis = uniform_basis(count, self.num_control_points, self.order, derivative)
        return basis @ self.control_points

    def __call__(self, s: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """Evaluate ``d^m q / ds^m`` at ``s``; shape (S, N) for array ``s``."""
        scalar = np.ndim(s) == 0
        b = basis_matrix(np.atleast_1d(s), self.num_control_points, self.order, derivative)
        out = b @ self.control_points
        return out[0] if scalar else out
