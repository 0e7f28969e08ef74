"""Subcommands of ``cosim``: each module defines ``add_parser(subparsers)``.

``add_parser`` registers the subcommand and sets ``main`` (``args.main(args) -> exit code``).
The exit codes every subcommand uses are defined here; a command that a signal stopped
exits with 128 + the signal (:func:`pendulum3d.cosim.signals.exit_code`).
"""

#: A run that failed: an FMU error, a NaN, a failed check.
EXIT_FAILED = 1
#: Bad input (scenario, FMU, arguments), reported as one line on stderr.
EXIT_BAD_INPUT = 2
#: The reader of standard output went away (``cosim ... | head``): 128 + SIGPIPE.
EXIT_BROKEN_PIPE = 141
