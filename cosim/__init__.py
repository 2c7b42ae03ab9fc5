"""Co-simulation master, scenarios, timed events, sweeps, the Python API and its ``Result``.

The studies and the report are in :mod:`studies`, the ``pneumo`` command line in :mod:`pneumo_cli`.

The Python API (see :mod:`cosim.api`): ``cosim.load_scenario``, ``cosim.simulate`` -> ``Result``
(``.summary``, ``.to_dataframe()``, ``.plot()``, ``.plot_estimates()``, ``.save(dir)``),
``cosim.sweep`` -> DataFrame. The modules (``cosim.master``, ``cosim.scenario`` ...) are imported
by name; ``dir(cosim)`` lists the API only.
"""
import os as _os
import sys as _sys

if _sys.argv and (_sys.argv[0] == "-m" or _os.path.basename(_sys.argv[0]) == "pneumo"):
    # python -m cosim.isolation, the pneumo script: Ctrl-C during the imports below
    from common.signals import quiet_startup

    quiet_startup()

from .api import Result, Scenario, ScenarioError, load_scenario, simulate, sweep  # noqa: E402

__all__ = ["load_scenario", "simulate", "sweep", "Result", "Scenario", "ScenarioError"]


def __dir__():
    return sorted(__all__)
