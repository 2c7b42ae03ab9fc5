"""Co-simulation master, scenarios, sweeps and the ``pneumo`` command line.

The Python API (see :mod:`cosim.api`): ``cosim.load_scenario``, ``cosim.simulate`` -> ``Result``
(``.summary``, ``.to_dataframe()``, ``.plot()``, ``.plot_estimates()``, ``.save(dir)``),
``cosim.sweep`` -> DataFrame. The modules (``cosim.master``, ``cosim.scenario`` ...) are imported
by name; ``dir(cosim)`` lists the API only.
"""
from .api import Result, Scenario, ScenarioError, load_scenario, simulate, sweep

__all__ = ["load_scenario", "simulate", "sweep", "Result", "Scenario", "ScenarioError"]


def __dir__():
    return sorted(__all__)
