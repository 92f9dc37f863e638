"""MotionBenchMaker's Panda problems (Chamzas et al., RA-L 2022) as scenes.

The problem set is the one VAMP publishes (``resources/panda/problems.tar.bz2``
in KavrakiLab/vamp), converted to one JSON file and shipped gzipped in
``scenes/mbm_panda_problems.json.gz`` (package data); the benchmark's own Panda (URDF,
SRDF, collision meshes; fingers fixed, 7 DoF) is in ``robots/mbm_panda/``.

* 7 families x 100 problems; ``index`` runs from 1 to 100 in each family, as
  in the source. ``table_pick:41`` is marked invalid by the source (its start
  or goal collides) and is skipped by :func:`iter_problems`.
* Every problem has a fixed start configuration and one goal configuration.
  With ``goal="pose"`` the goal is the ``panda_hand`` pose at the goal
  configuration (the planner picks the goal configuration itself); with
  ``goal="config"`` it is the goal configuration. Two task-space variants of
  the pose mode: ``pose_set``, the goal pose or its rotation by pi about the
  hand's z axis (the Panda gripper is symmetric), and ``pose_free_z``, the
  goal position with the hand's z axis along the goal's and the rotation
  about it free.
* Obstacles are boxes (full side lengths) and cylinders (axis along local z,
  centred) in the ``panda_link0`` frame, which is the world frame here.

The visual meshes of the benchmark's Panda are not shipped (9 MB): viewers
draw the collision meshes instead.
"""

from __future__ import annotations

import functools
import gzip
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from varplan_pin import data
from varplan_pin.core.errors import InputError
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Configuration, GoalSet, Pose, Region
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.robots.robot import Robot
from varplan_pin.scene import Scene

PROBLEMS_FILE = data.scene_file("mbm_panda_problems.json.gz")
ROBOT_FOLDER = data.robot_file("mbm_panda")
GOAL_FRAME = "panda_hand"
GOAL_MODES = ("pose", "config", "pose_set", "pose_free_z")
# The benchmark plans with the library's defaults, as a user's scene that
# sets no planner options does (docs/benchmarks.md, "One set of defaults").
MBM_OPTIONS = PlannerOptions()


@dataclass(frozen=True)
class MBMProblem:
    """One benchmark problem.

    Attributes:
        family: Problem family, e.g. ``bookshelf_small``.
        index: Index within the family (1-based, as in the source).
        boxes: ``(name, size [m] (3), position [m] (3), quat_xyzw (4))`` each.
        cylinders: ``(name, radius [m], length [m], position, quat_xyzw)`` each.
        start: Start configuration (7) [rad].
        goal: Goal configuration (7) [rad].
        valid: False if the source marks the problem invalid.
    """

    family: str
    index: int
    boxes: tuple[tuple[str, tuple[float, ...], tuple[float, ...], tuple[float, ...]], ...]
    cylinders: tuple[tuple[str, float, float, tuple[float, ...], tuple[float, ...]], ...]
    start: tuple[float, ...]
    goal: tuple[float, ...]
    valid: bool

    @property
    def name(self) -> str:
        return f"{self.family}:{self.index}"

    def obstacles(self) -> list[Obstacle]:
        """The problem's obstacles in the world (``panda_link0``) frame."""
        out = []
        for name, size, position, quat in self.boxes:
            out.append(Obstacle(name, "box", {"size": list(size)}, _placement(position, quat)))
        for name, radius, length, position, quat in self.cylinders:
            params = {"radius": radius, "length": length}
            out.append(Obstacle(name, "cylinder", params, _placement(position, quat)))
        return out


def _placement(position, quat_xyzw) -> pin.SE3:
    x, y, z, w = quat_xyzw
    rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
    return pin.SE3(rotation, np.asarray(position, dtype=float))


@functools.cache
def load_problems(path: str | None = None) -> dict[str, tuple[MBMProblem, ...]]:
    """All problems by family, read from ``path`` (``.json`` or ``.json.gz``)."""
    file = Path(path) if path else PROBLEMS_FILE
    try:
        opener = gzip.open if file.suffix == ".gz" else open
        with opener(file, "rt") as stream:
            data = json.load(stream)
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read the benchmark problems ({exc})", source=str(file)) from None
    families: dict[str, tuple[MBMProblem, ...]] = {}
    for family, problems in data["problems"].items():
        families[family] = tuple(_problem(family, p) for p in problems)
    return families


