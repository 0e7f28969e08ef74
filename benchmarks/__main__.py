"""``python -m benchmarks``: the master against OSP libcosim and direct calls (``cosim bench``)."""

from pendulum3d.cosim.bench import main
from pendulum3d.cosim.fmi import exit_skipping_teardown

exit_skipping_teardown(main())  # the process loaded pythonfmu FMUs (see pendulum3d.cosim.fmi)
