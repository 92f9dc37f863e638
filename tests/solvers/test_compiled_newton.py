"""The compiled inner loop of the augmented Lagrangian against its Python form."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from varplan_pin.bench.mbm import get_problem, problem_scene
from varplan_pin.planning.policy import AL_DEFAULTS
from varplan_pin.scene import load_scene
from varplan_pin.solvers import augmented_lagrangian as al
from varplan_pin.transcription.problem import Problem

pytestmark = pytest.mark.skipif(al._newton is None, reason="the _newton extension is not built")


@pytest.fixture(scope="module")
def mbm_problem():
    """An obstacle problem of the benchmark, and a start near its planned path."""
    scene = problem_scene(get_problem("box", 36), "pose")
    planner = scene.planner()
    problem = planner.problem(scene.start, scene.goal)
    problem.near_path = np.asarray(planner.plan(scene.start, scene.goal, seed=0).control_points)
    return problem


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), slope=st.sampled_from([0.0, 0.3, 2.0]))
def test_compiled_objective_is_the_problems(mbm_problem, seed, slope):
    """Value, gradient and Hessian model of the action plus slope deviation, to rounding."""
    problem = mbm_problem
    rng = np.random.default_rng(seed)
    x = rng.uniform(problem.lower, problem.upper)
    terms = {**problem.objective_terms(), "slope_weight": slope}
    objective = al._newton.Objective(**terms)
    f, grad, hess = al._newton.objective_terms(objective, x)
    saved = problem.options.slope_weight
    object.__setattr__(problem.options, "slope_weight", slope)
    problem._memo.clear()
    try:
        f_ref, grad_ref = problem.objective(x)
        hess_ref = problem.objective_hessian(x)
    finally:
        object.__setattr__(problem.options, "slope_weight", saved)
        problem._memo.clear()
    assert f == pytest.approx(f_ref, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(grad, grad_ref, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(hess, hess_ref, rtol=1e-11, atol=1e-11)


def _both(problem, x0, options, monkeypatch):
    """The backend's solve with the compiled loop, then with the Python one."""
    out = []
    for compiled in (al._newton, None):
        monkeypatch.setattr(al, "_newton", compiled)
        problem._memo.clear()
        problem._last_bounds = None
        problem._curvature.clear()
        problem._compiled = None  # the compiled constraints' own reuse and bounds
        problem.world.geometry.build_batch()
        out.append(al.solve(problem.evaluator(), x0, None, **options))
    return out


def test_compiled_loop_takes_the_python_loops_steps_on_a_benchmark_problem(
    mbm_problem, monkeypatch
):
    """Same status and evaluation count, the same control points to rounding."""
    problem = mbm_problem
    bend = np.sin(np.linspace(0.0, np.pi, problem.num_control_points))[:, None]
    x0 = (problem.near_path + 0.2 * bend).ravel()  # pushed into the obstacles and back
    options = dict(AL_DEFAULTS)
    compiled, python = _both(problem, x0, options, monkeypatch)
    assert compiled.status == python.status
    assert compiled.function_evaluations == python.function_evaluations
    assert compiled.iterations == python.iterations
    np.testing.assert_allclose(compiled.x, python.x, atol=1e-6)


def test_compiled_loop_on_a_paper_scene_with_free_ends(monkeypatch):
    """Free ends (end curvature in the Hessian) and the paper's obstacles."""
    scene = load_scene("paper:planar_three_obstacles")
    planner = scene.planner()
    problem = planner.problem(scene.start, scene.goal)
    result = planner.plan(scene.start, scene.goal, seed=0)
    x0 = np.asarray(result.control_points).ravel() + 0.01
    options = dict(AL_DEFAULTS)
    compiled, python = _both(problem, x0, options, monkeypatch)
    assert compiled.status == python.status
    assert compiled.function_evaluations == python.function_evaluations
    np.testing.assert_allclose(compiled.x, python.x, atol=1e-6)


