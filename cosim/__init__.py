"""Co-simulation master, scenarios, sweeps and the ``pneumo`` command line.

The Python API (see :mod:`cosim.api`): ``cosim.load_scenario``, ``cosim.simulate`` -> ``Result``
(``.summary``, ``.to_dataframe()``, ``.plot()``, ``.plot_estimates()``, ``.save(dir)``),
``cosim.sweep`` -> DataFrame.
"""
from .api import Result, ScenarioError, load_scenario, simulate, sweep

__all__ = ["load_scenario", "simulate", "sweep", "Result", "ScenarioError"]
