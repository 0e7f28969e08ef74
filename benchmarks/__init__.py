"""Performance benchmarks of the co-simulation (``python -m benchmarks``, ``cosim bench``).

Timings live here, never as assertions in the tests; docs/performance.md reports them.
"""
