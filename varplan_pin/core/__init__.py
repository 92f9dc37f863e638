"""The bottom layer: errors, checked input fields, planner options, B-splines.

Nothing here knows about robots, geometry or solvers; every other layer may
use it.
"""
