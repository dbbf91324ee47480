"""The ``daejnea`` command line: one module per command (see :mod:`daejnea.cli.app`).

``main(argv)`` runs it in-process (``daejnea = daejnea.cli:main``; ``python -m daejnea.cli``).
"""

from daejnea.cli.app import COMMANDS, Command, build_parser, main

__all__ = ["COMMANDS", "Command", "build_parser", "main"]
