"""``python -m benchmarks``: the issue 6 benchmark (see benchmarks/cosim_bench.py)."""

from benchmarks.cosim_bench import exit_now, main

exit_now(main())
