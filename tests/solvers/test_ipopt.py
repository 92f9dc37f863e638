"""The Ipopt backend: exact Callback derivatives, known optima shared with the AL
backend, the registry, option passing and an end-to-end plan."""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import pytest
from conftest import PLANAR_SCENE

from varplan_pin.core.bspline import BSplinePath, open_uniform_knots
from varplan_pin.core.errors import InputError, SolverNotFound
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Configuration, Position
from varplan_pin.geometry.verification import monotonic_optimum, path_length
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots.dh import chain_from_dict, chain_to_robot
from varplan_pin.scene import load_scene, plan
from varplan_pin.solvers import available_solvers, get_backend, get_solver
from varplan_pin.solvers.ipopt_ import build as _build
from varplan_pin.solvers.ipopt_ import solve as _ipopt_solve
from varplan_pin.solvers.solution import SolverOutput
from varplan_pin.transcription.problem import Problem


def solve(problem, x0, *args, **kwargs):
    """The backend on ``problem``'s evaluator."""
    return _ipopt_solve(problem.evaluator(), x0, *args, **kwargs)


def build(problem, *args, **kwargs):
    """The CasADi view of ``problem``'s evaluator."""
    return _build(problem.evaluator(), *args, **kwargs)


BACKENDS = ("al", "ipopt")


def precise_solver(name: str):
    """Backend ``name`` with its module's own (tight) defaults, not the planner's."""
    backend = get_backend(name)
    return lambda problem, x0, **kw: backend.load().solve(
        problem.evaluator(), x0, None, **backend.fixed_options, **kw
    )


DEEP = -0.1  # [m] EPA penetration depth is not smooth deeper than this (see test_problem)


def greville(m: int, k: int) -> np.ndarray:
    knots = open_uniform_knots(m, k)
    return np.array([knots[i + 1 : i + k].mean() for i in range(m)])


def dense(p: np.ndarray, order: int = 4, count: int = 4001) -> np.ndarray:
    return BSplinePath(p, order)(np.linspace(0.0, 1.0, count))


# ------------------------------------------------------------ derivatives
@pytest.fixture(scope="module")
def planar():
    scene = load_scene(PLANAR_SCENE)
    return scene, scene.planner().problem(scene.start, scene.goal)


@pytest.fixture(scope="module")
def x_near(planar):
    """A seeded random, nearly stretched arm whose samples graze the obstacles.

    Several pairs per sample are within the activation distance (so the
    aggregate mixes pairs), none deeper than ``DEEP``.
    """
    _, problem = planar
    rng = np.random.default_rng(3)
    p = np.zeros((problem.num_control_points, problem.num_joints))
    p[:, 0] = rng.uniform(0.45, 0.75) + np.linspace(-0.05, 0.05, problem.num_control_points)
    p[:, 1:] = rng.normal(0, 0.08, (1, 7)) + rng.normal(0, 0.03, p[:, 1:].shape)
    x = p.ravel()
    d, _ = problem.world.distances(
        problem.samples(x), problem.options.activation_distance, gradient=False
    )
    assert d.min() > DEEP
    active = d < problem.options.activation_distance
    assert np.sum(active.sum(axis=1) >= 2) >= 10  # the premise: pairs do compete
    return x


def casadi_jacobian(function: ca.Function, x: np.ndarray) -> np.ndarray:
    """The Jacobian CasADi builds for Ipopt: AD of the expression ``function(X)``."""
    symbol = ca.MX.sym("x", x.size)
    jac = ca.Function("jacobian_of", [symbol], [ca.jacobian(function(symbol), symbol)])
    return np.asarray(jac(x).full())


def casadi_central(function: ca.Function, x: np.ndarray, step: float) -> np.ndarray:
    """Central differences of the Callback's values, column by column, through CasADi."""
    columns = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = step
        plus = np.asarray(function(x + e).full()).ravel()
        minus = np.asarray(function(x - e).full()).ravel()
        columns.append((plus - minus) / (2 * step))
    return np.array(columns).T


