"""Robots and where they come from.

- :class:`~varplan_pin.robots.robot.Robot`: a Pinocchio model, its Coal
  collision geometry and a tool point; built from a URDF file or string, or
  from the Pinocchio objects a user has (:meth:`Robot.from_pinocchio`);
- :mod:`~varplan_pin.robots.collision_meshes`: collision meshes read by the
  planner's mesh reader (:mod:`varplan_pin.core.meshes`), not Coal's loader;
- :mod:`~varplan_pin.robots.dh`: DH chains with box links, as URDF;
- :mod:`~varplan_pin.robots.example_robots`: example-robot-data robots by name;
- :mod:`~varplan_pin.robots.sources`: the registry of sources scene files use.
"""

from varplan_pin.robots.robot import Robot

__all__ = ["Robot"]
