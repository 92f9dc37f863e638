"""The compiled kinematics (C++ extension) against Pinocchio's Python calls, and the fallback."""

from __future__ import annotations

import pickle

import numpy as np
import pinocchio as pin
import pytest
from conftest import dh_robot, random_configurations

from varplan_pin.ends import Pose, Position
from varplan_pin.kinematics import kernel as kinematics_kernel
from varplan_pin.kinematics.ik import (
    RANDOM_START_ITERATIONS,
    STALL_ITERATIONS,
    closest_solution,
    solve_ik,
)

needs_extension = pytest.mark.skipif(
    not kinematics_kernel.available(),
    reason="varplan_pin.kinematics._pin_kernels is not built (.ci/run requires it)",
)

# A spatial chain with a prismatic joint: both joint kinds, off-axis offsets.
MIXED_TABLE = {
    "width": 0.08,
    "joints": [
        {"d": 0.3, "alpha": 1.5707963},
        {"a": 0.5},
        {
            "type": "prismatic",
            "theta": 0.3,
            "a": 0.1,
            "alpha": -1.5707963,
            "lower": 0.0,
            "upper": 0.4,
        },
        {"a": 0.4, "alpha": 0.7},
        {"a": 0.3},
    ],
}


def robots(panda):
    return [("panda", panda), ("mixed", dh_robot(MIXED_TABLE))]


@needs_extension
def test_placements_and_jacobians_equal_pinocchio(panda):
    for name, robot in robots(panda):
        kernel = kinematics_kernel.kernel_for(robot)
        model, data = robot.model, robot.model.createData()
        joints = list(range(1, model.njoints))
        qs = random_configurations(robot, 3, 12)
        placements, jacobians = kernel.joint_placements_and_jacobians(qs, joints)
        only = kernel.joint_placements(qs, joints)
        assert placements.shape == (12, len(joints), 4, 4), name
        assert jacobians.shape == (12, 6, model.nv), name
        np.testing.assert_array_equal(only, placements)
        for s, q in enumerate(qs):
            pin.computeJointJacobians(model, data, q)
            for k, j in enumerate(joints):
                # The pin wheel's own library runs both: the same bits.
                np.testing.assert_array_equal(placements[s, k], data.oMi[j].homogeneous)
            np.testing.assert_array_equal(jacobians[s], np.asarray(data.J).reshape(6, model.nv))


@needs_extension
def test_end_residuals_equal_the_python_path(panda, monkeypatch):
    for name, robot in robots(panda):
        qs = random_configurations(robot, 11, 6)
        pose = Pose(robot.tool_placement(qs[0]))
        position = Position(robot.tool_position(qs[1]))
        compiled = [end.residual_and_jacobian(robot, q) for end in (pose, position) for q in qs]
        monkeypatch.setenv(kinematics_kernel.DISABLE_VARIABLE, "1")
        python = [end.residual_and_jacobian(robot, q) for end in (pose, position) for q in qs]
        monkeypatch.delenv(kinematics_kernel.DISABLE_VARIABLE)
        for (r_c, j_c), (r_p, j_p) in zip(compiled, python, strict=True):
            np.testing.assert_allclose(r_c, r_p, rtol=0, atol=1e-14, err_msg=name)
            np.testing.assert_allclose(j_c, j_p, rtol=0, atol=1e-13, err_msg=name)


@needs_extension
def test_residual_jacobians_match_finite_differences(panda):
    rng = np.random.default_rng(4)
    for name, robot in robots(panda):
        q_target, q = random_configurations(robot, 21, 2)
        for end in (Pose(robot.tool_placement(q_target)), Position(robot.tool_position(q_target))):
            _, jac = end.residual_and_jacobian(robot, q)
            direction = rng.normal(size=robot.model.nv)
            step = 1e-6
            plus = end.residual_and_jacobian(robot, q + step * direction)[0]
            minus = end.residual_and_jacobian(robot, q - step * direction)[0]
            np.testing.assert_allclose(
                jac @ direction, (plus - minus) / (2 * step), atol=1e-6, err_msg=name
            )


