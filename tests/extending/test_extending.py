"""Extension points used from outside the package, as docs/extending.md shows.

A toy end condition (the tool's x coordinate only, one equation) and a toy
solver backend (the augmented Lagrangian behind a new name, recording its
calls) are defined here, registered, and planned with; the planner, scene
files and result files take them with no change to the package.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import PLANAR_SCENE

from varplan_pin import InputError, Planner, Position, load_scene
from varplan_pin.ends import END_CONDITIONS, EndCondition, end_from_dict, register_end
from varplan_pin.scene import scene_from_dict
from varplan_pin.solvers import BACKENDS, Backend, OptionSpec, register_backend


@dataclass(frozen=True)
class ToolX(EndCondition):
    """The tool point on the plane ``x = value`` [m]; y, z and the configuration free."""

    value: float
    key = "tool_x"

    @property
    def size(self) -> int:
        return 1

    def residual(self, robot, q):
        return robot.tool_position(q)[:1] - self.value

    def jacobian(self, robot, q):
        return robot.tool_jacobian(q)[:1]

    def target_position(self, robot):
        return np.array([self.value, np.nan, np.nan])

    def position_error(self, robot, q):
        return self.error(robot, q)

    def residual_scale(self, length_scale):
        return np.full(1, 1.0 / length_scale)

    def to_value(self):
        return self.value

    @classmethod
    def from_value(cls, reader, value, where, robot):
        return cls(reader.number(value, where))


CALLS: list[dict[str, Any]] = []


def solve(evaluator, x0, deadline=None, *, budget=None, **options):
    """The toy backend: the augmented Lagrangian, with every call recorded."""
    from varplan_pin.solvers.augmented_lagrangian import solve as al_solve

    tag = options.pop("tag", "")
    CALLS.append({"tag": tag, "options": dict(options), "budget": budget})
    return al_solve(evaluator, x0, deadline, budget=budget, **options)


@pytest.fixture(scope="module")
def registered():
    register_end(ToolX)
    register_backend(
        Backend(
            name="toy",
            module=__name__,
            description="the augmented Lagrangian under another name",
            options={"tag": OptionSpec("str"), "max_outer": OptionSpec("int", positive=True)},
        )
    )
    yield
    END_CONDITIONS.pop("tool_x", None)
    BACKENDS.pop("toy", None)


@pytest.fixture(scope="module")
def planar():
    return load_scene(PLANAR_SCENE)


def test_a_new_end_condition_plans_and_holds(registered, planar):
    planner = Planner(planar.robot, planar.obstacles, planar.options)
    result = planner.plan(planar.start, ToolX(30.0), seed=0)
    assert result.found, result.reason
    x_end = planar.robot.tool_position(result.control_points[-1])[0]
    assert abs(x_end - 30.0) <= planar.options.end_tolerance


def test_a_new_end_condition_has_a_data_form(registered, planar):
    assert end_from_dict(ToolX(2.5).to_dict()) == ToolX(2.5)
    data = yaml.safe_load(PLANAR_SCENE.read_text())
    data["task"]["goal"] = {"tool_x": 30}
    scene = scene_from_dict(data, source="toy.yaml", base=PLANAR_SCENE.parent)
    assert scene.goal == ToolX(30.0)
    data["task"]["goal"] = {"tool_x": "far"}
    with pytest.raises(InputError, match=r"toy.yaml: task.goal.tool_x: expected a number"):
        scene_from_dict(data, source="toy.yaml", base=PLANAR_SCENE.parent)


def test_a_new_backend_gets_its_options_and_no_foreign_budgets(registered, planar):
    CALLS.clear()
    planner = Planner(planar.robot, planar.obstacles, planar.options)
    options = planar.options.replace(solver="toy", solver_options={"tag": "mine"})
    result = planner.plan(planar.start, planar.goal, options=options, seed=0)
    assert result.found, result.reason
    assert result.solver == "toy"
    assert CALLS and all(call["tag"] == "mine" for call in CALLS)
    # It declares no budget and the planner has no policy for it: no budget, no warm-up options.
    assert all("max_evaluations" not in c["options"] for c in CALLS)
    assert all("max_outer" not in c["options"] for c in CALLS)
    assert all(c["budget"] is None for c in CALLS)


def test_a_new_backends_options_are_checked(registered, planar):
    planner = Planner(planar.robot, planar.obstacles, planar.options)
    for options, message in (
        ({"tagg": "x"}, r"unknown option 'tagg' for the toy backend; did you mean 'tag'\?"),
        ({"max_outer": "many"}, r"solver_options.max_outer: 'many' is invalid"),
    ):
        bad = planar.options.replace(solver="toy", solver_options=options)
        with pytest.raises(InputError, match=message):
            planner.plan(planar.start, planar.goal, options=bad)


def test_the_same_query_with_a_new_kind_of_goal_and_the_old_one(registered, planar):
    # The toy goal contains the scene's goal point: its path is no longer.
    planner = Planner(planar.robot, planar.obstacles, planar.options)
    free = planner.plan(planar.start, ToolX(float(planar.goal.target[0])), seed=0)
    fixed = planner.plan(planar.start, Position(planar.goal.target), seed=0)
    assert free.found and fixed.found
    assert free.metrics.path_length <= fixed.metrics.path_length * 1.05
