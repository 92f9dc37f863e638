"""Kinematics beyond Pinocchio's own: batched placements and Jacobians in one
compiled call (:mod:`~varplan_pin.kinematics.kernel`, optional C++ extension
with a Python fallback), and inverse kinematics for any end condition
(:mod:`~varplan_pin.kinematics.ik`).
"""
