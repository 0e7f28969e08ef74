"""``python -m benchmarks``: the master against OSP libcosim and direct calls (``cosim bench``)."""

import sys

from pendulum3d.cosim.bench import main

sys.exit(main())
