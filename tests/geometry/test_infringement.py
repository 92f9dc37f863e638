"""Tests of the paper's proximity / infringement measure (varplan_pin.geometry.infringement)."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
import trimesh

from varplan_pin.geometry.infringement import (
    PaperMeasure,
    box_sdf,
    capsule_sdf,
    cylinder_sdf,
    mesh_arrays,
    mesh_sdf,
    points_in_mesh,
    sphere_sdf,
)
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots.dh import chain_from_dict, chain_to_robot


def _placement(xyz, rpy=(0.0, 0.0, 0.0)) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*map(float, rpy)), np.asarray(xyz, dtype=float))


def _robot(lengths, width=1.0):
    return chain_to_robot(
        chain_from_dict({"width": width, "joints": [{"a": float(a)} for a in lengths]})
    )


@pytest.fixture(scope="module")
def two_link():
    return _robot([4.0, 3.0])


@pytest.fixture(scope="module")
def mesh_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes")
    cube = folder / "cube.stl"
    trimesh.creation.box(extents=[2.0, 1.5, 3.0]).export(cube)
    ball = folder / "ball.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=1.2).export(ball)
    return {"cube": cube, "ball": ball}


@pytest.fixture(scope="module")
def cluttered(mesh_files):
    """A 3-link planar chain (self-collision pair link1-link3) among five shapes."""
    robot = _robot([4.0, 3.0, 3.0])
    obstacles = [
        Obstacle("sphere", "sphere", {"radius": 1.2}, _placement([5.0, 3.0, 0.0])),
        Obstacle("box", "box", {"size": [2.0, 1.5, 3.0]}, _placement([-4, 3, 0], [0.3, 0.2, 0.5])),
        Obstacle(
            "cyl", "cylinder", {"radius": 0.8, "length": 3.0}, _placement([0, -5, 0], [1.2, 0, 0])
        ),
        Obstacle(
            "cap", "capsule", {"radius": 0.6, "length": 2.0}, _placement([-5, -3, 0.2], [0, 1.4, 0])
        ),
        Obstacle("ball", "mesh", {"file": str(mesh_files["ball"])}, _placement([6.0, -3.0, 0.0])),
    ]
    world = CollisionWorld(robot, obstacles)
    return world, PaperMeasure(world)


# ------------------------------------------------------------ free branch
def test_free_value_and_gradient_by_hand(two_link):
    # Link 1 spans x in [0, 4], link 2 x in [4, 7], both |y|, |z| <= 0.5 at q = 0.
    sphere = Obstacle("s", "sphere", {"radius": 1.0}, _placement([2.0, 4.0, 0.0]))
    world = CollisionWorld(two_link, [sphere])
    measure = PaperMeasure(world)
    ds1 = 4.0 - 0.5 - 1.0  # above link 1's top face
    corner = np.array([4.0, 0.5])  # link 2's nearest edge
    offset = np.array([2.0, 4.0]) - corner
    ds2 = np.linalg.norm(offset) - 1.0
    values, grads = measure.values_and_gradients(np.zeros((1, 2)))
    assert values[0] == pytest.approx(ds1 / 4.0 + ds2 / 3.0, abs=1e-7)
    # d(ds)/dq = -n . v(point): link 1's face centre (2, 0.5) moves at (-0.5, 2)
    # per rad of q1; link 2's corner at (-0.5, 4) per q1 and (-0.5, 0) per q2.
    n = offset / np.linalg.norm(offset)
    expected = np.array(
        [-2.0 / 4.0 - n @ [-0.5, 4.0] / 3.0, -(n @ [-0.5, 0.0]) / 3.0],
    )
    np.testing.assert_allclose(grads[0], expected, atol=1e-6)
    assert measure.value(np.zeros(2)) == pytest.approx(values[0])


# ------------------------------------------------------- collision branch
def test_half_inside_box_gives_cube_root_of_half():
    robot = _robot([4.0])  # one link, x in [0, 4]
    big = Obstacle("big", "box", {"size": [10.0, 10.0, 10.0]}, _placement([7.0, 0.0, 0.0]))
    world = CollisionWorld(robot, [big])  # face at x = 2: half the link inside
    measure = PaperMeasure(world)
    q = np.zeros(1)
    assert measure.infringement_fractions(q)[0] == pytest.approx(0.5, abs=1e-12)
    # The regularised cube root is within 1.1 cbrt(eps) = 0.011 of cbrt.
    assert measure.value(q) == pytest.approx(-np.cbrt(0.5), abs=0.011)
    # Face off the lattice (x = 2.25): the n/8 rule interpolates linearly
    # along the axis, so the count is exact, with the hard count (band 0) too.
    shifted = CollisionWorld(robot, [Obstacle("big", "box", big.params, _placement([7.25, 0, 0]))])
    for band in (1.0, 0.0):
        fraction = PaperMeasure(shifted, band=band).infringement_fractions(q)[0]
        assert fraction == pytest.approx((4.0 - 2.25) / 4.0, abs=1e-12)


def test_fully_inside_counts_minus_one_per_link(two_link):
    big = Obstacle("big", "box", {"size": [20.0, 10.0, 10.0]}, _placement([3.5, 0.0, 0.0]))
    measure = PaperMeasure(CollisionWorld(two_link, [big]))
    qs = np.array([[0.0, 0.0], [0.3, -0.4]])
    values, grads = measure.values_and_gradients(qs)
    np.testing.assert_allclose(values, -2.0, atol=1e-12)
    np.testing.assert_allclose(grads, 0.0, atol=1e-12)  # deep inside: flat


def _paper_count(measure: PaperMeasure, q: np.ndarray, inside) -> np.ndarray:
    """Independent n/8 count: enumerate each link's cells and their 8 vertices."""
    model, data = measure.world.model, measure.world.model.createData()
    geom_data = pin.GeometryData(measure.world.exact_model)
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, measure.world.exact_model, geom_data)
    out = []
    for j in range(measure.num_links):
        half = measure.box_halves[j]
        counts = np.array([measure.transverse_cells] * 3)
        counts[np.argmax(half)] = measure.axial_cells
        edge = 2 * half / counts
        total = 0.0
        for cell in np.ndindex(*counts):
            corners = np.array([-half + edge * (np.array(cell) + c) for c in np.ndindex(2, 2, 2)])
            oMg = geom_data.oMg[j]
            world_corners = corners @ oMg.rotation.T + oMg.translation
            total += inside(world_corners).sum() / 8.0
        out.append(total / counts.prod())
    return np.array(out)