@needs_extension
def test_compiled_ik_follows_the_python_loop(panda, monkeypatch):
    """Same convergence verdicts, same solutions to rounding, from 60 random starts."""
    rng = np.random.default_rng(7)
    target = Pose(panda.tool_placement(random_configurations(panda, 8, 1)[0]))
    point = Position(panda.tool_position(random_configurations(panda, 9, 1)[0]))
    starts = random_configurations(panda, 10, 30)
    options = {"max_iterations": RANDOM_START_ITERATIONS, "stall_iterations": STALL_ITERATIONS}
    compiled = [solve_ik(panda, end, q0, **options) for end in (target, point) for q0 in starts]
    monkeypatch.setenv(kinematics_kernel.DISABLE_VARIABLE, "1")
    python = [solve_ik(panda, end, q0, **options) for end in (target, point) for q0 in starts]
    converged = 0
    for (q_c, ok_c), (q_p, ok_p) in zip(compiled, python, strict=True):
        assert ok_c == ok_p
        converged += ok_c
        if ok_c:
            np.testing.assert_allclose(q_c, q_p, atol=1e-9)
            assert panda.within_limits(q_c)
    assert converged >= 10  # the comparison covers converged and failed starts
    # A slide along the self-motion manifold uses the same residuals.
    q0 = next(q for q, ok in compiled[:30] if ok)
    reference = rng.uniform(panda.lower, panda.upper)
    seen = {}

    def first_blocked(label):
        def check(iterates):  # records the slide; blocks it at its 5th iterate
            seen[label] = np.array(iterates)
            return min(4, len(iterates) - 1)

        return check

    slid_python = closest_solution(panda, target, q0, reference)
    blocked_python = closest_solution(
        panda, target, q0, reference, first_blocked=first_blocked("python")
    )
    monkeypatch.delenv(kinematics_kernel.DISABLE_VARIABLE)
    slid = closest_solution(panda, target, q0, reference)
    blocked = closest_solution(panda, target, q0, reference, first_blocked=first_blocked("c++"))
    np.testing.assert_allclose(slid, slid_python, atol=1e-9)
    np.testing.assert_allclose(blocked, blocked_python, atol=1e-9)
    np.testing.assert_allclose(seen["c++"], seen["python"], atol=1e-9)
    assert len(seen["c++"]) > 5
    assert np.linalg.norm(target.residual(panda, slid)) < 1e-9
    assert np.linalg.norm(slid - reference) < np.linalg.norm(blocked - reference)


@needs_extension
def test_unreachable_target_reports_not_converged(planar8):
    far = Position(np.array([100.0, 0.0, 0.0]))
    q, ok = solve_ik(planar8, far, np.zeros(planar8.num_joints), max_iterations=40)
    assert not ok
    assert planar8.within_limits(q)
    # The closest point of a straight arm is the stretched arm toward the target.
    assert abs(np.linalg.norm(planar8.tool_position(q)) - planar8.reach) < 1e-3 * planar8.reach


@needs_extension
def test_bad_kernel_input_raises_clear_errors(panda):
    kernel = kinematics_kernel.kernel_for(panda)
    with pytest.raises(ValueError, match=r"qs must have shape \(S, nq\)"):
        kernel.joint_placements(np.zeros((3, 5)), [1])
    with pytest.raises(IndexError, match="joint out of range"):
        kernel.joint_placements(np.zeros((3, 7)), [99])
    with pytest.raises(IndexError, match="frame out of range"):
        kernel.residual_and_jacobian(1, 10_000, np.eye(4), np.zeros(7))
    with pytest.raises(ValueError, match=r"target must have shape \(4, 4\)"):
        kernel.residual_and_jacobian(1, panda.tool_frame_id, np.eye(3), np.zeros(7))
    with pytest.raises(ValueError, match=r"q0 must have shape \(nq,\)"):
        kernel.solve_ik(
            1,
            panda.tool_frame_id,
            np.eye(4),
            np.zeros(3),
            panda.lower,
            panda.upper,
            1e-9,
            10,
            1e-6,
            -1,
        )


def test_environment_variable_selects_the_python_calls(panda, monkeypatch):
    monkeypatch.setenv(kinematics_kernel.DISABLE_VARIABLE, "1")
    assert not kinematics_kernel.available()
    assert kinematics_kernel.kernel_for(panda) is None
    q = random_configurations(panda, 2, 1)[0]
    r, jac = Pose(panda.tool_placement(q)).residual_and_jacobian(panda, q)
    assert np.abs(r).max() < 1e-12 and jac.shape == (6, 7)


@needs_extension
def test_version_mismatch_falls_back_with_a_warning(monkeypatch):
    monkeypatch.setattr(kinematics_kernel._pin_kernels, "PINOCCHIO_VERSION", "0.0.0")
    monkeypatch.setattr(kinematics_kernel, "_warned", False)
    with pytest.warns(RuntimeWarning, match="built against Pinocchio 0.0.0"):
        assert not kinematics_kernel.available()


@needs_extension
def test_kernel_is_cached_per_robot_and_not_pickled():
    robot = dh_robot(MIXED_TABLE)
    kernel = kinematics_kernel.kernel_for(robot)
    assert kinematics_kernel.kernel_for(robot) is kernel
    copy = pickle.loads(pickle.dumps(robot))
    assert copy.kernel_cache == {}
    assert kinematics_kernel.kernel_for(copy) is not kernel


@needs_extension
def test_jacobian_differences_equal_the_python_loop(panda, monkeypatch):
    for name, robot in robots(panda):
        q_target, q = random_configurations(robot, 31, 2)
        for end in (Pose(robot.tool_placement(q_target)), Position(robot.tool_position(q_target))):
            compiled = end.jacobian_differences(robot, q, 1e-6)
            monkeypatch.setenv(kinematics_kernel.DISABLE_VARIABLE, "1")
            python = end.jacobian_differences(robot, q, 1e-6)
            monkeypatch.delenv(kinematics_kernel.DISABLE_VARIABLE)
            assert compiled.shape == (robot.model.nv, end.size, robot.model.nv), name
            # The same Jacobians at the same shifted points: the same differences.
            np.testing.assert_allclose(compiled, python, rtol=0, atol=1e-15, err_msg=name)
            assert np.abs(compiled).max() > 1e-7  # the Jacobian does change
