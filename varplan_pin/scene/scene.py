"""A scene: a robot, obstacles, a task and planner options, and the one-call plan.

A scene is what a YAML scene file holds (:func:`varplan_pin.scene.load_scene`),
and it can be built in Python too and written out (:meth:`Scene.to_yaml`), so
that the command line can verify, export and show the results planned in it.
Scenes pickle (for :func:`varplan_pin.bench.batch.plan_many` and Dask).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from varplan_pin.constraints import PathConstraint
from varplan_pin.core.errors import InputError
from varplan_pin.core.files import write_text
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import EndCondition
from varplan_pin.geometry.obstacles import Obstacle
from varplan_pin.planning.planner import Planner
from varplan_pin.planning.result import Result
from varplan_pin.robots.robot import Robot


@dataclass
class Scene:
    """Everything a plan needs.

    Attributes:
        name: Scene name.
        robot: The robot.
        obstacles: Fixed obstacles.
        start: Condition at ``s = 0``.
        goal: Condition at ``s = 1``.
        options: Planner options.
        description: Free text (what came from the paper, what was chosen).
        source: File the scene was read from, if any.
        path_constraints: Conditions along the whole path
            (:mod:`varplan_pin.constraints`).
        attached: Payloads fixed to the tool frame, placements in that frame
            (``robot`` already carries them, :meth:`Robot.with_attached`;
            kept for the file form).
    """

    name: str
    robot: Robot
    obstacles: list[Obstacle]
    start: EndCondition
    goal: EndCondition
    options: PlannerOptions = field(default_factory=PlannerOptions)
    description: str = ""
    source: str | None = None
    path_constraints: tuple[PathConstraint, ...] = ()
    attached: tuple[Obstacle, ...] = ()

    def planner(self, options: PlannerOptions | None = None) -> Planner:
        """A :class:`~varplan_pin.planning.Planner` for this robot among these obstacles."""
        return Planner(self.robot, self.obstacles, options or self.options)

    def to_dict(self) -> dict[str, Any]:
        """The scene-file mapping of this scene (see ``docs/scenes.md``).

        Raises:
            InputError: The robot has no file form (built from Pinocchio
                objects without ``urdf=``, or checking its GeometryModel's own
                pairs, which a scene file cannot hold).
        """
        if self.robot.spec is None:
            raise InputError(
                "the robot has no file form; build it with Robot.from_urdf_file, or pass "
                "urdf= (the file the model came from) to Robot.from_pinocchio",
                source=self.name,
                field="robot",
            )
        if self.robot.pair_rule == "model":
            raise InputError(
                "the robot checks its GeometryModel's own collision pairs, which a scene file "
                "cannot hold; build it with Robot.from_pinocchio(..., pairs='all') to write it out",
                source=self.name,
                field="robot",
            )
        defaults = PlannerOptions().to_dict()
        planner = {k: v for k, v in self.options.to_dict().items() if v != defaults[k]}
        data: dict[str, Any] = {"name": self.name}
        if self.description:
            data["description"] = self.description
        data["robot"] = _plain(self.robot.spec)
        if self.attached:
            data["attached"] = [_plain(o.to_dict()) for o in self.attached]
        data["obstacles"] = [_plain(o.to_dict()) for o in self.obstacles]
        data["task"] = {"start": _plain(self.start.to_dict()), "goal": _plain(self.goal.to_dict())}
        if self.path_constraints:
            data["task"]["path_constraints"] = [_plain(c.to_dict()) for c in self.path_constraints]
        if planner:
            data["planner"] = _plain(planner)
        return data

    def to_yaml(self, path: str | Path | None = None) -> str:
        """The scene file of this scene; written to ``path`` if given.

        File paths in it are absolute, so that it loads from anywhere.
        """
        text = yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)
        if path is not None:
            write_text(path, text, "the scene")
        return text

    def replaced(self, **changes: Any) -> Scene:
        return dataclasses.replace(self, **changes)


def _plain(value: Any) -> Any:
    """``value`` with numpy types turned into Python ones (for YAML)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray | np.generic):
        return _plain(value.tolist())
    return value


def plan(
    scene: Scene,
    *,
    options: PlannerOptions | None = None,
    start: EndCondition | None = None,
    goal: EndCondition | None = None,
    initial_control_points: np.ndarray | None = None,
    **overrides: Any,
) -> Result:
    """Plan a verified path for ``scene``: the one-call form of :class:`Planner`.

    Args:
        scene: Robot, obstacles, task and default options.
        options: Options replacing the scene's.
        start: Condition at ``s = 0`` replacing the scene's.
        goal: Condition at ``s = 1`` replacing the scene's.
        initial_control_points: First initial guess (n+1, N), e.g. from a
            sampling-based planner; later restarts use the IK heuristic.
        **overrides: Single options (``seed=1``, ``solver="ipopt"``, ...).

    Returns:
        A :class:`~varplan_pin.planning.Result`; ``found`` is False (with the
        reason) when no verified path was found within ``time_limit`` and
        ``max_restarts``.
    """
    return scene.planner().plan(
        start or scene.start,
        goal or scene.goal,
        options=options,
        initial_control_points=initial_control_points,
        name=scene.name,
        source=scene.source,
        path_constraints=scene.path_constraints,
        **overrides,
    )