def test_hard_count_matches_explicit_cells_and_soft_converges(two_link):
    centre, radius = np.array([4.5, 1.3, 0.2]), 1.4
    sphere = Obstacle("s", "sphere", {"radius": radius}, _placement(centre))
    world = CollisionWorld(two_link, [sphere])
    rng = np.random.default_rng(3)
    checked = 0
    for q in rng.uniform(-0.6, 0.6, size=(6, 2)):
        hard = PaperMeasure(world, band=0.0).infringement_fractions(q)
        expected = _paper_count(
            PaperMeasure(world), q, lambda p: np.linalg.norm(p - centre, axis=1) < radius
        )
        np.testing.assert_allclose(hard, expected, atol=1e-12)
        # The soft count tends to the hard one as the band shrinks.
        soft = PaperMeasure(world, band=1e-6).infringement_fractions(q)
        np.testing.assert_allclose(soft, expected, atol=1e-9)
        checked += int(expected.sum() > 0)
    assert checked >= 3


def test_mesh_obstacle_matches_box_obstacle(two_link, mesh_files):
    placement = _placement([3.0, 0.6, 0.1], [0.2, -0.1, 0.4])
    as_box = Obstacle("o", "box", {"size": [2.0, 1.5, 3.0]}, placement)
    as_mesh = Obstacle("o", "mesh", {"file": str(mesh_files["cube"])}, placement)
    box_measure = PaperMeasure(CollisionWorld(two_link, [as_box]))
    mesh_measure = PaperMeasure(CollisionWorld(two_link, [as_mesh]))
    rng = np.random.default_rng(5)
    for q in rng.uniform(-0.5, 0.5, size=(5, 2)):
        f_box, j_box = box_measure.infringement_fractions(q, gradient=True)
        f_mesh, j_mesh = mesh_measure.infringement_fractions(q, gradient=True)
        np.testing.assert_allclose(f_mesh, f_box, atol=1e-9)
        np.testing.assert_allclose(j_mesh, j_box, atol=1e-7)
    assert box_measure.infringement_fractions(np.zeros(2)).sum() > 0.1


