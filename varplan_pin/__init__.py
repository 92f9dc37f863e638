"""varplan_pin: direct variational path planning for redundant manipulators.

The method of Shukla, Singla, Wahi and Dasgupta (RAS 61, 2013) on Pinocchio
(kinematics) and Coal (collision and distance)::

    import varplan_pin as vp

    scene = vp.load_scene("paper:planar_three_obstacles")
    result = vp.plan(scene, seed=0)
    print(result.found, result.metrics.path_length)

or, from Pinocchio objects, built once and planned in many times::

    robot = vp.Robot.from_pinocchio(model, collision_model, tool_frame="panda_hand")
    planner = vp.Planner(robot, [vp.Obstacle.box("table", [1, 1, 0.05], placement)])
    result = planner.plan(vp.Configuration(q0), vp.Pose(goal), seed=0)

Everything else is imported from its subpackage: ``varplan_pin.robots``,
``.kinematics``, ``.ends``, ``.geometry``, ``.transcription``, ``.solvers``,
``.planning``, ``.trajectory``, ``.scene``, ``.viz``, ``.bench``.
"""

from typing import TYPE_CHECKING

# The public names load on first use (PEP 562), so that `varplan --help` and
# tools that only need a submodule do not pay for Pinocchio and Coal.
_PUBLIC = {
    "InputError": "varplan_pin.core.errors",
    "OutputError": "varplan_pin.core.errors",
    "SolverNotFound": "varplan_pin.core.errors",
    "VarplanError": "varplan_pin.core.errors",
    "PlannerOptions": "varplan_pin.core.options",
    "Configuration": "varplan_pin.ends",
    "EndCondition": "varplan_pin.ends",
    "Pose": "varplan_pin.ends",
    "Position": "varplan_pin.ends",
    "Obstacle": "varplan_pin.geometry.obstacles",
    "Planner": "varplan_pin.planning.planner",
    "Result": "varplan_pin.planning.result",
    "Robot": "varplan_pin.robots.robot",
    "Scene": "varplan_pin.scene",
    "load_scene": "varplan_pin.scene",
    "plan": "varplan_pin.scene",
}

if TYPE_CHECKING:
    from varplan_pin.core.errors import InputError, OutputError, SolverNotFound, VarplanError
    from varplan_pin.core.options import PlannerOptions
    from varplan_pin.ends import Configuration, EndCondition, Pose, Position
    from varplan_pin.geometry.obstacles import Obstacle
    from varplan_pin.planning.planner import Planner
    from varplan_pin.planning.result import Result
    from varplan_pin.robots.robot import Robot
    from varplan_pin.scene import Scene, load_scene, plan


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'varplan_pin' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))


__version__ = "0.2.0"

__all__ = [
    "Configuration",
    "EndCondition",
    "InputError",
    "Obstacle",
    "OutputError",
    "Planner",
    "PlannerOptions",
    "Pose",
    "Position",
    "Result",
    "Robot",
    "Scene",
    "SolverNotFound",
    "VarplanError",
    "load_scene",
    "plan",
]
