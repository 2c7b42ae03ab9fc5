"""Run a scenario into a folder: ``results.csv``, ``summary.json`` and the figures.

Everything is written atomically and in this order: results first (so a failing plot never loses
them), then the summary, then the plots. With a plot process (``plotter``, what ``pneumo run``
passes: :mod:`cosim.plot_worker`) the figures are sent to it without their data before the
simulation (their frames, built meanwhile), handed to it as the simulation ends and drawn
while this process writes the results; the summary lists them once they are written. A fault
inside the run (FMU error, instability) still writes all three, with ``summary.json`` saying what
happened and when.

The run is written into a hidden folder beside ``out_dir`` that replaces ``out_dir`` as a whole
when the run ends: a rerun never leaves the previous run's plots beside the new results, and a run
that fails before it has results (bad scenario, plant set-up error) leaves the previous folder as
it was. An existing ``out_dir`` is replaced only when it is empty or an earlier run's (the marker
file of :mod:`cosim.outdir`), and one process at a time writes it (a lock beside it). Where the
plant runs (this process or a child, ``isolate``) and the wall-clock limit (``timeout``) are
:func:`cosim.isolation.run_master`'s.
An interrupted run (Ctrl-C) keeps its partial results and raises :class:`RunInterrupted`.
"""
from __future__ import annotations

import math
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from common.atomic import atomic_write_json, new_work_dir, replace_dir

from .isolation import run_master
from .outdir import RUN_MARKER, check_run_dir, lock, mark  # noqa: F401 - check_run_dir: its former home
from .result import Offline, Result, RunResult
from .figure_jobs import IN_PROCESS, FigureJob
from .result_files import draws_figures, planned_figures, run_figures, wants_figures, write_into
from .scenario import Scenario

if TYPE_CHECKING:  # the summary module is imported after the simulation (cosim.result, the variants below)
    from .summary import Summary


class RunInterrupted(KeyboardInterrupt):
    """The run was interrupted (Ctrl-C, SIGTERM); its partial results are in :attr:`out`."""

    def __init__(self, out):
        super().__init__(f"interrupted; partial results in {out}")
        self.out = str(out)


# the former private names (cosim/result.py imports them); the implementations are common.atomic's


def run_to_dir(sc: Scenario, out_dir, progress: bool = False, plots: bool | None = None,
               profile: bool = False, isolate: str = "auto", timeout: float | None = None,
               fmt: str = "png", plotter=None) -> Summary:
    """Run ``sc`` and write its outputs to ``out_dir``; returns the summary dict.

    ``isolate``, ``timeout``: where the plant runs and the wall-clock limit
    (:func:`cosim.isolation.run_master`; ``timeout`` None: the scenario's ``timeout``).
    ``plots``: draw the figures (default the scenario's ``outputs.plots``), as ``fmt`` (png, svg);
    ``plotter``: what draws them (a :class:`cosim.plot_worker.PlotWorker`, which gets the figures
    of the recorded columns as soon as the simulation ends and draws them while this process
    writes results.csv; default: this process, after the results).

    Raises :class:`RunInterrupted` (a KeyboardInterrupt) after writing the partial results of an
    interrupted run."""
    out = check_run_dir(out_dir)
    with lock(out):
        out = check_run_dir(out_dir)  # what the folder holds now that no one else writes it
        return _run_locked(sc, out, progress, plots, profile, isolate, timeout, fmt, plotter)


