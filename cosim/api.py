"""The Python API: what ``pneumo`` does, in a few lines of a notebook.

::

    import cosim
    sc = cosim.load_scenario("paper-fig7", {"controller.forgetting": 0.99})
    res = cosim.simulate(sc)            # nothing is written
    res.summary["verdict"], res.to_dataframe().head()
    res.plot()                          # a matplotlib Figure (shown inline in Jupyter; show=True: a window)
    res.save("out/fig7")                # what 'pneumo run' writes
    table = cosim.sweep("sweep.toml", workers=2)   # a DataFrame, one row per case

and ``models.linearize(600).to_control()`` for the linearisation (python-control objects).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from .result import Result
from .scenario import Scenario, ScenarioError

__all__ = ["load_scenario", "simulate", "sweep", "Result", "Scenario", "ScenarioError"]


def load_scenario(name_or_path, overrides: dict | None = None) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file, with ``overrides`` applied.

    Parameters
    ----------
    name_or_path : str or path
        ``"paper-fig7"`` (``pneumo scenarios`` lists them) or a TOML file (every key with its
        default and unit: docs/reference.md).
    overrides : dict, optional
        Dotted keys as in sweeps: ``{"controller.forgetting": 0.99, "plant.parameters.J": 0.3}``.
        Unknown keys and bad values are refused with the key's path.

    Returns
    -------
    Scenario
        The validated scenario (a pydantic model: ``sc.duration``, ``sc.controller.order`` ...).

    Raises
    ------
    ScenarioError
        A ``ValueError`` naming the key and what is wrong with it.
    """
    from .scenario import load_scenario as _load
    from .scenario import resolve_paths, scenario_from_dict

    sc = _load(str(name_or_path))
    if not overrides:
        return sc
    from . import sweeps as _sweep_module

    doc = _sweep_module.apply_overrides(sc.model_dump(mode="json", exclude_unset=False), dict(overrides),
                                        origin="overrides")
    out = scenario_from_dict(doc, origin=f"{name_or_path} with overrides")
    path = Path(str(name_or_path))
    if path.exists():
        resolve_paths(out.plant, path.parent)
    return out


def simulate(scenario: Scenario | str, plant=None, progress: bool = False, profile: bool = False) -> Result:
    """Run ``scenario`` and return its :class:`Result`; nothing is written to disk.

    Parameters
    ----------
    scenario : Scenario or str or path
        A scenario from :func:`load_scenario`, or a built-in name / TOML file loaded with it.
    plant : object, optional
        An already opened plant (an object with the plant interface of ``cosim.plants``) to use
        instead of building the one ``[plant]`` describes; default: ``[plant]``'s.
    progress : bool, default False
        Show a progress bar (tqdm, on stderr) over the simulated time.
    profile : bool, default False
        Measure where the run's wall time goes: ``result.summary["profile"]`` then holds
        ``plant_s`` (plant FMU steps), ``controller_s`` (controller updates), ``other_s`` and
        ``total_s``, in seconds.

    Returns
    -------
    Result
        ``.summary`` (what ``summary.json`` holds: RMS errors, verdict, ...), ``.to_dataframe()``,
        ``.plot()``, ``.plot_estimates()``, ``.save(dir)``. A faulted run is a result too
        (``result.status == "fault"``, ``result.message``); the FMU's log stays in memory
        (``result.run.fmu_log``).

    Raises
    ------
    ValueError
        Bad input (an unknown scenario, a scenario that does not validate, a plant that does not
        fit), with a message naming what is wrong.
    """
    from .master import Master
    from .runner import offline_analysis

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    run = Master(scenario, plant=plant).setup().run(progress=progress, profile=profile)
    return Result(run.replace(offline=offline_analysis(run)), profile=profile)


def sweep(sweep_or_path, workers: int | None = None, scheduler: str | None = None, out_dir=None,
          progress: bool = False):
    """Run a sweep on local Dask worker processes (or a cluster) and return its table.

    Parameters
    ----------
    sweep_or_path : str or path or dict
        A sweep TOML file (format: docs/reference.md) or the dict ``cosim.sweep_file.load_sweep``
        returns.
    workers : int, optional
        Local worker processes; default 1.
    scheduler : str, optional
        Address of a running Dask scheduler (``"tcp://host:8786"``) instead of local workers.
    out_dir : str or path, optional
        Where the case files go (a rerun into it resumes); default: a temporary folder removed
        afterwards.
    progress : bool, default False
        Show a progress bar over the cases.

    Returns
    -------
    pandas.DataFrame
        One row per case (the rows of ``sweep.csv``): ``param:<key>`` columns, ``status``,
        ``verdict`` and the summary numbers.

    Notes
    -----
    Worker processes import the calling script: in a script, call this under
    ``if __name__ == "__main__":``.
    """
    from . import sweeps as _sweep_module

    sw = sweep_or_path
    if not isinstance(sw, dict):
        sw = _sweep_module.load_sweep(sw)
    if out_dir is not None:
        _sweep_module.run_sweep(sw, out_dir, workers=workers, scheduler=scheduler, progress=progress)
        return _sweep_module.write_table(Path(out_dir), sw)
    with tempfile.TemporaryDirectory(prefix="pneumo_sweep_") as d:
        _sweep_module.run_sweep(sw, d, workers=workers, scheduler=scheduler, progress=progress)
        return _sweep_module.write_table(Path(d), sw)
