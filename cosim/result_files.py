"""Writing a :class:`cosim.result.Result` to a folder: what ``pneumo run`` and ``Result.save`` write.

``results.csv``, ``summary.json``, the figures (:func:`write_plots`) and ``fmu.log``; the
:class:`~cosim.result.Result` itself holds the data only and calls these.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from common.atomic import atomic_write_json, atomic_write_text

if TYPE_CHECKING:
    from .figure_jobs import FigureJob
    from .result import Result, RunResult
    from .scenario import Scenario
    from .summary import Summary


#: the figure formats: the file suffix, matplotlib's backend chosen by it (``save_figure``)
PLOT_FORMATS = ("png", "svg")


def wants_figures(sc: Scenario, plots: bool | None) -> bool:
    """Whether a run of ``sc`` is to get its figures: ``plots``, default the scenario's ``outputs.plots``."""
    return bool(plots if plots is not None else sc.outputs.plots)


def draws_figures(result: RunResult, plots: bool | None) -> bool:
    """Whether the run ``result`` gets its figures: :func:`wants_figures`, never for an
    interrupted run."""
    return result.status != "interrupted" and wants_figures(result.scenario, plots)


def run_figures(result: RunResult, out: Path, fmt: str = "png") -> list[FigureJob]:
    """The figures drawn from the recorded columns alone (tracking, input/output, estimates), to be
    written into ``out`` as ``fmt`` (:data:`PLOT_FORMATS`)."""
    _check_format(fmt)
    if result.recorder.n < 2:
        return []
    return _figures(result.scenario, result.recorder, out, fmt)


def planned_figures(sc: Scenario, out: Path, fmt: str = "png") -> list[FigureJob]:
    """The :func:`run_figures` the run of ``sc`` will have, known before it runs: the recorded
    columns replaced by placeholders of the expected length
    (:class:`~cosim.figure_jobs.Expected`), to build the figures' frames ahead of the data
    (:meth:`cosim.plot_worker.PlotWorker.prepare`)."""
    from .figure_jobs import Expected

    _check_format(fmt)
    rows = int(round(sc.duration / sc.Ts)) // sc.outputs.decimation + 1
    return _figures(sc, Expected(rows, sc.duration), out, fmt)


def _check_format(fmt: str) -> None:
    if fmt not in PLOT_FORMATS:
        raise ValueError(f"plot format '{fmt}': give one of {', '.join(PLOT_FORMATS)}")


def _figures(sc: Scenario, rec, out: Path, fmt: str) -> list[FigureJob]:
    from .figure_jobs import FigureJob

    sw = sc.controller.switch_time if sc.controller.kind != "lead" else None
    jobs = [FigureJob("cosim.plots:plot_tracking",
                      (rec, out / f"tracking.{fmt}", f"{sc.name}: nominal beta = {sc.reference.nominal:g} counts", sw),
                      out / f"tracking.{fmt}")]
    if sc.figure == "fig3" or sc.controller.kind == "lead":
        p = out / f"input_output.{fmt}"
        jobs.append(FigureJob("cosim.plots:plot_io", (rec, p, f"{sc.name}: input (upper) and output (lower)"), p))
    if sc.controller.kind != "lead":
        p = out / f"estimates.{fmt}"
        jobs.append(FigureJob("cosim.plots:plot_estimates",
                              (rec, p, sc.controller.order, f"{sc.name}: online estimates (eq. 16-17)", sw), p))
    return jobs


def offline_figures(result: RunResult, out: Path, fmt: str = "png") -> list[FigureJob]:
    """The figures of the offline analysis (the estimates of the offline RLS against time)."""
    from .figure_jobs import FigureJob

    ident = result.offline.get("identify")
    if not ident or result.recorder.n < 2:
        return []
    p = out / f"theta_history.{fmt}"
    return [FigureJob("cosim.identify_io:plot_theta_history", (ident["_result"], p), p, {"Ts": result.scenario.Ts})]


def write_plots(result: RunResult, out: Path, fmt: str = "png", plotter=None, pending=None) -> list[str]:
    """The figures of the run ``result`` written into ``out``; returns their file names.

    ``plotter``: what draws them (:class:`cosim.plot_worker.PlotWorker`; default this process);
    ``pending``: the :func:`run_figures` already submitted to it (:func:`cosim.runner.run_to_dir`
    submits them as soon as the simulation ends)."""
    from .figure_jobs import IN_PROCESS

    plotter = plotter or IN_PROCESS
    if pending is None:
        pending = plotter.submit(run_figures(result, out, fmt))
    offline = offline_figures(result, out, fmt)
    later = plotter.submit(offline) if offline else None
    return pending.result() + (later.result() if later else [])


def write_into(result: Result, folder: Path, plots: bool | None = None, fmu_log: bool = True,
               csv: bool = True, fmt: str = "png", plotter=None, pending=None) -> Summary:
    """Write results.csv, summary.json, the figures (and fmu.log) into the existing ``folder``
    in that order, so that a failing plot never loses the results; returns the summary.
    ``csv=False``: results.csv is there already (:func:`cosim.runner.run_to_dir` writes it first).
    ``fmt``, ``plotter``, ``pending``: see :func:`write_plots`."""
    folder = Path(folder)
    if csv:
        result.recorder.write_csv(folder / "results.csv")
    summary = result.summary
    atomic_write_json(folder / "summary.json", summary)
    if fmu_log and result.run.fmu_log is not None:
        atomic_write_text(folder / "fmu.log", "".join(f"{ln}\n" for ln in result.run.fmu_log))
    if draws_figures(result.run, plots):
        summary["plots"] = write_plots(result.run, folder, fmt, plotter, pending)
        atomic_write_json(folder / "summary.json", summary)
    return summary


def save(result: Result, out_dir, plots: bool | None = None) -> Path:
    """Write what ``pneumo run`` writes into ``out_dir`` (replacing an earlier run there as a
    whole); returns the folder."""
    from common.atomic import new_work_dir, replace_dir

    from .outdir import check_run_dir, mark

    out = check_run_dir(out_dir)
    work = new_work_dir(out)
    try:
        mark(work)
        write_into(result, work, plots)
    except BaseException:
        import shutil

        shutil.rmtree(work, ignore_errors=True)
        raise
    replace_dir(work, out)
    return out
