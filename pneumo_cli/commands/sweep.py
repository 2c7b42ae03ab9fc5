"""``pneumo sweep SWEEP.toml --out DIR`` and ``pneumo sweep-plot TABLE --x KEY --metric NAME``."""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("sweep", help="run a scenario over a grid / random sample of settings (Dask)",
                       description="Run a scenario over the cases of a sweep file (a grid and/or a seeded random "
                                   "sample of dotted keys; format: docs/reference.md) on local Dask worker "
                                   "processes or a cluster. Each finished case is kept in --out/cases, so a "
                                   "rerun resumes; the table is sweep.csv and sweep.parquet, one row per case.")
    p.add_argument("sweep", help="sweep TOML file (format: docs/reference.md)")
    p.add_argument("--out", required=True, help="output folder (re-running into it resumes)")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, metavar="ADDR", help="address of a Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--retry-failed", action="store_true",
                   help="also rerun the cases recorded as failed (status error) in --out")
    p.add_argument("--dashboard", metavar="ADDR", default=None,
                   help="serve the local cluster's Dask dashboard at ADDR, e.g. :8787 (default: off)")
    p.add_argument("--timeout", type=float, default=None, metavar="SECONDS",
                   help="wall-clock limit of each case (also the scenario key 'timeout'); a case past it is "
                        "recorded as a fault, even when its FMU is blocked in its C code")
    p.set_defaults(func=run)
    q = sub.add_parser("sweep-plot", help="plot a metric of a sweep table against one or two parameters",
                       description="Plot one column of a sweep table (sweep.parquet or sweep.csv written by "
                                   "'pneumo sweep') against a swept parameter, or as a colour map over two.")
    q.add_argument("table", help="sweep.parquet or sweep.csv")
    q.add_argument("--x", required=True, metavar="KEY", help="swept parameter (dotted key) on the x axis")
    q.add_argument("--y", default=None, metavar="KEY", help="second swept parameter (colour map)")
    q.add_argument("--metric", required=True, metavar="COLUMN", help="column to plot, e.g. rms_error_after_counts")
    q.add_argument("--out", required=True, metavar="FILE.png", help="PNG file")
    q.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    q.set_defaults(func=run_plot)


def run(args) -> int:
    import os

    from cosim.sweeps import MAX_WORKERS, load_sweep, run_sweep

    if args.workers is not None and not (1 <= args.workers <= MAX_WORKERS):
        raise ValueError(f"--workers {args.workers}: give 1 to {MAX_WORKERS} local worker processes")
    if args.workers and args.scheduler:
        raise ValueError("give either --workers (local processes) or --scheduler (a Dask cluster), not both")
    if args.dashboard is not None and args.scheduler:
        raise ValueError("--dashboard is for the local cluster; a --scheduler serves its own dashboard")
    if args.timeout is not None and not (args.timeout > 0 and args.timeout < float("inf")):
        raise ValueError(f"--timeout {args.timeout:g}: give a positive number of seconds")
    sweep = load_sweep(args.sweep)
    res = run_sweep(sweep, args.out, workers=args.workers or min(os.cpu_count() or 1, MAX_WORKERS),
                    scheduler=args.scheduler, progress=not args.no_progress, retry_failed=args.retry_failed,
                    dashboard=args.dashboard, timeout=args.timeout)
    stale = f"; {res['stale']} case files of an earlier configuration moved to cases/stale" if res["stale"] else ""
    print(f"{res['cases']} cases: ran {res['ran']}, skipped {res['skipped']} already done, "
          f"{res['failed']} failed; {res['wall_s']:.1f} s{stale}")
    print(f"table: {res['csv']} and {res['parquet']}")
    return 0 if res["failed"] == 0 else 1


def run_plot(args) -> int:
    from common.atomic import check_new_file
    from cosim.sweeps import plot_table

    check_new_file(args.out, args.force, "--out")
    plot_table(args.table, args.x, args.metric, args.out, y=args.y)
    print(f"plot written to {args.out}")
    return 0