@pytest.mark.parametrize("kind", ["f", "h", "g"])
def test_callback_jacobians_match_central_differences(planar, x_near, kind):
    _, problem = planar
    evaluator, functions = build(problem)
    function = functions[kind]
    jac_ad = casadi_jacobian(function, x_near)
    # The Callback's own Jacobian function (inputs: x and the unused nominal output).
    jac_fn = function.jacobian()
    jac_own = np.asarray(jac_fn(x_near, np.zeros(function.size_out(0))).full())
    np.testing.assert_array_equal(jac_ad, jac_own)
    fd = casadi_central(function, x_near, 1e-6)
    assert jac_ad.shape == fd.shape == (function.size1_out(0), problem.num_variables)
    scale = np.abs(fd).max()
    assert scale > 1e-3  # not vacuous
    np.testing.assert_allclose(jac_ad, fd, rtol=1e-4, atol=1e-6 * scale)
    # The declared pattern is the B-spline's local support: ends only for h,
    # k consecutive control points per sample for g.
    nnz = function.jacobian().sparsity_out(0).nnz()
    n = problem.num_joints
    expected = {
        "f": problem.num_variables,
        "h": problem.num_equalities * n,
        "g": evaluator.num_g * problem.order * n,
    }[kind]
    assert nnz == expected


def test_aggregate_is_a_conservative_smooth_max(planar, x_near):
    _, problem = planar
    evaluator, functions = build(problem)
    g = np.asarray(functions["g"](x_near).full()).ravel()
    raw, _ = problem.inequalities(x_near, gradient=False)
    raw = raw.reshape(len(problem.sample_params), -1)
    worst = raw.max(axis=1)
    assert g.shape == worst.shape
    assert np.all(g >= worst)  # conservative: g <= 0 implies every pair is clear
    assert np.all(g <= worst + np.log(raw.shape[1]) / evaluator.rho + 1e-15)


