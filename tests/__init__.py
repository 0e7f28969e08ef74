"""The test suite.

Importing it pins the BLAS kernels (:mod:`pendulum3d.cosim.kernels`) before any of its
modules imports NumPy, also for ``python -m tests.golden``.
"""

import pendulum3d.cosim  # noqa: F401
