"""``python -m benchmarks``: the issue 6 benchmark (see benchmarks/cosim_bench.py)."""

import sys

from benchmarks.cosim_bench import main

sys.exit(main())