def test_pairs_unaggregated_match_the_problem(planar, x_near):
    _, problem = planar
    evaluator, functions = build(problem, aggregation="none")
    g = np.asarray(functions["g"](x_near).full()).ravel()
    raw, jac = problem.inequalities(x_near)
    # Coal's GJK/EPA warm starts make repeated distances agree to rounding only.
    np.testing.assert_allclose(g, raw, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(
        casadi_jacobian(functions["g"], x_near), jac.to_dense(), rtol=1e-6, atol=1e-12
    )


def test_one_problem_evaluation_per_point(planar, x_near):
    _, problem = planar
    evaluator, functions = build(problem)
    before = dict(problem.counters)
    for kind in ("f", "h", "g"):
        functions[kind](x_near)
        casadi_jacobian(functions[kind], x_near)
    assert evaluator.evaluations == 1
    # At most one distance computation (none when the problem's own memo of
    # its last points already holds x_near).
    assert problem.counters["inequalities"] - before["inequalities"] <= 1
    assert evaluator.calls["g"] >= 1 and evaluator.calls["jac_g"] >= 1


# ------------------------------------------------------------ known optima
Q_START = np.array([-0.5, 0.3, 1.0])
Q_GOAL = np.array([1.0, -0.7, 0.2])


@pytest.mark.parametrize("backend", BACKENDS)
def test_fixed_ends_without_obstacles_give_the_straight_line(planar3, backend):
    opts = PlannerOptions(num_control_points=6)
    problem = Problem(
        planar3,
        CollisionWorld(planar3, []),
        Configuration(Q_START),
        Configuration(Q_GOAL),
        opts,
        with_obstacles=False,
    )
    rng = np.random.default_rng(0)
    x0 = np.linspace(Q_START, Q_GOAL, 6) + rng.normal(0.0, 0.3, (6, 3))
    out = precise_solver(backend)(problem, x0.ravel())
    assert isinstance(out, SolverOutput)
    assert out.converged and out.status == "converged", out.message
    assert out.primal_residual <= 1e-7
    p = problem.control_points(out.x)
    # q(s) = q0 + s (q1 - q0): control points on the segment at the Greville
    # abscissae (evenly spaced inside, closer together at the clamped ends).
    t = greville(6, 4)[:, None]
    np.testing.assert_allclose(p, (1 - t) * Q_START + t * Q_GOAL, atol=1e-4)
    assert problem.action(out.x) == pytest.approx(0.5 * np.sum((Q_GOAL - Q_START) ** 2), rel=1e-6)
    assert path_length(dense(p)) == pytest.approx(monotonic_optimum(Q_START, Q_GOAL), rel=1e-5)


@pytest.fixture(scope="module")
def two_link():
    return chain_to_robot(chain_from_dict({"width": 0.1, "joints": [{"a": 1.0}, {"a": 1.0}]}))


Q_REF = np.array([-0.4, 1.1])


@pytest.mark.parametrize("theta", [0.8, -0.5])
def test_free_ends_related_by_a_base_rotation(two_link, theta):
    """The optimum turns joint 1 by theta and keeps the elbow still; both backends agree."""
    robot = two_link
    q_goal = Q_REF + [theta, 0.0]
    start = Position(robot.tool_position(Q_REF))
    goal = Position(robot.tool_position(q_goal))
    problem = Problem(
        robot,
        CollisionWorld(robot, []),
        start,
        goal,
        PlannerOptions(num_control_points=6),
        with_obstacles=False,
    )
    rng = np.random.default_rng(1)
    ends = [Q_REF + rng.normal(0, 0.2, 2), q_goal + rng.normal(0, 0.2, 2)]
    x0 = np.linspace(*ends, 6).ravel()
    answers = {}
    for backend in BACKENDS:
        out = precise_solver(backend)(problem, x0)
        assert out.converged, (backend, out.message)
        p = problem.control_points(out.x)
        qs = dense(p)
        assert path_length(qs) == pytest.approx(abs(theta), abs=1e-3), backend
        np.testing.assert_allclose(p[0], Q_REF, atol=1e-3, err_msg=backend)
        np.testing.assert_allclose(p[-1], q_goal, atol=1e-3, err_msg=backend)
        np.testing.assert_allclose(qs[:, 1], Q_REF[1], atol=1e-3, err_msg=backend)
        assert np.linalg.norm(robot.tool_position(p[0]) - start.target) < 1e-6
        assert np.linalg.norm(robot.tool_position(p[-1]) - goal.target) < 1e-6
        answers[backend] = p
    np.testing.assert_allclose(answers["ipopt"], answers["al"], atol=1e-3)


# ------------------------------------------------------------ registry, options
def test_unknown_solver_lists_the_available_ones():
    assert {"al", "ipopt"} <= set(available_solvers)
    with pytest.raises(SolverNotFound) as info:
        get_solver("nope")
    message = str(info.value)
    assert "'nope'" in message and "'al'" in message and "'ipopt'" in message
    assert get_backend("ipopt").load().solve is _ipopt_solve


def small_problem(planar3) -> Problem:
    return Problem(
        planar3,
        CollisionWorld(planar3, []),
        Configuration(Q_START),
        Configuration(Q_GOAL),
        PlannerOptions(num_control_points=6),
        with_obstacles=False,
    )


def test_ipopt_options_are_passed_through(planar3):
    problem = small_problem(planar3)
    x0 = np.zeros(problem.num_variables)
    out = solve(problem, x0, **{"ipopt.max_iter": 2})
    assert out.status == "max_iterations" and not out.converged
    assert out.iterations == 2 and out.message == "Maximum_Iterations_Exceeded"
    out = solve(problem, x0, ipopt_options={"max_iter": 1})
    assert out.iterations == 1
    # The dotted form wins over the mapping.
    out = solve(problem, x0, ipopt_options={"max_iter": 1}, **{"ipopt.max_iter": 3})
    assert out.iterations == 3
    with pytest.raises(TypeError, match="inner"):
        solve(problem, x0, inner="newton")
    with pytest.raises(InputError, match="no_such_option"):  # Ipopt rejects it: one line
        solve(problem, x0, **{"ipopt.no_such_option": 1})
    out = solve(problem, x0, max_outer=8)  # the planner's AL warm-start option
    assert out.converged and out.extra["ignored_options"] == ["max_outer"]
    assert out.function_evaluations <= out.extra["callback_calls"]["f"]


def test_deadline_in_the_past_stops_at_once(planar3):
    problem = small_problem(planar3)
    x0 = np.full(problem.num_variables, 10.0)  # outside the bounds: clipped
    t0 = time.perf_counter()
    out = solve(problem, x0, deadline=time.perf_counter() - 1.0)
    assert time.perf_counter() - t0 < 1.0
    assert out.status == "time_limit" and not out.converged
    assert np.all(out.x <= problem.upper)


def test_deadline_stops_a_running_solve(planar, x_near):
    _, problem = planar
    budget = 0.3
    t0 = time.perf_counter()
    # A tolerance it cannot reach: only the deadline stops it.
    out = solve(problem, x_near, t0 + budget, **{"ipopt.tol": 1e-14, "ipopt.max_iter": 100000})
    elapsed = time.perf_counter() - t0
    assert out.status == "time_limit" and out.message == "Maximum_WallTime_Exceeded"
    assert budget <= elapsed < budget + 0.5
    assert out.iterations >= 1 and np.isfinite(out.dual_residual)


# ------------------------------------------------------------ end to end
def test_plan_with_ipopt_finds_a_verified_path(planar):
    scene, _ = planar
    result = plan(scene, solver="ipopt", seed=0)
    assert result.found, result.reason
    assert result.solver == "ipopt"
    assert result.metrics["min_distance"] > 0
    assert max(result.metrics["start_error"], result.metrics["goal_error"]) <= 1e-3
    # Near the monotonic optimum of its own ends, like the AL backend's plan.
    assert result.metrics["path_length"] <= 1.2 * result.metrics["optimal_length"]


def test_copy_free_buffers_give_what_the_dm_interface_gives(planar, x_near):
    """CasADi calls the callbacks through their nonzero buffers (eval_buffer);
    values, Jacobians and the model Hessian equal the DM interface's (eval)."""
    from varplan_pin.solvers.ipopt_ import _Hessian

    _, problem = planar
    evaluator, functions = build(problem)
    x = ca.DM(x_near)
    for name, function in functions.items():
        assert function.has_eval_buffer()
        np.testing.assert_array_equal(function(x).full(), function.eval([x])[0].full())
        jacobian = function.jacobian()  # CasADi's Jacobian: our _Jacobian callback
        through_buffers = jacobian(x, ca.DM(function.size, 1))
        direct = function.jacobian_value(x_near)
        assert through_buffers.sparsity() == direct.sparsity(), name
        np.testing.assert_array_equal(through_buffers.full(), direct.full())
    ng = problem.num_equalities + evaluator.num_g
    lam = np.linspace(0.1, 1.0, ng)
    hess = _Hessian("hess_buffers", evaluator, proximal=2.0)
    args = [x, ca.DM(0, 1), ca.DM(1.5), ca.DM(lam)]
    through_buffers = hess(*args).full()
    hess.last_x = None  # the proximal weight adapts to steps: start both alike
    np.testing.assert_array_equal(through_buffers, hess.eval(args)[0].full())


# ------------------------------------------------------------ model Hessian
def _hessian_at(evaluator, x, lam_f, lam_g):
    from varplan_pin.solvers.ipopt_ import _Hessian

    hess = _Hessian("hess_test", evaluator)
    out = hess(x, ca.DM(0, 1), lam_f, lam_g)
    upper = np.asarray(ca.DM(out).full())
    assert np.allclose(np.tril(upper, -1), 0.0)  # Ipopt's upper triangle only
    return upper + np.triu(upper, 1).T


def test_model_hessian_is_the_newton_model_plus_the_aggregate_covariance(planar, x_near):
    _, problem = planar
    evaluator, _ = build(problem)
    ng = problem.num_equalities + evaluator.num_g
    # Without multipliers: the objective's model, scaled by Ipopt's factor.
    full = _hessian_at(evaluator, x_near, 2.5, np.zeros(ng))
    np.testing.assert_allclose(full, 2.5 * problem.objective_hessian(x_near), rtol=1e-12)
    # End multipliers add the end curvature, obstacle multipliers a PSD term.
    lam = np.zeros(ng)
    lam[: problem.num_equalities] = 0.3
    lam[problem.num_equalities :] = 1.0
    with_ends = problem.objective_hessian(x_near) + problem.equality_curvature(
        x_near, lam[: problem.num_equalities]
    )
    extra = _hessian_at(evaluator, x_near, 1.0, lam) - with_ends
    assert np.abs(extra).max() > 1e-6  # competing pairs: not vacuous
    assert np.linalg.eigvalsh(extra).min() >= -1e-8 * np.abs(extra).max()


def test_aggregate_curvature_matches_differences_of_the_softmax_weights(planar, x_near):
    """``rho`` times the covariance is the derivative of the softmax-weighted gradient
    with the pair gradients held fixed."""
    _, problem = planar
    evaluator, _ = build(problem)
    lam = np.zeros(evaluator.num_g)
    g_raw, jg = problem.inequalities(x_near, gradient=True)
    values = g_raw.reshape(evaluator.num_g, -1)
    s = int(np.argmax((values > values.max(axis=1, keepdims=True) - 3 / evaluator.rho).sum(1)))
    lam[s] = 1.0
    model = evaluator.aggregate_curvature(x_near, lam)
    a = jg.point_grads[s]  # (C, N), held fixed
    b = problem.sample_basis[s]
    n = problem.num_joints

    def weighted_gradient(x):
        q = problem.samples(x)[s]
        v = values[s] + a @ (q - problem.samples(x_near)[s])  # pairs linearised
        w = np.exp(evaluator.rho * (v - v.max()))
        w /= w.sum()
        return np.kron(b, w @ a)

    step = 1e-7
    fd = np.zeros_like(model)
    for i in range(problem.num_variables):
        e = np.zeros(problem.num_variables)
        e[i] = step
        fd[:, i] = (weighted_gradient(x_near + e) - weighted_gradient(x_near - e)) / (2 * step)
    assert np.count_nonzero(np.abs(model) > 1e-3 * np.abs(model).max()) > n  # not vacuous
    np.testing.assert_allclose(model, fd, rtol=1e-4, atol=1e-5 * np.abs(model).max())


def test_model_hessian_settles_the_free_problem_in_a_few_iterations(planar):
    scene, _ = planar
    planner = scene.planner()
    free = planner.problem(scene.start, scene.goal, with_obstacles=False)
    x0 = np.tile(np.full(free.num_joints, 0.3), free.num_control_points)  # a curled arm
    model = solve(free, x0, proximal=0.0)  # the model alone, without step control
    lbfgs = solve(free, x0, hessian="lbfgs")
    assert model.converged and lbfgs.converged
    assert 5 * model.iterations < lbfgs.iterations
    assert model.extra["callback_calls"]["hess"] >= model.iterations


def test_proximal_term_shortens_the_steps_and_keeps_the_solution(planar, x_near):
    """The proximal term is a model term only: Ipopt's first step is shorter
    with it, and the free problem ends at the same minimum (to Ipopt's
    tolerance ``tol=1e-3``: the damped iterates converge more slowly)."""
    scene, problem = planar

    def first_step(proximal):
        out = solve(problem, x_near, proximal=proximal, **{"ipopt.max_iter": 1})
        return float(np.max(np.abs(out.x - x_near)))

    assert first_step(30.0) < 0.5 * first_step(0.0)
    free = scene.planner().problem(scene.start, scene.goal, with_obstacles=False)
    x0 = np.tile(np.full(free.num_joints, 0.3), free.num_control_points)
    plain, damped = solve(free, x0, proximal=0.0), solve(free, x0)
    assert plain.converged and damped.converged
    assert damped.primal_residual < 1e-6
    assert (
        abs(free.objective(damped.x)[0] - free.objective(plain.x)[0])
        < 0.01 * free.objective(plain.x)[0]
    )


# ------------------------------------------------------------ budgets and warm starts
def test_ipopt_declares_an_iteration_budget_and_warm_starts():
    backend = get_backend("ipopt")
    assert backend.budget_unit == "iterations" and backend.budget_option == "ipopt.max_iter"
    assert backend.warm_starts
    backend.check_options({"hessian": "lbfgs", "lam_g0": [0.0], "ipopt.max_iter": 5})
    with pytest.raises(InputError):
        backend.check_options({"hessian": "bfgs"})


def test_iteration_budget_stops_a_solve(planar, x_near):
    _, problem = planar
    out = get_backend("ipopt").solve(problem.evaluator(), x_near, **{"ipopt.max_iter": 3})
    assert out.iterations == 3 and out.status == "max_iterations"


@pytest.mark.parametrize("factor", [0.5, 1e6])
def test_a_solve_whose_objective_passes_the_bound_is_abandoned(planar, x_near, factor):
    """``abandon_above``: Ipopt stops once the objective exceeds the factor times
    its start (below 1 at once), and a bound never reached changes nothing."""
    _, problem = planar
    free = get_backend("ipopt").solve(problem.evaluator(), x_near, **{"ipopt.max_iter": 20})
    watched = get_backend("ipopt").solve(
        problem.evaluator(), x_near, abandon_above=factor, **{"ipopt.max_iter": 20}
    )
    if factor < 1:
        assert watched.status == "abandoned" and not watched.converged
        assert watched.iterations <= 1
        assert "times its start" in watched.message
    else:
        assert watched.status == free.status and watched.iterations == free.iterations
        np.testing.assert_allclose(watched.x, free.x, atol=1e-6)  # GJK warm starts differ


def test_warm_start_keeps_the_old_samples_multipliers(planar):
    _, problem = planar
    backend = get_backend("ipopt")
    ne, num_s = problem.num_equalities, len(problem.sample_params)
    rng = np.random.default_rng(0)
    previous = SolverOutput(
        x=np.zeros(problem.num_variables),
        converged=True,
        status="converged",
        extra={"lam_g": rng.uniform(0.1, 1.0, ne + num_s), "lam_x": np.ones(3)},
    )
    params = problem.sample_params
    extra_s = 0.5 * (params[3:6] + params[4:7])
    refined = problem.replaced(sample_params=np.concatenate([params, extra_s]))
    warm = backend.warm_start(problem.evaluator(), refined.evaluator(), previous)
    assert warm["ipopt.warm_start_init_point"] == "yes"
    assert warm["abandon_above"] > 1 and warm["ipopt.mu_strategy"] == "monotone"
    lam = warm["lam_g0"]
    assert lam.size == ne + len(refined.sample_params)
    np.testing.assert_array_equal(lam[:ne], previous.extra["lam_g"][:ne])
    rows = np.searchsorted(refined.sample_params, params)
    np.testing.assert_array_equal(lam[ne:][rows], previous.extra["lam_g"][ne:])
    new = np.setdiff1d(np.arange(len(refined.sample_params)), rows)
    assert new.size == extra_s.size and np.all(lam[ne:][new] == 0.0)
    np.testing.assert_array_equal(warm["lam_x0"], np.ones(3))


def test_solve_records_the_multipliers_a_warm_start_needs(planar, x_near):
    _, problem = planar
    out = get_backend("ipopt").solve(problem.evaluator(), x_near, **{"ipopt.max_iter": 20})
    assert out.extra["lam_g"].shape == (problem.num_equalities + len(problem.sample_params),)
    assert out.extra["lam_x"].shape == (problem.num_variables,)
    resumed = get_backend("ipopt").solve(
        problem.evaluator(),
        out.x,
        lam_g0=out.extra["lam_g"],
        lam_x0=out.extra["lam_x"],
        **{"ipopt.max_iter": 1, "ipopt.warm_start_init_point": "yes"},
    )
    assert resumed.iterations == 1