def _compare_constraints(problem, x, weights):
    """The compiled constraints at x against the problem's Python evaluation,
    both from fresh warm starts (EPA's normals depend on them) and no carried bounds."""
    problem.world.geometry.build_batch()
    constraints = problem.compiled_constraints(al._newton)
    assert constraints is not None
    constraints.set_last_bounds(None)
    h, jh, g, hit_s, hit_c, grads = constraints.evaluate(x)
    problem.world.geometry.build_batch()
    problem._memo.clear()
    problem._last_bounds = None
    h_ref, jh_ref = problem.equalities(x, dense=True)
    np.testing.assert_allclose(h, h_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jh, jh_ref, rtol=1e-12, atol=1e-12)
    g_ref, jg_ref = problem.inequalities(x)
    np.testing.assert_allclose(g, g_ref, rtol=1e-9, atol=1e-9)
    if g_ref.size:
        ref_s, ref_c, ref_grads = jg_ref.hits()
        np.testing.assert_array_equal(hit_s, ref_s)
        np.testing.assert_array_equal(hit_c, ref_c)
        # Penetrating pairs' gradients carry EPA's normals, which move by up
        # to ~1e-5 with the samples' last bits (Eigen's product, not numpy's).
        np.testing.assert_allclose(grads, ref_grads, rtol=1e-7, atol=1e-4)
    else:
        assert g.size == 0 and len(hit_s) == 0
    curvature = constraints.curvature(x, weights)
    problem._curvature.clear()
    np.testing.assert_allclose(
        curvature, problem.equality_curvature(x, weights), rtol=1e-9, atol=1e-9
    )


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_compiled_constraints_are_the_problems(mbm_problem, seed):
    """A fixed start, a pose goal and the obstacles' barrier, near the planned path:
    the values, Jacobians, hits and end curvature of the Python problem, to rounding."""
    problem = mbm_problem
    rng = np.random.default_rng(seed)
    x = np.clip(
        problem.near_path.ravel() + rng.normal(0.0, 0.05, problem.num_variables),
        problem.lower,
        problem.upper,
    )
    weights = rng.normal(0.0, 10.0, problem.num_equalities)
    _compare_constraints(problem, x, weights)


@pytest.mark.parametrize(
    ("source", "with_obstacles"),
    [("config", True), ("paper", True), ("paper", False)],
)
def test_compiled_constraints_of_other_ends(source, with_obstacles):
    """Both ends fixed (a configuration goal), position ends with free end
    configurations (a paper scene), and a problem without obstacles."""
    if source == "config":
        scene = problem_scene(get_problem("table_pick", 10), "config")
    else:
        scene = load_scene("paper:staggered_cubes")
    planner = scene.planner()
    result = planner.plan(scene.start, scene.goal, seed=0)
    problem = planner.problem(scene.start, scene.goal)
    if not with_obstacles:
        problem = Problem(
            problem.robot,
            problem.world,
            problem.start,
            problem.goal,
            problem.options,
            with_obstacles=False,
        )
    rng = np.random.default_rng(3)
    x = np.asarray(result.control_points).ravel()
    x = np.clip(x + rng.normal(0.0, 0.02, x.size), problem.lower, problem.upper)
    _compare_constraints(problem, x, rng.normal(0.0, 10.0, problem.num_equalities))


def test_compiled_constraints_follow_a_rebuilt_batch(mbm_problem):
    """A problem held across plans queries the world's current batch (fresh warm starts)."""
    problem = mbm_problem
    first = problem.compiled_constraints(al._newton)
    assert problem.compiled_constraints(al._newton) is first
    problem.world.geometry.build_batch()
    assert problem.compiled_constraints(al._newton) is not first


def test_constraints_without_a_compiled_form_stay_with_python():
    """The paper's measure is asked of the problem (its callbacks)."""
    scene = load_scene("paper:staggered_cubes")
    planner = scene.planner()
    problem = planner.problem(scene.start, scene.goal)
    assert problem.compiled_constraints(al._newton) is not None
    paper = Problem(
        problem.robot,
        problem.world,
        problem.start,
        problem.goal,
        dataclasses.replace(problem.options, measure="paper"),
    )
    assert paper.compiled_constraints(al._newton) is None
