"""The transcription: objective, constraints and their derivatives (SPEC 1-4)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from varplan_pin.core.bspline import BSplinePath, open_uniform_knots
from varplan_pin.ends import Configuration
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.kinematics.ik import solve_ik
from varplan_pin.transcription.problem import SLOPE_EPS, Problem, penalty

DEEP = -0.1  # [m] rows deeper than this are skipped (EPA is not smooth there)


@pytest.fixture(scope="module")
def problem(planar_scene):
    return planar_scene.planner().problem(planar_scene.start, planar_scene.goal)


@pytest.fixture(scope="module")
def end_configurations(planar_scene):
    robot = planar_scene.robot
    q_start, ok_start = solve_ik(robot, planar_scene.start, np.zeros(8))
    q_goal, ok_goal = solve_ik(robot, planar_scene.goal, np.zeros(8))
    assert ok_start and ok_goal
    return q_start, q_goal


@pytest.fixture(scope="module")
def x_line(problem, end_configurations):
    """Evenly spaced control points between IK solutions of the two ends."""
    q_start, q_goal = end_configurations
    return np.linspace(q_start, q_goal, problem.num_control_points).ravel()


@pytest.fixture(scope="module")
def x_bent(x_line, problem):
    rng = np.random.default_rng(0)
    p = problem.control_points(x_line).copy()
    p[1:-1] += rng.normal(0.0, 0.05, p[1:-1].shape)
    return p.ravel()


@pytest.fixture(scope="module")
def x_free(problem):
    """A slightly bent, nearly stretched arm passing near the obstacles, never deep in them."""
    rng = np.random.default_rng(3)
    p = np.zeros((problem.num_control_points, problem.num_joints))
    p[:, 0] = rng.uniform(0.45, 0.75) + np.linspace(-0.05, 0.05, problem.num_control_points)
    p[:, 1:] = rng.normal(0, 0.08, (1, 7)) + rng.normal(0, 0.03, p[:, 1:].shape)
    x = p.ravel()
    d = sample_distances(problem, x)
    assert d.min() > DEEP  # the premise of the derivative tests below
    assert np.sum(d < problem.options.activation_distance) > 40  # and they are not vacuous
    return x


def greville(m: int, k: int) -> np.ndarray:
    knots = open_uniform_knots(m, k)
    return np.array([knots[i + 1 : i + k].mean() for i in range(m)])


def straight(q_start, q_goal, m, k) -> np.ndarray:
    """Control points of the uniformly parametrised line q(s) = q0 + s (q1 - q0)."""
    t = greville(m, k)[:, None]
    return (1.0 - t) * q_start + t * q_goal


def central(fun, x, direction, h):
    return (np.asarray(fun(x + h * direction)) - np.asarray(fun(x - h * direction))) / (2 * h)


# ---------------------------------------------------------------- sizes
def test_sizes(problem, planar_scene):
    assert problem.num_joints == 8
    assert problem.num_control_points == planar_scene.options.num_control_points
    assert problem.num_variables == 8 * problem.num_control_points
    assert problem.num_equalities == 6
    assert problem.num_inequalities == len(problem.sample_params) * problem.world.num_pairs
    m = problem.num_control_points
    np.testing.assert_allclose(problem.lower, np.tile(planar_scene.robot.lower, m))
    np.testing.assert_allclose(problem.upper, np.tile(planar_scene.robot.upper, m))
    assert problem.sample_params[0] == 0.0 and problem.sample_params[-1] == 1.0


def test_samples_are_points_of_the_path(problem, x_bent):
    path = BSplinePath(problem.control_points(x_bent), problem.order)
    np.testing.assert_allclose(problem.samples(x_bent), path(problem.sample_params), atol=1e-12)


# ------------------------------------------------------------- objective
def test_objective_gradient_matches_finite_differences(problem, x_bent):
    value, grad = problem.objective(x_bent)
    assert np.isfinite(value) and grad.shape == (problem.num_variables,)
    h = 1e-6
    fd = np.array(
        [central(lambda x: problem.objective(x)[0], x_bent, e, h) for e in np.eye(x_bent.size)]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-7)


def test_objective_gradient_on_a_straight_line(problem, end_configurations):
    """Where the slope deviation is smoothed at zero the gradient is still exact."""
    x = straight(*end_configurations, problem.num_control_points, problem.order).ravel()
    _, grad = problem.objective(x)
    rng = np.random.default_rng(5)
    for _ in range(5):
        v = rng.normal(size=x.size)
        fd = central(lambda y: problem.objective(y)[0], x, v, 1e-6)
        assert grad @ v == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_action_of_the_straight_line_is_the_exact_minimum(problem, end_configurations):
    q_start, q_goal = end_configurations
    x = straight(q_start, q_goal, problem.num_control_points, problem.order).ravel()
    minimum = 0.5 * float(np.sum((q_goal - q_start) ** 2))
    assert problem.action(x) == pytest.approx(minimum, rel=1e-12)
    # The path is q0 + s (q1 - q0), its slope constant.
    path = BSplinePath(problem.control_points(x), problem.order)
    s = np.linspace(0, 1, 21)
    np.testing.assert_allclose(path(s), q_start + s[:, None] * (q_goal - q_start), atol=1e-12)
    # Any other path between the same ends has a larger action.
    rng = np.random.default_rng(1)
    for _ in range(10):
        p = problem.control_points(x).copy()
        p[1:-1] += rng.normal(0.0, 0.1, p[1:-1].shape)
        assert problem.action(p.ravel()) > minimum
    # Evenly spaced control points give the same segment, travelled at a varying speed.
    even = np.linspace(q_start, q_goal, problem.num_control_points).ravel()
    assert problem.action(even) > minimum * (1 + 1e-3)


@settings(max_examples=40, deadline=None)
@given(
    m=st.integers(4, 12),
    seed=st.integers(0, 2**16),
)
def test_action_is_a_quadratic_form_bounded_below_by_the_straight_line(planar3, m, seed):
    rng = np.random.default_rng(seed)
    weights = tuple(rng.uniform(0.5, 2.0, 3))
    options_ = _options(num_control_points=m, joint_weights=weights)
    world = CollisionWorld(planar3, [])
    q0, q1 = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    prob = Problem(planar3, world, Configuration(q0), Configuration(q1), options_, False)
    minimum = 0.5 * float(np.sum(np.array(weights) * (q1 - q0) ** 2))
    x = straight(q0, q1, m, 4).ravel()
    assert prob.action(x) == pytest.approx(minimum, rel=1e-10, abs=1e-14)
    p = prob.control_points(x).copy()
    p[1:-1] += rng.normal(0.0, 0.2, p[1:-1].shape)
    assert prob.action(p.ravel()) >= minimum - 1e-12
    # A = 1/2 int q'^T W q' ds, checked by dense quadrature.
    path = BSplinePath(p, 4)
    s = np.linspace(0.0, 1.0, 20001)
    speed2 = np.sum(np.array(weights) * path(s, 1) ** 2, axis=1)
    dense = 0.5 * float(np.sum(0.5 * (speed2[1:] + speed2[:-1]) * np.diff(s)))
    assert prob.action(p.ravel()) == pytest.approx(dense, rel=1e-6)


def _options(**changes):
    from varplan_pin.core.options import PlannerOptions

    return PlannerOptions(**changes)


def slope_penalty(problem, x) -> float:
    return (problem.objective(x)[0] - problem.action(x)) / problem.options.slope_weight


def test_slope_penalty_vanishes_on_a_straight_line(problem, end_configurations):
    assert problem.options.slope_weight > 0
    x = straight(*end_configurations, problem.num_control_points, problem.order).ravel()
    assert abs(slope_penalty(problem, x)) < 1e-12


def test_slope_penalty_is_positive_on_a_bent_path(problem, x_bent):
    phi = slope_penalty(problem, x_bent)
    assert phi > 1e-3
    # It is the paper's sum_j int |q_j' - (q_j(1) - q_j(0))| ds, smoothed by at most eps a joint.
    p = problem.control_points(x_bent)
    path = BSplinePath(p, problem.order)
    s = np.linspace(0.0, 1.0, 40001)
    deviation = np.abs(path(s, 1) - (p[-1] - p[0])).sum(axis=1)
    exact = float(np.sum(0.5 * (deviation[1:] + deviation[:-1]) * np.diff(s)))
    assert phi <= exact + 1e-6
    assert phi >= exact - problem.num_joints * SLOPE_EPS


def test_slope_penalty_grows_with_the_bend(problem, end_configurations):
    base = straight(*end_configurations, problem.num_control_points, problem.order)
    bump = np.zeros_like(base)
    bump[1:-1, 2] = np.sin(np.linspace(0, np.pi, problem.num_control_points)[1:-1])
    values = [slope_penalty(problem, (base + a * bump).ravel()) for a in (0.0, 0.1, 0.3, 1.0)]
    assert values[0] < 1e-12
    assert all(a < b for a, b in zip(values, values[1:], strict=False))


# ------------------------------------------------------------ equalities
def test_equalities_vanish_at_ik_solutions(problem, x_line):
    h, jac = problem.equalities(x_line)
    assert h.shape == (6,) and jac.shape == (6, problem.num_variables)
    np.testing.assert_allclose(h, 0.0, atol=1e-9)


def test_equalities_are_scaled_position_errors(problem, x_bent, planar_scene):
    p = problem.control_points(x_bent).copy()
    p[0] += 0.1
    h, _ = problem.equalities(p.ravel())
    robot = planar_scene.robot
    expected = (robot.tool_position(p[0]) - planar_scene.start.target) / robot.reach
    np.testing.assert_allclose(h[:3], expected, atol=1e-12)


def test_equality_jacobian_matches_finite_differences(problem, x_bent):
    x = x_bent.copy()
    x[:8] += 0.05  # ends off their targets
    _, jac = problem.equalities(x)
    dense = jac.toarray()
    h = 1e-6
    fd = np.column_stack(
        [central(lambda y: problem.equalities(y)[0], x, e, h) for e in np.eye(x.size)]
    )
    np.testing.assert_allclose(dense, fd, rtol=1e-5, atol=1e-8)
    # Only the end control points enter the equalities.
    assert np.all(dense[:3, 8:] == 0) and np.all(dense[3:, :-8] == 0)


# ---------------------------------------------------------- inequalities
def sample_distances(problem, x):
    values, _ = problem.world.distances(
        problem.samples(x), problem.options.activation, gradient=False
    )
    return values.ravel()


def test_inequalities_are_nonpositive_exactly_when_clear(problem, x_bent):
    g, jac = problem.inequalities(x_bent)
    d = sample_distances(problem, x_bent)
    assert g.shape == (problem.num_inequalities,) == d.shape
    clear = d >= problem.options.clearance
    assert clear.any() and (~clear).any()
    assert np.all(g[clear] <= 0.0)
    assert np.all(g[~clear] > 0.0)
    # Beyond the activation distance the constraint is constant (inactive).
    far = d >= problem.options.activation_distance
    assert far.any()
    dense = jac.to_dense()
    assert np.all(dense[far] == 0.0)


def test_inequality_jacobian_matches_finite_differences(problem, x_free):
    g, jac = problem.inequalities(x_free)
    dense = jac.to_dense()
    assert dense.shape == (problem.num_inequalities, problem.num_variables)
    rng = np.random.default_rng(2)
    h = 1e-5
    activation = problem.options.activation_distance
    active = sample_distances(problem, x_free) < activation
    directions = [u / np.linalg.norm(u) for u in rng.normal(size=(6, x_free.size))]
    directions += [np.eye(x_free.size)[i] for i in (0, 17, 45, 90)]
    for v in directions:
        fd = central(lambda y: problem.inequalities(y, gradient=False)[0], x_free, v, h)
        around = [sample_distances(problem, x_free + a * h * v) for a in (-1.0, 1.0)]
        # Skip rows crossing the activation distance (a kink) within the step.
        crossing = np.maximum(*around) >= activation
        ok = active & ~crossing
        # atol: GJK's tolerance (1e-9 [m]) over the step is about 1e-7 here,
        # and warm starts differ between the three evaluations.
        np.testing.assert_allclose(dense[ok] @ v, fd[ok], rtol=1e-3, atol=1e-6)
        np.testing.assert_allclose(dense[~active] @ v, 0.0)
    assert np.abs(dense[active]).max() > 1e-3


def test_inequality_jacobian_columns_match_finite_differences(problem, x_free):
    """Every column, on the rows that are active and stay active."""
    _, jac = problem.inequalities(x_free)
    dense = jac.to_dense()
    h = 1e-5
    activation = problem.options.activation_distance
    d = sample_distances(problem, x_free)
    ok = d < activation - 1e-3
    for i in range(problem.num_variables):
        e = np.eye(problem.num_variables)[i]
        fd = central(lambda y: problem.inequalities(y, gradient=False)[0], x_free, e, h)
        # atol: GJK's tolerance over the step (warm starts differ between evaluations).
        np.testing.assert_allclose(dense[ok, i], fd[ok], rtol=1e-3, atol=1e-6, err_msg=f"col {i}")


def test_inequalities_in_penetration_follow_the_linear_penalty(problem, x_free):
    """Moving the arm into an obstacle: g grows linearly with the depth, with exact slope."""
    robot = problem.robot
    base = problem.control_points(x_free)
    for angle in (0.1, 0.2):
        p = base.copy()
        p[:, 0] -= angle  # towards 'between'
        x = p.ravel()
        g, jac = problem.inequalities(x)
        d = sample_distances(problem, x)
        # The clearance of each sample (it tapers towards the ends).
        shape = (len(problem.sample_params), problem.world.num_pairs)
        clearance = np.broadcast_to(problem.pair_clearance, shape).ravel()
        inside = (d < clearance) & (d > DEEP)
        if not inside.any():
            continue
        v = np.zeros_like(x)
        v[0 :: robot.num_joints] = 1.0  # turn the whole path about joint 1
        fd = central(lambda y: problem.inequalities(y, gradient=False)[0], x, v, 1e-6)
        np.testing.assert_allclose((jac.to_dense() @ v)[inside], fd[inside], rtol=1e-3, atol=1e-7)
        assert np.all(g[inside] > 0)
        return
    pytest.fail("no configuration penetrating the clearance found")


def test_inequality_rmatvec_equals_dense_transpose(problem, x_bent):
    _, jac = problem.inequalities(x_bent)
    dense = jac.to_dense()
    rng = np.random.default_rng(3)
    for _ in range(3):
        v = rng.normal(size=problem.num_inequalities)
        np.testing.assert_allclose(jac.rmatvec(v), dense.T @ v, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jac.to_sparse().toarray(), dense)


def test_inequality_rmatvec_matches_finite_differences(problem, x_free):
    """d/dx (w . g(x)) = J^T w."""
    rng = np.random.default_rng(4)
    _, jac = problem.inequalities(x_free)
    h = 1e-6
    d = sample_distances(problem, x_free)
    w = rng.uniform(0.0, 1.0, problem.num_inequalities)
    w[d > problem.options.activation_distance - 1e-3] = 0.0  # not across the kink
    grad = jac.rmatvec(w)
    assert np.abs(grad).max() > 1e-3
    for _ in range(5):
        u = rng.normal(size=x_free.size)
        u /= np.linalg.norm(u)
        fd = central(lambda y: w @ problem.inequalities(y, gradient=False)[0], x_free, u, h)
        assert grad @ u == pytest.approx(fd, rel=1e-4, abs=1e-8)


def test_problem_without_obstacles_has_no_inequalities(planar_scene, x_bent):
    world = CollisionWorld(planar_scene.robot, planar_scene.obstacles)
    free = Problem(
        planar_scene.robot,
        world,
        planar_scene.start,
        planar_scene.goal,
        planar_scene.options,
        with_obstacles=False,
    )
    g, jac = free.inequalities(x_bent)
    assert free.num_inequalities == 0 and g.size == 0
    assert jac.rmatvec(np.zeros(0)).shape == (free.num_variables,)


# ----------------------------------------------------------------- penalty
C1, C2 = 100.0, 5.0


@settings(max_examples=200, deadline=None)
@given(m=st.floats(-1e6, 1e6, allow_nan=False))
def test_penalty_is_nonpositive_iff_margin_nonnegative(m):
    value, slope = penalty(np.array([m]), C1, C2)
    assert np.isfinite(value[0]) and np.isfinite(slope[0])
    assert (value[0] <= 0.0) == (m >= 0.0)
    assert slope[0] <= 0.0  # decreasing (the exponential underflows far away)
    if m < 100 * C2:
        assert slope[0] < 0.0
    if m >= 0:
        assert value[0] >= -C1
        assert value[0] == pytest.approx(-C1 * (1.0 - np.exp(-m / C2)), abs=1e-9)


def test_penalty_is_c1_at_zero():
    h = np.array([1e-8, 1e-6, 1e-4])
    right, right_slope = penalty(h, C1, C2)
    left, left_slope = penalty(-h, C1, C2)
    zero, zero_slope = penalty(np.array([0.0]), C1, C2)
    assert zero[0] == 0.0
    assert zero_slope[0] == pytest.approx(-C1 / C2)
    # Continuous value, equal one-sided slopes.
    np.testing.assert_allclose(right / h, -C1 / C2, rtol=1e-4)
    np.testing.assert_allclose(left / -h, -C1 / C2, rtol=1e-12)
    np.testing.assert_allclose(right_slope, -C1 / C2, rtol=1e-4)
    np.testing.assert_allclose(left_slope, -C1 / C2, rtol=1e-12)


def test_penalty_slope_matches_finite_differences():
    m = np.linspace(-20.0, 20.0, 81) + 0.0123
    h = 1e-6
    _, slope = penalty(m, C1, C2)
    fd = (penalty(m + h, C1, C2)[0] - penalty(m - h, C1, C2)[0]) / (2 * h)
    np.testing.assert_allclose(slope, fd, rtol=1e-6)


def test_penalty_follows_the_paper_in_free_space():
    m = np.array([0.5, 5.0, 50.0])
    value, _ = penalty(m, 100.0, 5.0)
    np.testing.assert_allclose(value, -100.0 * (1.0 - np.exp(-m / 5.0)))


def test_repeated_queries_are_answered_from_the_memo(problem, x_bent):
    g, jac = problem.inequalities(x_bent)
    before = dict(problem.counters)
    again, jac_again = problem.inequalities(x_bent)
    values_only, none = problem.inequalities(x_bent, gradient=False)
    h, jh = problem.equalities(x_bent)
    h2, jh2 = problem.equalities(x_bent, dense=True)
    assert problem.counters["inequalities"] == before["inequalities"]
    np.testing.assert_array_equal(again, g)
    np.testing.assert_array_equal(values_only, g)
    assert none is None and jac_again is jac
    np.testing.assert_array_equal(jh.toarray(), jh2)
    # A values-only memo does not answer a query that needs the gradient.
    x_other = x_bent + 1e-3
    problem.inequalities(x_other, gradient=False)
    count = problem.counters["inequalities"]
    _, jac_other = problem.inequalities(x_other)
    assert jac_other is not None and problem.counters["inequalities"] == count + 1
    # The memo is keyed on the values of x, not on the array object.
    x_mutated = x_other.copy()
    problem.inequalities(x_mutated)
    assert problem.counters["inequalities"] == count + 1
    x_mutated[0] += 0.01
    problem.inequalities(x_mutated)
    assert problem.counters["inequalities"] == count + 2


# ------------------------------------------------------- end curvature (Newton model)
@pytest.fixture(scope="module")
def pose_goal_problem():
    from varplan_pin.bench import mbm

    scene = mbm.problem_scene(mbm.get_problem("box", 3), "pose")
    return scene.planner().problem(scene.start, scene.goal)


def _goal_curvature_by_differences(problem, x, weights, h=1e-5):
    """Central differences of ``x -> J_h(x)^T w``, the gradient of ``w . h(x)``."""

    def gradient(y):
        return problem.replaced().equalities(y, dense=True)[1].T @ weights

    return np.column_stack([central(gradient, x, e, h) for e in np.eye(x.size)])


def test_equality_curvature_is_the_weighted_residual_hessian(pose_goal_problem):
    problem = pose_goal_problem.replaced()
    rng = np.random.default_rng(5)
    p = np.tile(problem.start.q, (problem.num_control_points, 1))
    p[-1] += rng.normal(0.0, 0.3, p.shape[1])
    x = p.ravel()
    weights = rng.normal(0.0, 1.0, problem.num_equalities)
    expected = _goal_curvature_by_differences(problem, x, weights)
    expected = 0.5 * (expected + expected.T)
    got = problem.equality_curvature(x, weights)
    n = problem.num_joints
    assert np.abs(got[-n:, -n:]).max() > 1e-2  # a pose residual is not linear
    np.testing.assert_allclose(got, expected, atol=1e-4 * np.abs(expected).max())


def test_equality_curvature_is_reused_only_near_where_it_was_computed(pose_goal_problem):
    from varplan_pin.transcription.problem import CURVATURE_REUSE

    problem = pose_goal_problem.replaced()
    rng = np.random.default_rng(6)
    p = np.tile(problem.start.q, (problem.num_control_points, 1))
    p[-1] += rng.normal(0.0, 0.3, p.shape[1])
    weights = rng.normal(0.0, 1.0, problem.num_equalities)
    problem.equality_curvature(p.ravel(), weights)
    for move, rtol in ((0.5 * CURVATURE_REUSE, 5e-2), (3.0 * CURVATURE_REUSE, 1e-12)):
        moved = p.copy()
        moved[-1] += move * np.sign(rng.normal(size=p.shape[1]))
        fresh = pose_goal_problem.replaced().equality_curvature(moved.ravel(), weights)
        got = problem.equality_curvature(moved.ravel(), weights)
        assert np.linalg.norm(got - fresh) <= rtol * np.linalg.norm(fresh)


def test_at_a_pose_end_the_links_rigid_with_the_tool_have_no_constraint(pose_goal_problem):
    """The hand's placement at a pose end is the pose: its constraints there are
    constants (a grasp closer to the object than the clearance), dropped like those
    of a fixed configuration; the other links keep the tapered clearance."""
    from varplan_pin.bench import mbm
    from varplan_pin.ends import Position

    problem = pose_goal_problem
    world, robot = problem.world, problem.robot
    tool_joint = robot.model.frames[robot.tool_frame_id].parentJoint
    names = [world.pair_info[k] for k in range(world.num_pairs)]
    # Rigid with the tool: each body on the tool's joint or fixed in the world.
    hand = np.array(
        [
            {world.parent_joint[a], world.parent_joint[b]} in ({tool_joint}, {0, tool_joint})
            for a, b in world.pairs
        ]
    )
    assert hand.any() and (~hand).any()
    hand_names = [n for n, h in zip(names, hand, strict=True) if h]
    assert any("hand" in n.name_a and not n.self_collision for n in hand_names)
    last = problem.pair_clearance[-1]
    assert np.all(last[hand] == -np.inf)
    np.testing.assert_array_equal(last[~hand], problem.sample_clearance[-1])
    # Inner samples and the fixed start are unchanged.
    np.testing.assert_array_equal(
        problem.pair_clearance[1:-1], np.repeat(problem.sample_clearance[1:-1, None], len(hand), 1)
    )
    assert np.all(problem.pair_clearance[0] == -np.inf)
    # A position end leaves the hand's orientation free: nothing is dropped there.
    scene = mbm.problem_scene(mbm.get_problem("box", 3), "pose")
    position = scene.planner().problem(scene.start, Position(robot.tool_position(scene.start.q)))
    np.testing.assert_array_equal(position.pair_clearance[-1], position.sample_clearance[-1])


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    num_samples=st.integers(1, 6),
    num_cols=st.integers(1, 5),
    num_points=st.integers(2, 6),
)
def test_sparse_constraint_jacobian_equals_the_dense_one(seed, num_samples, num_cols, num_points):
    """The sparse form answers as the dense form with zeros at the missing gradients."""
    from varplan_pin.transcription.problem import ConstraintJacobian, SparseConstraintJacobian

    rng = np.random.default_rng(seed)
    n = 3
    basis = rng.normal(size=(num_samples, num_points))
    mask = rng.random((num_samples, num_cols)) < 0.4
    hit_s, hit_c = np.nonzero(mask)
    order = rng.permutation(len(hit_s))  # hits come in no particular order
    hit_s, hit_c = hit_s[order], hit_c[order]
    grads = rng.normal(size=(len(hit_s), n))
    sparse = SparseConstraintJacobian(basis, num_cols, hit_s, hit_c, grads)
    dense_grads = np.zeros((num_samples, num_cols, n))
    dense_grads[hit_s, hit_c] = grads
    dense = ConstraintJacobian(basis, dense_grads)
    np.testing.assert_array_equal(sparse.point_grads, dense_grads)
    np.testing.assert_allclose(sparse.to_dense(), dense.to_dense(), atol=1e-13)
    v = rng.normal(size=num_samples * num_cols)
    np.testing.assert_allclose(sparse.rmatvec(v), dense.rmatvec(v), atol=1e-12)
    np.testing.assert_allclose(sparse.rmatvec(v), dense.to_dense().T @ v, atol=1e-12)
    rows = rng.choice(num_samples * num_cols, size=min(4, num_samples * num_cols), replace=False)
    np.testing.assert_allclose(sparse.rows(rows), dense.rows(rows), atol=1e-13)
    # The Gauss-Newton term of the rows with a positive weight (none, some or all).
    for weights in (-np.ones_like(v), v, np.abs(v) + 1.0):
        active = dense.to_dense()[weights > 0]
        expected = active.T @ active
        np.testing.assert_allclose(sparse.active_gram(weights), expected, atol=1e-12)
        np.testing.assert_allclose(dense.active_gram(weights), expected, atol=1e-12)


def test_distance_constraints_equal_the_penalty_of_every_pair(planar_scene, x_bent, monkeypatch):
    """g at the active pairs only (the others share one value) equals the dense penalty."""
    problem = planar_scene.planner().problem(planar_scene.start, planar_scene.goal)  # a fresh memo
    seen = {}
    original = problem.world.distance_hits

    def recording(*args, **kwargs):
        seen["out"] = original(*args, **kwargs)
        return seen["out"]

    monkeypatch.setattr(problem.world, "distance_hits", recording)
    # The numpy barrier (the compiled one is compared with it below).
    monkeypatch.setattr(problem.world, "barrier_hits", lambda *args, **kwargs: None)
    o = problem.options
    g, jac = problem.inequalities(x_bent)
    dist, (hit_s, hit_k, rows) = seen["out"]
    grads = np.zeros((*dist.shape, problem.num_joints))
    grads[hit_s, hit_k] = rows
    value, slope = penalty(dist - problem.pair_clearance, o.penalty_c1, o.penalty_c2)
    scale = o.penalty_c2 / (o.penalty_c1 * problem.length_scale)
    assert np.any(dist < o.activation_distance) and np.any(dist >= o.activation_distance)
    np.testing.assert_array_equal(g, (value * scale).ravel())
    np.testing.assert_array_equal(jac.point_grads, (slope * scale)[:, :, None] * grads)


@pytest.mark.parametrize("spec", ["bookshelf_small:5", "cage:4"])
def test_compiled_and_numpy_barriers_give_the_same_constraints(spec, monkeypatch):
    """The obstacle constraints and their Jacobian from the compiled barrier
    (CollisionWorld.barrier_hits) equal those of the numpy barrier on the
    distances, along a path into the obstacles."""
    from varplan_pin.bench.mbm import parse_spec, problem_scene
    from varplan_pin.geometry import batch_distance

    if not batch_distance.available():
        pytest.skip("varplan_pin.geometry._coal_batch is not built (.ci/run requires it)")
    scene = problem_scene(parse_spec(spec), goal="config")
    planner = scene.planner()
    start, goal = scene.start.fixed_configuration, scene.goal.fixed_configuration
    m = scene.options.num_control_points
    bend = np.sin(np.linspace(0, np.pi, m))[:, None] * np.linspace(0.3, -0.3, len(start))
    x = (np.linspace(start, goal, m) + bend).ravel()
    compiled = planner.problem(scene.start, scene.goal)
    g_c, jac_c = compiled.inequalities(x)
    numpy_path = planner.problem(scene.start, scene.goal)
    monkeypatch.setattr(numpy_path.world, "barrier_hits", lambda *args, **kwargs: None)
    g_n, jac_n = numpy_path.inequalities(x)
    assert np.count_nonzero(g_n > g_n.min()) > 10  # pairs within the activation distance
    scale = np.max(np.abs(jac_n.to_dense()))
    np.testing.assert_allclose(g_c, g_n, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(jac_c.to_dense(), jac_n.to_dense(), atol=1e-6 * scale)
