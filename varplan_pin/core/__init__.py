"""The bottom layer: errors, checked input fields, planner options, B-splines,
mesh files (read, checked and built into Coal BVHs).

Nothing here knows about robots, geometry or solvers; every other layer may
use it.
"""
