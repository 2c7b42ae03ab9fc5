"""The ``pneumo`` command line: :mod:`pneumo_cli.cli` dispatches, :mod:`pneumo_cli.commands` holds one
module per sub-command. The top of the package graph (models -> fmu -> cosim -> studies -> here)."""
import os as _os
import sys as _sys

#: the cyclic garbage collector's first threshold in the command line (mypy's choice): a command
#: allocates most of its objects while it imports numpy, pydantic, matplotlib ..., and they all
#: survive; at Python's default (700) the collector walks them ~260 times, three of them full
#: collections, 0.15 s of the CPU time of ``pneumo run paper-fig7`` (a tenth). Cycles are still
#: collected, every 200 000 allocations, so a long sweep's memory stays bounded.
GC_THRESHOLD = (200_000, 30, 30)

if _sys.argv and (_sys.argv[0] == "-m" or _os.path.basename(_sys.argv[0]) == "pneumo"):
    # the command line (python -m pneumo_cli.cli, the pneumo script): Ctrl-C during the imports
    import gc as _gc

    from common.signals import quiet_startup

    _gc.set_threshold(*GC_THRESHOLD)
    quiet_startup()
