"""Open-uniform B-splines: the properties the planner relies on (SPEC section 1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import quad
from scipy.optimize import linprog

from varplan_pin.core.bspline import (
    BSplinePath,
    basis_matrix,
    gauss_legendre_nodes,
    open_uniform_knots,
)

ORDERS = st.integers(min_value=2, max_value=6)
UNIT = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)


@st.composite
def spline_sizes(draw):
    """(num_control_points, order)."""
    order = draw(ORDERS)
    return draw(st.integers(min_value=order, max_value=order + 10)), order


@st.composite
def splines(draw, max_joints=4):
    """A BSplinePath with random control points in [-3, 3]."""
    m, k = draw(spline_sizes())
    n = draw(st.integers(min_value=1, max_value=max_joints))
    points = draw(
        arrays(np.float64, (m, n), elements=st.floats(-3.0, 3.0, allow_nan=False, width=64))
    )
    return BSplinePath(points, k)


def span_edges(m: int, k: int) -> np.ndarray:
    """Distinct knots of the open-uniform vector, computed independently: uniform on [0, 1]."""
    return np.linspace(0.0, 1.0, m - k + 2)


def active_indices(s: float, m: int, k: int) -> range:
    """The k control points whose basis functions can be non-zero at s."""
    spans = m - k + 1
    mu = min(int(np.floor(s * spans)), spans - 1)  # span index, last span closed at 1
    return range(mu, mu + k)


# ------------------------------------------------------------ knot vector
@pytest.mark.parametrize(("m", "k"), [(4, 4), (5, 4), (12, 4), (7, 3), (2, 2), (9, 5)])
def test_knots_are_open_uniform(m, k):
    knots = open_uniform_knots(m, k)
    assert knots.size == m + k
    assert np.all(knots[:k] == 0.0) and np.all(knots[-k:] == 1.0)
    np.testing.assert_allclose(np.unique(knots), span_edges(m, k), atol=1e-15)
    assert np.all(np.diff(knots) >= 0)


# ------------------------------------------------------- partition of unity
@settings(max_examples=200, deadline=None)
@given(size=spline_sizes(), s=st.lists(UNIT, min_size=1, max_size=20))
def test_basis_is_a_nonnegative_partition_of_unity(size, s):
    m, k = size
    b = basis_matrix(np.array(s), m, k)
    assert b.shape == (len(s), m)
    assert np.all(b >= -1e-14)
    np.testing.assert_allclose(b.sum(axis=1), 1.0, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(size=spline_sizes(), s=UNIT)
def test_basis_has_local_support(size, s):
    """At most the k control points of the knot span act at s."""
    m, k = size
    row = basis_matrix(np.array([s]), m, k)[0]
    outside = np.ones(m, dtype=bool)
    outside[list(active_indices(s, m, k))] = False
    assert np.all(np.abs(row[outside]) < 1e-14)


@settings(max_examples=100, deadline=None)
@given(size=spline_sizes(), s=st.lists(UNIT, min_size=1, max_size=10))
def test_derivative_rows_sum_to_zero(size, s):
    """Derivatives of a partition of unity sum to zero (a constant path does not move)."""
    m, k = size
    for order in range(1, k):
        b = basis_matrix(np.array(s), m, k, derivative=order)
        scale = max(1.0, float(np.abs(b).max()))
        np.testing.assert_allclose(b.sum(axis=1), 0.0, atol=1e-9 * scale)


# ------------------------------------------------------------ interpolation
@settings(max_examples=150, deadline=None)
@given(path=splines())
def test_end_points_are_interpolated(path):
    p = path.control_points
    np.testing.assert_allclose(path(0.0), p[0], atol=1e-12)
    np.testing.assert_allclose(path(1.0), p[-1], atol=1e-12)
    both = path(np.array([0.0, 1.0]))
    np.testing.assert_allclose(both, p[[0, -1]], atol=1e-12)


def test_scalar_and_array_evaluation_shapes():
    path = BSplinePath(np.arange(12.0).reshape(6, 2), order=4)
    assert path(0.3).shape == (2,)
    assert path(np.array([0.3])).shape == (1, 2)
    assert path(np.linspace(0, 1, 7), derivative=2).shape == (7, 2)
    assert path.num_control_points == 6 and path.num_joints == 2


def test_constant_control_points_give_a_constant_path():
    p = np.tile([0.5, -1.0, 2.0], (7, 1))
    path = BSplinePath(p, order=4)
    s = np.linspace(0, 1, 33)
    np.testing.assert_allclose(path(s), np.tile(p[0], (s.size, 1)), atol=1e-12)
    np.testing.assert_allclose(path(s, 1), 0.0, atol=1e-9)


# -------------------------------------------------------------- convex hull
@settings(max_examples=150, deadline=None)
@given(path=splines(), s=st.lists(UNIT, min_size=1, max_size=10))
def test_path_stays_within_joint_ranges_of_control_points(path, s):
    """Joint limits imposed on the control points bound the whole path."""
    q = path(np.array(s))
    lo = path.control_points.min(axis=0)
    hi = path.control_points.max(axis=0)
    assert np.all(q >= lo - 1e-12)
    assert np.all(q <= hi + 1e-12)


def hull_residual(point: np.ndarray, vertices: np.ndarray) -> float:
    """L1 distance from ``point`` to the convex hull of the rows of ``vertices`` (an LP).

    Variables: convex weights (>= 0, summing to 1) and the positive and negative parts
    of the residual; minimise the residual.
    """
    count, dim = vertices.shape
    eye = np.eye(dim)
    a_eq = np.block([[vertices.T, eye, -eye], [np.ones((1, count)), np.zeros((1, 2 * dim))]])
    b_eq = np.concatenate([point, [1.0]])
    cost = np.concatenate([np.zeros(count), np.ones(2 * dim)])
    res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    assert res.status == 0
    return float(res.fun)


def in_convex_hull(point: np.ndarray, vertices: np.ndarray) -> bool:
    scale = 1.0 + float(np.abs(vertices).max())
    return hull_residual(point, vertices) <= 1e-9 * scale


@settings(max_examples=100, deadline=None)
@given(path=splines(max_joints=3), s=UNIT)
def test_point_lies_in_convex_hull_of_its_k_active_control_points(path, s):
    m, k = path.num_control_points, path.order
    active = path.control_points[list(active_indices(s, m, k))]
    assert in_convex_hull(path(s), active)


def test_convex_hull_check_is_not_vacuous():
    """The hull test rejects a point outside a hull (guards the property above)."""
    square = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    assert in_convex_hull(np.array([0.5, 0.5]), square)
    assert not in_convex_hull(np.array([1.5, 0.5]), square)


# --------------------------------------------------------------- derivatives
@st.composite
def interior_parameters(draw, m, k, h):
    """A parameter at least 10 h away from every knot."""
    edges = span_edges(m, k)
    span = draw(st.integers(0, len(edges) - 2))
    a, b = edges[span], edges[span + 1]
    t = draw(st.floats(0.0, 1.0))
    return a + 10 * h + t * (b - a - 20 * h)


@settings(max_examples=100, deadline=None)
@given(data=st.data(), size=spline_sizes())
def test_derivative_matrices_match_central_differences(data, size):
    m, k = size
    h = 1e-6
    s = np.array([data.draw(interior_parameters(m, k, h)) for _ in range(5)])
    for order in range(1, k):
        lower = basis_matrix(s - h, m, k, order - 1)
        upper = basis_matrix(s + h, m, k, order - 1)
        fd = (upper - lower) / (2 * h)
        exact = basis_matrix(s, m, k, order)
        scale = max(1.0, float(np.abs(exact).max()))
        np.testing.assert_allclose(exact, fd, atol=1e-5 * scale, rtol=1e-5)


@settings(max_examples=60, deadline=None)
@given(data=st.data(), path=splines())
def test_path_derivatives_match_central_differences(data, path):
    m, k = path.num_control_points, path.order
    assume(k >= 3)
    h = 1e-6
    s = np.array([data.draw(interior_parameters(m, k, h)) for _ in range(4)])
    fd1 = (path(s + h) - path(s - h)) / (2 * h)
    fd2 = (path(s + h, 1) - path(s - h, 1)) / (2 * h)
    d1, d2 = path(s, 1), path(s, 2)
    np.testing.assert_allclose(d1, fd1, atol=1e-5 * max(1.0, np.abs(d1).max()))
    np.testing.assert_allclose(d2, fd2, atol=1e-5 * max(1.0, np.abs(d2).max()))


def test_derivative_of_linear_parametrisation_is_constant():
    """Control points at the Greville abscissae reproduce q(s) = s exactly."""
    m, k = 9, 4
    knots = open_uniform_knots(m, k)
    greville = np.array([knots[i + 1 : i + k].mean() for i in range(m)])
    path = BSplinePath(greville[:, None], k)
    s = np.linspace(0.0, 1.0, 41)
    np.testing.assert_allclose(path(s)[:, 0], s, atol=1e-12)
    np.testing.assert_allclose(path(s, 1)[:, 0], 1.0, atol=1e-9)
    np.testing.assert_allclose(path(s, 2)[:, 0], 0.0, atol=1e-7)


# ----------------------------------------------------------------- quadrature
@settings(max_examples=100, deadline=None)
@given(size=spline_sizes())
def test_gauss_legendre_integrates_polynomials_exactly_on_each_span(size):
    m, k = size
    nodes, weights = gauss_legendre_nodes(m, k)
    edges = span_edges(m, k)
    assert nodes.shape == weights.shape
    assert np.all(weights > 0)
    assert np.all((nodes > 0.0) & (nodes < 1.0))
    np.testing.assert_allclose(weights.sum(), 1.0, atol=1e-13)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inside = (nodes > a) & (nodes < b)
        assert inside.sum() >= 1
        centre = 0.5 * (a + b)
        for degree in range(2 * (k - 2) + 1):
            exact = ((b - centre) ** (degree + 1) - (a - centre) ** (degree + 1)) / (degree + 1)
            approx = weights[inside] @ (nodes[inside] - centre) ** degree
            assert approx == pytest.approx(exact, abs=1e-14, rel=1e-11)
    # Every node belongs to exactly one span.
    spans = zip(edges[:-1], edges[1:], strict=True)
    total = sum(((nodes > a) & (nodes < b)).sum() for a, b in spans)
    assert total == nodes.size


@settings(max_examples=30, deadline=None)
@given(path=splines(max_joints=3))
def test_quadrature_gives_the_exact_action_integral(path):
    """sum_w |q'(s)|^2 equals the integral of the piecewise polynomial |q'|^2."""
    m, k = path.num_control_points, path.order
    nodes, weights = gauss_legendre_nodes(m, k)
    approx = weights @ np.sum(path(nodes, 1) ** 2, axis=1)
    edges = span_edges(m, k)
    exact = sum(
        quad(lambda t: float(np.sum(path(t, 1) ** 2)), a, b, epsabs=1e-13, epsrel=1e-13)[0]
        for a, b in zip(edges[:-1], edges[1:], strict=True)
    )
    assert approx == pytest.approx(exact, rel=1e-9, abs=1e-10)


# ----------------------------------------------------------------- bad input
@pytest.mark.parametrize("order", [-1, 0, 1])
def test_order_below_two_is_rejected(order):
    with pytest.raises(ValueError, match="order"):
        open_uniform_knots(5, order)
    with pytest.raises(ValueError, match="order"):
        basis_matrix(np.array([0.5]), 5, order)
    with pytest.raises(ValueError):
        BSplinePath(np.zeros((5, 2)), order)


@pytest.mark.parametrize(("m", "k"), [(3, 4), (1, 2), (0, 2), (4, 5)])
def test_too_few_control_points_are_rejected(m, k):
    with pytest.raises(ValueError, match="control points"):
        open_uniform_knots(m, k)
    with pytest.raises(ValueError):
        basis_matrix(np.array([0.5]), m, k)
    with pytest.raises(ValueError):
        gauss_legendre_nodes(m, k)


@pytest.mark.parametrize("shape", [(6,), (2, 3, 4), ()])
def test_control_points_must_be_two_dimensional(shape):
    with pytest.raises(ValueError, match="2-D"):
        BSplinePath(np.zeros(shape), 4)


def test_control_points_are_stored_as_float():
    path = BSplinePath([[0, 1], [1, 2], [2, 3], [3, 4]], 4)
    assert path.control_points.dtype == np.float64
    np.testing.assert_allclose(path(1.0), [3.0, 4.0])


@given(st.integers(4, 20), st.integers(2, 5), st.integers(0, 2), st.integers(2, 400))
def test_uniform_samples_equal_the_path_on_linspace(m, k, derivative, count):
    """``path.uniform(count)`` (a basis computed once per size) is the path
    at ``np.linspace(0, 1, count)``, bit for bit."""
    assume(m >= k and derivative < k)
    points = np.random.default_rng(m * 31 + k).normal(size=(m, 3))
    path = BSplinePath(points, k)
    grid = np.linspace(0.0, 1.0, count)
    np.testing.assert_array_equal(path.uniform(count, derivative), path(grid, derivative))
