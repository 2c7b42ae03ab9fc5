"""Co-simulation master, scenarios, timed events, sweeps, the Python API and its ``Result``.

The studies and the report are in :mod:`studies`, the ``pneumo`` command line in :mod:`pneumo_cli`.

The Python API (see :mod:`cosim.api`): ``cosim.load_scenario``, ``cosim.simulate`` -> ``Result``
(``.summary``, ``.to_dataframe()``, ``.plot()``, ``.plot_estimates()``, ``.save(dir)``),
``cosim.sweep`` -> DataFrame. The modules (``cosim.master``, ``cosim.scenario`` ...) are imported
by name; ``dir(cosim)`` lists the API only.

The API is imported on first use, so that ``pneumo run`` (which imports ``cosim.master``
and with it this package) does not load the sweep machinery it does not use.
"""
import os as _os
import sys

if sys.argv and (sys.argv[0] == "-m" or _os.path.basename(sys.argv[0]) == "pneumo"):
    # python -m cosim.isolation, the pneumo script: Ctrl-C during the imports below
    from common.signals import quiet_startup

    quiet_startup()

__all__ = ["load_scenario", "simulate", "sweep", "Result", "Scenario", "ScenarioError"]


def __dir__():
    return sorted(__all__)


def __getattr__(name):
    if name in __all__:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'cosim' has no attribute '{name}'")
