"""Sub-commands of ``pneumo``: one module per command, each exposing ``register(subparsers)``.

``register`` adds an ``argparse`` sub-parser and sets ``func`` to a callable ``func(args) -> int``.
User errors are raised as ``ValueError`` (or ``OSError`` for files) with a message that names what
is wrong and how to fix it; :func:`pneumo_cli.cli.main` turns them into one line on stderr and exit code 2.
"""
