"""varplan_pin: direct variational path planning for redundant manipulators.

The method of Shukla, Singla, Wahi and Dasgupta (RAS 61, 2013) on Pinocchio
(kinematics) and Coal (collision and distance)::

    import varplan_pin as vp

    scene = vp.load_scene("scenes/planar_three_obstacles.yaml")
    result = vp.plan(scene, seed=0)
    print(result.found, result.metrics["path_length"])
"""

from .bspline import BSplinePath, basis_matrix
from .collision import CollisionWorld
from .dh import DHChain, chain_to_robot, load_dh_file
from .ends import Configuration, EndCondition, Pose, Position
from .errors import InputError, SolverNotFound, VarplanError
from .example_robots import EXAMPLE_ROBOTS, load_example_robot
from .options import PlannerOptions
from .planner import make_problem, plan
from .problem import Problem
from .result import Result
from .robot import Robot
from .scene import Obstacle, Scene, load_scene, scene_from_dict
from .solvers import available_solvers

__version__ = "0.1.0"

__all__ = [
    "EXAMPLE_ROBOTS",
    "BSplinePath",
    "CollisionWorld",
    "Configuration",
    "DHChain",
    "EndCondition",
    "InputError",
    "Obstacle",
    "PlannerOptions",
    "Pose",
    "Position",
    "Problem",
    "Result",
    "Robot",
    "Scene",
    "SolverNotFound",
    "VarplanError",
    "available_solvers",
    "basis_matrix",
    "chain_to_robot",
    "load_dh_file",
    "load_example_robot",
    "load_scene",
    "make_problem",
    "plan",
    "scene_from_dict",
]