def _problem(family: str, p: dict) -> MBMProblem:
    boxes = tuple(
        (b["name"], tuple(b["size"]), tuple(b["position"]), tuple(b["orientation_quat_xyzw"]))
        for b in p["box"]
    )
    cylinders = tuple(
        (
            c["name"],
            float(c["radius"]),
            float(c["length"]),
            tuple(c["position"]),
            tuple(c["orientation_quat_xyzw"]),
        )
        for c in p["cylinder"]
    )
    return MBMProblem(
        family=family,
        index=int(p["index"]),
        boxes=boxes,
        cylinders=cylinders,
        start=tuple(float(v) for v in p["start"][:7]),
        goal=tuple(float(v) for v in p["goals"][0][:7]),
        valid=bool(p["valid"]),
    )


def families() -> list[str]:
    """Names of the problem families."""
    return list(load_problems())


def get_problem(family: str, index: int) -> MBMProblem:
    """One problem; raises :class:`InputError` naming the bad family or index."""
    problems = load_problems()
    if family not in problems:
        raise InputError(
            f"unknown benchmark family {family!r}; available: {sorted(problems)}", field="mbm"
        )
    for problem in problems[family]:
        if problem.index == index:
            return problem
    indices = [p.index for p in problems[family]]
    raise InputError(
        f"no problem {index} in {family!r}; indices run {min(indices)}..{max(indices)}",
        field="mbm",
    )


def parse_spec(spec: str) -> MBMProblem:
    """The problem named ``FAMILY:INDEX`` (e.g. ``bookshelf_small:3``)."""
    family, sep, index = spec.partition(":")
    if not sep or not index.strip().isdigit():
        raise InputError(f"expected FAMILY:INDEX, got {spec!r}", field="mbm")
    return get_problem(family.strip(), int(index))


def iter_problems(
    selected_families: list[str] | None = None, per_family: int | None = None
) -> Iterator[MBMProblem]:
    """Valid problems of the selected families (all by default), the first ``per_family``."""
    problems = load_problems()
    for family in selected_families or list(problems):
        if family not in problems:
            raise InputError(
                f"unknown benchmark family {family!r}; available: {sorted(problems)}",
                field="families",
            )
        valid = [p for p in problems[family] if p.valid]
        yield from valid[:per_family] if per_family is not None else valid


@functools.cache
def mbm_robot() -> Robot:
    """The benchmark's Panda: 7 arm joints, fingers fixed, tool frame ``panda_hand``."""
    urdf = ROBOT_FOLDER / "panda.urdf"
    return Robot.from_urdf_string(
        urdf.read_text(),
        name="mbm_panda",
        tool_frame=GOAL_FRAME,
        package_dirs=[str(ROBOT_FOLDER)],
        srdf_path=ROBOT_FOLDER / "panda.srdf",
        source=str(urdf),
    )


def _default_options(solver: str) -> PlannerOptions:
    return MBM_OPTIONS.replace(solver=solver)


def problem_scene(
    problem: MBMProblem,
    goal: str = "pose",
    options: PlannerOptions | None = None,
    solver: str = "al",
) -> Scene:
    """``problem`` as a scene: fixed start configuration, goal by ``goal`` mode.

    Args:
        problem: The benchmark problem.
        goal: ``"pose"`` (the ``panda_hand`` pose at the goal configuration),
            ``"config"`` (the goal configuration itself), ``"pose_set"`` or
            ``"pose_free_z"`` (see the module doc).
        options: Planner options (by default the library's, with ``solver``).
        solver: Backend of the default options.
    """
    if goal not in GOAL_MODES:
        raise InputError(f"goal mode must be one of {list(GOAL_MODES)}, got {goal!r}", field="goal")
    robot = mbm_robot()
    q_goal = np.array(problem.goal)
    target = robot.tool_placement(q_goal)
    if goal == "pose":
        goal_end = Pose(target)
    elif goal == "pose_set":
        flipped = target * pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, np.pi), np.zeros(3))
        goal_end = GoalSet((Pose(target), Pose(flipped)))
    elif goal == "pose_free_z":
        goal_end = Region(target, orientation="free_axis", axis=(0.0, 0.0, 1.0))
    else:
        goal_end = Configuration(q_goal)
    return Scene(
        name=f"mbm_{problem.family}_{problem.index}_{goal}",
        robot=robot,
        obstacles=problem.obstacles(),
        start=Configuration(np.array(problem.start)),
        goal=goal_end,
        options=options or _default_options(solver),
        description=f"MotionBenchMaker Panda {problem.name}, {goal} goal",
        source=None,
    )
