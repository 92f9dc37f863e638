"""Planning: initial guesses, sampler seeding, the planner loop and Method II.

- :class:`~varplan_pin.planning.planner.Planner`: built once for a robot
  among obstacles; :meth:`Planner.problem` builds a query's transcription and
  :meth:`Planner.plan` solves, verifies and restarts;
- :class:`~varplan_pin.planning.result.Result` and its typed
  :class:`~varplan_pin.planning.result.Metrics`;
- :mod:`~varplan_pin.planning.initial_guess` (IK end candidates),
  :mod:`~varplan_pin.planning.sampling` (RRT-Connect seeds),
  :mod:`~varplan_pin.planning.method_ii` (the paper's fixed-end baseline).
"""

from varplan_pin.planning.planner import Planner
from varplan_pin.planning.result import Metrics, Result

__all__ = ["Metrics", "Planner", "Result"]