def _run_locked(sc, out: Path, progress, plots, profile, isolate, timeout, fmt, plotter) -> Summary:
    work = new_work_dir(out)
    mark(work)
    keep = False
    plotter = plotter or IN_PROCESS
    try:
        log = None
        if sc.plant.kind in ("builtin", "fmu"):
            log = work / "fmu.log"  # the plant FMU's own messages, appended as they arrive
            log.write_text("")
        if wants_figures(sc, plots):
            plotter.prepare(planned_figures(sc, work, fmt))  # frames, built by the plot process while this one simulates
        # the radii (no figure shows them) after the figures are handed over: the plot process's
        # wait is the command's
        run = run_master(sc, fmu_log=log, progress=progress, profile=profile, isolate=isolate, timeout=timeout,
                         radii_later=True)
        pending = plotter.submit(run_figures(run, work, fmt)) if draws_figures(run, plots) else None
        run = run.completed()
        run.recorder.write_csv(work / "results.csv")
        keep = True
        result = Result(run.replace(offline=offline_analysis(run)), profile=profile)
        # results.csv is written above, before the offline analysis that could fail: not twice
        summary = write_into(result, work, plots, fmu_log=log is None, csv=False, fmt=fmt, plotter=plotter,
                             pending=pending)
    except BaseException:
        plotter.abort()  # nothing more is written into the folder once it is moved
        log = work / "fmu.log"
        fresh = not out.exists() or not any(out.iterdir())
        if keep or (fresh and log.exists() and log.stat().st_size):
            # results written so far are kept; a failed set-up into a new folder keeps the FMU's log
            # (an earlier run's results in the folder are never replaced by a failed set-up)
            replace_dir(work, out)
        else:
            shutil.rmtree(work, ignore_errors=True)
        raise
    replace_dir(work, out)
    if result.status == "interrupted":
        raise RunInterrupted(out)
    return summary


def offline_analysis(result: RunResult) -> Offline:
    """Offline RLS (Fig. 4) and lattice J_N (Fig. 5) over the run's own (u, y) data."""
    sc = result.scenario
    o = sc.outputs
    if not (o.identify_order or o.lattice_nmax):
        return {}
    from controller import identify

    rec = result.recorder
    t = rec.column("t_s")
    keep = t >= o.identify_start
    # Deviation variables about the window's mean: the ARMA model (eq. 13) has no constant term.
    # J_N is over the covariance window k = lattice_nmax .. lattice_step - 1 (controller.identify).
    u = rec.column("u_ctrl_V")[keep]
    y = rec.column("beta_counts")[keep]
    u = u - np.mean(u)
    y = y - np.mean(y)
    out = Offline()
    try:
        if o.identify_order:
            res = identify(u, y, o.identify_order, forgetting=sc.controller.forgetting)
            out["identify"] = {"order": o.identify_order, "theta_a": res.theta_a.tolist(),
                               "theta_b": res.theta_b.tolist(), "_result": res}
        if o.lattice_nmax:
            k = min(o.lattice_step, len(u))
            lat = identify(u[:k], y[:k], 1, lattice_nmax=o.lattice_nmax)
            out["lattice_J"] = {str(m): float(v) for m, v in lat.lattice_J.items()}
            out["lattice_theta"] = {str(m): v.tolist() for m, v in lat.lattice_theta.items()}
            out["lattice_equations"] = lat.lattice_equations
            out["lattice_step"] = k
            out["lattice_window"] = lat.lattice_window
    except ValueError as exc:
        out["error"] = str(exc)
    return out


