"""``python -m benchmarks``: the issue 6 benchmark (see benchmarks/cosim_bench.py)."""

from benchmarks.cosim_bench import main
from cosim.fmi import exit_skipping_teardown

exit_skipping_teardown(main())  # the process loaded pythonfmu FMUs (see cosim.fmi)
