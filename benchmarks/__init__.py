"""Performance benchmarks of the co-simulation (``python -m benchmarks``, ``cosim bench``).

Timings live here, never as assertions in the tests; docs/performance.md reports them.
Importing the package pins the BLAS kernels (:mod:`pendulum3d.cosim.kernels`) before any
benchmark imports NumPy.
"""

import pendulum3d.cosim  # noqa: F401