def run_scenario(sc: Scenario, out_dir, progress: bool = False, isolate: str = "auto",
                 timeout: float | None = None, plots: bool | None = None, fmt: str = "png",
                 plotter=None) -> Summary:
    """Run ``sc`` and its ``compare_nominal`` variants; Fig. 5 comparison when the lattice is on.
    ``isolate``, ``timeout``, ``plots``, ``fmt``, ``plotter``: per run, see :func:`run_to_dir`."""
    out = Path(out_dir)
    iso: dict[str, Any] = {"isolate": isolate, "timeout": timeout, "plots": plots, "fmt": fmt, "plotter": plotter}
    drawn = wants_figures(sc, plots)
    summary = run_to_dir(sc, out, progress=progress, **iso)
    if sc.compare_nominal:
        from .summary import OfflineSummary, VariantSummary

        curves = {}
        if "lattice_J" in summary.get("offline", {}):
            curves[f"beta = {sc.reference.nominal:g}"] = summary["offline"]["lattice_J"]
        variants = {}
        for beta in sc.compare_nominal:
            v = sc.model_copy(deep=True)
            v.reference.nominal = float(beta)
            v.compare_nominal = []
            v.name = f"{sc.name}-beta{beta:g}"
            sv = run_to_dir(v, out / f"beta_{beta:g}", progress=progress, **iso)
            var = VariantSummary(status=sv["status"], rms_error_before_counts=sv["rms_error_before_counts"],
                                 verdict=sv["verdict"], stable=sv["stable"])
            off = sv.get("offline", OfflineSummary())
            if "lattice_J" in off:
                curves[f"beta = {beta:g}"] = off["lattice_J"]
                var["lattice_J"] = off["lattice_J"]
                if "lattice_theta" in off:
                    var["lattice_theta"] = off["lattice_theta"]
                if "lattice_equations" in off:
                    var["lattice_equations"] = off["lattice_equations"]
            variants[f"{beta:g}"] = var
        summary["variants"] = variants
        if len(curves) > 1 and drawn:
            p = out / f"lattice_orders.{fmt}"
            job = FigureJob("cosim.plots:plot_lattice_compare",
                            (curves, p, f"{sc.name}: J_N against model order (eq. 15)"), p)
            summary.setdefault("plots", []).extend(_draw([job], plotter))
        atomic_write_json(out / "summary.json", summary)
    if sc.compare_lead and sc.controller.kind != "lead":
        v = sc.model_copy(deep=True)
        v.controller.kind = "lead"
        v.compare_lead = False
        v.events = [e for e in v.events if not any(k.startswith("controller.") for k in e.set)]
        v.name = f"{sc.name}-lead"
        sv = run_to_dir(v, out / "lead", progress=progress, **iso)
        summary["lead_variant"] = {k: sv.get(k) for k in ("status", "verdict", "rms_error_before_counts",
                                                           "event_recovery")}
        if drawn:
            p = out / f"recovery.{fmt}"
            job = FigureJob("cosim.plots:plot_recovery",
                            ({sc.controller.kind: out / "results.csv", "lead": out / "lead" / "results.csv"},
                             [e["applied_at_s"] for e in summary.get("events", [])], p,
                             f"{sc.name}: tracking error through the events"), p)
            summary.setdefault("plots", []).extend(_draw([job], plotter))
        atomic_write_json(out / "summary.json", summary)
    return summary


def _draw(jobs: list[FigureJob], plotter) -> list[str]:
    return (plotter or IN_PROCESS).submit(jobs).result()


def summary_line(summary: Mapping[str, Any]) -> str:
    def f(x):
        if x is None or (isinstance(x, float) and not math.isfinite(x)):
            return "n/a"
        return f"{x:.1f}" if abs(x) < 1e5 else f"{x:.3g}"

    ident = summary.get("identification") or {}
    kind = ((summary.get("settings") or {}).get("controller") or {}).get("kind")
    lead_only = kind == "lead" if kind else ident.get("verdict") == "not-estimated"
    # a lead-only run has no switch: its whole run after start-up is in the "before" RMS
    rms = (f"RMS error {f(summary['rms_error_before_counts'])} counts" if lead_only else
           f"RMS error before/after switch {f(summary['rms_error_before_counts'])}/"
           f"{f(summary['rms_error_after_counts'])} counts")
    return (f"{summary['scenario']}: {summary['status']}"
            f"{' (' + summary['message'] + ')' if summary['message'] else ''}; "
            f"{rms}, offset {f(summary['steady_offset_counts'])} counts, "
            f"verdict {summary['verdict']}"
            f"{' (' + '; '.join(summary['criteria']['reasons']) + ')' if summary['criteria']['reasons'] else ''}, "
            f"identification {ident.get('verdict', 'n/a')}"
            f"{' (' + '; '.join(ident['reasons']) + ')' if ident.get('reasons') and not lead_only else ''}, "
            f"{summary['real_time_factor']:.1f}x real time")
