"""Time parameterisation (issue 7): limits, path following, rest at the ends, errors.

The planar scene is planned once for the module. The TOPP-RA against scaling
comparison plans all four shipped scenes (about 35 s of planning).
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest
from conftest import SCENES
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from varplan_pin.core.bspline import BSplinePath
from varplan_pin.core.errors import InputError
from varplan_pin.scene import load_scene, plan
from varplan_pin.trajectory.timing import (
    DEFAULT_ACCELERATION_FACTOR,
    STATIC_TOLERANCE,
    PiecewiseConstantAcceleration,
    QuinticScaling,
    Trajectory,
    plot_trajectory,
    time_parameterize,
    trajectory,
)

try:
    import toppra  # noqa: F401

    HAVE_TOPPRA = True
except ImportError:
    HAVE_TOPPRA = False

METHODS = [
    "scale",
    pytest.param("toppra", marks=pytest.mark.skipif(not HAVE_TOPPRA, reason="toppra")),
]
TOL = 1e-6  # relative tolerance on the limits between design grid points
COMPARE_SCENES = ["planar_three_obstacles", "staggered_cubes", "shelves", "bars"]


@pytest.fixture(scope="module")
def planar():
    scene = load_scene(SCENES / "planar_three_obstacles.yaml")
    result = plan(scene, seed=0)
    assert result.found, result.reason
    return scene, result


@pytest.fixture(scope="module")
def trajs(planar):
    scene, result = planar
    methods = ["scale", "toppra"] if HAVE_TOPPRA else ["scale"]
    return {m: time_parameterize(result, scene.robot, method=m) for m in methods}


def dense_times(traj: Trajectory, count: int = 2000) -> np.ndarray:
    return np.linspace(0.0, traj.duration, count)


# --------------------------------------------------------------- behaviour
@pytest.mark.parametrize("method", METHODS)
def test_within_velocity_and_acceleration_limits(trajs, method):
    traj = trajs[method]
    t = dense_times(traj)
    vel, acc = np.abs(traj.velocities(t)), np.abs(traj.accelerations(t))
    assert vel.shape == acc.shape == (2000, 8)
    assert np.all(vel <= traj.max_velocity * (1 + TOL))
    assert np.all(acc <= traj.max_acceleration * (1 + TOL))
    # Not needlessly slow: the worst joint reaches one of its limits.
    usage = max(np.max(vel / traj.max_velocity), np.max(acc / traj.max_acceleration))
    assert usage > 0.99


@pytest.mark.parametrize("method", METHODS)
def test_follows_the_planned_path(planar, trajs, method):
    _, result = planar
    traj = trajs[method]
    t = dense_times(traj)
    s = traj.path_parameter(t)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(s) >= 0.0)
    assert np.all(traj.path_parameter(t, 1) >= 0.0)
    np.testing.assert_allclose(traj.positions(t), result.path(s), rtol=0, atol=1e-14)
    np.testing.assert_allclose(traj.positions(0.0), result.control_points[0], atol=1e-12)
    np.testing.assert_allclose(traj.positions(traj.duration), result.control_points[-1], atol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_starts_and_ends_at_rest(trajs, method):
    traj = trajs[method]
    ends = np.array([0.0, traj.duration])
    np.testing.assert_array_equal(traj.velocities(ends), 0.0)
    np.testing.assert_array_equal(traj.path_parameter(ends, 1), 0.0)
    # ... and stays there outside [0, T].
    outside = np.array([-1.0, traj.duration + 1.0])
    np.testing.assert_array_equal(traj.velocities(outside), 0.0)
    np.testing.assert_array_equal(traj.accelerations(outside), 0.0)
    np.testing.assert_allclose(traj.positions(outside), traj.positions(ends), atol=1e-9)
    if method == "scale":  # the quintic also starts and stops with zero acceleration
        np.testing.assert_allclose(traj.accelerations(ends), 0.0, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_velocities_and_accelerations_are_the_time_derivatives(trajs, method):
    traj = trajs[method]
    h = 1e-6
    t = np.linspace(0.05, 0.95, 37) * traj.duration
    fd_vel = (traj.positions(t + h) - traj.positions(t - h)) / (2 * h)
    np.testing.assert_allclose(fd_vel, traj.velocities(t), atol=1e-6)
    if method == "scale":  # TOPP-RA accelerations jump at grid points
        fd_acc = (traj.velocities(t + h) - traj.velocities(t - h)) / (2 * h)
        np.testing.assert_allclose(fd_acc, traj.accelerations(t), atol=1e-5)


def test_default_limits_come_from_the_robot(planar, trajs):
    scene, _ = planar
    traj = trajs["scale"]
    np.testing.assert_array_equal(traj.max_velocity, scene.robot.model.velocityLimit)
    np.testing.assert_array_equal(traj.max_velocity, 2.0)  # DH robots: 2 rad/s
    np.testing.assert_array_equal(traj.max_acceleration, DEFAULT_ACCELERATION_FACTOR * 2.0)
    assert traj.joint_names == scene.robot.joint_names
    assert traj.method == "scale"
    assert traj.info["limiting"] in ("velocity", "acceleration")
    assert traj.info["joint"] in traj.joint_names


def test_scale_duration_is_the_closed_form(planar):
    """Limits v / c and a / c^2 give exactly c times the duration; lower limits never speed up."""
    scene, result = planar
    base = time_parameterize(result, max_velocity=1.0, max_acceleration=3.0)
    slow = time_parameterize(result, max_velocity=0.5, max_acceleration=0.75)
    assert slow.duration == pytest.approx(2 * base.duration, rel=1e-12)
    per_joint = time_parameterize(result, max_velocity=np.full(8, 1.0), max_acceleration=[3.0] * 8)
    assert per_joint.duration == base.duration
    # Velocity-limited when accelerations are free: the quintic's s_dot peaks at
    # 15 / (8 T) at s = 1/2, so 15/8 |q'(1/2)| <= T <= 15/8 max |q'| (vmax = 1).
    fast = time_parameterize(result, max_velocity=1.0, max_acceleration=1e9)
    assert fast.info["limiting"] == "velocity"
    peak = np.max(np.abs(result.path(np.linspace(0, 1, 20001), 1)))
    mid = np.max(np.abs(result.path(0.5, 1)))
    assert 15 / 8 * mid * (1 - 1e-9) <= fast.duration <= 15 / 8 * peak * (1 + 1e-9)
    vel, _ = fast.limit_usage(20001)
    assert vel.max() == pytest.approx(1.0, abs=1e-6)


def test_sample_at_a_control_rate(trajs):
    traj = trajs["scale"]
    times, q, qd, qdd = traj.sample(100.0)
    n = len(times)
    assert q.shape == qd.shape == qdd.shape == (n, 8)
    assert times[0] == 0.0 and times[-1] == traj.duration
    steps = np.diff(times)
    np.testing.assert_allclose(steps[:-1], 0.01, rtol=1e-9)
    assert 1e-6 < steps[-1] <= 0.01 + 1e-12
    assert n == int(np.ceil(traj.duration * 100 - 1e-4)) + 1
    np.testing.assert_array_equal(q, traj.positions(times))
    np.testing.assert_array_equal(qd[[0, -1]], 0.0)
    # A rate whose period divides the duration: no short last step, no duplicate.
    exact = Trajectory(
        traj.path,
        QuinticScaling(0.5),
        traj.joint_names,
        traj.max_velocity,
        traj.max_acceleration,
        "scale",
    )
    np.testing.assert_allclose(exact.sample_times(10.0), np.arange(6) / 10.0, atol=1e-15)


def test_trajectory_function_for_result(planar, trajs):
    scene, result = planar
    traj = trajectory(result, scene.robot)
    assert traj.duration == trajs["scale"].duration
    with pytest.raises(InputError, match="expected a Result"):
        trajectory(result.path, scene.robot)


def test_bare_path_and_static_path():
    p = np.array([[0.0, 0.0], [0.2, -0.1], [0.8, 0.4], [1.0, 1.0]])
    traj = time_parameterize(BSplinePath(p, 4), max_velocity=[1.0, 2.0])
    assert traj.joint_names == ["joint1", "joint2"]
    np.testing.assert_array_equal(traj.max_acceleration, [2.0, 4.0])
    named = time_parameterize(BSplinePath(p, 4), max_velocity=1.0, joint_names=["a", "b"])
    assert named.joint_names == ["a", "b"]
    still = time_parameterize(BSplinePath(np.ones((5, 2)), 4), max_velocity=1.0)
    assert still.duration == 0.0
    times, q, qd, _ = still.sample(50.0)
    assert times.tolist() == [0.0] and np.all(q == 1.0) and np.all(qd == 0.0)


@settings(max_examples=25, deadline=None)
@given(
    p=arrays(np.float64, (6, 3), elements=st.floats(-2, 2)),
    vmax=arrays(np.float64, 3, elements=st.floats(0.1, 5)),
    factor=st.floats(0.1, 10),
)
def test_scale_meets_limits_on_random_paths(p, vmax, factor):
    path = BSplinePath(p, 4)
    traj = time_parameterize(path, max_velocity=vmax, max_acceleration=factor * vmax)
    if np.ptp(p, axis=0).max() <= STATIC_TOLERANCE:
        assert traj.duration == 0.0
        return
    vel, acc = traj.limit_usage(4001)
    assert np.all(vel <= 1 + TOL) and np.all(acc <= 1 + TOL)
    assert max(vel.max(), acc.max()) > 0.999
    s = traj.path_parameter(dense_times(traj))
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0) and np.all(np.diff(s) >= 0)


def test_piecewise_constant_acceleration_scaling():
    times, s, sd = np.array([0.0, 1.0, 3.0]), np.array([0.0, 0.25, 1.0]), np.array([0.0, 0.5, 0.25])
    # Segment i covers (sd_i + sd_i+1) / 2 * dt_i of s: 0.25 and 0.75.
    scaling = PiecewiseConstantAcceleration(times, s, sd)
    np.testing.assert_allclose(scaling.s_ddot, [0.5, -0.125])
    np.testing.assert_allclose(scaling(times), s, atol=1e-15)
    np.testing.assert_allclose(scaling(times, 1), sd, atol=1e-15)
    assert scaling(0.5) == pytest.approx(0.0625)
    slow = scaling.stretched(2.0)
    assert slow.duration == 6.0
    np.testing.assert_allclose(slow(2 * np.linspace(0, 3, 7)), scaling(np.linspace(0, 3, 7)))


# ------------------------------------------------------------------ TOPP-RA
@pytest.fixture(scope="module")
def compared(planar):
    pytest.importorskip("toppra")
    rows = {}
    for name in COMPARE_SCENES:
        if name == "planar_three_obstacles":
            scene, result = planar
        else:
            scene = load_scene(SCENES / f"{name}.yaml")
            result = plan(scene, seed=0)
        assert result.found, (name, result.reason)
        rows[name] = {
            m: time_parameterize(result, scene.robot, method=m) for m in ("scale", "toppra")
        }
    return rows


@pytest.mark.parametrize("name", COMPARE_SCENES)
def test_toppra_is_no_slower_than_scaling(compared, name):
    scale, topp = compared[name]["scale"], compared[name]["toppra"]
    assert topp.duration <= scale.duration * (1 + 1e-6)
    assert topp.duration > 0
    for traj in (scale, topp):
        vel, acc = traj.limit_usage(2000)
        assert np.all(vel <= 1 + TOL) and np.all(acc <= 1 + TOL), (name, traj.method)
        # Rest at both ends (to rounding: the end derivatives are sums of products).
        ends = traj.velocities(np.array([0.0, traj.duration]))
        np.testing.assert_allclose(ends, 0.0, atol=1e-12)
        s = traj.path_parameter(dense_times(traj))
        assert np.all(np.diff(s) >= 0) and s[-1] == pytest.approx(1.0, abs=1e-12)
    assert topp.info["stretch"] < 1.001  # the grid check barely had to slow it down


# ------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("kwargs", "field", "value"),
    [
        ({"max_velocity": 0.0}, "max_velocity[0]", "0.0"),
        ({"max_velocity": -1.0}, "max_velocity[0]", "-1.0"),
        ({"max_velocity": [1.0] * 7 + [float("nan")]}, "max_velocity[7]", "nan"),
        ({"max_velocity": float("inf")}, "max_velocity[0]", "inf"),
        ({"max_velocity": [1.0, 2.0]}, "max_velocity", "[1.0, 2.0]"),
        ({"max_velocity": "fast"}, "max_velocity", "'fast'"),
        ({"max_acceleration": [1.0] * 3 + [-2.0] + [1.0] * 4}, "max_acceleration[3]", "-2.0"),
        ({"max_acceleration": np.ones((2, 8))}, "max_acceleration", "(2, 8)"),
        ({"method": "fastest"}, "method", "'fastest'"),
        ({"grid_points": 1}, "grid_points", "1"),
    ],
)
def test_bad_arguments_are_named(planar, kwargs, field, value):
    scene, result = planar
    with pytest.raises(InputError) as info:
        time_parameterize(result, scene.robot, **kwargs)
    message = str(info.value)
    assert message.startswith(f"{field}: "), message
    assert value in message


def test_missing_limits_robot_mismatch_and_empty_result(planar, planar3):
    scene, result = planar
    with pytest.raises(InputError, match="max_velocity: no velocity limits"):
        time_parameterize(result)
    with pytest.raises(InputError, match="robot: .* has 3 joints, the path 8"):
        time_parameterize(result, planar3)
    with pytest.raises(InputError, match="result_or_path: expected a Result or a BSplinePath"):
        time_parameterize(result.control_points, scene.robot)
    empty = dataclasses.replace(result, control_points=np.zeros((0, 8)), found=False)
    with pytest.raises(InputError, match="control_points: the result has no path"):
        time_parameterize(empty, scene.robot)


def test_missing_toppra_says_how_to_install(planar, monkeypatch):
    scene, result = planar
    monkeypatch.setitem(sys.modules, "toppra", None)  # makes `import toppra` fail
    with pytest.raises(InputError, match="pip install toppra"):
        time_parameterize(result, scene.robot, method="toppra")
    assert time_parameterize(result, scene.robot).method == "scale"  # scaling needs nothing


def test_rate_must_be_positive(trajs):
    for rate in (0, -10.0, float("nan"), "x"):
        with pytest.raises(InputError, match="rate_hz: "):
            trajs["scale"].sample(rate)


# ------------------------------------------------------------------- figure
def test_plot_trajectory_writes_a_png(trajs, tmp_path):
    out = plot_trajectory(trajs["scale"], tmp_path / "sub" / "one.png", max_velocity=2.0)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    both = plot_trajectory(list(trajs.values()), tmp_path / "both.png", show_acceleration=True)
    assert both.stat().st_size > 10_000
    with pytest.raises(InputError, match="traj: "):
        plot_trajectory([], tmp_path / "none.png")


def test_rounding_level_motion_is_at_rest():
    """Control points a few ulps apart (found by hypothesis) give a path at rest."""
    p = np.full((6, 3), 0.1)
    p[2, 1] = np.nextafter(0.1, 1.0)
    p[4, 0] = np.nextafter(0.1, 0.0)
    traj = time_parameterize(BSplinePath(p, 4), max_velocity=0.109375)
    assert traj.duration == 0.0
