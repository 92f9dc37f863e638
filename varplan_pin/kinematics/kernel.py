"""Compiled kinematics for the hot loops, through the optional C++ extension.

From Python, each Pinocchio call costs more in binding overhead than its
kernel does. Without the extension the optimiser's distance evaluation runs
one ``computeJointJacobians`` per sample and reads every moving joint's
placement one element at a time, and inverse kinematics runs thousands of
Newton steps a plan, each a few Python calls (``benchmarks/micro_bench.py``
compares the two paths). The extension
``varplan_pin.kinematics._pin_kernels`` (built from ``_pin_kernels.cpp`` at install
time, linked to the ``pin`` wheel's own ``libpinocchio_default``) runs the
same Pinocchio algorithms over a batch, or over a whole Newton loop, in one
call. Placements and Jacobians are bit for bit those of the Python calls;
the IK loop agrees with :func:`varplan_pin.kinematics.ik.solve_ik` to rounding (about
1e-14 rad; its 6 x 6 solves are Eigen's Cholesky, not LAPACK's).

The extension is optional: :func:`kernel_for` returns None, and callers keep
their Python path, when it was not built, when it was built against another
Pinocchio version than the one installed, or when the environment variable
``VARPLAN_PURE_PYTHON`` is set to a non-empty value other than ``0`` (the
same switch as :mod:`varplan_pin.geometry.batch_distance`).
"""

from __future__ import annotations

import warnings

import pinocchio as pin  # loads libpinocchio_default.so, which the extension links against

from varplan_pin.core.extensions import DISABLE_VARIABLE, pure_python  # noqa: F401 (re-exported)
from varplan_pin.robots.robot import Robot

try:
    from varplan_pin.kinematics import _pin_kernels
except ImportError:  # not built (no compiler, or no Pinocchio headers, at install time)
    _pin_kernels = None

_warned = False


def available() -> bool:
    """True if the extension is built for the installed Pinocchio and not disabled."""
    global _warned
    if _pin_kernels is None or pure_python():
        return False
    if _pin_kernels.PINOCCHIO_VERSION != pin.__version__:
        if not _warned:
            _warned = True
            warnings.warn(
                f"varplan_pin.kinematics._pin_kernels was built against Pinocchio "
                f"{_pin_kernels.PINOCCHIO_VERSION} but Pinocchio {pin.__version__} is "
                "installed; using the Python calls (reinstall varplan_pin to rebuild it)",
                RuntimeWarning,
                stacklevel=2,
            )
        return False
    return True


def kernel_for(robot: Robot):
    """The compiled kinematics of ``robot``'s model, or None (see :func:`available`).

    Built once per robot (the model goes in by ``saveToString``) and kept in
    ``robot.kernel_cache``. Built again if the
    model's frame count changed (a frame added after the first use).

    Returns:
        An object with ``joint_placements(qs, joints)`` -> (S, M, 4, 4),
        ``joint_placements_and_jacobians(qs, joints)`` -> ((S, M, 4, 4),
        (S, 6, nv)) (``data.J`` after ``computeJointJacobians``),
        ``residual_and_jacobian(kind, frame, target, q)``,
        ``jacobian_differences(kind, frame, target, q, step)``,
        ``slide(kind, frame, target, q0, reference, lower, upper, max_step,
        max_iterations)`` -> iterates (K, nq) and ``solve_ik(kind, frame,
        target, q0, lower, upper, tolerance, max_iterations, damping,
        stall_iterations)`` -> ``(q, converged, iterations)``. ``kind`` 0 is
        a position target (3,), 1 a pose target (4, 4) (see
        ``EndCondition.kernel_target``); ``stall_iterations`` < 0 never
        gives up early.
    """
    # The hot path (residuals call this at every evaluation): the switch and
    # the cached kernel; the version check of available() only when a kernel
    # is built.
    if _pin_kernels is None or pure_python():
        return None
    cache = robot.kernel_cache
    kernel = cache.get("kinematics")
    if kernel is not None and kernel.nframes == robot.model.nframes:
        return kernel
    if not available():
        return None
    kernel = cache["kinematics"] = _pin_kernels.Kinematics(robot.model.saveToString())
    return kernel