# -------------------------------------------------------------- geometry
def test_winding_number_agrees_with_trimesh(mesh_files):
    rng = np.random.default_rng(7)
    for name in ("cube", "ball"):
        loaded = coal.MeshLoader().load(str(mesh_files[name]))
        vertices, triangles = mesh_arrays(loaded)
        reference = trimesh.load(str(mesh_files[name]))
        points = rng.uniform(-1.8, 1.8, size=(400, 3))
        # Points on the surface are ambiguous for both tests: keep clear ones.
        clear = np.abs(trimesh.proximity.signed_distance(reference, points)) > 1e-4
        points = points[clear]
        inside = points_in_mesh(points, vertices, triangles)
        np.testing.assert_array_equal(inside, reference.contains(points))
        assert 0.1 < inside.mean() < 0.9


def test_signed_distance_functions_against_closed_forms(mesh_files):
    rng = np.random.default_rng(11)
    p = rng.uniform(-2.5, 2.5, size=(300, 3))
    half = np.array([1.0, 0.75, 1.5])
    loaded = coal.MeshLoader().load(str(mesh_files["cube"]))
    d_box, g_box = box_sdf(p, half)
    d_mesh, g_mesh = mesh_sdf(p, *mesh_arrays(loaded))
    np.testing.assert_allclose(d_mesh, d_box, atol=1e-9)
    # Gradients agree except on the box's interior medial planes (ties).
    q = np.sort(np.abs(p) - half, axis=1)
    unambiguous = (d_box > 0) | (q[:, 2] - q[:, 1] > 1e-6)
    np.testing.assert_allclose(g_mesh[unambiguous], g_box[unambiguous], atol=1e-9)
    # The other SDFs against central finite differences of themselves.
    for sdf, args in ((sphere_sdf, (1.1,)), (cylinder_sdf, (0.8, 1.2)), (capsule_sdf, (0.6, 1.0))):
        value, grad = sdf(p, *args)
        step = 1e-6
        for k in range(3):
            e = np.zeros(3)
            e[k] = step
            fd = (sdf(p + e, *args)[0] - sdf(p - e, *args)[0]) / (2 * step)
            smooth = np.abs(fd - grad[:, k]) < 1e-5
            assert smooth.mean() > 0.97  # only medial-axis points may differ
        np.testing.assert_allclose(np.linalg.norm(grad, axis=1), 1.0, atol=1e-12)
    assert sphere_sdf(np.array([[0.0, 0.0, 2.0]]), 1.1)[0][0] == pytest.approx(0.9)
    assert cylinder_sdf(np.array([[0.0, 0.0, 0.0]]), 0.8, 1.2)[0][0] == pytest.approx(-0.8)
    assert capsule_sdf(np.array([[0.0, 0.0, 2.6]]), 0.6, 1.0)[0][0] == pytest.approx(1.0)


# -------------------------------------------------------------- gradients
def _check_gradients(measure, qs, step, rtol, atol, colliding):
    """Compare with central differences; skip points where a kink is in reach.

    A kink (switch of the closest feature, of the maximising body, or of the
    branch) shows up as central differences with steps h and 2h that
    disagree; such points say nothing about the gradient and are skipped.
    """
    values, grads = measure.values_and_gradients(qs)
    checked, nonzero = 0, 0
    n = qs.shape[1]
    for q, d, g in zip(qs, values, grads, strict=True):
        if (d <= 0) != colliding:
            continue
        offsets = np.concatenate([np.eye(n) * step, np.eye(n) * 2 * step])
        around, _ = measure.values_and_gradients(
            np.concatenate([q + offsets, q - offsets]), gradient=False
        )
        if np.any((around <= 0) != colliding):
            continue  # a branch switch within reach
        plus, minus = around[: 2 * n], around[2 * n :]
        fd = (plus - minus) / (2 * np.repeat([step, 2 * step], n))
        fd1, fd2 = fd[:n], fd[n:]
        if np.any(np.abs(fd1 - fd2) > atol + rtol * np.abs(fd1)):
            continue
        np.testing.assert_allclose(g, fd1, rtol=rtol, atol=atol)
        checked += 1
        nonzero += int(np.linalg.norm(g) > 1e-3)
    return checked, nonzero


