"""The image-guided 3D inverted pendulum of IMR Hannover as FMI 2.0 co-simulation FMUs and
a co-simulation master: the Python API (docs/python-api.md).

>>> import pendulum3d as p3d
>>> run = p3d.simulate("regulation", stop_time=2.0)  # doctest: +SKIP
>>> run.metrics["max_abs_psi_deg"]  # doctest: +SKIP

:func:`simulate`, :func:`sweep` and :func:`design` are what ``cosim run``, ``cosim sweep``
and ``cosim design`` compute, on the same functions; :func:`session` gives a run to
advance in pieces; the Gymnasium environment is :mod:`pendulum3d.gym` (imported on its
own, with the ``gym`` extra).

Importing the package pins the BLAS kernels first (:mod:`pendulum3d.cosim.kernels`: the
same numbers on every machine), and loads neither NumPy nor the master: each function
imports what it needs when it is called.
"""

import pendulum3d.cosim  # noqa: F401 - first of all: pins the BLAS kernels before NumPy loads
from pendulum3d.simulation import Run, design, session, simulate, sweep

__all__ = ["Run", "design", "session", "simulate", "sweep"]
