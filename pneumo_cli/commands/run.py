"""``pneumo run NAME|FILE --out DIR``: run a scenario (built-in name, TOML file, or an SSP of
``pneumo export-ssp``)."""
from __future__ import annotations

import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

PAPER_SCENARIOS = ["paper-fig3", "paper-fig4", "paper-fig5", "paper-fig6", "paper-fig7",
                   "paper-order3", "paper-mrac"]
#: beyond the paper: its open problem solved, and adaptation when the plant changes
BEYOND_SCENARIOS = ["paper-order3-robust", "payload-change", "supply-drop"]


def register(sub) -> None:
    p = sub.add_parser("run", help="run a co-simulation scenario (built-in name or TOML file)",
                       description="Run a scenario; write results.csv, summary.json and plots to --out.")
    p.add_argument("scenario", help="built-in name (see 'pneumo scenarios'), a scenario TOML file, or an SSP "
                                    "(system.ssp of 'pneumo export-ssp')")
    p.add_argument("--out", required=True, help="output folder")
    p.epilog = ("Exit code 0 when the run ends with verdict tracks or degraded, 1 for unstable or a "
                "fault (see summary.json 'verdict' and 'criteria').")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (there is one only when stderr is a terminal)")
    p.add_argument("--show", action="store_true",
                   help="also open the tracking figure (and the estimates) in a window when the run is done")
    p.add_argument("--plots", choices=["png", "svg", "none"], default="png",
                   help="the figures as PNG, as SVG, or none (the scenario's outputs.plots = false: none); "
                        "drawn in a second process while the run writes its results")
    add_isolation_options(p)
    p.set_defaults(func=run)


def add_isolation_options(p) -> None:
    """``--isolate`` and ``--timeout`` (see cosim/isolation.py)."""
    p.add_argument("--isolate", choices=["auto", "always", "never"], default="auto",
                   help="run the plant in a child process, so that an FMU that crashes or hangs ends the run as "
                        "a fault with its results kept; auto (default): for a third-party FMU or with a timeout")
    p.add_argument("--timeout", type=float, default=None, metavar="SECONDS",
                   help="wall-clock limit of the run (also the scenario key 'timeout'); past it the run ends as "
                        "a fault with its results kept, even when the FMU is blocked in its C code")


def run(args) -> int:
    # first, before the heavy imports: the plot process imports matplotlib while this one simulates
    plotter = _plot_worker(args)
    try:
        code = _run(args, plotter)
    except BaseException:
        if plotter is not None:
            plotter.abort()
        raise
    if plotter is not None:
        plotter.close()  # the command's files are complete when it returns
    return code


def _plot_worker(args):
    """The plot process (cosim/plot_worker.py) when figures are to be drawn, else None."""
    if args.plots == "none":
        return None
    from cosim.plot_worker import PlotWorker

    return PlotWorker.start()


def _plot_options(args, sc, plotter) -> dict[str, Any]:
    """run_scenario's plots, fmt and plotter for ``--plots`` and the scenario's outputs.plots."""
    drawn = args.plots != "none" and sc.outputs.plots
    if not drawn and plotter is not None:
        plotter.close()  # not needed after all: stopped now rather than left importing
    return {"plots": drawn, "fmt": args.plots if drawn else "png", "plotter": plotter if drawn else None}


def _run(args, plotter) -> int:
    from cosim.runner import run_scenario, summary_line
    from cosim.scenario import load_scenario

    if Path(args.scenario).suffix == ".ssp":
        return _run_ssp(args, plotter)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = load_scenario(args.scenario)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    summary = run_scenario(sc, args.out, progress=show_progress(args, sc),
                           isolate=args.isolate, timeout=args.timeout, **_plot_options(args, sc, plotter))
    print(summary_line(summary))
    print(f"results in {Path(args.out).resolve()}")
    if args.show:
        show_run(sc, Path(args.out))
    return exit_code(summary)


def show_progress(args, sc) -> bool:
    """The progress bar (tqdm) for a run longer than 3 s simulated, on a terminal only: a bar
    written into a log file or a pipe is noise, and without it tqdm is not imported."""
    return not args.no_progress and sc.duration > 3.0 and sys.stderr.isatty()


def _run_ssp(args, plotter) -> int:
    """An SSP of 'pneumo export-ssp': its plant FMU with the controller its ctrl FMU holds (cosim/ssp.py)."""
    import shutil
    import tempfile

    from cosim.runner import run_scenario, summary_line
    from cosim.ssp import scenario_from_ssp

    if args.show:
        raise ValueError("--show is for scenarios; open the figures of the SSP's run in --out")
    work = Path(tempfile.mkdtemp(prefix="pneumo_ssp_run_"))
    try:
        sc = scenario_from_ssp(args.scenario, work)
        summary = run_scenario(sc, args.out, progress=show_progress(args, sc),
                               isolate=args.isolate, timeout=args.timeout, **_plot_options(args, sc, plotter))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(summary_line(summary))
    print(f"results in {Path(args.out).resolve()}")
    return exit_code(summary)


class _Columns:
    """``results.csv`` read back, with the ``column(name)`` the figure functions use."""

    def __init__(self, path: Path):
        import pandas as pd

        self._df = pd.read_csv(path)

    def column(self, name: str):
        return self._df[name].to_numpy()


def show_run(sc, out: Path) -> None:
    """The run's tracking figure (and estimates) on screen through pyplot; blocks until closed."""
    import matplotlib.pyplot as plt

    from cosim.plots import fig_estimates, fig_tracking

    rec = _Columns(out / "results.csv")
    sw = sc.controller.switch_time if sc.controller.kind != "lead" else None
    fig_tracking(rec, f"{sc.name}: nominal beta = {sc.reference.nominal:g} counts", sw, pyplot=True)
    if sc.controller.kind != "lead":
        fig_estimates(rec, sc.controller.order, f"{sc.name}: online estimates (eq. 16-17)", sw, pyplot=True)
    plt.show()


def exit_code(summary: Mapping[str, Any]) -> int:
    """0 for a run that ended normally with a verdict other than ``unstable``, else 1."""
    return 0 if summary["status"] == "ok" and summary.get("verdict") != "unstable" else 1


def run_builtin_scenarios(out: Path, quick: bool = False) -> int:
    """The README's main job: every paper scenario into ``out/<name>``."""
    from cosim.runner import run_scenario, summary_line
    from cosim.scenario import load_scenario, shortened

    worst = 0
    for name in PAPER_SCENARIOS + BEYOND_SCENARIOS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = load_scenario(name)
        if quick:
            sc = shortened(sc, 8.0)
        summary = run_scenario(sc, out / name, progress=sys.stderr.isatty())
        print(summary_line(summary))
        worst = max(worst, 0 if summary["status"] == "ok" else 1)
    print(f"plots and results under {out.resolve()}/<scenario>/ (tracking.png, summary.json, results.csv, ...)")
    return worst
