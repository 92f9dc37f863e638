"""A planned path ``q(s)``, ``s in [0, 1]``, in time: time parameterisation
within joint velocity and acceleration limits (:mod:`~varplan_pin.trajectory.timing`)
and export at a control rate as CSV, JSON or a ROS 2 JointTrajectory
(:mod:`~varplan_pin.trajectory.export`).
"""
