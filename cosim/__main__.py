"""``python -m pendulum3d.cosim`` is the ``cosim`` command."""

from pendulum3d.cosim.cli import console_main

console_main()
