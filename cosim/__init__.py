"""Co-simulation master, scenarios, sweeps and the ``pneumo`` command line.

The Python API (see :mod:`cosim.api`): ``cosim.load_scenario``, ``cosim.simulate`` -> ``Result``
(``.summary``, ``.to_dataframe()``, ``.plot()``, ``.plot_estimates()``, ``.save(dir)``),
``cosim.sweep`` -> DataFrame. The modules (``cosim.master``, ``cosim.scenario`` ...) are imported
by name; ``dir(cosim)`` lists the API only.

The API is imported on first use, so that ``pneumo run`` (which imports ``cosim.commands.run``
and with it this package) does not load the sweep machinery it does not use.
"""
import os as _os
import sys
import types

if sys.argv and (sys.argv[0] == "-m" or _os.path.basename(sys.argv[0]) == "pneumo"):
    # the command line (python -m cosim.cli, the pneumo script): Ctrl-C during the imports below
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


class _Package(types.ModuleType):
    """``cosim.sweep`` is the API function, also after the submodule ``cosim.sweep`` is imported
    (the import system then sets the package attribute, which this setter ignores)."""

    @property
    def sweep(self):
        from .api import sweep

        return sweep

    @sweep.setter
    def sweep(self, value):
        pass


sys.modules[__name__].__class__ = _Package