def _configurations(world, rng, count, colliding):
    qs = rng.uniform(-np.pi, np.pi, size=(40 * count, world.model.nq))
    keep = [q for q in qs if world.in_collision(q) == colliding]
    return np.array(keep[:count])


def test_gradients_match_finite_differences_free(cluttered):
    world, measure = cluttered
    qs = _configurations(world, np.random.default_rng(21), 12, colliding=False)
    checked, nonzero = _check_gradients(measure, qs, 1e-4, 1e-3, 1e-4, colliding=False)
    assert checked >= 8 and nonzero >= 8


def test_gradients_match_finite_differences_colliding(cluttered):
    world, measure = cluttered
    qs = _configurations(world, np.random.default_rng(22), 24, colliding=True)
    # The smoothed volume is piecewise C^1 with slopes up to ~1.5 / h per
    # vertex and the regularised cube root steepens it near 0: a relative
    # tolerance, the step small against the band (h = 0.375 to 0.5 m here).
    checked, nonzero = _check_gradients(measure, qs, 1e-6, 1e-4, 1e-5, colliding=True)
    assert checked >= 10 and nonzero >= 8


def test_self_collision_gradient():
    robot = _robot([4.0, 3.0, 3.0])
    world = CollisionWorld(robot, [])
    assert [p.self_collision for p in world.pair_info] == [True]  # link1-link3 only
    measure = PaperMeasure(world)
    rng = np.random.default_rng(23)
    # Folded back: link 3 lies across link 1.
    qs = np.column_stack(
        [rng.uniform(-1, 1, 30), rng.uniform(2.3, 2.9, 30), rng.uniform(1.5, 2.9, 30)]
    )
    qs = np.array([q for q in qs if world.in_collision(q)])
    assert len(qs) >= 5
    checked, nonzero = _check_gradients(measure, qs, 1e-6, 1e-4, 1e-5, colliding=True)
    assert checked >= 4 and nonzero >= 3
    # Joint 1 moves both links rigidly: nothing changes.
    _, grads = measure.values_and_gradients(qs)
    np.testing.assert_allclose(grads[:, 0], 0.0, atol=1e-9)


# ------------------------------------------------------------------- sign
def test_sign_matches_collision_check(cluttered):
    world, measure = cluttered
    qs = np.random.default_rng(31).uniform(-np.pi, np.pi, size=(150, world.model.nq))
    values, _ = measure.values_and_gradients(qs, gradient=False)
    colliding = np.array([world.in_collision(q) for q in qs])
    np.testing.assert_array_equal(values > 0, ~colliding)
    assert 10 <= colliding.sum() <= 140
    assert np.all(values[colliding] < 0)  # here no collision escapes the lattice


def test_depth_weight_makes_shallow_collisions_negative(two_link):
    # A small sphere pokes 2 cm into link 1's top face between lattice
    # vertices: no vertex is near it, so the paper's measure is 0 there.
    sphere = Obstacle("s", "sphere", {"radius": 0.05}, _placement([2.25, 0.53, 0.0]))
    world = CollisionWorld(two_link, [sphere])
    assert world.in_collision(np.zeros(2))
    q = np.zeros(2)
    assert PaperMeasure(world).value(q) == 0.0
    weighted = PaperMeasure(world, depth_weight=1.0)
    value, grad = weighted.values_and_gradients(q[None])
    assert value[0] == pytest.approx(-0.02 / 4.0, abs=1e-6)
    assert grad[0, 0] < 0  # rotating link 1 up pushes it further in
