"""Writing a :class:`cosim.result.Result` to a folder: what ``pneumo run`` and ``Result.save`` write.

``results.csv``, ``summary.json``, the figures (:func:`write_plots`) and ``fmu.log``; the
:class:`~cosim.result.Result` itself holds the data only and calls these.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from common.atomic import atomic_write_json, atomic_write_text

if TYPE_CHECKING:
    from .result import Result, RunResult
    from .summary import Summary


def write_plots(result: RunResult, out: Path) -> list[str]:
    """The figures of the run ``result`` written into ``out``; returns their file names."""
    from . import plots

    sc = result.scenario
    rec = result.recorder
    written: list[str] = []
    if rec.n < 2:
        return written
    sw = sc.controller.switch_time if sc.controller.kind != "lead" else None
    title = f"{sc.name}: nominal beta = {sc.reference.nominal:g} counts"
    p = out / "tracking.png"
    plots.plot_tracking(rec, p, title, sw)
    written.append(p.name)
    if sc.figure == "fig3" or sc.controller.kind == "lead":
        p = out / "input_output.png"
        plots.plot_io(rec, p, f"{sc.name}: input (upper) and output (lower)")
        written.append(p.name)
    if sc.controller.kind != "lead":
        p = out / "estimates.png"
        plots.plot_estimates(rec, p, sc.controller.order, f"{sc.name}: online estimates (eq. 16-17)", sw)
        written.append(p.name)
    ident = result.offline.get("identify")
    if ident:
        from .identify_io import plot_theta_history

        p = out / "theta_history.png"
        plot_theta_history(ident["_result"], p, Ts=sc.Ts)
        written.append(p.name)
    return written


def write_into(result: Result, folder: Path, plots: bool | None = None, fmu_log: bool = True,
               csv: bool = True) -> Summary:
    """Write results.csv, summary.json, the figures (and fmu.log) into the existing ``folder``
    in that order, so that a failing plot never loses the results; returns the summary.
    ``csv=False``: results.csv is there already (:func:`cosim.runner.run_to_dir` writes it first)."""
    folder = Path(folder)
    if csv:
        result.recorder.write_csv(folder / "results.csv")
    summary = result.summary
    atomic_write_json(folder / "summary.json", summary)
    if fmu_log and result.run.fmu_log is not None:
        atomic_write_text(folder / "fmu.log", "".join(f"{ln}\n" for ln in result.run.fmu_log))
    if result.status != "interrupted" and (plots if plots is not None else result.scenario.outputs.plots):
        summary["plots"] = write_plots(result.run, folder)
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
