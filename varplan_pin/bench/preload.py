"""What a benchmark worker imports before its first problem.

The package imports its heavy libraries on first use; a worker that imported
them inside its first timed plan would charge that problem with them. The
process pool's fork server imports this module once, and every worker starts
with these already loaded.
"""

import casadi  # noqa: F401  (the ipopt and casadi:* backends)
import scipy.interpolate  # noqa: F401  (B-spline bases)
import scipy.linalg  # noqa: F401  (IK's LAPACK calls)
import scipy.optimize  # noqa: F401  (the augmented Lagrangian's L-BFGS-B option)
import scipy.sparse  # noqa: F401  (sparse Jacobians)

import varplan_pin.bench.records  # noqa: F401
import varplan_pin.solvers.augmented_lagrangian  # noqa: F401
