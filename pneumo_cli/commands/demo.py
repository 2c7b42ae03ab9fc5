"""``pneumo demo``: the README's main job.

Runs every paper scenario and the scenarios beyond it on the built-in plant FMU
(``--out/<scenario>/``), the linearisation study along the stroke (``--out/study/``) and the
reproduction report (``--out/report/report.md``), writing results and plots.

The scenarios, the study and the report's own computations are independent of each other, so
they run side by side in worker processes (``--jobs``, default: every core this process may use).
Each worker computes exactly what the serial run computes (same scenario objects, same seeds,
fresh interpreters started with 'spawn', so no state is inherited from the parent): the results
are the same bit for bit (tests/test_demo_pool.py).
"""
from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: rough cost order (longest first), so that the longest jobs start first on few cores
_LONG_FIRST = ("study", "ripple", "paper-order3-robust", "mrac", "payload-change", "supply-drop", "paper-fig5",
               "paper-mrac", "gravity", "exact")


def register(sub) -> None:
    p = sub.add_parser("demo", help="the main job: paper scenarios and the linearisation study",
                       description="Run every paper scenario and those beyond it, the linearisation study "
                                   "and the reproduction report; write results and plots to --out (minutes; "
                                   "one line per step).")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--quick", action="store_true", help="shorter runs, a coarser study and no report (smoke test)")
    p.add_argument("--jobs", type=_jobs, default=0, metavar="N",
                   help="worker processes (0: one per usable core; 1: everything in this process)")
    p.set_defaults(func=run)


def _jobs(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise argparse.ArgumentTypeError(f"'{text}': give a whole number >= 0 (0: one per usable core)")
    return n


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)


def scenario_job(name: str, out: Path, quick: bool, progress: bool = False) -> dict:
    """One built-in scenario into ``out/<name>`` (as ``pneumo run``); its summary."""
    from cosim.runner import run_scenario
    from cosim.scenario import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario(name)
    if quick:  # 8 s, or up to 4 s past the last event (a run must contain its events)
        last = max((e.time for e in sc.events), default=0.0)
        sc.duration = min(sc.duration, max(8.0, last + 4.0))
    return dict(run_scenario(sc, Path(out) / name, progress=progress))


def study_job(out: Path, quick: bool, progress: bool = False) -> dict:
    """The linearisation study along the stroke into ``out/study``; its summary."""
    import numpy as np

    from studies.study import run_study
    from models.parameters import ParameterSet

    step = 250 if quick else 50
    return run_study(np.arange(100, 1101, step), Path(out) / "study", ParameterSet.paper(), progress=progress)


def _call(fn, args, kwargs):
    return fn(*args, **kwargs)


class _Serial:
    """The executor interface for ``--jobs 1``: each job runs when its result is asked for."""

    class _Lazy:
        def __init__(self, fn, args, kwargs):
            self.fn, self.args, self.kwargs = fn, args, kwargs

        def result(self):
            return self.fn(*self.args, **self.kwargs)

    def submit(self, fn, *args, **kwargs):
        return self._Lazy(fn, args, kwargs)

    def shutdown(self, wait=True, cancel_futures=False):
        pass


def _executor(jobs: int, n_tasks: int):
    if jobs == 1 or n_tasks <= 1:
        return _Serial()
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=min(jobs, n_tasks), mp_context=multiprocessing.get_context("spawn"))


def run(args) -> int:
    from pneumo_cli.commands.run import BEYOND_SCENARIOS, PAPER_SCENARIOS
    from cosim.runner import summary_line

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out '{out}' is a file; give a folder for the results")
    out.mkdir(parents=True, exist_ok=True)
    jobs = args.jobs or usable_cores()
    serial = jobs == 1
    names = PAPER_SCENARIOS + BEYOND_SCENARIOS
    # serial: progress bars as before; in workers they would interleave, so one line per job instead
    bars = serial and sys.stderr.isatty()
    tasks: dict[str, tuple[Callable[..., dict], tuple, dict[str, Any]]] = {
        n: (scenario_job, (n, out, args.quick), {"progress": bars}) for n in names}
    tasks["study"] = (study_job, (out, args.quick), {"progress": serial and not args.quick})
    rep_dir = out / "report"
    if not args.quick:
        from studies.report import report_jobs

        rep_dir.mkdir(parents=True, exist_ok=True)
        tasks.update(report_jobs(rep_dir))
    order = [k for k in _LONG_FIRST if k in tasks] + [k for k in tasks if k not in _LONG_FIRST]
    ex = _executor(jobs, len(tasks))
    if not serial:
        print(f"{len(tasks)} jobs on {min(jobs, len(tasks))} worker processes", file=sys.stderr)
    try:
        if serial:  # the order of the serial demo: scenarios, study, report
            order = list(tasks)
        fut = {k: ex.submit(_call, *tasks[k]) for k in order}
        worst = 0
        for n in names:
            summary = fut[n].result()
            print(summary_line(summary), flush=True)
            worst = max(worst, 0 if summary["status"] == "ok" else 1)
        print(f"plots and results under {out.resolve()}/<scenario>/ (tracking.png, summary.json, results.csv, ...)")
        study = fut["study"].result()
        orders = ", ".join(f"{r['beta_counts']:.0f}:{r.get('lattice_order', '-')}" for r in study["rows"])
        print(f"linearisation study ({len(study['rows'])} angles; lattice order by beta {orders}) -> {out / 'study'}")
        if not args.quick:
            from studies.report import write_report

            done = {k: fut[k].result() for k in report_jobs(rep_dir)}
            rep = write_report(rep_dir, runs_dir=out, done=done, steps=True)
            print(f"reproduction report (one row per claim of the paper) -> {rep}")
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown()
    print(f"main job done: see {out.resolve()}/<scenario>/tracking.png and {out.resolve()}/study/*.png")
    return worst
