"""The Python API: what ``pneumo`` does, in a few lines of a notebook.

::

    import cosim
    sc = cosim.load_scenario("paper-fig7", {"controller.forgetting": 0.99})
    res = cosim.simulate(sc)            # nothing is written
    res.summary["verdict"], res.to_dataframe().head()
    res.plot()                          # a matplotlib Figure (shown inline in Jupyter)
    res.save("out/fig7")                # what 'pneumo run' writes
    table = cosim.sweep("sweep.toml", workers=2)   # a DataFrame, one row per case

and ``models.linearize(600).to_control()`` for the linearisation (python-control objects).
"""
from __future__ import annotations

import importlib
import tempfile
from pathlib import Path

from .result import Result
from .scenario import Scenario, ScenarioError

# by name: the attribute ``cosim.sweep`` is the function below (see cosim/__init__.py)
_sweep_module = importlib.import_module("cosim.sweep")

__all__ = ["load_scenario", "simulate", "sweep", "Result", "ScenarioError"]


def load_scenario(name_or_path, overrides: dict | None = None) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file, with ``overrides`` applied.

    Parameters
    ----------
    name_or_path : str or path
        ``"paper-fig7"`` (``pneumo scenarios`` lists them) or a TOML file.
    overrides : dict, optional
        Dotted keys as in sweeps: ``{"controller.forgetting": 0.99, "plant.parameters.J": 0.3}``.
        Unknown keys and bad values are refused with the key's path.
    """
    from .scenario import load_scenario as _load
    from .scenario import resolve_paths, scenario_from_dict

    sc = _load(str(name_or_path))
    if not overrides:
        return sc
    doc = _sweep_module.apply_overrides(sc.model_dump(mode="json", exclude_unset=False), dict(overrides),
                                        origin="overrides")
    out = scenario_from_dict(doc, origin=f"{name_or_path} with overrides")
    path = Path(str(name_or_path))
    if path.exists():
        resolve_paths(out.plant, path.parent)
    return out


def simulate(scenario: Scenario | str, plant=None, progress: bool = False, profile: bool = False) -> Result:
    """Run ``scenario`` (a :class:`Scenario` or a name/path) and return its :class:`Result`.

    Nothing is written to disk: the FMU's log stays in memory (``result.run.fmu_log``). A faulted
    run is a result too (``result.status == "fault"``, ``result.message``); bad input raises
    ``ValueError``. ``plant``: an already opened plant object to use instead of ``[plant]``.
    """
    from .master import Master
    from .runner import offline_analysis

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    run = Master(scenario, plant=plant).setup().run(progress=progress, profile=profile)
    run.offline = offline_analysis(run)
    return Result(run, profile=profile)


def sweep(sweep_or_path, workers: int | None = None, scheduler: str | None = None, out_dir=None,
          progress: bool = False):
    """Run a sweep (a TOML file or the dict :func:`cosim.sweep.load_sweep` returns) on Dask and
    return its table as a pandas DataFrame (the rows of ``sweep.csv``).

    ``out_dir``: where the case files go (a rerun into it resumes); default: a temporary folder
    removed afterwards.
    """
    sw = sweep_or_path
    if not isinstance(sw, dict):
        sw = _sweep_module.load_sweep(sw)
    if out_dir is not None:
        _sweep_module.run_sweep(sw, out_dir, workers=workers, scheduler=scheduler, progress=progress)
        return _sweep_module.write_table(Path(out_dir), sw)
    with tempfile.TemporaryDirectory(prefix="pneumo_sweep_") as d:
        _sweep_module.run_sweep(sw, d, workers=workers, scheduler=scheduler, progress=progress)
        return _sweep_module.write_table(Path(d), sw)
