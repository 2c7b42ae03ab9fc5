"""The ``pneumo`` command line: :mod:`pneumo_cli.cli` dispatches, :mod:`pneumo_cli.commands` holds one
module per sub-command. The top of the package graph (models -> fmu -> cosim -> studies -> here)."""
import os as _os
import sys as _sys

if _sys.argv and (_sys.argv[0] == "-m" or _os.path.basename(_sys.argv[0]) == "pneumo"):
    # the command line (python -m pneumo_cli.cli, the pneumo script): Ctrl-C during the imports
    from common.signals import quiet_startup

    quiet_startup()
