"""Subcommands of ``cosim``: each module defines ``add_parser(subparsers)``.

``add_parser`` registers the subcommand and sets ``main`` (``args.main(args) -> exit code``).
"""
