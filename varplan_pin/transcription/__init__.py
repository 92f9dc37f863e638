"""The planning problem as a solver-independent nonlinear program.

:class:`Problem` turns a robot, its collision world, two end conditions and the
planner options into the program every backend solves: the objective (action
plus slope deviation), the end equalities, the obstacle inequalities and the
joint-limit bounds on the control points, with their derivatives.
"""

from varplan_pin.transcription.problem import Problem

__all__ = ["Problem"]
