"""What every backend returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SolverOutput:
    """The outcome of one backend run on one :class:`~varplan_pin.transcription.Problem`.

    Attributes:
        x: Final decision vector (control points, row-major).
        converged: The backend's own convergence test passed.
        status: Short machine-readable status (``converged``, ``time_limit``, ...).
        message: Human-readable detail.
        iterations: Outer iterations (AL) or Ipopt iterations.
        function_evaluations: Objective / constraint evaluations.
        primal_residual: Largest constraint violation at ``x``.
        dual_residual: Stationarity residual at ``x`` (backend's own measure).
        wall_time: Seconds spent in the backend.
        extra: Backend-specific statistics (passed through).
    """

    x: np.ndarray
    converged: bool
    status: str
    message: str = ""
    iterations: int = 0
    function_evaluations: int = 0
    primal_residual: float = float("nan")
    dual_residual: float = float("nan")
    wall_time: float = 0.0
    extra: dict = field(default_factory=dict)
