"""varplan_pin: direct variational path planning for redundant manipulators.

The method of Shukla, Singla, Wahi and Dasgupta (RAS 61, 2013) on Pinocchio
(kinematics) and Coal (collision and distance)::

    import varplan_pin as vp

    scene = vp.load_scene("scenes/planar_three_obstacles.yaml")
    result = vp.plan(scene, seed=0)
    print(result.found, result.metrics["path_length"])
"""

from varplan_pin.core.bspline import BSplinePath, basis_matrix
from varplan_pin.core.errors import InputError, SolverNotFound, VarplanError
from varplan_pin.core.options import PlannerOptions
from varplan_pin.ends import Configuration, EndCondition, Pose, Position
from varplan_pin.geometry.world import CollisionWorld
from varplan_pin.planning.planner import make_problem, plan
from varplan_pin.planning.problem import Problem
from varplan_pin.planning.result import Result
from varplan_pin.robots.dh import DHChain, chain_to_robot, load_dh_file
from varplan_pin.robots.example_robots import EXAMPLE_ROBOTS, load_example_robot
from varplan_pin.robots.robot import Robot
from varplan_pin.scene.yaml_format import Obstacle, Scene, load_scene, scene_from_dict
from varplan_pin.solvers import available_solvers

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
