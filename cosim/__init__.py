"""The co-simulation master, its command line and everything around it.

First of all, the BLAS kernels of this process are pinned (:mod:`pendulum3d.cosim.kernels`),
before anything imports NumPy.
"""

from pendulum3d.cosim.kernels import pin

pin()
