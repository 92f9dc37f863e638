"""Inverse kinematics: reachable targets are reached, within the joint limits."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import dh_robot, planar_chain_dict
from hypothesis import given, settings
from hypothesis import strategies as st

from varplan_pin.ends import Configuration, Pose, Position
from varplan_pin.kinematics.ik import ik_solutions, solve_ik

TOL = 1e-6  # [m] and [rad]


@pytest.fixture(params=["planar8", "panda"])
def robot(request):
    return request.getfixturevalue(request.param)


def nearby(robot, q, rng, scale=0.3):
    return np.clip(q + rng.normal(0.0, scale, q.size), robot.lower, robot.upper)


def rotation_error(a: pin.SE3, b: pin.SE3) -> float:
    return float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)))


def test_reaches_random_reachable_positions(robot):
    rng = np.random.default_rng(0)
    for _ in range(15):
        q_true = robot.random_configuration(rng)
        target = robot.tool_position(q_true)
        # 1e-7: with a joint at its limit the clipped iteration converges only linearly.
        q, ok = solve_ik(robot, Position(target), nearby(robot, q_true, rng), tolerance=1e-7)
        assert ok
        assert np.linalg.norm(robot.tool_position(q) - target) < TOL
        assert robot.within_limits(q, tol=0.0)


def test_restarts_find_solutions_from_random_starts(robot):
    """ik_solutions starts from random configurations, not from a hint."""
    rng = np.random.default_rng(1)
    for _ in range(4):
        target = robot.tool_position(robot.random_configuration(rng))
        found = ik_solutions(robot, Position(target), rng, count=3)
        assert 1 <= len(found) <= 3
        for q in found:
            assert np.linalg.norm(robot.tool_position(q) - target) < TOL
            assert robot.within_limits(q, tol=0.0)
        for a in range(len(found)):
            for b in range(a + 1, len(found)):
                assert np.max(np.abs(found[a] - found[b])) > 1e-3


def test_reaches_random_poses(robot):
    rng = np.random.default_rng(2)
    for _ in range(10):
        q_true = robot.random_configuration(rng)
        target = robot.tool_placement(q_true)
        q, ok = solve_ik(robot, Pose(target), nearby(robot, q_true, rng), tolerance=1e-7)
        assert ok
        reached = robot.tool_placement(q)
        assert np.linalg.norm(reached.translation - target.translation) < TOL
        assert rotation_error(reached, target) < TOL
        assert robot.within_limits(q, tol=0.0)


def test_converged_flag_tells_the_truth(panda):
    """From arbitrary starts IK may fail, but it says so, and stays within limits."""
    rng = np.random.default_rng(3)
    outcomes = []
    for _ in range(30):
        target = panda.tool_position(panda.random_configuration(rng))
        end = Position(target)
        q, ok = solve_ik(panda, end, panda.random_configuration(rng), tolerance=1e-9)
        error = float(np.linalg.norm(end.residual(panda, q)))
        assert ok == (error < 1e-9)
        assert panda.within_limits(q, tol=0.0)
        outcomes.append(ok)
    assert sum(outcomes) >= 20


def test_unreachable_position_is_reported(planar8):
    target = np.array([80.0, 0.0, 0.0])
    q0 = np.full(8, 0.3)
    q, ok = solve_ik(planar8, Position(target), q0)
    assert not ok
    assert planar8.within_limits(q, tol=0.0)
    # It gets close to the best possible (stretched towards the target, 26 short).
    before = np.linalg.norm(planar8.tool_position(q0) - target)
    after = np.linalg.norm(planar8.tool_position(q) - target)
    assert 26.0 - 1e-9 <= after < min(before, 27.0)


def test_out_of_plane_position_is_unreachable_for_planar_arm(planar8):
    q, ok = solve_ik(planar8, Position([30.0, 10.0, 1.0]), np.zeros(8))
    assert not ok
    assert abs(planar8.tool_position(q)[2]) < 1e-12


def test_configuration_end_returns_itself(planar8):
    target = np.linspace(-1.0, 1.0, 8)
    q, ok = solve_ik(planar8, Configuration(target), np.zeros(8))
    assert ok
    np.testing.assert_array_equal(q, target)
    q[0] = 5.0  # a copy: the end condition is not modified
    assert Configuration(target).q[0] == -1.0
    assert ik_solutions(planar8, Configuration(target), np.random.default_rng(0), 5)[
        0
    ].tolist() == (target.tolist())


def test_start_outside_limits_is_clipped(planar3):
    target = planar3.tool_position([0.2, 0.3, -0.4])
    q, ok = solve_ik(planar3, Position(target), np.array([10.0, -10.0, 0.0]))
    assert planar3.within_limits(q, tol=0.0)
    if ok:
        assert np.linalg.norm(planar3.tool_position(q) - target) < TOL


def test_joint_limits_are_respected_when_they_bind():
    """A 2-link arm whose elbow may only bend one way reaches the elbow-up solution."""
    robot = dh_robot(
        {
            "width": 0.1,
            "joints": [{"a": 1.0}, {"a": 1.0, "lower": 0.0, "upper": np.pi}],
        }
    )
    q_true = np.array([-0.4, 1.2])
    target = robot.tool_position(q_true)
    # Start on the forbidden (elbow-down) side, on the far side of the target:
    # the start is clipped to the straight arm and the first steps bend the
    # elbow up. (From a start on the target's other side, such as (0.8, -1.2),
    # the clipped arm swings straight onto the target's direction, a saddle of
    # |h|^2 where the gradient has no elbow component: only rounding noise
    # leaves it, and whether it does differs between the Python and compiled
    # loops.)
    q, ok = solve_ik(robot, Position(target), np.array([-1.2, -0.5]), max_iterations=500)
    assert ok
    assert robot.within_limits(q, tol=0.0)
    np.testing.assert_allclose(q, q_true, atol=1e-6)


def test_single_joint_arm():
    """One revolute joint: the target angle is the atan2 of the target."""
    robot = dh_robot(planar_chain_dict([1.5]))
    angle = 0.7
    target = 1.5 * np.array([np.cos(angle), np.sin(angle), 0.0])
    assert robot.tool_jacobian([0.0]).shape == (6, 1)
    q, ok = solve_ik(robot, Position(target), np.array([0.0]))
    assert ok
    np.testing.assert_allclose(q, [angle], atol=1e-8)
    pose = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, angle), target)
    q, ok = solve_ik(robot, Pose(pose), np.array([0.1]))
    assert ok
    np.testing.assert_allclose(q, [angle], atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), spread=st.floats(0.0, 2.0))
def test_samples_near_a_configuration_stay_within_the_limits(seed, spread):
    """Robot.random_configuration_near: clipped to the limits for any spread, and
    the draw depends only on the generator (same seed, same sample)."""
    robot = dh_robot(planar_chain_dict([1.0, 0.8, 0.6, 0.4]))
    rng = np.random.default_rng(seed)
    centre = robot.random_configuration(rng)
    q = robot.random_configuration_near(centre, np.random.default_rng(seed), spread)
    assert robot.within_limits(q, tol=0.0)
    again = robot.random_configuration_near(centre, np.random.default_rng(seed), spread)
    assert np.array_equal(q, again)


def test_samples_near_a_configuration_scatter_by_the_spread(panda):
    """The offsets have a standard deviation of ``spread`` times each joint's range
    (away from the limits, where clipping does not bite)."""
    rng = np.random.default_rng(0)
    centre = 0.5 * (panda.lower + panda.upper)
    qs = np.array([panda.random_configuration_near(centre, rng, 0.02) for _ in range(4000)])
    ratio = qs.std(axis=0) / (0.02 * (panda.upper - panda.lower))
    assert np.allclose(ratio, 1.0, atol=0.05)
    assert np.allclose(qs.mean(axis=0), centre, atol=0.01)


def test_ik_solutions_from_starts_around_a_configuration_solve_the_end(panda):
    """``around``: the random starts are drawn near a configuration; what comes back
    still solves the end condition, within the limits."""
    rng = np.random.default_rng(3)
    q_ref = panda.random_configuration(rng)
    end = Pose(panda.tool_placement(q_ref))
    found = ik_solutions(panda, end, rng, count=3, around=q_ref)
    assert found
    for q in found:
        assert np.linalg.norm(end.residual(panda, q)) < TOL
        assert panda.within_limits(q)


class _WithoutBatch:
    """The compiled kinematics without its batched IK (an extension built before it)."""

    def __init__(self, kernel):
        self._kernel = kernel

    def __getattr__(self, name):
        if name == "solve_ik_many":
            raise AttributeError(name)
        return getattr(self._kernel, name)


@pytest.mark.parametrize("options", [{}, {"around": "ref"}, {"near": "ref"}, {"patient": True}])
def test_batched_ik_starts_give_the_solutions_of_one_start_at_a_time(panda, monkeypatch, options):
    """The starts drawn and solved at once give, bit for bit, the solutions (and
    the generator state) of the loop that draws and solves them one by one."""
    from varplan_pin.kinematics import ik
    from varplan_pin.kinematics.kernel import kernel_for

    kernel = kernel_for(panda)
    if getattr(kernel, "solve_ik_many", None) is None:
        pytest.skip("compiled kinematics not built")
    q_ref = panda.random_configuration(np.random.default_rng(7))
    end = Pose(panda.tool_placement(q_ref))
    kwargs = {k: (q_ref if v == "ref" else v) for k, v in options.items()}
    outputs = []
    for patched in (False, True):
        if patched:
            monkeypatch.setattr(ik, "kernel_for", lambda robot: _WithoutBatch(kernel_for(robot)))
        rng = np.random.default_rng(11)
        found = ik.ik_solutions(panda, end, rng, count=4, attempts=4, **kwargs)
        outputs.append(([q.tobytes() for q in found], rng.random()))
    assert outputs[0] == outputs[1]
    assert outputs[0][0]  # some start converged
