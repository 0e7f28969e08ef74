"""``python -m cosim`` is the ``cosim`` command."""

from cosim.cli import console_main

console_main()
