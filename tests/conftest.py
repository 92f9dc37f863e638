"""Shared fixtures and helpers: robots, scenes and hand-written kinematics.

Robots are expensive to build (URDF -> Pinocchio -> Coal), so they are session
scoped and must not be mutated by tests.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import settings

from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.robots.dh import chain_from_dict, chain_to_robot, load_dh_file
from varplan_pin.robots.example_robots import load_example_robot
from varplan_pin.scene import load_scene

# CI draws the same examples on every run (a landing must not depend on
# which random examples a run drew); locally the examples vary, to find new
# failures. `.ci/run` sets HYPOTHESIS_PROFILE=ci.
settings.register_profile("ci", derandomize=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
ROBOTS = ROOT / "robots"
PLANAR_SCENE = SCENES / "planar_three_obstacles.yaml"
PLANAR8 = ROBOTS / "planar8.yaml"


# ------------------------------------------------------------------ helpers
def planar_chain_dict(lengths, width=0.1, **extra) -> dict:
    """A DH table of a planar arm (all z axes parallel) with the given link lengths."""
    return {"width": width, "joints": [{"a": float(a)} for a in lengths], **extra}


def dh_robot(table: dict):
    """Build a robot from a DH table mapping."""
    return chain_to_robot(chain_from_dict(table))


def sphere(name: str, radius: float, xyz) -> Obstacle:
    return Obstacle(name, "sphere", {"radius": radius}, pin.SE3(np.eye(3), np.asarray(xyz, float)))


def box(name: str, size, xyz, rpy=(0.0, 0.0, 0.0)) -> Obstacle:
    return Obstacle(
        name,
        "box",
        {"size": list(size)},
        pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, float)),
    )


def cylinder(name: str, radius: float, length: float, xyz, rpy=(0.0, 0.0, 0.0)) -> Obstacle:
    return Obstacle(
        name,
        "cylinder",
        {"radius": radius, "length": length},
        pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, float)),
    )


def trimesh_reference(path, scale=(1.0, 1.0, 1.0), unit: float = 1.0) -> dict:
    """A mesh file read by trimesh alone, as numbers to compare with the planner's reading.

    trimesh's own loader (its DAE code too, which ignores ``<unit>``: pass
    ``unit``), scaled, vertices merged (normals and texture coordinates
    ignored), unused vertices dropped.
    """
    import trimesh

    mesh = trimesh.load(str(path), force="mesh")
    mesh.apply_transform(np.diag([*(unit * np.asarray(scale, dtype=float)), 1.0]))
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.remove_unreferenced_vertices()
    return trimesh_numbers(mesh)


def trimesh_numbers(mesh) -> dict:
    """Faces, vertices, area, volume and bounds of a trimesh mesh (trimesh's formulas)."""
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat mesh's centre of mass
        volume = float(mesh.volume)
    return {
        "faces": len(mesh.faces),
        "vertices": len(mesh.vertices),
        "area": float(mesh.area),
        "volume": volume,
        "bounds": np.asarray(mesh.bounds, dtype=float),
    }


def bvh_numbers(bvh) -> dict:
    """:func:`trimesh_numbers` of a Coal BVH, through trimesh (vertices merged the same way)."""
    import trimesh

    from varplan_pin.core.meshes import bvh_arrays

    vertices, triangles = bvh_arrays(bvh)
    mesh = trimesh.Trimesh(vertices, triangles, process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.remove_unreferenced_vertices()
    return trimesh_numbers(mesh)


def numbers_disagree(ours: dict, reference: dict, rtol: float = 1e-3) -> list[str]:
    """Where two :func:`trimesh_numbers` differ by more than ``rtol`` (0.1 %), as text."""
    extent = max(float(np.max(reference["bounds"][1] - reference["bounds"][0])), 1e-12)
    box_volume = float(np.prod(reference["bounds"][1] - reference["bounds"][0]))
    differences = []
    for key in ("faces", "vertices", "area"):
        if abs(ours[key] - reference[key]) > rtol * max(abs(reference[key]), 1e-300):
            differences.append(f"{key} {ours[key]} vs {reference[key]}")
    volume_scale = max(abs(reference["volume"]), rtol * box_volume, 1e-300)
    if abs(ours["volume"] - reference["volume"]) > rtol * volume_scale:
        differences.append(f"volume {ours['volume']} vs {reference['volume']}")
    gap = float(np.max(np.abs(ours["bounds"] - reference["bounds"])))
    if gap > rtol * extent:
        differences.append(f"bounds off by {gap}")
    return differences


# A spatial 5-DOF chain (thin box links) among a sphere, a tilted box and a tilted cylinder.
SPATIAL_TABLE = {
    "width": 0.1,
    "joints": [
        {"a": 0.0, "d": 0.5, "alpha": np.pi / 2},
        {"a": 0.6, "alpha": 0.0},
        {"a": 0.5, "alpha": np.pi / 2, "d": 0.1},
        {"a": 0.0, "d": 0.4, "alpha": -np.pi / 2},
        {"a": 0.3},
    ],
}


def spatial_obstacles() -> list[Obstacle]:
    return [
        sphere("ball", 0.2, [0.6, 0.3, 0.6]),
        box("crate", [0.3, 0.4, 0.2], [0.2, -0.6, 0.5], rpy=(0.3, 0.2, 0.1)),
        cylinder("pole", 0.1, 0.8, [-0.5, 0.2, 0.4], rpy=(1.0, 0.0, 0.4)),
    ]


def pair_index(world: CollisionWorld, a: str, b: str) -> int:
    """Index of the pair named (a, b) in either order."""
    for k, info in enumerate(world.pair_info):
        if {info.name_a, info.name_b} == {a, b}:
            return k
    raise KeyError((a, b))


def dh_transform(theta, d, a, alpha) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha), written out in full."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_frames(rows, q, base=None) -> list[np.ndarray]:
    """World transforms of DH frames 0..n for rows of dicts (type, a, alpha, d, theta)."""
    frames = [np.eye(4) if base is None else np.asarray(base, float)]
    for row, qj in zip(rows, q, strict=True):
        theta, d = row.get("theta", 0.0), row.get("d", 0.0)
        if row.get("type", "revolute") == "revolute":
            theta = theta + qj
        else:
            d = d + qj
        frames.append(frames[-1] @ dh_transform(theta, d, row.get("a", 0.0), row.get("alpha", 0.0)))
    return frames


def random_configurations(robot, seed: int, count: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([robot.random_configuration(rng) for _ in range(count)])


# ----------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def planar8():
    """The paper's planar 8-link arm (robots/planar8.yaml)."""
    return chain_to_robot(load_dh_file(PLANAR8))


@pytest.fixture(scope="session")
def planar3():
    """A small planar 3-link arm, link lengths 1.0, 0.8, 0.6, width 0.1."""
    return dh_robot(planar_chain_dict([1.0, 0.8, 0.6]))


@pytest.fixture(scope="session")
def panda():
    return load_example_robot("panda")


@pytest.fixture(scope="session")
def planar_scene():
    return load_scene(PLANAR_SCENE)
